"""Intrinsics from a lab's own images (a real camera's, ``tests/data/kuka_2``), against plain
OpenCV on the same images.
"""

import json
import shutil
from pathlib import Path

import cv2
import numpy as np
import pytest

from robogonio.cli import main
from robogonio.io.calibration import read_intrinsics
from robogonio.targets import Board
from robogonio.workflows.lab_images import calibrate_images

DATA = Path(__file__).parents[1] / "data" / "kuka_2"
BOARD = Board(24, 17, 15.0)
#: The intrinsics' RMS may exceed plain OpenCV's on the same images by at most this.
RMS_SLACK_PX = 0.005
#: On these real images the stated std of the focal lengths and principal point (the
#: jackknife's over the views) exceeds the fit's residuals' by at least this (4.5 to 9.4 here):
#: real corners err together within a view.
JACKKNIFE_OVER_FIT_MIN = 3.0


def plain_opencv(files):
    obj, img = [], []
    for f in files:
        g = cv2.imread(str(f), cv2.IMREAD_GRAYSCALE)
        ok, c = cv2.findChessboardCornersSB(
            g, (24, 17), flags=cv2.CALIB_CB_EXHAUSTIVE | cv2.CALIB_CB_ACCURACY
        )
        assert ok
        obj.append(BOARD.points.astype(np.float32))
        img.append(c)
    rms, K, _, _, _ = cv2.calibrateCamera(
        obj, img, g.shape[::-1], None, None, flags=cv2.CALIB_FIX_K3
    )
    return rms, K


def test_real_images_match_plain_opencv(tmp_path):
    files = sorted(DATA.glob("im_*.png"))
    intr, rec = calibrate_images(DATA, BOARD, tmp_path / "c.json")
    rms, K = plain_opencv(files)
    assert len(rec["images"]) == len(files) and not rec["not_used"]
    assert intr.rms_px <= rms + RMS_SLACK_PX
    np.testing.assert_allclose(intr.K, K, rtol=2e-3)
    d = json.loads((tmp_path / "c.json").read_text())
    assert (
        d["image_size"] == [960, 600] and len(d["dist"]) == 5 and np.array(d["K"]).shape == (3, 3)
    )
    np.testing.assert_allclose(read_intrinsics(tmp_path / "c.json").K, intr.K)
    assert all(
        intr.std[p] > JACKKNIFE_OVER_FIT_MIN * intr.fit_std[p] for p in ("fx", "fy", "cx", "cy")
    )
    assert d["intrinsics_std"]["fx"] == intr.std["fx"]


def test_images_not_used_are_named_and_yaml_is_opencvs(tmp_path):
    for f in sorted(DATA.glob("im_*.png"))[:5]:
        shutil.copy(f, tmp_path / f.name)
    (tmp_path / "notes.png").write_text("not an image")
    cv2.imwrite(str(tmp_path / "blank.png"), np.full((600, 960), 128, np.uint8))
    cv2.imwrite(str(tmp_path / "small.png"), np.full((60, 96), 128, np.uint8))
    intr, rec = calibrate_images(tmp_path / "*.png", BOARD, tmp_path / "out" / "c.yml")
    assert set(rec["not_used"]) == {"notes.png", "blank.png", "small.png"}
    assert "not found" in rec["not_used"]["blank.png"]
    fs = cv2.FileStorage(str(tmp_path / "out" / "c.yml"), cv2.FILE_STORAGE_READ)
    np.testing.assert_allclose(fs.getNode("camera_matrix").mat(), intr.K)
    fs.release()


def test_the_size_most_images_share_is_the_sets_and_too_few_say_why(tmp_path):
    """A smaller image first in the set does not decide its size; with too few views, the
    error says why the others were not used, grouped.
    """
    files = sorted(DATA.glob("im_*.png"))
    first = cv2.imread(str(files[0]), cv2.IMREAD_GRAYSCALE)
    cv2.imwrite(str(tmp_path / "a_half.png"), cv2.resize(first, None, fx=0.5, fy=0.5))
    for f in files[:4]:
        shutil.copy(f, tmp_path / f.name)
    intr, rec = calibrate_images(tmp_path / "*.png", BOARD)
    assert tuple(intr.image_size) == (960, 600) and len(intr.used) == 4
    assert (
        set(rec["not_used"]) == {"a_half.png"}
        and "the others 960 x 600" in rec["not_used"]["a_half.png"]
    )
    few = tmp_path / "few"
    few.mkdir()
    shutil.copy(files[0], few / files[0].name)
    for k in range(3):
        cv2.imwrite(str(few / f"tiny{k}.png"), np.full((75, 120), 128, np.uint8))
    with pytest.raises(ValueError, match=r"found it in 0 of 4; not used: ") as info:
        calibrate_images(few / "*.png", BOARD)
    said = str(info.value)
    assert "3 board not found (tiny0.png: too dark" in said
    assert "1 of another size (im_01.png: 960 x 600 px, the others 120 x 75)" in said


def test_the_command(tmp_path, capsys):
    out = tmp_path / "c.json"
    argv = [
        "calibrate",
        "intrinsics",
        "--images",
        str(DATA),
        "--board",
        "24x17",
        "--square-mm",
        "15",
        "--out",
        str(out),
    ]
    assert main(argv) == 0
    assert "board found in 7 of 7 images" in capsys.readouterr().out and out.exists()
    assert main([*argv[:-1], str(DATA / "im_01.png")]) == 2  # never over an input
    assert main(["calibrate", "intrinsics", "--images", str(DATA), "--board", "24-17"]) == 2
    assert "COLSxROWS" in capsys.readouterr().err
    with pytest.raises(ValueError, match="3 x 3 inner corners"):
        Board(2, 17, 15.0)


def named_pose_file(tmp_path):
    """The seven images' poses, each line led by its image's name (pairing by name)."""
    lines = (DATA / "RobotPosesVec.txt").read_text().splitlines()
    p = tmp_path / "poses.txt"
    p.write_text(
        "".join(f"{f.name} {lines[int(f.stem[3:]) - 1]}\n" for f in sorted(DATA.glob("im_*.png")))
    )
    return p


def handeye_argv(tmp_path):
    board = ["--board", "24x17", "--square-mm", "15"]
    poses = ["--robot-poses", str(named_pose_file(tmp_path))]
    return ["calibrate", "handeye", "--images", str(DATA), *board, *poses]


@pytest.mark.parametrize("method", ["liang-mao", "reprojection"])
def test_handeye_from_real_images_and_robot_poses(method, tmp_path, capsys):
    out = tmp_path / "h.json"
    argv = [*handeye_argv(tmp_path), "--units", "m", "--method", method, "--out", str(out)]
    if method == "reprojection":
        argv += ["--robot-sigma-mm", "0.02"]  # one trial: the test's time
    assert main(argv) == 0, capsys.readouterr().err
    rec = json.loads(out.read_text())
    X, q = np.array(rec["cam2flange"]), rec["quality"]
    assert len(rec["images"]) == 7 and rec["units"] == "mm" and rec["outlier_images"] == []
    # The data set's own consistency (README): the board's pose in the base agrees to about
    # a millimetre and a tenth of a degree over the poses; the camera sits ~0.14 m from the flange.
    assert max(rec["residuals"]["translation_mm"]) < 3.0
    assert q["board_spread_mm_max"] < 3.0 and q["board_spread_deg_max"] < 0.3
    assert 100 < np.linalg.norm(X[:3, 3]) < 200
    if method == "reprojection":  # used only when it generalises no worse than Liang and Mao
        assert rec["method"] == "reprojection" or "not_used" in rec["reprojection"]
    if rec["method"] == "reprojection":  # its own fit and the corrections it took, reported
        assert q["fit_px_median"] < q["reprojection_px_median"]
        assert len(q["robot_corrections_mm"]) == 7 and q["robot_correction_mm_max"] > 0
    assert "cross-validated on held-out images" in capsys.readouterr().out


def test_handeye_from_images_refuses_poses_given_in_metres_as_mm(tmp_path, capsys):
    argv = handeye_argv(tmp_path)
    assert main(argv) == 2
    assert "look like metres" in capsys.readouterr().err
    assert main(argv[:-2]) == 2
    assert "needs --robot-poses" in capsys.readouterr().err


def test_a_bad_robot_pose_is_flagged_and_left_out_on_request(tmp_path, capsys):
    good = tmp_path / "good.json"
    argv = [*handeye_argv(tmp_path), "--units", "m", "--out", str(good)]
    assert main(argv) == 0
    lines = named_pose_file(tmp_path).read_text().splitlines()
    name, *m = lines[3].split()
    m[3] = str(float(m[3]) + 0.008)  # its x 8 mm off (the file is in metres)
    lines[3] = " ".join([name, *m])
    (tmp_path / "poses.txt").write_text("\n".join(lines) + "\n")
    assert main([*argv[:-1], str(tmp_path / "flagged.json")]) == 0
    assert "--drop-outliers" in capsys.readouterr().out
    flagged = json.loads((tmp_path / "flagged.json").read_text())
    assert flagged["outlier_images"] == [name] and flagged["dropped_outliers"] == []
    assert main([*argv[:-1], str(tmp_path / "dropped.json"), "--drop-outliers"]) == 0
    dropped = json.loads((tmp_path / "dropped.json").read_text())
    assert dropped["dropped_outliers"] == [name] and name in dropped["not_used"]
    assert len(dropped["images"]) == 6 and dropped["outlier_images"] == []
    t_good = np.array(json.loads(good.read_text())["cam2flange"])[:3, 3]
    off = [np.linalg.norm(np.array(r["cam2flange"])[:3, 3] - t_good) for r in (dropped, flagged)]
    assert off[0] < 0.5 * off[1]  # without the bad pose, closer to the clean data's result
    m[3] = str(float(m[3]) + 0.022)  # 30 mm off: the poses no longer fit together
    lines[3] = " ".join([name, *m])
    (tmp_path / "poses.txt").write_text("\n".join(lines) + "\n")
    capsys.readouterr()
    assert main([*argv[:-1], str(tmp_path / "refused.json")]) == 2
    assert f"{name}: pose 3 (0-based) does not fit" in capsys.readouterr().err
    assert main([*argv[:-1], str(tmp_path / "gross.json"), "--drop-outliers"]) == 0
    assert json.loads((tmp_path / "gross.json").read_text())["dropped_outliers"] == [name]


def test_the_quality_report_flags_a_bad_robot_pose():
    from robogonio.calib.handeye_report import quality
    from robogonio.calib.intrinsics import board_poses, detect_corners
    from robogonio.io.poses import read_robot_poses
    from robogonio.workflows.lab_images import calibrate_images

    files = sorted(DATA.glob("im_*.png"))
    F_all, _ = read_robot_poses(DATA / "RobotPosesVec.txt", "matrix", "m")
    F = F_all[[int(f.stem[3:]) - 1 for f in files]].copy()
    intr, _ = calibrate_images(files, BOARD)
    corners = [detect_corners(cv2.imread(str(f), cv2.IMREAD_GRAYSCALE), BOARD) for f in files]
    T = board_poses(corners, intr, BOARD)
    good = quality(F, T, corners, BOARD, intr, "liang-mao", folds=3)
    assert good["outlier_images"] == [] and good["board_spread_mm_max"] < 3.0
    assert np.isfinite(good["cross_validated_px_median"])
    assert good["cross_validated_px_median"] >= good["reprojection_px_median"] * 0.5
    F[3, :3, 3] += [30.0, 0.0, 0.0]  # one pose 30 mm off, as a bad robot reading
    bad = quality(F, T, corners, BOARD, intr, "liang-mao", folds=3)
    assert bad["outlier_images"] == [3]


def charuco_views(tmp_path, n=10, seed=0):
    """Synthetic views of a ChArUco board through a known camera, some with part of the
    board out of the image (what a steep view of the hemisphere does to a checkerboard).
    """
    from scipy.spatial.transform import Rotation

    from robogonio.targets import CharucoBoard

    board = CharucoBoard(8, 6, 30.0, 22.0)
    s = 8.0  # board image px per mm
    art = board.opencv().generateImage((int(8 * 30 * s), int(6 * 30 * s)), marginSize=0)
    K = np.array([[900.0, 0, 480], [0, 900.0, 300], [0, 0, 1]])
    rng = np.random.default_rng(seed)
    for k in range(n):
        R = Rotation.from_euler(
            "xyz", [rng.uniform(-30, 30), rng.uniform(-30, 30), rng.uniform(-20, 20)], degrees=True
        ).as_matrix()
        centre = np.array([120.0, 90.0, 0.0])
        shift = [rng.choice([-1, 1]) * 230.0 if k % 3 == 0 else 0.0, 0.0, rng.uniform(450, 650)]
        t = np.array(shift) - R @ centre
        H = K @ np.column_stack([R[:, 0], R[:, 1], t]) @ np.diag([1 / s, 1 / s, 1])
        img = cv2.warpPerspective(art, H, (960, 600), borderValue=255)
        cv2.imwrite(str(tmp_path / f"v{k:02d}.png"), img)
    return board, K


def test_a_charuco_board_calibrates_from_partial_views(tmp_path):
    board, K = charuco_views(tmp_path)
    intr, rec = calibrate_images(tmp_path, board, tmp_path / "c.json")
    assert len(rec["images"]) >= 8
    np.testing.assert_allclose(
        intr.K[[0, 1, 0, 1], [0, 1, 2, 2]], K[[0, 1, 0, 1], [0, 1, 2, 2]], rtol=0.01
    )
    from robogonio.calib.intrinsics import detect_corners

    counts = [
        len(detect_corners(cv2.imread(str(f), cv2.IMREAD_GRAYSCALE), board)[0])
        for f in sorted(tmp_path.glob("v*.png"))
    ]
    assert min(counts) < len(board.points) <= max(counts)  # partial views were used
    argv = [
        "calibrate",
        "intrinsics",
        "--images",
        str(tmp_path / "v*.png"),
        "--board",
        "charuco:8x6",
        "--square-mm",
        "30",
        "--marker-mm",
        "22",
    ]
    assert main(argv) == 0
    assert main(argv[:-2]) == 2  # a ChArUco board needs its markers' size
