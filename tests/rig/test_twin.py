import dataclasses

import cv2
import numpy as np
import pytest

from robogonio.frames import invert_transform, transform_points
from robogonio.rig.protocols import Camera, Lights, Robot
from robogonio.rig.sim.twin import DITHER_DN, TwinParams, make_twin

#: One worker runs this module: its module fixtures are built once.
pytestmark = pytest.mark.xdist_group("test_twin")

SIGMAS = 4.0  # tolerance of a noisy mean against its analytic value
HIGHLIGHT_TOL_PX = 2.0


def stop_index(plan, el_deg, az_deg):
    el, az = np.degrees(plan.stops.elevation), np.degrees(plan.stops.azimuth)
    return int(np.flatnonzero(np.isclose(el, el_deg) & np.isclose(az, az_deg))[0])


@pytest.fixture(scope="module")
def plan15(cfg):
    from robogonio.plan import make_plan

    return make_plan(cfg, step_deg=15.0)


def test_twin_implements_the_protocols(cfg):
    tw = make_twin(cfg, "material", "lambertian", seed=1, params=TwinParams(scale=0.02))
    assert isinstance(tw.robot, Robot)
    assert isinstance(tw.camera, Camera)
    assert isinstance(tw.lights, Lights)


def test_twin_differs_from_nominal_like_a_real_cell(cfg, plan15):
    tw = make_twin(cfg, "material", "lambertian", seed=2, params=TwinParams(scale=0.02))
    i = stop_index(plan15, 45, 0)
    tw.robot.move_to_joints(plan15.ik.joints[i])
    nominal, true = tw.robot.flange_pose(), tw.robot.true_flange_pose()
    err = np.linalg.norm(nominal[:3, 3] - true[:3, 3])
    assert 0.1 < err < 5.0  # about a millimetre, systematic
    tw.robot.move_to_joints(plan15.ik.joints[i])
    np.testing.assert_array_equal(true, tw.robot.true_flange_pose())  # same target, same place
    d = np.linalg.norm(tw.true_cam2flange[:3, 3] - cfg.camera.cam2flange[:3, 3])
    assert 0.1 < d < 15


def test_lambertian_roi_mean_matches_radiometry(cfg, plan15):
    """Head-on bulb (zenith), camera at 60 deg elevation: mean of a pixel window at the
    sample centre against f_r I cos(theta_i) / d^2 computed from the truth by hand.
    """
    albedo = 0.5
    params = TwinParams(scale=0.1).varied(camera={"vignetting": 0.0}).without_error_sources()
    tw = make_twin(cfg, "material", f"lambertian:{albedo}", seed=4, params=params)
    height = 3.0  # the surface raised well above a real misalignment: its sign shows
    tw.scene.surface_z_mm = height
    tw.robot.move_to_joints(plan15.ik.joints[stop_index(plan15, 60, 30)])
    bulb = cfg.lights.count - 1
    tw.lights.on(bulb)
    exposure = 0.05
    tw.camera.set_exposure(exposure)
    frame = tw.camera.capture()
    uv = tw.project_sample(np.zeros((1, 3)))[0]
    u0, v0 = np.round(uv).astype(int)
    win = frame.image[v0 - 3 : v0 + 4, u0 - 3 : u0 + 4].astype(float)
    # Independent construction: back-project each window pixel onto the sample plane.
    vv, uu = np.mgrid[v0 - 3 : v0 + 4, u0 - 3 : u0 + 4]
    pts = np.stack([uu.ravel(), vv.ravel()], -1).astype(float).reshape(-1, 1, 2)
    xy = cv2.undistortPoints(pts, tw.true_K, tw.true_distortion).reshape(-1, 2)
    cam2sample = invert_transform(tw.sample2base) @ tw.true_cam2base()
    o = cam2sample[:3, 3]
    d = (cam2sample[:3, :3] @ np.column_stack([xy, np.ones(len(xy))]).T).T
    x = o - ((o[2] - height) / d[:, 2])[:, None] * d
    b = tw.true_bulbs_sample[bulb]
    r2 = np.sum((b - x) ** 2, axis=1)
    cos_i = (b - x)[:, 2] / np.sqrt(r2)
    inten = params.bulbs.intensity * tw.bulb_intensity[bulb] * np.array(params.bulbs.bulb_tint)
    L = albedo / np.pi * (cos_i / r2)[:, None] * inten
    e = L * params.sensor.electrons_per_unit * exposure + params.sensor.dark_current_e_s * exposure
    gain = (
        2**params.sensor.bits - 1
    ) / params.sensor.full_well_e  # the full well fills the bit depth
    expect = e * gain + params.sensor.black_level_dn
    got = win.reshape(-1, 3).mean(axis=0)
    # Each twin pixel is the mean of 1 / scale**2 sensor pixels.
    n_sensor = len(e) / params.scale**2
    sigma = gain * np.sqrt(e.mean(axis=0) + params.sensor.read_noise_e**2) / np.sqrt(n_sensor)
    assert np.all(e.mean(axis=0) > 500)  # a well exposed window, not noise
    np.testing.assert_array_less(np.abs(got - expect.mean(axis=0)), SIGMAS * sigma + 0.5)


def test_specular_highlight_where_the_mirror_direction_predicts(cfg, plan15):
    params = TwinParams(scale=0.15).varied(
        camera={"vignetting": 0.0}, sensor={"read_noise_e": 0.0, "dark_current_e_s": 0.0}
    )
    from robogonio.brdf.models import RoughConductor

    tw = make_twin(cfg, "material", RoughConductor(alpha=0.02), seed=5, params=params)
    tw.robot.move_to_joints(plan15.ik.joints[stop_index(plan15, 45, -90)])
    bulb = 6  # elevation 45 deg on the arch at azimuth +90: its mirror direction is the stop
    tw.lights.on(bulb)
    tw.camera.set_exposure(1e-4)
    img = tw.radiance_image(tw.true_cam2base(), bulb)[..., 1]
    v, u = np.unravel_index(np.argmax(cv2.GaussianBlur(img, (5, 5), 0)), img.shape)
    # Law of reflection: the highlight is where the line from the camera to the bulb's
    # mirror image below the plane crosses the plane.
    c = (invert_transform(tw.sample2base) @ tw.true_cam2base())[:3, 3]
    b = tw.true_bulbs_sample[bulb] * np.array([1, 1, -1.0])
    x = c + (c[2] / (c[2] - b[2])) * (b - c)
    uv = tw.project_sample(x[None])[0]
    assert np.hypot(u - uv[0], v - uv[1]) < HIGHLIGHT_TOL_PX
    frame = tw.camera.capture()
    assert frame.image[..., 1].max() > frame.image[..., 1].mean() * 5


def test_noise_is_deterministic_for_the_state(cfg, plan15):
    a = make_twin(cfg, "material", "plastic", seed=9, params=TwinParams(scale=0.03))
    b = make_twin(cfg, "material", "plastic", seed=9, params=TwinParams(scale=0.03))
    frames = []
    for tw in (a, b):
        tw.robot.move_to_joints(plan15.ik.joints[10])
        tw.lights.on(5)
        tw.camera.set_exposure(0.02)
        frames.append([tw.camera.capture().image for _ in range(2)])
    np.testing.assert_array_equal(frames[0][0], frames[1][0])
    np.testing.assert_array_equal(frames[0][1], frames[1][1])
    assert not np.array_equal(frames[0][0], frames[0][1])  # a second frame has new noise
    c = make_twin(cfg, "material", "plastic", seed=10, params=TwinParams(scale=0.03))
    assert not np.allclose(c.true_cam2flange, a.true_cam2flange)


def test_exposure_scales_signal_and_saturation_clips(cfg, plan15):
    tw = make_twin(cfg, "spectralon", seed=3, params=dataclasses.replace(TwinParams(scale=0.03)))
    tw.robot.move_to_joints(plan15.ik.joints[stop_index(plan15, 60, 0)])
    tw.lights.on(12)
    means = []
    for e in (0.01, 0.02):
        tw.camera.set_exposure(e)
        img = tw.camera.capture().image.astype(float) - tw.camera.black_level_dn
        means.append(img.mean())
    assert means[1] / means[0] == pytest.approx(2.0, rel=0.05)
    tw.camera.set_exposure(10.0)
    assert tw.camera.capture().image.max() == tw.camera.saturation
    with pytest.raises(ValueError, match="exposure"):
        tw.camera.set_exposure(0)


def test_truth_is_complete(cfg):
    tw = make_twin(cfg, "artifact", seed=1, params=TwinParams(scale=0.02))
    t = tw.truth()
    for key in (
        "cam2flange",
        "K",
        "distortion",
        "robot_params",
        "bulbs_sample_mm",
        "bulb_intensity",
        "sample2base",
    ):
        assert key in t
    p = transform_points(np.array(t["sample2base"]), np.zeros(3))
    np.testing.assert_allclose(p, cfg.hemisphere.centre)


def test_edges_are_antialiased_where_they_matter(cfg):
    assert (
        make_twin(cfg, "checkerboard", seed=1, params=TwinParams(scale=0.02)).params.supersample
        == 3
    )
    assert (
        make_twin(
            cfg, "material", "plastic", seed=1, params=TwinParams(scale=0.02)
        ).params.supersample
        == 1
    )


#: The antialiased image against every pixel rendered from its sub-rays: the edges and the
#: bulb's image agree to rounding; the spheres' smooth shading, where only the centre is
#: rendered, within this fraction of the image's peak (about 5e-4 seen, against shot noise
#: of about 1e-2).
ADAPTIVE_PEAK_FRAC = 2e-3
ADAPTIVE_SUM_REL = 1e-4


def _looking_at_sample(tw, eye):
    """The camera's pose (cam2base) at ``eye`` (sample frame, mm), looking at the origin."""
    z = -eye / np.linalg.norm(eye)
    x = np.cross([0.0, 1.0, 0.0], z)
    x /= np.linalg.norm(x)
    pose = np.eye(4)
    pose[:3, :3] = np.column_stack([x, np.cross(z, x), z])
    pose[:3, 3] = eye
    return tw.sample2base @ pose


@pytest.mark.parametrize("kind", ["checkerboard", "artifact", "mirror"])
def test_antialiasing_only_where_the_image_needs_it_matches_every_pixel_supersampled(cfg, kind):
    # The mirror at a scale where the bulb's image is under a pixel wide, from eyes a fraction
    # of a pixel apart: some of them see it between the pixels' centres.
    tw = make_twin(cfg, kind, seed=4, params=TwinParams(scale=0.02 if kind == "mirror" else 0.06))
    views = [(3, [0.0, 0.0, 350.0]), (6, [150.0, 60.0, 300.0]), (9, [-200.0, 0.0, 280.0])]
    if kind == "mirror":
        b = tw.true_bulbs_sample[6] * [-1, -1, 1]
        views = [(6, b * 350.0 / np.linalg.norm(b) + [0.4 * k, -0.3 * k, 0.0]) for k in range(6)]
    for bulb, eye in views:
        pose = _looking_at_sample(tw, np.asarray(eye, float))
        adaptive = tw.radiance_image(pose, bulb)
        full = tw.radiance_image(pose, bulb, adaptive=False)
        peak = full.max()
        if kind == "mirror":
            assert peak > 100 * np.median(full), "the bulb's image is in view"
        assert np.abs(adaptive - full).max() <= ADAPTIVE_PEAK_FRAC * peak, (kind, bulb, eye)
        assert abs(adaptive.sum() / full.sum() - 1) <= ADAPTIVE_SUM_REL, (kind, bulb, eye)


def test_pixel_noise_is_the_mean_of_the_sensor_pixels_it_covers(cfg, plan15):
    # A twin pixel at scale s averages 1 / s**2 sensor pixels: the variance of the
    # difference of two frames is 2 (gain s + read^2) / (1 / s**2) in one sensor pixel's
    # terms, and the sensor model the reduction uses says the same.
    params = TwinParams(scale=0.05).varied(
        camera={"vignetting": 0.0}, sensor={"dark_current_e_s": 0.0}
    )
    params = params.without_error_sources()
    tw = make_twin(cfg, "spectralon", seed=3, params=params)
    tw.robot.move_to_joints(plan15.ik.joints[stop_index(plan15, 60, 0)])
    tw.lights.on(12)
    tw.camera.set_exposure(0.02)
    a, b = (tw.camera.capture().image[..., 1].astype(float) for _ in range(2))
    h, w = a.shape
    win = np.s_[h // 2 - 6 : h // 2 + 6, w // 2 - 6 : w // 2 + 6]
    signal = 0.5 * (a[win] + b[win]).mean() - params.sensor.black_level_dn
    got = np.var(a[win] - b[win])
    gain = params.pixel_gain_dn_per_e
    one_sensor_pixel = gain * signal + (gain * params.sensor.read_noise_e) ** 2
    rounding = DITHER_DN**2 + 1 / 12  # the dither and the rounding to whole DN
    expect = 2 * (one_sensor_pixel * params.scale**2 + rounding)
    assert signal > 1000
    assert 0.7 * expect < got < 1.3 * expect  # 144 pixel pairs: about 12 % spread
    np.testing.assert_allclose(2 * tw.sensor.variance(signal), expect, rtol=1e-9)


def test_panel_departs_from_the_ptfe_model_smoothly_at_its_stated_level():
    from robogonio.brdf.budget import reference_rel_unc
    from robogonio.brdf.models import spectralon
    from robogonio.frames import cartesian_from_spherical
    from robogonio.rig.sim.twin import PanelDeviation

    base = spectralon()
    panel = PanelDeviation(base, 0.01, 2.0, seed=7)
    g = np.random.default_rng(0)
    t, p = np.radians(g.uniform(0, 75, (2, 3000))), g.uniform(0, 2 * np.pi, (2, 3000))
    wi, wo = cartesian_from_spherical(1.0, t[0], p[0]), cartesian_from_spherical(1.0, t[1], p[1])
    rel = panel(wi, wo)[:, 1] / base(wi, wo)[:, 1] - 1
    z = rel / reference_rel_unc(wi, wo, 0.01, 2.0)
    assert 0.8 < np.sqrt(np.mean(z**2)) < 1.25  # the stated level, as a standard deviation
    np.testing.assert_allclose(panel(wo, wi), panel(wi, wo), rtol=1e-12)  # reciprocal
    a = 0.7  # isotropic: both directions turned about the normal
    turn = np.array([[np.cos(a), -np.sin(a), 0], [np.sin(a), np.cos(a), 0], [0, 0, 1]])
    np.testing.assert_allclose(panel(wi @ turn.T, wo @ turn.T), panel(wi, wo), rtol=1e-9)
    # Smooth: a degree apart, the departure changes by a small part of its level.
    wo2 = cartesian_from_spherical(1.0, t[1] + np.radians(1), p[1])
    rel2 = panel(wi, wo2)[:, 1] / base(wi, wo2)[:, 1] - 1
    assert np.median(np.abs(rel2 - rel)) < 0.1 * 0.01
    other = PanelDeviation(base, 0.01, 2.0, seed=8)
    assert not np.allclose(other(wi, wo), panel(wi, wo))


def test_stray_light_is_a_uniform_veil_while_a_bulb_is_lit(cfg, plan15):
    params = TwinParams(scale=0.03).varied(camera={"vignetting": 0.0})
    tw = make_twin(cfg, "material", "lambertian:0.5", seed=4, params=params)
    tw.robot.move_to_joints(plan15.ik.joints[stop_index(plan15, 60, 30)])
    cam = tw.true_cam2base()
    lit = tw.radiance_image(cam, 12)
    level = tw.stray
    tw.stray = 0.0
    veil = lit - tw.radiance_image(cam, 12)
    b = tw.true_bulbs_sample[12]
    inten = params.bulbs.intensity * tw.bulb_intensity[12] * np.array(params.bulbs.bulb_tint)
    white_normal = inten / np.pi / float(b @ b)  # a white diffuser lit head-on from there
    np.testing.assert_allclose(veil, np.broadcast_to(level * white_normal, veil.shape), rtol=1e-9)
    assert 0.5 * params.bulbs.stray_fraction <= level <= 1.5 * params.bulbs.stray_fraction
    assert not tw.radiance_image(cam, None).any()  # no bulb, no stray light
