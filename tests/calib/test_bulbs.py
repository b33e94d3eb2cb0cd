"""Bulb positions through the mirror: triangulation, detection, view choice, session."""

import json

import cv2
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from robogonio.acquire import AcquireOptions, Session, acquire_twin
from robogonio.acquire.runner import mirror_views
from robogonio.calib.bulbs import detect_bulb, mirror_rays, triangulate, triangulate_bulbs
from robogonio.calib.intrinsics import CameraIntrinsics
from robogonio.frames import invert_transform, look_at
from robogonio.plan import make_plan
from robogonio.plan.trajectory import Stops
from robogonio.rig.sim.twin import TwinParams
from robogonio.workflows.calibration import calibrate_mirror_session

#: One worker runs this module: its module fixtures are built once.
pytestmark = pytest.mark.xdist_group("test_bulbs")

#: Twin, 422 x 338 px, six stops, the robot's own poses with the true mounting: the
#: direction of each bulb seen from the sample centre (what the BRDF uses); its distance is
#: the weak direction of a triangulation through a 300 mm mirror (see the benchmark).
DIRECTION_DEG = 0.15


def test_triangulation_recovers_a_point_and_refuses_parallel_rays(rng):
    x = np.array([10.0, -400.0, 900.0])
    o = rng.normal(0, 100, (5, 3))
    d = (x - o) / np.linalg.norm(x - o, axis=1, keepdims=True)
    p, rms, _ = triangulate(o, d)
    np.testing.assert_allclose(p, x, atol=1e-8)
    assert rms < 1e-8
    with pytest.raises(ValueError, match="parallel"):
        triangulate(o[:2], np.repeat(d[:1], 2, axis=0))
    with pytest.raises(ValueError, match="two or more"):
        triangulate(o[:1], d[:1])


def test_mirror_rays_meet_at_the_bulb(rng):
    """Independent construction: OpenCV projects the bulb's mirror image into three cameras."""
    bulb = np.array([-5.0, -700.0, 650.0])
    K = np.array([[850.0, 0, 211], [0, 850.0, 169], [0, 0, 1]])
    eyes = np.array([[0.0, 250, 240], [40.0, 230, 260], [-30.0, 260, 220]])
    cams = look_at(eyes, [0.0, 0, 0], [0, 0, -1.0])
    uv = []
    for c in cams:
        w2c = invert_transform(c)
        rv = Rotation.from_matrix(w2c[:3, :3]).as_rotvec()
        u, _ = cv2.projectPoints(bulb * [1, 1, -1.0], rv, w2c[:3, 3], K, np.zeros(5))
        uv.append(u.ravel())
    o, d = mirror_rays(cams, np.array(uv), K)
    obs = [(0, i, o[i], d[i]) for i in range(3)] + [(1, 3, None, None)]
    fits = triangulate_bulbs(obs, 2)
    np.testing.assert_allclose(fits[0].position, bulb, atol=1e-6)
    assert fits[1].position is None and "0 view" in fits[1].reason and fits[1].rejected == [3]
    # A mirror 2 mm above the sample plane moves the answer by 4 mm in z.
    raised = triangulate_bulbs([(0, i, o[i] + [0, 0, 2.0], d[i]) for i in range(3)], 1, 2.0)
    np.testing.assert_allclose(raised[0].position, bulb + np.array([0, 0, 2.0]), atol=1e-6)


def test_detect_bulb_subpixel_and_rejections():
    v, u = np.mgrid[0:120, 0:160].astype(float)
    c = np.array([71.3, 52.8])
    img = 5000 * np.exp(-((u - c[0]) ** 2 + (v - c[1]) ** 2) / (2 * 1.5**2)) + 20
    img += np.random.default_rng(1).normal(0, 3, img.shape)
    np.testing.assert_allclose(detect_bulb(img, c + np.array([6, -4])), c, atol=0.05)
    assert detect_bulb(img, [10.0, 10.0]) is None  # nothing near the prediction
    streak = np.full((120, 160), 20.0)
    streak[10:110, 80:83] = 4000.0
    assert detect_bulb(streak, [81.0, 60.0], window_px=60) is None  # a glint, not a disc
    assert detect_bulb(img, [400.0, 60.0]) is None  # predicted outside the image


def test_mirror_views_see_the_bulb_in_the_mirror(cfg, default_plan):
    s, k = mirror_views(default_plan)
    assert len(s) > 100 and np.all(np.diff(s) >= 0)
    assert set(k) >= set(range(2, cfg.lights.count))  # every bulb that can be is seen
    C = default_plan.stops.cam2sample[s]
    virtual = default_plan.light_pos_sample[k] * [1, 1, -1.0]
    K = cfg.camera.K
    for Ci, b in zip(C[::10], virtual[::10], strict=True):
        w2c = invert_transform(Ci)
        rv = Rotation.from_matrix(w2c[:3, :3]).as_rotvec()
        uv, _ = cv2.projectPoints(b[None], rv, w2c[:3, 3], K, np.zeros(5))
        assert 0 < uv.ravel()[0] < cfg.camera.width_px
        assert 0 < uv.ravel()[1] < cfg.camera.height_px


@pytest.fixture(scope="module")
def mirror_session(cfg, tmp_path_factory):
    full = make_plan(cfg, step_deg=15.0)
    s, k = mirror_views(full)
    pick = np.unique(s[(k >= 8) & (k <= 11)])[:6]
    st = full.stops
    stops = Stops(st.elevation[pick], st.azimuth[pick], st.cam2sample[pick])
    plan = make_plan(cfg, stops=stops)
    root = tmp_path_factory.mktemp("mir") / "m"
    acquire_twin(
        plan, "mirror", root, seed=5, params=TwinParams(), options=AcquireOptions(progress=False)
    )
    truth = json.loads((root / "truth" / "truth.json").read_text())
    h, w = truth["image_shape"]
    cal = root / "calibration"
    cal.mkdir()
    intr = CameraIntrinsics(
        K=np.array(truth["K"]), distortion=np.array(truth["distortion"]), image_size=(w, h)
    )
    (cal / "intrinsics.json").write_text(json.dumps(intr.to_dict()))
    (cal / "handeye.json").write_text(json.dumps({"cam2flange": truth["cam2flange"]}))
    return root, truth


def test_bulbs_from_a_mirror_session(mirror_session):
    root, truth = mirror_session
    fits, _ = calibrate_mirror_session(root)
    tb = np.array(truth["bulbs_sample_mm"])
    done = [f for f in fits if f.status != "nominal"]
    assert len(done) >= 3
    for f in done:
        a, b = f.position / np.linalg.norm(f.position), tb[f.bulb] / np.linalg.norm(tb[f.bulb])
        assert np.degrees(np.arccos(a @ b)) < DIRECTION_DEG
        assert f.rms_mm < 2.0 and np.isfinite(f.std_mm)
    saved = json.loads((root / "calibration" / "bulbs.json").read_text())
    assert len(saved["bulbs_sample_mm"]) == len(tb)
    assert set(saved["nominal_bulbs"]) == {f.bulb for f in fits if f.status == "nominal"}
    assert saved["sources"]["poses_from_robot"] > 0


def test_a_mirror_capture_is_exposed_for_the_bulbs_image_once(mirror_session):
    """One frame a capture (no bracket for a dark image's mean), and the exposure found once:
    the first capture starts from the shortest exposure (the bulb is the brightest thing in
    view), each one after from the one before.
    """
    root, _ = mirror_session
    with Session.open(root) as s:
        recs, trials = s.captures(), s.trial_exposures()
    assert all(len(r.exposures_s) == 1 for r in recs)
    assert sum(len(trials.get(r.capture, [])) for r in recs) <= 1
    assert len({r.exposures_s[0] for r in recs[1:]}) <= 2


def _narrow_rays(rng, bulb, n, noise_mm):
    """Rays from cameras about 350 mm over the sample through a 300 mm mirror to the bulb's
    mirror image: they meet at small angles, as on the rig.
    """
    virtual = bulb * np.array([1.0, 1.0, -1.0])
    hits = np.column_stack([rng.uniform(-150, 150, (n, 2)), np.zeros(n)])
    d = hits - virtual
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    o = hits + 400 * d  # the cameras, on the far side of the mirror
    o += rng.normal(0, noise_mm, o.shape)  # pose errors move the rays sideways
    return o, -d


def test_the_arch_prior_fixes_the_distance_and_keeps_the_direction(rng):
    nominal = np.array([[0.0, 707.1, 707.1]])
    errs, z_rad, z_dir = [], [], []
    for _ in range(200):
        true = nominal[0] + rng.normal(0, 1.5, 3)  # placed within the arch's tolerance
        o, d = _narrow_rays(rng, true, 8, 0.5)
        free = triangulate_bulbs([(0, i, o[i], d[i]) for i in range(8)], 1)[0]
        fit = triangulate_bulbs(
            [(0, i, o[i], d[i]) for i in range(8)], 1, nominal=nominal, prior_sigma_mm=1.5
        )[0]
        assert fit.status in ("triangulated", "arch-constrained")
        u = true / np.linalg.norm(true)
        e = fit.position - true
        errs.append((np.linalg.norm(e), np.linalg.norm(free.position - true)))
        z_rad.append(abs(e @ u) / fit.radial_std_mm)
        a = fit.position / np.linalg.norm(fit.position)
        z_dir.append(np.degrees(np.arccos(np.clip(a @ u, -1, 1))) / fit.direction_std_deg)
    errs = np.array(errs)
    assert np.median(errs[:, 0]) < 0.8 * np.median(errs[:, 1])  # the prior helps
    # The reported uncertainties cover the errors (within two std about 95 % of the time).
    assert np.mean(np.array(z_rad) < 2) > 0.85 and np.mean(np.array(z_dir) < 2.5) > 0.85


def test_rays_that_disagree_with_the_arch_keep_the_nominal_bulb(rng):
    nominal = np.array([[0.0, 707.1, 707.1]])
    o, d = _narrow_rays(rng, nominal[0] + [0, 120.0, 60.0], 6, 0.2)  # another light's image
    fit = triangulate_bulbs(
        [(0, i, o[i], d[i]) for i in range(6)], 1, nominal=nominal, prior_sigma_mm=1.5
    )[0]
    assert fit.status == "nominal" and "nominal position kept" in fit.reason
    np.testing.assert_allclose(fit.position, nominal[0])
    assert not fit.to_dict()["ok"]
    # One wrong view among good ones is left out instead.
    o, d = _narrow_rays(rng, nominal[0], 6, 0.2)
    d[2] = (d[2] + [0.0, 0.05, 0.0]) / np.linalg.norm(d[2] + [0.0, 0.05, 0.0])
    fit = triangulate_bulbs(
        [(0, i, o[i], d[i]) for i in range(6)], 1, nominal=nominal, prior_sigma_mm=1.5
    )[0]
    assert fit.outlier_views == [2] and fit.status != "nominal"
    assert np.linalg.norm(fit.position - nominal[0]) < 3.0


def test_mirror_session_refuses_poses_of_another_plan(mirror_session, tmp_path):
    root, _ = mirror_session
    other = tmp_path / "a"
    (other / "calibration").mkdir(parents=True)
    (other / "session.json").write_text(json.dumps({"plan_digest": "x"}))
    (other / "calibration" / "poses.json").write_text(
        json.dumps({"method": "sphere-artifact", "poses": []})
    )
    with pytest.raises(ValueError, match="another plan"):
        calibrate_mirror_session(root, poses=other / "calibration" / "poses.json")


def test_a_bulb_seen_once_is_fixed_across_its_ray_where_poses_are_measured(rng):
    """One view's ray fixes the bulb across itself and the arch along it: the zenith bulb's
    case, whose reflection only the zenith stop sees on a coarse grid. Its ray errs as the
    session's other rays scatter about their bulbs; a ray far from the arch keeps the
    nominal bulb.
    """
    nominal = np.array([[0.0, 707.1, 707.1], [0.0, 0.0, 1000.0]])
    z_dir, std = [], []
    for _ in range(100):
        true = nominal + rng.normal(0, 1.5, nominal.shape)
        o0, d0 = _narrow_rays(rng, true[0], 6, 1.0)  # a bulb seen six times, rays 1 mm off
        o1, d1 = _narrow_rays(rng, true[1], 1, 1.0)
        obs = [(0, i, o0[i], d0[i]) for i in range(6)] + [(1, 6, o1[0], d1[0])]
        fit = triangulate_bulbs(obs, 2, nominal=nominal, prior_sigma_mm=1.5, single_view=True)[1]
        assert fit.status == "arch-constrained" and fit.views == [6]
        u = true[1] / np.linalg.norm(true[1])
        a = fit.position / np.linalg.norm(fit.position)
        z_dir.append(np.degrees(np.arccos(np.clip(a @ u, -1, 1))) / fit.direction_std_deg)
        std.append(fit.direction_std_deg)
        # Without single views (a robot's poses), it keeps the drawing's tolerance.
        kept = triangulate_bulbs(obs, 2, nominal=nominal, prior_sigma_mm=1.5)[1]
        assert kept.status == "nominal" and "two needed" in kept.reason
    prior_deg = np.degrees(1.5 * np.sqrt(2) / 1000.0)
    # Its direction is known better than the drawing's, and what it states covers its error:
    # with the other rays' 1 mm scatter ignored (the 0.3 mm floor) it would not.
    assert np.median(std) < 0.8 * prior_deg
    assert 0.85 < np.mean(np.array(z_dir) < 2.0) and np.median(z_dir) < 1.2
    # A ray that passes far from the nominal bulb (another light's image) is not taken.
    o1, d1 = _narrow_rays(rng, nominal[1] + [40.0, 0.0, 0.0], 1, 0.2)
    obs = [(1, 0, o1[0], d1[0])]
    fit = triangulate_bulbs(obs, 2, nominal=nominal, prior_sigma_mm=1.5, single_view=True)[1]
    assert fit.status == "nominal" and "nominal position kept" in fit.reason
    np.testing.assert_allclose(fit.position, nominal[1])


def test_a_bulb_of_two_agreeing_views_errs_as_the_sessions_rays_scatter(rng):
    """Two rays that happen to meet tell nothing of their error (one degree of freedom):
    the bulb's uncertainty comes from the session's rays about their bulbs.
    """
    nominal = np.array([[0.0, 707.1, 707.1], [0.0, 500.0, 866.0]])
    o0, d0 = _narrow_rays(rng, nominal[0], 8, 1.0)  # a bulb of eight views, rays 1 mm off
    o1, d1 = _narrow_rays(rng, nominal[1], 2, 0.0)  # two rays through the bulb itself
    two = [(1, 8, o1[0], d1[0]), (1, 9, o1[1], d1[1])]
    alone = triangulate_bulbs(two, 2, nominal=nominal, prior_sigma_mm=1.5)[1]
    pooled = triangulate_bulbs(
        [(0, i, o0[i], d0[i]) for i in range(8)] + two, 2, nominal=nominal, prior_sigma_mm=1.5
    )[1]
    assert pooled.status != "nominal" and alone.status != "nominal"
    assert pooled.tangential_std_mm > 2.0 * alone.tangential_std_mm
