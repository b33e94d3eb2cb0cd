"""Benchmark: hand-eye accuracy of every method over seeded trials.

Run:  .venv/bin/python benchmarks/bench_calib.py [--trials 50] [--poses 20] [--corner-px 0.2]
                                                 [--systematic] [--robot-sigma MM]

Each trial draws a true camera-to-flange (2 mm, 0.3 deg from nominal) and the
calibration poses (``calibration_stops``, planned with full checks). The board
(13 x 10 corners, 11 mm) lies at the sample centre. Robot poses carry the
IRB 1600's repeatability (3 sigma = 50 um) and, with ``--systematic``, the
twin's kinematic errors (link lengths 0.4 mm, offsets 0.02 deg sigma: the
controller reports its nominal model). Corners carry Gaussian noise of
``--corner-px`` on the full 3376 x 2704 sensor with the nominal intrinsics
known. Board poses come from PnP. Reported: median and 90th percentile
rotation (deg) and translation (mm) error against the truth per method, and
the joint reprojection refinement's error as a fraction of the best
pose-based method's. Writes benchmarks/results/calib.json.
"""

from __future__ import annotations

import argparse

import cv2
import numpy as np
from scipy.spatial.transform import Rotation

from _results import save_results
from robogonio.calib.handeye import (
    ReprojectionWeights,
    hand_eye,
    pose_methods,
    refine_reprojection,
)
from robogonio.calib.intrinsics import Board
from robogonio.config import default_config
from robogonio.frames import invert_transform, rotation_angle_between, transform_from_rotation
from robogonio.plan import make_plan
from robogonio.plan.calibration import calibration_stops
from robogonio.rig.sim.twin import Faults, SimRobot, TwinParams

METHODS = pose_methods()


def trial(cfg, seed, n_poses, corner_px, systematic, robot_sigma):
    rng = np.random.default_rng([seed, 99])
    plan = make_plan(cfg, stops=calibration_stops(cfg, n_poses, seed=seed))
    still = {"link_sigma_mm": 0.0, "offset_sigma_deg": 0.0}
    params = TwinParams() if systematic else TwinParams().varied(robot=still)
    robot = SimRobot(cfg, params, np.random.default_rng([seed, 1]), Faults(), seed)
    X = cfg.camera.cam2flange @ transform_from_rotation(
        Rotation.from_rotvec(np.radians(rng.normal(0, 0.3, 3))), rng.normal(0, 2.0, 3)
    )
    W = np.eye(4)
    W[:3, 3] = cfg.hemisphere.centre
    K, dist = cfg.camera.K, np.zeros(5)
    board = Board()
    F_rep, corners, T = [], [], []
    for q in plan.ik.joints:
        robot.move_to_joints(q)
        f_true, f_rep = robot.true_flange_pose(), robot.flange_pose()
        t2c = invert_transform(f_true @ X) @ W
        rvec = Rotation.from_matrix(t2c[:3, :3]).as_rotvec()
        uv, _ = cv2.projectPoints(board.points, rvec, t2c[:3, 3], K, dist)
        c = uv.reshape(-1, 2) + rng.normal(0, corner_px, (len(board.points), 2))
        ok, rv, tv = cv2.solvePnP(board.points, c.reshape(-1, 1, 2), K, dist)
        if not ok:
            raise RuntimeError(f"PnP failed in trial {seed}")
        T.append(transform_from_rotation(Rotation.from_rotvec(rv.ravel()), tv.ravel()))
        F_rep.append(f_rep)
        corners.append(c)
    F_rep, T = np.array(F_rep), np.array(T)
    errs = {}
    for m in METHODS:
        Xm = hand_eye(F_rep, T, m).cam2flange
        errs[m] = (
            float(np.degrees(rotation_angle_between(Xm, X))),
            float(np.linalg.norm(Xm[:3, 3] - X[:3, 3])),
        )
    X0 = hand_eye(F_rep, T, "liang-mao").cam2flange
    board_in_base = F_rep @ X0 @ T
    W0 = board_in_base[0].copy()
    W0[:3, 3] = board_in_base[:, :3, 3].mean(axis=0)
    Xr = refine_reprojection(
        F_rep, corners, board.points, K, dist, X0, W0, ReprojectionWeights(robot_sigma)
    ).cam2flange
    errs["reprojection"] = (
        float(np.degrees(rotation_angle_between(Xr, X))),
        float(np.linalg.norm(Xr[:3, 3] - X[:3, 3])),
    )
    return errs


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--trials", type=int, default=50)
    ap.add_argument("--poses", type=int, default=20)
    ap.add_argument("--corner-px", type=float, default=0.2)
    ap.add_argument(
        "--systematic", action="store_true", help="include the robot's systematic kinematic errors"
    )
    ap.add_argument(
        "--robot-sigma",
        type=float,
        default=None,
        help="robot pose sigma given to the reprojection refinement, mm (default: 0.017, the "
        "repeatability; 0.5 with --systematic)",
    )
    args = ap.parse_args()
    if args.robot_sigma is None:
        args.robot_sigma = 0.5 if args.systematic else 0.05 / 3
    cfg = default_config()
    all_errs = [
        trial(cfg, s, args.poses, args.corner_px, args.systematic, args.robot_sigma)
        for s in range(args.trials)
    ]
    names = [*METHODS, "reprojection"]
    table = {}
    print(
        f"hand-eye over {args.trials} trials, {args.poses} poses, corner noise "
        f"{args.corner_px} px, repeatability 50 um (3 sigma)"
        + (", systematic kinematic errors" if args.systematic else "")
        + f"; refinement told robot sigma {args.robot_sigma:.3g} mm"
    )
    print(f"{'method':14s} {'rot med':>8s} {'rot p90':>8s} {'mm med':>8s} {'mm p90':>8s}")
    for m in names:
        r = np.array([e[m][0] for e in all_errs])
        t = np.array([e[m][1] for e in all_errs])
        table[m] = {
            "rot_median_deg": round(float(np.median(r)), 4),
            "rot_p90_deg": round(float(np.percentile(r, 90)), 4),
            "trans_median_mm": round(float(np.median(t)), 3),
            "trans_p90_mm": round(float(np.percentile(t, 90)), 3),
        }
        print(
            f"{m:14s} {table[m]['rot_median_deg']:8.4f} {table[m]['rot_p90_deg']:8.4f} "
            f"{table[m]['trans_median_mm']:8.3f} {table[m]['trans_p90_mm']:8.3f}"
        )
    best_t = min(table[m]["trans_median_mm"] for m in METHODS)
    best_r = min(table[m]["rot_median_deg"] for m in METHODS)
    ratio = (
        table["reprojection"]["rot_median_deg"] / best_r,
        table["reprojection"]["trans_median_mm"] / best_t,
    )
    print(
        f"reprojection / best pose-based: rotation {ratio[0]:.2f}x, translation "
        f"{ratio[1]:.2f}x (goal 0.7x)"
    )
    save_results(
        f"calib_{args.corner_px:g}px" + ("_systematic" if args.systematic else ""),
        {"args": vars(args), "table": table, "ratio_to_best": ratio},
    )


if __name__ == "__main__":
    main()
