"""Benchmark: hand-eye on a real eye-in-hand data set, every method against plain OpenCV.

Run:  .venv/bin/python benchmarks/bench_kuka.py [--folds 4]

Data: ``../shared/data/handeye/kuka_2`` (28 images 1920 x 1200 of a 24 x 17 board of 15 mm
squares, and the KUKA's flange poses in metres; Ali et al., Sensors 2019). There is no
truth: each method is judged by the figures of ``robogonio.calib.handeye_report``: AX = XB
residuals over pose pairs, the spread of the board's pose in the base, the reprojection
error through the reported poses and its 4-fold cross-validated value, and outlier images.

``plain OpenCV``: the same images through ``findChessboardCornersSB``, ``calibrateCamera``,
``solvePnP`` and ``calibrateHandEye`` (Park), nothing of robogonio's; its intrinsics RMS and
detection time are printed next to robogonio's. Then the reprojection refinement at each
robot sigma ``calibrate handeye`` tries (its own fit through the poses it corrected, the
error through the reported poses, held out, and the corrections), and the outlier rule on
the data with one pose moved. ``--command``: instead, times the whole step a user runs,
``robogonio calibrate handeye --images ... --method reprojection`` (detection, Zhang, the
robot sigma its corrections are consistent with, the cross-validated choice), with the load.
Writes benchmarks/results/kuka.json (kuka_command.json).
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import cv2
import numpy as np

from _results import save_results
from robogonio.calib.handeye import HAND_EYE_METHODS, ReprojectionWeights
from robogonio.calib.handeye_report import quality
from robogonio.calib.intrinsics import (
    CameraIntrinsics,
    board_poses,
    calibrate_intrinsics,
    detect_corners,
)
from robogonio.io.poses import read_robot_poses
from robogonio.targets import Board
from robogonio.workflows.lab_images import ROBOT_SIGMAS_MM, grey8

DATA = Path(__file__).resolve().parents[2] / "shared" / "data" / "handeye" / "kuka_2"
BOARD = Board(24, 17, 15.0)


def plain_opencv(files):
    t0 = time.perf_counter()
    corners = []
    for f in files:
        g = cv2.imread(str(f), cv2.IMREAD_GRAYSCALE)
        ok, c = cv2.findChessboardCornersSB(
            g, (24, 17), flags=cv2.CALIB_CB_EXHAUSTIVE | cv2.CALIB_CB_ACCURACY
        )
        corners.append(c if ok else None)
    detect_s = time.perf_counter() - t0
    obj = [BOARD.points.astype(np.float32)] * len(corners)
    rms, K, dist, _, _ = cv2.calibrateCamera(
        obj, corners, g.shape[::-1], None, None, flags=cv2.CALIB_FIX_K3
    )
    return corners, detect_s, rms, K, dist


#: The pose corrupted to show the outlier rule, and by how much (x, mm).
BAD_POSE, BAD_MM = 11, 8.0


def reprojection_by_sigma(F, T, corners, intr, folds) -> list[dict]:
    """The reprojection refinement at every robot sigma ``handeye_from_images`` tries: its
    own fit, the error through the reported poses, held out, and the corrections it took.
    """
    print(
        f"{'robot sigma mm':>14s} {'fit px':>7s} {'reported px':>11s} {'CV px mean':>10s} "
        f"{'median':>7s} {'corr. mm med':>12s} {'max':>6s} {'s':>6s}"
    )
    out = []
    for sigma in ROBOT_SIGMAS_MM:
        t0 = time.perf_counter()
        w = ReprojectionWeights(robot_sigma_mm=sigma)
        q = quality(F, T, corners, BOARD, intr, "reprojection", folds, w)
        s = time.perf_counter() - t0
        print(
            f"{sigma:14.2f} {q['fit_px_median']:7.3f} {q['reprojection_px_median']:11.3f} "
            f"{q['cross_validated_px_mean']:10.3f} {q['cross_validated_px_median']:7.3f} "
            f"{q['robot_correction_mm_median']:12.3f} {q['robot_correction_mm_max']:6.3f} "
            f"{s:6.1f}"
        )
        q = {k: v for k, v in q.items() if k not in ("robot_corrections", "cam2flange")}
        out.append({"robot_sigma_mm": sigma, "seconds": s, **q})
    return out


def time_command(data: Path) -> None:
    """The whole ``calibrate handeye --method reprojection`` step on the data, timed."""
    import json
    import os
    import tempfile

    from robogonio.cli import main as cli

    with tempfile.TemporaryDirectory() as tmp:
        lines = (data / "RobotPosesVec.txt").read_text().splitlines()
        poses = Path(tmp) / "poses.txt"
        named = [f"{f.name} {lines[int(f.stem[3:]) - 1]}\n" for f in sorted(data.glob("im_*.png"))]
        poses.write_text("".join(named))
        out = Path(tmp) / "handeye.json"
        argv = ["calibrate", "handeye", "--images", str(data), "--board", "24x17"]
        argv += ["--square-mm", "15", "--robot-poses", str(poses), "--units", "m"]
        load = os.getloadavg()
        t0 = time.perf_counter()
        assert cli([*argv, "--method", "reprojection", "--out", str(out)]) == 0
        seconds = time.perf_counter() - t0
        rec = json.loads(out.read_text())
    print(f"calibrate handeye --method reprojection: {seconds:.1f} s (load before {load})")
    save_results(
        "kuka_command",
        {
            "seconds": seconds,
            "load_1_5_15": load,
            "cpus": os.cpu_count(),
            "method_kept": rec["method"],
            "robot_sigma_mm": rec["reprojection"]["robot_sigma_mm"],
        },
    )


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--folds", type=int, default=4)
    ap.add_argument("--data", type=Path, default=DATA, help="the kuka_2 folder")
    ap.add_argument("--command", action="store_true", help="time the whole CLI step only")
    args = ap.parse_args()
    if args.command:
        return time_command(args.data)
    files = sorted(args.data.glob("im_*.png"))
    F, _ = read_robot_poses(args.data / "RobotPosesVec.txt", "matrix", "m")
    oc, oc_s, oc_rms, oc_K, oc_dist = plain_opencv(files)
    t0 = time.perf_counter()
    # As robogonio calibrate --images reads them: the file as it is, grey by luminance.
    corners = [
        detect_corners(grey8(cv2.imread(str(f), cv2.IMREAD_UNCHANGED)), BOARD) for f in files
    ]
    ours_s = time.perf_counter() - t0
    intr = calibrate_intrinsics(corners, (1920, 1200), BOARD)
    print(
        f"{len(files)} images; corners found: robogonio {sum(c is not None for c in corners)}, "
        f"OpenCV {sum(c is not None for c in oc)}"
    )
    print(
        f"intrinsics RMS: robogonio {intr.rms_px:.4f} px ({ours_s:.1f} s detection), plain "
        f"OpenCV {oc_rms:.4f} px ({oc_s:.1f} s)"
    )
    T = board_poses(corners, intr, BOARD)
    rows = [quality(F, T, corners, BOARD, intr, m, args.folds) for m in HAND_EYE_METHODS]
    oc_T = []
    for c in oc:
        _, rv, tv = cv2.solvePnP(BOARD.points, c, oc_K, oc_dist)
        M = np.eye(4)
        M[:3, :3], M[:3, 3] = cv2.Rodrigues(rv)[0], tv.ravel()
        oc_T.append(M)
    camera = CameraIntrinsics(K=oc_K, distortion=oc_dist.ravel(), image_size=(1920, 1200))
    oc_corners = [c.reshape(-1, 2) for c in oc]
    plain = quality(F, np.array(oc_T), oc_corners, BOARD, camera, "park", args.folds)
    plain["method"] = "plain OpenCV (park)"
    rows.append(plain)
    head = (
        f"{'method':22s} {'AX=XB deg':>9s} {'mm':>6s} {'spread deg':>10s} {'mm':>6s} "
        f"{'reproj px':>9s} {'CV px':>7s}  outliers"
    )
    print(head)
    for r in rows:
        print(
            f"{r['method']:22s} {r['ax_xb_deg_median']:9.4f} {r['ax_xb_mm_median']:6.3f} "
            f"{r['board_spread_deg_max']:10.4f} {r['board_spread_mm_max']:6.3f} "
            f"{r['reprojection_px_median']:9.3f} {r['cross_validated_px_median']:7.3f}  "
            f"{r['outlier_images']}"
        )
    sigmas = reprojection_by_sigma(F, T, corners, intr, args.folds)
    bad = F.copy()
    bad[BAD_POSE, :3, 3] += [BAD_MM, 0.0, 0.0]
    flagged = quality(bad, T, corners, BOARD, intr, "liang-mao", args.folds)["outlier_images"]
    print(f"one pose ({BAD_POSE}) {BAD_MM} mm off: outlier poses flagged {flagged}")
    save_results(
        "kuka",
        {
            "reprojection_by_robot_sigma": sigmas,
            "bad_pose": {"index": BAD_POSE, "offset_mm": BAD_MM, "flagged": flagged},
            "folds": args.folds,
            "intrinsics_rms_px": intr.rms_px,
            "opencv_intrinsics_rms_px": oc_rms,
            "detect_s": ours_s,
            "opencv_detect_s": oc_s,
            "methods": rows,
        },
    )


if __name__ == "__main__":
    main()
