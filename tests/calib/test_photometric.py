from pathlib import Path

import cv2
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from robogonio.acquire.roll import RollRig
from robogonio.calib.intrinsics import Board, CameraIntrinsics
from robogonio.calib.photometric import (
    AxisStages,
    axis_delta,
    axis_error,
    counter_rotate,
    predicted_displacement,
    refine_optical_axis,
    roll_energy,
    roll_pair_poses,
)
from robogonio.frames import invert_transform, look_at
from robogonio.plan.arms import kinematics_for
from robogonio.plan.calibration import roll_views
from robogonio.plan.kinematics import UnreachableError
from robogonio.plan.motion import checked_joints
from robogonio.render.plots import plot_difference_images
from robogonio.rig.sim.twin import TwinParams, make_twin

#: One worker runs this module: its module fixtures are built once.
pytestmark = pytest.mark.xdist_group("test_photometric")

#: Optical-axis accuracy after the shift stage on small (338 x 270 px) twin images with an
#: ideal robot (what is left is the corners' noise); the benchmark covers the real robot.
AXIS_TOL_DEG, OFFSET_TOL_MM = 0.02, 0.15


def test_roll_energy_vanishes_for_a_true_quarter_turn(rng):
    """A camera rolled by +90 deg about its axis sees the image turned as np.rot90 does
    (independent construction on a square image centred on the principal point).
    """
    m0 = rng.uniform(0, 100, (61, 61))
    c = (30.0, 30.0)
    assert roll_energy(m0, np.rot90(m0, 1), c, 20) < 1e-4
    assert roll_energy(m0, np.rot90(m0, -1), c, 20) > 10
    np.testing.assert_allclose(
        counter_rotate(np.rot90(m0, 1), c)[1:-1, 1:-1], m0[1:-1, 1:-1], atol=1e-4
    )
    with pytest.raises(ValueError, match="crop"):
        roll_energy(m0, m0, c, 40)


def test_roll_pair_turns_the_camera_about_its_estimated_axis(cfg):
    C = look_at([400.0, 0, 700], [400.0, 0, 322], [1.0, 0, 0])
    X = cfg.camera.cam2flange
    F = roll_pair_poses(C, X)
    cams = F @ X
    np.testing.assert_allclose(cams[0], C, atol=1e-9)
    np.testing.assert_allclose(cams[1][:3, 3], C[:3, 3], atol=1e-9)
    np.testing.assert_allclose(cams[1][:3, 2], C[:3, 2], atol=1e-12)
    rel = invert_transform(cams[0]) @ cams[1]
    np.testing.assert_allclose(rel[:3, :3], [[0, -1, 0], [1, 0, 0], [0, 0, 1]], atol=1e-12)


def test_displacement_model_matches_projected_corners():
    """Independent construction: project board corners with OpenCV from the two true camera
    poses C E and C roll(90) E and counter-rotate the second set.
    """
    K = np.array([[800.0, 0, 320], [0, 800.0, 250], [0, 0, 1]])
    C = look_at([0.0, -200, 350], [0, 0, 0], [0, 1.0, 0])  # board2cam = inv(C), board at z=0
    board2cam = invert_transform(C)
    p = np.array([0.2, -0.15, 1.5, -2.0])
    E = axis_delta(p)
    X_est = np.eye(4)
    X_true = X_est @ E
    F = roll_pair_poses(C, X_est)
    P = Board().points
    uv = []
    for f in F:
        t2c = invert_transform(f @ X_true)
        rv = Rotation.from_matrix(t2c[:3, :3]).as_rotvec()
        u, _ = cv2.projectPoints(P, rv, t2c[:3, 3], K, np.zeros(5))
        uv.append(u.reshape(-1, 2))
    M = cv2.getRotationMatrix2D((320.0, 250.0), -90.0, 1.0)
    want = uv[1] @ M[:, :2].T + M[:, 2] - uv[0]
    got = predicted_displacement(p, K, board2cam, uv[0])
    np.testing.assert_allclose(got, want, atol=1e-6)
    assert np.abs(want).max() > 5  # the construction is not trivially zero


@pytest.fixture(scope="module")
def roll_twin(cfg):
    params = TwinParams(scale=0.1).varied(
        robot={"link_sigma_mm": 0.0, "offset_sigma_deg": 0.0, "repeat_sigma_mm": 0.0}
    )
    tw = make_twin(cfg, "checkerboard", seed=4, params=params)
    kin = kinematics_for(cfg.robot)
    C = roll_views(cfg)
    q0 = checked_joints(
        kin,
        cfg,
        tw.sample2base @ C[0] @ invert_transform(cfg.camera.cam2flange),
        np.radians([0, 10, 10, 0, 60, 0]),
    )
    tw.robot.move_to_joints(q0)
    h, w = tw.image_shape
    intr = CameraIntrinsics(K=tw.true_K, distortion=tw.true_distortion, image_size=(w, h))
    rig = RollRig((tw.robot, tw.camera, tw.lights), cfg, intr, tw.sample2base @ C, 12, 0.08)
    return tw, rig, [invert_transform(c) for c in C]


def test_refinement_finds_the_true_axis(cfg, roll_twin, tmp_path):
    tw, rig, views = roll_twin
    X0 = cfg.camera.cam2flange
    before = axis_error(X0, tw.true_cam2flange)
    hc = min(tw.image_shape) // 4
    stages = AxisStages(shift_steps=2, max_evaluations=3)
    r = refine_optical_axis(rig, X0, tw.true_K, views, hc, stages=stages)
    after = axis_error(r.cam2flange, tw.true_cam2flange)
    assert before[0] > 0.1 and before[1] > 1.0  # the nominal mounting starts well off
    assert after[0] < AXIS_TOL_DEG and after[1] < OFFSET_TOL_MM
    assert r.energy_after < 0.2 * r.energy_before
    assert (
        r.evaluations == 2 + 3 + stages.repeats
        and np.all(r.tilt_std_deg < 0.01)
        and np.all(r.offset_std_mm < 0.1)
    )
    assert r.chosen in ("shift", "energy") and r.energy_noise > 0
    assert r.shift_residual_px < 0.5
    plot_difference_images(r, tw.true_K, hc, tmp_path / "fig6.png")
    assert (tmp_path / "fig6.png").stat().st_size > 10_000
    d = r.to_dict()
    assert d["method"] == "photometric" and len(d["history"]) == r.evaluations


def test_a_start_at_the_true_axis_is_not_made_worse(roll_twin):
    # Started where it should end, every energy the search finds lower is noise: the
    # estimate must stay within its stated std of the start (the energy stage alone, which
    # chases the lowest of noisy evaluations, moved off it).
    tw, rig, views = roll_twin
    X0 = tw.true_cam2flange
    robot = (0.01, 0.05)
    stages = AxisStages(shift_steps=1, max_evaluations=6)
    r = refine_optical_axis(rig, X0, tw.true_K, views, min(tw.image_shape) // 4,
                            stages=stages, robot_error=robot)  # fmt: skip
    deg, mm = axis_error(r.cam2flange, tw.true_cam2flange)
    assert deg <= 2 * np.hypot(*r.tilt_std_deg) and mm <= 2 * np.hypot(*r.offset_std_mm)
    # The robot's error between the rolls is in the stated std.
    assert np.all(r.tilt_std_deg >= robot[0]) and np.all(r.offset_std_mm >= robot[1])


def test_refinement_refuses_bad_views(cfg, roll_twin):
    tw, rig, views = roll_twin
    with pytest.raises(ValueError, match="20 %"):
        refine_optical_axis(rig, cfg.camera.cam2flange, tw.true_K, views[:1], 40)
    with pytest.raises(ValueError, match="20 %"):
        roll_views(cfg, (400.0, 420.0))


def test_board_out_of_view_is_a_clear_error(cfg, roll_twin):
    tw, rig, views = roll_twin
    dark = RollRig((tw.robot, tw.camera, tw.lights), cfg, rig.intr, rig.cams2base, 0, 1e-5)
    with pytest.raises(ValueError, match="not found"):
        refine_optical_axis(dark, cfg.camera.cam2flange, tw.true_K, views, 40)


def test_checked_joints(cfg, coarse_plan):
    kin = kinematics_for(cfg.robot)
    q_from = coarse_plan.ik.joints[3]
    target = coarse_plan.ik.flange2base[4]
    q = checked_joints(kin, cfg, target, q_from)
    np.testing.assert_allclose(kin.forward(q), target, atol=1e-9)
    far = target.copy()
    far[:3, 3] += [2000.0, 0, 0]
    with pytest.raises(UnreachableError):
        checked_joints(kin, cfg, far, q_from)


def test_a_refinement_that_finds_no_lower_energy_says_so():
    from robogonio.calib.photometric import AxisRefinement
    from robogonio.render.text import refine_text

    r = AxisRefinement(
        cam2flange=np.eye(4), energy_before=187.2, energy_after=187.2, evaluations=9,
        images_before=[], images_after=[],
    )  # fmt: skip
    assert not r.improved and r.to_dict()["improved"] is False
    lines = refine_text(r, {"moves": 4}, None, Path("cal"))
    assert any("estimate is kept unchanged" in line for line in lines)
    better = AxisRefinement(np.eye(4), 187.2, 150.0, 9, [], [], chosen="energy")
    assert better.improved
    assert not any("kept" in line for line in refine_text(better, {"moves": 4}, None, Path("c")))
