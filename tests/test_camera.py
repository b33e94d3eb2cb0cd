"""The camera model and the region of interest, against constructions written out here."""

import numpy as np
import pytest

from robogonio.camera import CameraModel, plane_points, roi_mask, roi_window
from robogonio.frames import invert_transform, look_at

K = np.array([[800.0, 0, 320.0], [0, 810.0, 240.0], [0, 0, 1]])
DIST = np.array([-0.21, 0.08, 0.0012, -0.0007, -0.01])
SHAPE = (480, 640)
#: Pixel agreement of two constructions of the same projection.
PX_TOL = 1e-6


def brown_conrady(K, d, p):
    """OpenCV's distortion model (k1, k2, p1, p2, k3), written from its documented formula."""
    k1, k2, p1, p2, k3 = d
    x, y = p[..., 0] / p[..., 2], p[..., 1] / p[..., 2]
    r2 = x * x + y * y
    radial = 1 + k1 * r2 + k2 * r2**2 + k3 * r2**3
    xd = x * radial + 2 * p1 * x * y + p2 * (r2 + 2 * x * x)
    yd = y * radial + p1 * (r2 + 2 * y * y) + 2 * p2 * x * y
    return np.stack([K[0, 0] * xd + K[0, 2], K[1, 1] * yd + K[1, 2]], -1)


@pytest.fixture
def camera():
    return CameraModel(K, DIST, np.eye(4))


def test_projection_is_the_documented_distortion_model(camera, rng):
    p = np.column_stack([rng.uniform(-80, 80, (200, 2)), rng.uniform(300, 400, 200)])
    np.testing.assert_allclose(camera.project(p), brown_conrady(K, DIST, p), atol=PX_TOL)


def test_rays_invert_the_projection(camera, rng):
    uv = np.column_stack([rng.uniform(60, 580, 100), rng.uniform(60, 420, 100)])
    back = camera.project(camera.rays(uv) * 350.0)
    np.testing.assert_allclose(back, uv, atol=1e-3)


def test_plane_points_are_where_the_pixels_look(camera, rng):
    cam2sample = look_at([120.0, -60.0, 330.0], [5.0, 3.0, 0.0], [0, 1.0, 0])
    on_plane = np.column_stack([rng.uniform(-15, 15, (50, 2)), np.zeros(50)])
    p_cam = (np.c_[on_plane, np.ones(50)] @ invert_transform(cam2sample).T)[:, :3]
    xy = plane_points(camera, cam2sample, camera.project(p_cam))
    np.testing.assert_allclose(xy, on_plane[:, :2], atol=1e-3)


def test_roi_from_above_is_the_disk_of_its_radius():
    # A distortion-free camera 350 mm above the centre sees a disk of f r / H pixels radius.
    cam = CameraModel(K, np.zeros(5), np.eye(4))
    cam2sample = look_at([0, 0, 350.0], [0, 0, 0.0], [0, -1.0, 0])
    window, inside = roi_window(cam, SHAPE, cam2sample, 15.0)
    r_px = np.sqrt(800.0 * 810.0) * 15.0 / 350.0
    assert inside.sum() == pytest.approx(np.pi * r_px**2, rel=0.06)
    v, u = np.nonzero(inside)
    assert abs(u.mean() + window[1].start - 320.0) < 0.5
    assert abs(v.mean() + window[0].start - 240.0) < 0.5
    full = roi_mask(cam, SHAPE, cam2sample, 15.0)
    assert full.shape == SHAPE and full.sum() == inside.sum()


def test_roi_of_a_nominal_capture_covers_the_sample_centre(cfg, coarse_plan):
    shape = (81, 101)
    cam = CameraModel.nominal(cfg.camera, shape)
    cam2base = cam.cam2base(coarse_plan.ik.flange2base[3])
    m = roi_mask(cam, shape, invert_transform(cfg.hemisphere.sample2base) @ cam2base, 15.0)
    assert 10 < m.sum() < m.size / 4
    v, u = np.nonzero(m)
    assert abs(u.mean() - 50) < 10 and abs(v.mean() - 40) < 10


def test_bad_camera_and_a_roi_behind_it_are_refused():
    with pytest.raises(ValueError, match="camera matrix"):
        CameraModel(np.eye(2), DIST, np.eye(4))
    with pytest.raises(ValueError, match="distortion"):
        CameraModel(K, [0.1, 0.2, np.nan, 0, 0], np.eye(4))
    with pytest.raises(ValueError, match="cam2flange"):
        CameraModel(K, DIST, np.eye(3))
    below = look_at([0, 0, -350.0], [0, 0, -700.0], [0, 1.0, 0])
    with pytest.raises(ValueError, match="behind the camera"):
        roi_window(CameraModel(K, DIST, np.eye(4)), SHAPE, below, 15.0)
