"""Camera poses from the sphere artifact, against independent constructions and the truth."""

import json
import re

import cv2
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from robogonio.acquire import AcquireOptions, acquire_twin
from robogonio.acquire.session import Session
from robogonio.brdf.budget import pose_jacobians
from robogonio.calib.artifact import (
    Artifact,
    fit_pose,
    initial_pose,
    pose_covariance,
    refine_intrinsics,
    silhouette_residuals,
)
from robogonio.calib.intrinsics import CameraIntrinsics
from robogonio.frames import invert_transform, look_at
from robogonio.plan import make_plan
from robogonio.rig.sim.twin import TwinParams
from robogonio.workflows.calibration import (
    calibrate_artifact_session,
    read_annotation,
    twin_annotation,
)
from robogonio.workflows.score import pose_errors_against_truth, true_camera_poses

#: One worker runs this module: its module fixtures are built once.
pytestmark = pytest.mark.xdist_group("test_artifact")

#: Median pose error on 422 x 338 px twin images with calibrated intrinsics along a 30 deg
#: trajectory (the issue's goals, 0.05 deg and 0.2 mm, hold in the benchmark).
POSE_DEG, POSE_MM = 0.05, 0.3
#: The true regions' miss from stop to stop over the stated one: within this range (the
#: fit's covariance alone gives 6.9 on this session, its residuals' shared part being ~0).
POSE_COV_RATIO = (0.5, 2.0)


def _tangent_points(o, c, R, n=24):
    """Points where rays from ``o`` graze the sphere (c, R): a circle on the sphere."""
    d = c - o
    L = np.linalg.norm(d)
    e = d / L
    a = np.cross(e, [0.0, 0.0, 1.0] if abs(e[2]) < 0.9 else [1.0, 0.0, 0.0])
    a /= np.linalg.norm(a)
    b = np.cross(e, a)
    # The tangent circle: centre at o + e (L - R^2 / L), radius R sqrt(1 - R^2 / L^2).
    m = o + e * (L - R * R / L)
    r = R * np.sqrt(1 - R * R / (L * L))
    t = np.linspace(0, 2 * np.pi, n, endpoint=False)
    return m + r * (np.cos(t)[:, None] * a + np.sin(t)[:, None] * b)


def test_tangent_cone_model_against_projected_tangent_points():
    art = Artifact.default()
    K = np.array([[850.0, 0, 211], [0, 850.0, 169], [0, 0, 1]])
    cam2art = look_at([120.0, -200, 260], [-40.0, 40, 10], [0, 0, -1.0])  # sphere 4 off-axis
    art2cam = invert_transform(cam2art)
    j = 4
    x = _tangent_points(cam2art[:3, 3], art.centres[j], art.radii[j])
    rv = Rotation.from_matrix(art2cam[:3, :3]).as_rotvec()
    uv, _ = cv2.projectPoints(x, rv, art2cam[:3, 3], K, np.zeros(5))
    uv = uv.reshape(-1, 2)
    rays = np.column_stack([uv, np.ones(len(uv))]) @ np.linalg.inv(K).T
    rays /= np.linalg.norm(rays, axis=1, keepdims=True)
    idx = np.full(len(uv), j)
    np.testing.assert_allclose(silhouette_residuals(art2cam, art, rays, idx, K[0, 0]), 0, atol=1e-6)
    # Moving the outline outward by one pixel gives +1 px of misfit, about.
    c_img, _ = cv2.projectPoints(art.centres[j : j + 1], rv, art2cam[:3, 3], K, np.zeros(5))
    out = uv + (uv - uv.mean(axis=0)) / np.linalg.norm(uv - uv.mean(axis=0), axis=1)[:, None]
    r_out = np.column_stack([out, np.ones(len(out))]) @ np.linalg.inv(K).T
    r_out /= np.linalg.norm(r_out, axis=1, keepdims=True)
    np.testing.assert_allclose(
        silhouette_residuals(art2cam, art, r_out, idx, K[0, 0]), 1.0, atol=0.05
    )
    # The outline's centre is not the projection of the sphere's centre (off-axis sphere,
    # 0.06 px here: as large as the outline precision, which the cone model does not lose).
    assert np.linalg.norm(uv.mean(axis=0) - c_img.ravel()) > 0.03


@pytest.fixture(scope="module")
def artifact_session(cfg, tmp_path_factory):
    plan = make_plan(cfg, step_deg=30.0)
    root = tmp_path_factory.mktemp("art") / "s"
    acquire_twin(
        plan, "artifact", root, seed=3, params=TwinParams(), options=AcquireOptions(progress=False)
    )
    truth = json.loads((root / "truth" / "truth.json").read_text())
    h, w = truth["image_shape"]
    intr = CameraIntrinsics(
        K=np.array(truth["K"]), distortion=np.array(truth["distortion"]), image_size=(w, h)
    )
    cal = root / "calibration"
    cal.mkdir()
    (cal / "intrinsics.json").write_text(json.dumps(intr.to_dict()))
    return root


def test_poses_from_the_artifact_match_the_truth(artifact_session):
    root = artifact_session
    fits, out = calibrate_artifact_session(root, twin_annotation(root))
    e = pose_errors_against_truth(root, fits)
    with Session.open(root) as s:
        stops = len({r.stop for r in s.captures()})
    assert not out["failed"] and len(e["angle_deg"]) == stops
    assert np.median(e["angle_deg"]) < POSE_DEG
    assert np.median(e["position_mm"]) < POSE_MM
    assert out["median_rms_px"] < 0.3 and out["sources"]["cam2flange"] == "nominal"
    saved = json.loads((root / "calibration" / "poses.json").read_text())
    assert len(saved["poses"]) == stops and "cam2sample" in saved["poses"][0]
    # The joint intrinsics refinement keeps a good calibration good.
    K1, _fits1, rms = refine_intrinsics(fits, np.array(out["K"]))
    assert abs(K1[0, 0] / out["K"][0][0] - 1) < 0.005 and rms < 0.3


def test_the_pose_covariance_is_the_parameters_carried_to_the_sample_frame():
    # Draws of the fit's parameters (rotation vector and translation of artifact2cam), each
    # turned into the camera's rotation and centre in the sample frame by matrices: their
    # covariance is the one carried by derivatives.
    rng = np.random.default_rng(8)
    T = invert_transform(look_at(np.array([120.0, -80.0, 300.0]), np.zeros(3), [0, 0, -1.0]))
    A = rng.normal(size=(6, 6)) * np.r_[[2e-4] * 3, [0.05] * 3][:, None]
    cov_x = A @ A.T
    x0 = np.r_[Rotation.from_matrix(T[:3, :3]).as_rotvec(), T[:3, 3]]
    draws = rng.multivariate_normal(x0, cov_x, 20000)
    R0 = T[:3, :3].T  # cam2sample's rotation
    out = []
    for x in draws:
        R = Rotation.from_rotvec(x[:3]).as_matrix()
        out.append(np.r_[Rotation.from_matrix(R.T @ R0.T).as_rotvec(), -R.T @ x[3:]])
    want = np.cov(np.array(out).T)
    got = pose_covariance(T, cov_x)
    sd = np.sqrt(np.diag(want))
    np.testing.assert_allclose(got / np.outer(sd, sd), want / np.outer(sd, sd), atol=0.03)


def test_the_pose_covariance_states_where_the_region_falls(artifact_session):
    # The region of interest is where a camera's ray through the sample centre's pixels
    # meets the sample: each stop's covariance, with the pointing error of a view that the
    # fit's residuals do not show, carried there (``pose_jacobians``), must give the true
    # poses' misses from stop to stop (their spread about their mean: the part common to
    # every stop is the calibration's stated term).
    from robogonio.config import UncertaintyConfig

    view = np.diag([np.radians(UncertaintyConfig().camera_view_deg) ** 2] * 3 + [0.0] * 3)
    root = artifact_session
    fits, _ = calibrate_artifact_session(root, twin_annotation(root))
    saved = json.loads((root / "calibration" / "poses.json").read_text())
    assert all(len(p["cov_sample"]) == 6 for p in saved["poses"] if p["ok"])
    true = true_camera_poses(root)
    miss, stated = [], []
    for f in fits:
        est, tr = invert_transform(f.artifact2cam), true[f.capture]
        u = -est[:3, 3] / np.linalg.norm(est[:3, 3])
        ray, c = tr[:3, :3] @ (est[:3, :3].T @ u), tr[:3, 3]
        miss.append((c - c[2] / ray[2] * ray)[:2])
        Dx = pose_jacobians(est[None, :3, 3])[0][0, :2]
        stated.append(np.sqrt(np.trace(Dx @ (f.cov + view) @ Dx.T)))
    miss = np.array(miss)
    spread = np.sqrt(np.mean(np.sum((miss - miss.mean(0)) ** 2, axis=1)))
    ratio = spread / np.median(stated)
    assert POSE_COV_RATIO[0] < ratio < POSE_COV_RATIO[1], ratio


def test_bad_annotations_are_refused(artifact_session, tmp_path):
    root = artifact_session
    uv = twin_annotation(root)
    with pytest.raises(ValueError, match="need 5 sphere centres"):
        calibrate_artifact_session(root, uv[:3])
    with pytest.raises(ValueError, match="annotated"):
        calibrate_artifact_session(root, uv[[1, 0, 3, 4, 2]] + [[40.0, -30.0]])
    bad = tmp_path / "a.json"
    bad.write_text('{"centers": []}')
    with pytest.raises(ValueError, match="centres_px"):
        read_annotation(bad)


def test_an_image_without_the_artifact_is_reported(artifact_session):
    art = Artifact.default()
    K = np.array([[850.0, 0, 211], [0, 850.0, 169], [0, 0, 1]])
    T = initial_pose(twin_annotation(artifact_session), art, K)
    fit = fit_pose(np.zeros((338, 422)), T, art, K, capture=7)
    assert not fit.ok and "sphere" in fit.reason and fit.to_dict()["reason"]


def test_wrong_session_kind(cfg, tmp_path):
    from robogonio.acquire.session import Session

    s = Session.create(tmp_path / "x", {"kind": "mirror"})
    s.close()
    with pytest.raises(ValueError, match="not an artifact"):
        calibrate_artifact_session(tmp_path / "x", np.zeros((5, 2)))


def _outline_with_outliers(art2cam, art, K, frac, rng, n=72):
    """Exact outline points of every sphere (projected tangent circles), a fraction ``frac``
    of them moved radially by 0.5 to 6 px (edges of something else), all with 0.15 px noise.
    """
    cam2art = invert_transform(art2cam)
    rv = Rotation.from_matrix(art2cam[:3, :3]).as_rotvec()
    pts, idx = [], []
    for j in range(len(art.radii)):
        x = _tangent_points(cam2art[:3, 3], art.centres[j], art.radii[j], n)
        uv, _ = cv2.projectPoints(x, rv, art2cam[:3, 3], K, np.zeros(5))
        uv = uv.reshape(-1, 2)
        bad = rng.random(n) < frac
        out = (uv - uv.mean(axis=0)) / np.linalg.norm(uv - uv.mean(axis=0), axis=1)[:, None]
        uv += rng.normal(0, 0.15, uv.shape)
        uv[bad] += (
            out[bad]
            * rng.choice([-1.0, 1.0], bad.sum())[:, None]
            * rng.uniform(0.5, 6, (bad.sum(), 1))
        )
        pts.append(uv)
        idx.append(np.full(n, j))
    return np.concatenate(pts), np.concatenate(idx)


@pytest.mark.parametrize("frac", [0.2, 0.3])
def test_fit_pose_survives_outlier_outline_points(monkeypatch, frac):
    """Trimming that does not converge ends on a fit of the points it kept (no crash)."""
    import robogonio.calib.artifact as artifact_mod

    art = Artifact.default()
    K = np.array([[850.0, 0, 211], [0, 850.0, 169], [0, 0, 1]])
    true = invert_transform(look_at([60.0, -150, 300], [0.0, 0, 0], [0, 0, -1.0]))
    errs = []
    for seed in range(20):
        rng = np.random.default_rng(seed)
        outline = _outline_with_outliers(true, art, K, frac, rng)
        monkeypatch.setattr(artifact_mod, "outline_points", lambda *a, o=outline, **k: o)
        start = true @ np.block(
            [
                [
                    Rotation.from_rotvec(rng.normal(0, 0.01, 3)).as_matrix(),
                    rng.normal(0, 1, (3, 1)),
                ],
                [np.zeros((1, 3)), np.ones((1, 1))],
            ]
        )
        fit = fit_pose(np.zeros((338, 422)), start, art, K, iterations=2)
        assert fit.ok, fit.reason
        assert fit.rejected_points > 0 and fit.points == len(fit.outline[0])
        errs.append(
            np.degrees(Rotation.from_matrix(fit.artifact2cam[:3, :3] @ true[:3, :3].T).magnitude())
        )
    assert np.median(errs) < 0.05


def test_a_fit_far_from_where_the_other_views_put_the_artifact_is_set_aside(rng):
    """Twelve views whose poses agree to a tenth of a millimetre with the robot's motion,
    one of them fitted 17 mm and 2.7 deg away (a wrong local minimum with a small misfit):
    that one fails with how far it was, the others stay; noise alone sets none aside.
    """
    from robogonio.calib.artifact import PoseFit, flag_inconsistent

    X = look_at([0.0, 80.0, 60.0], [0.0, 80.0, 500.0], [1.0, 0.0, 0.0])
    A = np.eye(4)
    A[:3, 3] = [600.0, 0.0, 50.0]  # the artifact in the base
    F = []
    for k in range(12):
        cam = look_at(
            [600 + 300 * np.cos(k), 300 * np.sin(k), 350.0], [600.0, 0.0, 50.0], [0, 0, -1]
        )
        F.append(cam @ invert_transform(X))
    F = np.array(F)

    def fits(bad: bool):
        out = []
        for k, f in enumerate(F):
            wobble = np.eye(4)
            wobble[:3, :3] = Rotation.from_rotvec(rng.normal(0, 2e-4, 3)).as_matrix()
            wobble[:3, 3] = rng.normal(0, 0.1, 3)
            if bad and k == 3:
                wobble[:3, :3] = Rotation.from_rotvec([0, np.radians(2.7), 0]).as_matrix()
                wobble[:3, 3] = [17.0, 0.0, 0.0]
            out.append(PoseFit(k, invert_transform(f @ X) @ A @ wobble, rms_px=0.1))
        return out

    assert all(f.ok for f in flag_inconsistent(fits(False), F, X))
    checked = flag_inconsistent(fits(True), F, X)
    assert [f.capture for f in checked if not f.ok] == [3]
    m = re.match(r"([\d.]+) mm and ([\d.]+) deg", checked[3].reason)
    mm, deg = float(m.group(1)), float(m.group(2))
    assert abs(mm - 17) < 0.5 and abs(deg - 2.7) < 0.05 and "wrong local fit" in checked[3].reason


def test_a_fit_looser_than_the_robots_pose_is_set_aside():
    from robogonio.calib.artifact import PoseFit, set_aside_uncertain

    T = np.eye(4)
    fits = [PoseFit(capture=0, artifact2cam=T, std_deg=0.3, std_mm=1.8),
            PoseFit(capture=1, artifact2cam=T, std_deg=1.35, std_mm=7.6),  # three spheres
            PoseFit(capture=2, artifact2cam=T, std_deg=0.2, std_mm=4.5),
            PoseFit(capture=3, artifact2cam=None, reason="2 spheres found")]  # fmt: skip
    out = set_aside_uncertain(fits, 0.35, 2.5)  # the nominal rig's levels, per axis
    assert [f.ok for f in out] == [True, False, False, False]
    assert "wider than the robot's own" in out[1].reason and "4.3 mm" in out[2].reason
    assert out[3].reason == "2 spheres found"
