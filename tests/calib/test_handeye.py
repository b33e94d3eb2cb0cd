import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from robogonio.calib.handeye import hand_eye, pose_methods
from robogonio.frames import invert_transform, rotation_angle_between, transform_from_rotation

METHODS = pose_methods()

#: Exact data: every method recovers X to these.
EXACT_DEG, EXACT_MM = 1e-6, 1e-5
#: 0.05 deg / 0.2 mm noise on the board poses, 20 poses.
NOISY_DEG, NOISY_MM = 0.1, 2.0


def scene(rng, n=20, noise_deg=0.0, noise_mm=0.0):
    X = transform_from_rotation(Rotation.from_rotvec(rng.normal(0, 0.05, 3)), [2.0, -1.5, 121.0])
    target2base = transform_from_rotation(Rotation.from_rotvec([0, 0, 0.3]), [550.0, 0, 75])
    F = []
    for _ in range(n):
        R = Rotation.from_rotvec(rng.normal(0, 0.5, 3)) * Rotation.from_euler(
            "y", 180, degrees=True
        )
        F.append(transform_from_rotation(R, rng.uniform([400, -200, 300], [700, 200, 600])))
    F = np.array(F)
    T = invert_transform(F @ X) @ target2base
    if noise_deg or noise_mm:
        dR = Rotation.from_rotvec(np.radians(rng.normal(0, noise_deg, (n, 3)))).as_matrix()
        T[:, :3, :3] = dR @ T[:, :3, :3]
        T[:, :3, 3] += rng.normal(0, noise_mm, (n, 3))
    return F, T, X


@pytest.mark.parametrize("method", METHODS)
def test_every_method_recovers_x_from_exact_data(method, rng):
    F, T, X = scene(rng)
    r = hand_eye(F, T, method)
    assert np.degrees(rotation_angle_between(r.cam2flange, X)) < EXACT_DEG
    assert np.linalg.norm(r.cam2flange[:3, 3] - X[:3, 3]) < EXACT_MM
    assert r.rotation_residual_deg.max() < 1e-6 and r.translation_residual_mm.max() < 1e-4


def test_liang_mao_with_noise_matches_the_opencv_methods(rng):
    F, T, X = scene(rng, noise_deg=0.05, noise_mm=0.2)
    errs = {}
    for m in METHODS:
        r = hand_eye(F, T, m)
        errs[m] = (
            np.degrees(rotation_angle_between(r.cam2flange, X)),
            np.linalg.norm(r.cam2flange[:3, 3] - X[:3, 3]),
        )
    assert errs["liang-mao"][0] < NOISY_DEG and errs["liang-mao"][1] < NOISY_MM
    median_cv = np.median([errs[m][0] for m in METHODS[1:]])
    assert errs["liang-mao"][0] <= 2 * median_cv


def test_a_registered_method_reaches_the_solver_and_the_command_line(rng, capsys):
    from robogonio.calib.handeye import (
        HAND_EYE_METHODS,
        HandEyeMethod,
        hand_eye_method,
        register_hand_eye,
    )
    from robogonio.cli import main

    F, T, _ = scene(rng, noise_deg=0.05, noise_mm=0.2)
    calls = []

    def park_twice(F, T):
        calls.append(len(F))
        return hand_eye(F, T, "park").cam2flange

    register_hand_eye(HandEyeMethod("park-again", "Park and Martin, once more", park_twice))
    try:
        r = hand_eye(F, T, "park-again")
        assert calls == [len(F)]
        np.testing.assert_allclose(r.cam2flange, hand_eye(F, T, "park").cam2flange)
        assert "park-again" in pose_methods() and hand_eye_method("park-again").base == "park-again"
        assert main(["calibrate", "handeye", "--help"]) == 0
        assert "park-again: Park and Martin, once more" in capsys.readouterr().out
    finally:
        del HAND_EYE_METHODS["park-again"]
    with pytest.raises(ValueError, match="must be one of"):
        hand_eye_method("park-again")
    with pytest.raises(ValueError, match="registered already"):
        register_hand_eye(HandEyeMethod("park", "again", park_twice))
    with pytest.raises(ValueError, match="start from a pose-based"):
        register_hand_eye(HandEyeMethod("again", "a refinement of one", start="reprojection"))
    with pytest.raises(ValueError, match="refines on the board's corners"):
        hand_eye(F, T, "reprojection")


def test_degenerate_inputs_name_the_cause(rng):
    F, T, _ = scene(rng, n=20)
    with pytest.raises(ValueError, match="at least 3 poses"):
        hand_eye(F[:2], T[:2])
    # Rotations about one axis only.
    Fz = F[:1].repeat(6, axis=0).copy()
    for k in range(6):
        Fz[k, :3, :3] = Rotation.from_euler("z", 20 * k, degrees=True).as_matrix() @ F[0, :3, :3]
    with pytest.raises(ValueError, match="parallel axes"):
        hand_eye(Fz, T[:6])
    Ft = F[:1].repeat(5, axis=0).copy()
    Ft[:, :3, 3] += rng.normal(0, 50, (5, 3))
    with pytest.raises(ValueError, match="tiny"):
        hand_eye(Ft, T[:5])
    with pytest.raises(ValueError, match="as many"):
        hand_eye(F, T[:5])
    with pytest.raises(ValueError, match="method"):
        hand_eye(F, T, "magic")


def board_views(rng):
    """Twelve exact views of the default board: poses, X, W, the camera and the corners."""
    import cv2

    from robogonio.calib.intrinsics import Board

    F, _, X = scene(rng, n=12)
    W = transform_from_rotation(Rotation.from_rotvec([0, 0, 0.3]), [550.0, 0, 75])
    K = np.array([[1500.0, 0, 640], [0, 1500.0, 480], [0, 0, 1]])
    dist, board = np.zeros(5), Board()
    corners = []
    for f in F:
        t2c = invert_transform(f @ X) @ W
        uv, _ = cv2.projectPoints(
            board.points, Rotation.from_matrix(t2c[:3, :3]).as_rotvec(), t2c[:3, 3], K, dist
        )
        corners.append(uv.reshape(-1, 2))
    return F, X, W, K, dist, board, corners


def test_reprojection_refinement_recovers_x_and_the_board(rng):

    from robogonio.calib.handeye import refine_reprojection

    F, X, W, K, dist, board, corners = board_views(rng)
    X0 = X @ transform_from_rotation(Rotation.from_rotvec([0.01, -0.01, 0.02]), [1.0, -1, 2])
    W0 = W @ transform_from_rotation(Rotation.from_rotvec([0.0, 0.01, 0.0]), [2.0, 1, -1])
    Xr, Wr, rms, corrections = refine_reprojection(F, corners, board.points, K, dist, X0, W0)
    np.testing.assert_allclose(corrections, np.broadcast_to(np.eye(4), (len(F), 4, 4)), atol=1e-5)
    assert np.degrees(rotation_angle_between(Xr, X)) < 1e-5
    assert np.linalg.norm(Xr[:3, 3] - X[:3, 3]) < 1e-4
    assert np.linalg.norm(Wr[:3, 3] - W[:3, 3]) < 1e-4
    assert rms.max() < 1e-6


def test_kronecker_rows_are_numpys_kron(rng):
    from robogonio.calib.handeye import kronecker_rows

    RA = Rotation.random(4, random_state=1).as_matrix()
    RB = Rotation.random(4, random_state=2).as_matrix()
    M = kronecker_rows(RA, RB)
    eye = np.eye(3)
    for m in range(4):
        np.testing.assert_allclose(M[m], np.kron(RA[m], eye) - np.kron(eye, RB[m].T), atol=1e-15)
    X = Rotation.random(random_state=3).as_matrix()
    np.testing.assert_allclose(M[0] @ X.ravel(), (RA[0] @ X - X @ RB[0]).ravel(), atol=1e-14)


def test_liang_mao_in_blocks_equals_the_stacked_system(rng, monkeypatch):
    """Summed normal equations over blocks of pairs give the stacked SVD's answer."""
    import robogonio.calib.handeye as he

    F, T, _ = scene(rng, n=30, noise_deg=0.05, noise_mm=0.2)
    # Independent construction: the full stacked Kronecker system and its SVD.
    A, B = he.motion_pairs(F, T)
    eye = np.eye(3)
    RA, RB = A[:, :3, :3], B[:, :3, :3]
    M = np.concatenate([np.kron(a, eye) - np.kron(eye, b.T) for a, b in zip(RA, RB, strict=True)])
    v = np.linalg.svd(M, full_matrices=False)[2][-1].reshape(3, 3)
    v /= np.cbrt(np.linalg.det(v))
    U, _, W = np.linalg.svd(v)
    R0 = U @ W

    def cost(R):
        return np.sum((A[:, :3, :3] @ R - R @ B[:, :3, :3]) ** 2)

    monkeypatch.setattr(he, "PAIR_CHUNK", 37)  # many uneven blocks
    X = he.hand_eye(F, T).cam2flange
    # The refined rotation is no worse than the stacked null vector on the stacked cost...
    assert cost(X[:3, :3]) <= cost(R0) + 1e-12
    assert np.degrees(rotation_angle_between(X, transform_from_rotation(R0, np.zeros(3)))) < 0.05
    # ...and the translation is the stacked least-squares solution for that rotation.
    C = np.concatenate(eye - A[:, :3, :3])
    d = np.concatenate(A[:, :3, 3] - B[:, :3, 3] @ X[:3, :3].T)
    np.testing.assert_allclose(X[:3, 3], np.linalg.lstsq(C, d, rcond=None)[0], atol=1e-8)
    monkeypatch.setattr(he, "PAIR_CHUNK", 10**6)
    np.testing.assert_allclose(he.hand_eye(F, T).cam2flange, X, atol=1e-9)


def test_reprojection_refinement_returns_the_robots_errors(rng):
    """Poses reported with errors: through the corrections it returns (in the flange frame,
    ``F @ c``) each image's board pose is the true one, through the reported poses it is not.
    The corrections are the robot's errors only up to what ``X`` and ``W`` absorb (a common
    shift of the camera or of the board), so the test checks the poses, not the errors.
    """
    from robogonio.calib.handeye import ReprojectionWeights, refine_reprojection
    from robogonio.calib.handeye_report import reprojection_rms

    F, X, W, K, dist, board, corners = board_views(rng)
    err = [transform_from_rotation(Rotation.identity(), t) for t in rng.normal(0, 0.3, (12, 3))]
    F_reported = F @ np.array(err)
    w = ReprojectionWeights(robot_sigma_mm=0.3, corner_sigma_px=0.05)
    fit = refine_reprojection(F_reported, corners, board.points, K, dist, X, W, w)
    Xf, Wf = fit.cam2flange, fit.target2base
    for f_true, f_rep, c in zip(F, F_reported, fit.robot_corrections, strict=True):
        seen = invert_transform(f_rep @ c @ Xf) @ Wf
        true = invert_transform(f_true @ X) @ W
        # Exact corners: what is left is the optimiser's tolerance (a planar board's pose is
        # least certain in its tilt), far under the 0.1 deg / 0.3 mm the errors would leave.
        assert np.degrees(rotation_angle_between(seen, true)) < 0.02
        assert np.linalg.norm(seen[:3, 3] - true[:3, 3]) < 0.05
    assert fit.rms_px.max() < 0.01
    reported = reprojection_rms(F_reported, corners, board, K, dist, Xf, Wf)
    assert np.median(reported) > 0.2
    deg, mm = fit.correction_sizes()
    assert deg.shape == mm.shape == (12,) and np.median(mm) > 0.1


def test_the_robot_sigma_is_the_one_its_corrections_are_consistent_with(rng):
    """Robot poses off by 0.3 mm (and 0.3 mm over a 1 m lever): the refinement's prior is
    consistent (chi2 / dof = 1) at about that sigma, not at the grid's smallest, which a
    held-out reprojection prefers; a grid that cannot reach it says which end was taken.
    """
    from robogonio.calib.handeye import consistent_robot_sigma

    F, X, W, K, dist, board, corners = board_views(rng)
    n, true = 8, 0.3
    err = [
        transform_from_rotation(Rotation.from_rotvec(r), t)
        for r, t in zip(
            rng.normal(0, true / 1000, (n, 3)), rng.normal(0, true, (n, 3)), strict=True
        )
    ]
    F_reported = F[:n] @ np.array(err)
    noisy = [c + rng.normal(0, 0.05, c.shape) for c in corners[:n]]
    args = (F_reported, noisy, board.points, K, dist, X, W)
    sigma, ratios, edge = consistent_robot_sigma(*args, (0.03, 0.3, 3.0))
    assert edge is None and true / 2 < sigma < 2 * true, (sigma, ratios)
    assert ratios[0.03] > 1 > ratios[3.0]
    sigma, _, edge = consistent_robot_sigma(*args, (1.0, 3.0))
    assert edge == "smallest" and sigma == 1.0
