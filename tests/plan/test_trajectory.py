import dataclasses

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from robogonio.config import HemisphereConfig
from robogonio.frames import check_transform, transform_points
from robogonio.plan.trajectory import hemisphere_stops, sample2base_from_centre

AXIS_TOL_MM = 1e-6


@pytest.mark.parametrize(("step", "count"), [(7.5, 276), (15.0, 66), (5.0, 593), (2.5, 2410)])
def test_stop_counts(cfg, step, count):
    h = cfg.hemisphere if step == 7.5 else cfg.hemisphere.with_step(step)
    assert len(hemisphere_stops(h)) == count


def test_counts_by_hand():
    # 11 rings x 25 azimuths + zenith with the defaults; rings start at the first elevation.
    h = HemisphereConfig(elevation_step_deg=5.0, azimuth_step_deg=5.0, first_elevation_deg=5.0)
    assert len(hemisphere_stops(h)) == 17 * 37 + 1
    h = dataclasses.replace(HemisphereConfig(), zenith=False)
    assert len(hemisphere_stops(h)) == 11 * 25
    full = HemisphereConfig(azimuth_min_deg=0.0, azimuth_max_deg=360.0)
    assert len(hemisphere_stops(full)) == 11 * 48 + 1


def test_every_optical_axis_passes_through_centre_at_radius(cfg):
    s = hemisphere_stops(cfg.hemisphere)
    check_transform(s.cam2sample)
    o = s.cam2sample[:, :3, 3]
    z = s.cam2sample[:, :3, 2]
    np.testing.assert_allclose(np.linalg.norm(o, axis=1), 350.0, atol=AXIS_TOL_MM)
    # Distance of the centre (origin) from each optical axis line, and in front of the camera.
    dist = np.linalg.norm(np.cross(-o, z), axis=1)
    assert dist.max() < AXIS_TOL_MM
    assert np.all(np.sum(-o * z, axis=1) > 0)
    # In the base frame, through the configured centre.
    cam2base = sample2base_from_centre(cfg.hemisphere.centre) @ s.cam2sample
    p = transform_points(cam2base, np.array([0.0, 0.0, 350.0]))
    np.testing.assert_allclose(p, np.broadcast_to(cfg.hemisphere.centre, p.shape), atol=AXIS_TOL_MM)


def test_orientation_is_the_papers_pitch_and_yaw(cfg):
    """Independent construction: Rz(p) Ry(pi/2 + t) orients a forward-x tool; our camera frame
    is that tool with axes renamed (camera z = tool x, camera x = tool y, camera y = tool z).
    """
    s = hemisphere_stops(cfg.hemisphere)
    t, p = s.inclination, s.azimuth
    for i in range(len(s)):
        tool = Rotation.from_euler("ZY", [p[i], np.pi / 2 + t[i]]).as_matrix()
        cam = tool[:, [1, 2, 0]]
        np.testing.assert_allclose(s.cam2sample[i, :3, :3], cam, atol=1e-12)
        x0 = 350.0 * np.array(
            [np.sin(t[i]) * np.cos(p[i]), np.sin(t[i]) * np.sin(p[i]), np.cos(t[i])]
        )
        np.testing.assert_allclose(s.cam2sample[i, :3, 3], x0, atol=1e-9)


def test_path_order_is_serpentine_with_zenith_last(cfg):
    s = hemisphere_stops(cfg.hemisphere)
    el, az = np.degrees(s.elevation), np.degrees(s.azimuth)
    assert el[-1] == pytest.approx(90.0)
    assert np.all(np.diff(el) >= -1e-9)
    np.testing.assert_allclose(az[:25], np.arange(-90, 90.1, 7.5))
    np.testing.assert_allclose(az[25:50], np.arange(90, -90.1, -7.5))
    assert az.min() == pytest.approx(-90) and az.max() == pytest.approx(90)
    # azimuth 0 is along base +x: the stop at az 0 on the lowest ring has the largest x.
    i = np.argmin(np.abs(az[:25]))
    assert s.cam2sample[i, 0, 3] == pytest.approx(s.cam2sample[:25, 0, 3].max())
