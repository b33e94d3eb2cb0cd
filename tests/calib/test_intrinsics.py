import cv2
import numpy as np
import pytest

from robogonio.calib.intrinsics import (
    Board,
    CameraIntrinsics,
    calibrate_intrinsics,
    detect_corners,
)
from robogonio.io.calibration import read_intrinsics, write_intrinsics

#: Zhang on exact synthetic corners from varied views.
K_REL_TOL = 1e-4
#: Detected corners against the twin's true projection of the board.
CORNER_TOL_PX = 0.5

K_TRUE = np.array([[800.0, 0, 330], [0, 800.0, 250], [0, 0, 1]])
DIST_TRUE = np.array([-0.1, 0.05, 0.001, -0.0005, 0.0])


def synthetic_views(rng, board, n=15):
    corners = []
    for _ in range(n):
        rvec = rng.normal(0, 0.35, 3)
        tvec = np.array([rng.uniform(-40, 40), rng.uniform(-30, 30), rng.uniform(250, 450)])
        uv, _ = cv2.projectPoints(board.points, rvec, tvec, K_TRUE, DIST_TRUE)
        corners.append(uv.reshape(-1, 2))
    return corners


def test_zhang_recovers_known_intrinsics(rng):
    board = Board()
    corners = synthetic_views(rng, board)
    corners[3] = None  # a view where the board was not found
    intr = calibrate_intrinsics(corners, (660, 500), board)
    np.testing.assert_allclose(intr.K, K_TRUE, rtol=K_REL_TOL, atol=0.05)
    np.testing.assert_allclose(intr.distortion[:4], DIST_TRUE[:4], atol=1e-3)
    assert intr.rms_px < 1e-3
    assert intr.rejected == (3,) and 3 not in intr.used and len(intr.per_image_rms_px) == 14
    with pytest.raises(ValueError, match="at least 3"):
        calibrate_intrinsics([corners[0], None, corners[1]], (660, 500), board)


#: Corner noise of the covariance's test, px, and its repeats.
CORNER_NOISE_PX, REPEATS = 0.3, 40
#: The rms over repeats of each parameter's error over its stated std (1 for a right std:
#: 40 repeats put it within about 0.78 and 1.22) and the mean squared Mahalanobis distance of
#: the 8 parameters' errors (8 for a right covariance, about 6.4 to 9.6 over 40 repeats).
Z_RMS_RANGE, MAHALANOBIS_RANGE = (0.75, 1.3), (5.5, 11.0)
#: Corners that err together: a smooth error field over the image (amplitude px, the same in
#: every view of a repeat, as a lens beyond its model or a board off flat), plus each
#: corner's own noise, and the repeats. With it the fit's std is 5 to 10 times too small for
#: the focal lengths and principal point; the jackknife's, 1.1 to 2.3.
FIELD_PX, FIELD_NOISE_PX, FIELD_REPEATS = 0.3, 0.05, 12
FIELD_Z_RMS_MAX, FIT_Z_RMS_MIN = 3.0, 3.0

_TRUTH = np.r_[K_TRUE[0, 0], K_TRUE[1, 1], K_TRUE[0, 2], K_TRUE[1, 2], DIST_TRUE[:4]]


def _error(intr) -> np.ndarray:
    K = intr.K
    return np.r_[K[0, 0], K[1, 1], K[0, 2], K[1, 2], intr.distortion[:4]] - _TRUTH


def test_the_fits_covariance_is_opencvs_and_states_the_corners_noise(rng):
    """The fit's std is what ``cv2.calibrateCameraExtended`` states; the stated one is at
    least that, and within 2x of it where every corner errs alone; over noisy repeats the
    errors scatter as the fit's whole covariance says.
    """
    board = Board()
    corners = [c + rng.normal(0, CORNER_NOISE_PX, c.shape) for c in synthetic_views(rng, board)]
    intr = calibrate_intrinsics(corners, (660, 500), board)
    obj = [board.points.astype(np.float32)] * len(corners)
    img = [c.astype(np.float32).reshape(-1, 1, 2) for c in corners]
    std_cv = cv2.calibrateCameraExtended(obj, img, (660, 500), None, None,
                                         flags=cv2.CALIB_FIX_K3)[5].ravel()  # fmt: skip
    np.testing.assert_allclose(list(intr.fit_std.values()), std_cv[:8], rtol=1e-4)
    ratio = np.array([intr.std[p] / intr.fit_std[p] for p in intr.std])
    assert np.all((ratio >= 1) & (ratio < 2)), ratio
    z, m = [], []
    for _ in range(REPEATS):
        views = [c + rng.normal(0, CORNER_NOISE_PX, c.shape) for c in synthetic_views(rng, board)]
        intr = calibrate_intrinsics(views, (660, 500), board, jackknife=False)
        e = _error(intr)
        z.append(e / np.sqrt(np.diag(intr.cov)))
        m.append(e @ np.linalg.solve(intr.cov, e))
    z_rms = np.sqrt(np.mean(np.square(z), axis=0))
    assert np.all((z_rms > Z_RMS_RANGE[0]) & (z_rms < Z_RMS_RANGE[1])), z_rms
    assert MAHALANOBIS_RANGE[0] < np.mean(m) < MAHALANOBIS_RANGE[1], np.mean(m)


def test_corners_that_err_together_are_stated_by_the_jackknife(rng):
    board = Board()
    z_stated, z_fit = [], []
    for _ in range(FIELD_REPEATS):
        ph = rng.uniform(0, 2 * np.pi, 4)

        def field(c, ph=ph):
            u, v = c[:, 0], c[:, 1]
            du = np.sin(u / 60 + ph[0]) * np.cos(v / 70 + ph[1])
            dv = np.sin(v / 55 + ph[2]) * np.cos(u / 80 + ph[3])
            return FIELD_PX * np.column_stack([du, dv])

        views = [c + field(c) + rng.normal(0, FIELD_NOISE_PX, c.shape)
                 for c in synthetic_views(rng, board)]  # fmt: skip
        intr = calibrate_intrinsics(views, (660, 500), board)
        e = _error(intr)[:4]
        z_stated.append(e / np.sqrt(np.diag(intr.cov))[:4])
        z_fit.append(e / np.array(list(intr.fit_std.values()))[:4])
    stated, fit = (np.sqrt(np.mean(np.square(z), axis=0)) for z in (z_stated, z_fit))
    assert np.all(stated < FIELD_Z_RMS_MAX), stated
    assert np.all(fit > FIT_Z_RMS_MIN), fit


def test_intrinsics_files_round_trip(tmp_path, rng):
    cov = np.diag([0.5, 0.5, 0.3, 0.3, 1e-4, 1e-3, 1e-6, 1e-6]) ** 2
    intr = CameraIntrinsics(K=K_TRUE, distortion=DIST_TRUE, image_size=(660, 500), rms_px=0.2,
                            cov=cov)  # fmt: skip
    for name in ("c.json", "c.yaml"):
        back = read_intrinsics(write_intrinsics(tmp_path / name, intr))
        np.testing.assert_allclose(back.K, intr.K)
        np.testing.assert_allclose(back.distortion, intr.distortion)
        assert back.image_size == (660, 500)
    back = read_intrinsics(tmp_path / "c.json")
    np.testing.assert_allclose(back.cov, cov)
    assert back.std["fx"] == 0.5


def test_detected_corners_match_the_twins_projection(cfg):
    """The twin knows where the board corners land; detection (with the orientation taken
    from a rough prediction) must agree with that independent projection.
    """
    from robogonio.plan import make_plan
    from robogonio.plan.calibration import calibration_stops
    from robogonio.rig.sim.twin import TwinParams, make_twin

    stops = calibration_stops(cfg, 6, seed=0)
    plan = make_plan(cfg, stops=stops)
    i = int(np.argmax(np.linalg.norm(stops.cam2sample[:, :3, 3], axis=1)))  # the farthest view
    tw = make_twin(cfg, "checkerboard", seed=3, params=TwinParams(scale=0.12))
    tw.robot.move_to_joints(plan.ik.joints[i])
    tw.lights.on(12)
    tw.camera.set_exposure(0.05)
    img = tw.camera.capture().image
    board = Board()
    truth = tw.project_sample(board.points)
    # A rough prediction: the truth rotated by a few degrees and shifted a few pixels.
    pred = truth + 4.0
    c = detect_corners(img, board, black_level_dn=tw.camera.black_level_dn, predicted=pred)
    assert c is not None
    err = np.linalg.norm(c - truth, axis=1)
    assert np.median(err) < CORNER_TOL_PX
    # A prediction from the other side of the board gives the half-turned order.
    flipped = detect_corners(
        img, board, black_level_dn=tw.camera.black_level_dn, predicted=truth[::-1]
    )
    np.testing.assert_allclose(flipped, c[::-1])
    assert detect_corners(np.zeros_like(img), board) is None


def _board_image(cols, rows, sq=24, margin=40):
    """A flat, sharp image of a checkerboard of cols x rows inner corners, 8-bit."""
    h, w = (rows + 1) * sq + 2 * margin, (cols + 1) * sq + 2 * margin
    img = np.full((h, w), 230, np.uint8)
    for j in range(rows + 1):
        for i in range(cols + 1):
            if (i + j) % 2 == 0:
                y, x = margin + j * sq, margin + i * sq
                img[y : y + sq, x : x + sq] = 25
    return img


def test_a_board_not_found_is_told_why():
    from robogonio.calib.intrinsics import Board, detect_corners, why_not_found

    board = Board(9, 6, 10.0)
    img = _board_image(9, 6)
    assert detect_corners(img, board) is not None  # the construction is a findable board
    assert "too dark" in why_not_found(np.zeros_like(img), board)
    clipped = np.where(img > 100, 255, img).astype(np.uint8)
    clipped[:, : img.shape[1] // 2] = 255
    assert "clipped" in why_not_found(clipped, board)
    cut = img[:, : img.shape[1] - 40 - 24 * 2]  # two columns of squares out of view
    assert detect_corners(cut, board) is None
    assert "partly out of view" in why_not_found(cut, board)
    small = why_not_found(_board_image(4, 3), Board(12, 8, 10.0))
    assert "4 x 3 inner corners seen of 12 x 8" in small and "the board given" in small
    noise = np.random.default_rng(0).integers(0, 255, img.shape).astype(np.uint8)
    assert "no 9 x 6 inner corners in view" in why_not_found(noise, board)


#: A ROS camera_info file as camera_calibration writes one (its own layout and order).
ROS_FILE = """image_width: 640
image_height: 480
camera_name: narrow_stereo
camera_matrix:
  rows: 3
  cols: 3
  data: [801.5, 0.0, 321.25, 0.0, 802.5, 241.75, 0.0, 0.0, 1.0]
distortion_model: plumb_bob
distortion_coefficients:
  rows: 1
  cols: 5
  data: [-0.1, 0.02, 0.001, -0.002, 0.0]
rectification_matrix:
  rows: 3
  cols: 3
  data: [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0]
projection_matrix:
  rows: 3
  cols: 4
  data: [790.0, 0.0, 320.0, 0.0, 0.0, 790.0, 240.0, 0.0, 0.0, 0.0, 1.0, 0.0]
"""


def test_a_yaml_file_is_a_ros_camera_info_and_yml_stays_opencv(tmp_path):
    import cv2
    import yaml

    intr = CameraIntrinsics(K=K_TRUE, distortion=DIST_TRUE, image_size=(660, 500), rms_px=0.2)
    d = yaml.safe_load(write_intrinsics(tmp_path / "c.yaml", intr).read_text())
    keys = ["image_width", "image_height", "camera_name", "camera_matrix", "distortion_model",
            "distortion_coefficients", "rectification_matrix", "projection_matrix"]  # fmt: skip
    assert list(d) == keys and (d["image_width"], d["image_height"]) == (660, 500)
    assert d["camera_matrix"]["rows"] == d["camera_matrix"]["cols"] == 3
    np.testing.assert_allclose(np.reshape(d["camera_matrix"]["data"], (3, 3)), K_TRUE)
    np.testing.assert_allclose(d["distortion_coefficients"]["data"], DIST_TRUE)
    assert d["distortion_model"] == "plumb_bob"
    np.testing.assert_allclose(np.reshape(d["rectification_matrix"]["data"], (3, 3)), np.eye(3))
    P = np.reshape(d["projection_matrix"]["data"], (3, 4))
    np.testing.assert_allclose(P, np.column_stack([K_TRUE, np.zeros(3)]))
    # A lab's own ROS file, read as it is (K from camera_matrix, not the projection).
    (tmp_path / "ros.yaml").write_text(ROS_FILE)
    back = read_intrinsics(tmp_path / "ros.yaml")
    np.testing.assert_allclose(back.K, [[801.5, 0, 321.25], [0, 802.5, 241.75], [0, 0, 1]])
    np.testing.assert_allclose(back.distortion, [-0.1, 0.02, 0.001, -0.002, 0.0])
    assert back.image_size == (640, 480)
    # .yml: OpenCV's FileStorage, and an OpenCV file named .yaml is still read as one.
    yml = write_intrinsics(tmp_path / "c.yml", intr)
    assert "!!opencv-matrix" in yml.read_text()
    fs = cv2.FileStorage(str(yml), cv2.FILE_STORAGE_READ)
    np.testing.assert_allclose(fs.getNode("camera_matrix").mat(), K_TRUE)
    (tmp_path / "opencv.yaml").write_text(yml.read_text())
    np.testing.assert_allclose(read_intrinsics(tmp_path / "opencv.yaml").K, K_TRUE)
    with pytest.raises(ValueError, match="5 or 8 distortion coefficients"):
        write_intrinsics(tmp_path / "d.yaml", CameraIntrinsics(K_TRUE, np.zeros(4), (660, 500)))
    (tmp_path / "bad.yaml").write_text("camera_matrix: 3\n")
    with pytest.raises(ValueError, match="not a ROS camera_info file"):
        read_intrinsics(tmp_path / "bad.yaml")


def test_a_board_type_is_detected_by_its_registered_detector():
    """A new board type is its class and one entry in BOARD_DETECTORS; an unregistered one
    is refused by name.
    """
    import dataclasses

    from robogonio.calib.intrinsics import BOARD_DETECTORS, Board, detect_corners

    @dataclasses.dataclass(frozen=True)
    class InvertedBoard(Board):
        """A checkerboard printed in negative (its detector inverts the image first)."""

    calls = []

    def detect(gray, board, predicted=None):
        calls.append(board)
        return BOARD_DETECTORS[Board](255 - gray, Board(board.cols, board.rows), predicted)

    img = 255 - _board_image(9, 6)
    with pytest.raises(ValueError, match="no corner detector for the board type InvertedBoard"):
        detect_corners(img, InvertedBoard(9, 6, 10.0))
    BOARD_DETECTORS[InvertedBoard] = detect
    try:
        c = detect_corners(img, InvertedBoard(9, 6, 10.0))
    finally:
        del BOARD_DETECTORS[InvertedBoard]
    assert calls and c is not None and c.shape == (54, 2)


def test_an_implausible_fit_is_refused_with_its_cause(cfg):
    from robogonio.calib.intrinsics import (
        PLAUSIBLE_FOCAL_RATIO,
        CameraIntrinsics,
        check_plausible,
    )

    K0 = cfg.camera.K_for((338, 422))

    def fit(fx_times, rms):
        K = K0.copy()
        K[0, 0] *= fx_times
        K[1, 1] *= fx_times
        return CameraIntrinsics(K, np.zeros(5), (422, 338), rms_px=rms)

    check_plausible(fit(1.1, 0.1), K0)  # a sound fit passes
    with pytest.raises(ValueError, match=r"1.50 px rms"):
        check_plausible(fit(1.0, 1.5), K0)
    with pytest.raises(ValueError, match=r"4.20 times the rig's nominal"):
        check_plausible(fit(4.2, 0.1), K0)
    check_plausible(fit(0.99 * PLAUSIBLE_FOCAL_RATIO, 0.1), K0)
    check_plausible(fit(4.2, 0.1))  # without a nominal camera: the residuals only
    with pytest.raises(ValueError, match="rms"):
        check_plausible(fit(1.0, float("nan")))
