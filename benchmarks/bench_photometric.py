"""Benchmark: photometric refinement of the optical axis over seeded twin trials.

Run:  .venv/bin/python benchmarks/bench_photometric.py [--trials 50] [--scale 0.1]
                                                       [--evaluations 24] [--ideal-robot]
                                                       [--starts 0.01/0.02,0.1/0.2,1/2]

Each trial builds a checkerboard twin (seeded: true mounting 2 mm / 0.3 deg
sigma from nominal, true intrinsics with distortion, the robot's kinematic
errors and repeatability unless ``--ideal-robot``), starts from the nominal
camera-to-flange (a harder start than a hand-eye result) with the true
intrinsics, and runs ``refine_optical_axis`` on the two default roll views
(400 and 650 mm at 60 deg elevation). Reported: optical-axis angle (deg) and
lateral offset (mm) against the truth before, after the shift stage and after
the energy stage (BFGS), the energy E before and after, and rig evaluations.
``--starts``: each trial starts that far from the true axis instead (tilt deg / offset mm),
and per start the share of trials no worse than the start beyond twice the stated std, the
share better on both, and the share within twice the stated std of the truth.
Writes benchmarks/results/photometric*.json.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from _results import save_results
from robogonio.acquire.roll import RollRig
from robogonio.calib.intrinsics import CameraIntrinsics
from robogonio.calib.photometric import AxisStages, axis_delta, axis_error, refine_optical_axis
from robogonio.config import default_config
from robogonio.frames import invert_transform
from robogonio.plan.arms import kinematics_for
from robogonio.plan.calibration import roll_views
from robogonio.plan.motion import checked_joints
from robogonio.rig.sim.twin import TwinParams, make_twin


def started_off(X, deg: float, mm: float, rng):
    """``X`` with its optical axis tilted by ``deg`` about a random axis across it and moved
    ``mm`` across it (the four parameters the refinement sees).
    """
    from scipy.spatial.transform import Rotation

    from robogonio.frames import transform_from_rotation

    a = rng.uniform(0, 2 * np.pi, 2)
    tilt = Rotation.from_rotvec(np.radians(deg) * np.array([np.cos(a[0]), np.sin(a[0]), 0.0]))
    return X @ transform_from_rotation(tilt, mm * np.array([np.cos(a[1]), np.sin(a[1]), 0.0]))


def trial(cfg, seed, scale, evaluations, ideal, start=None):
    still = {"link_sigma_mm": 0.0, "offset_sigma_deg": 0.0, "repeat_sigma_mm": 0.0}
    params = TwinParams(scale=scale).varied(**({"robot": still} if ideal else {}))
    tw = make_twin(cfg, "checkerboard", seed=seed, params=params)
    C = roll_views(cfg)
    kin = kinematics_for(cfg.robot)
    X0 = cfg.camera.cam2flange
    if start is not None:  # a start this far from the truth, not the nominal mounting
        X0 = started_off(tw.true_cam2flange, *start, np.random.default_rng([seed, 9]))
    q0 = checked_joints(
        kin, cfg, tw.sample2base @ C[0] @ invert_transform(X0), np.radians([0, 10, 10, 0, 60, 0])
    )
    tw.robot.move_to_joints(q0)
    h, w = tw.image_shape
    intr = CameraIntrinsics(K=tw.true_K, distortion=tw.true_distortion, image_size=(w, h))
    rig = RollRig((tw.robot, tw.camera, tw.lights), cfg, intr, tw.sample2base @ C, 12, 0.08)
    r = refine_optical_axis(
        rig,
        X0,
        tw.true_K,
        [invert_transform(c) for c in C],
        min(h, w) // 4,
        stages=AxisStages(max_evaluations=evaluations),
        robot_error=(cfg.uncertainty.robot_relative_deg, cfg.uncertainty.robot_relative_mm),
    )
    first_energy = next(hh for hh in r.history if hh["stage"] == "energy")
    X_shift = X0 @ axis_delta(first_energy["params"])
    return {
        "before": axis_error(X0, tw.true_cam2flange),
        "shift": axis_error(X_shift, tw.true_cam2flange),
        "after": axis_error(r.cam2flange, tw.true_cam2flange),
        "E_before": r.energy_before,
        "E_shift": first_energy["energy"],
        "E_after": r.energy_after,
        "evaluations": r.evaluations,
        "std_tilt_deg": float(r.tilt_std_deg[0]),
        "std_axis_deg": float(np.hypot(*r.tilt_std_deg)),
        "std_offset_mm": float(np.hypot(*r.offset_std_mm)),
        "chosen": r.chosen,
    }


def start_sweep(cfg, args) -> dict:
    """``--starts``: per start error, how often the result is no worse than the start beyond
    twice its stated std, how often better, and how often within twice its std of the truth.
    """
    out = {}
    print(f"{'start deg / mm':>15s} {'not worse':>10s} {'better':>7s} {'within 2 std':>13s} "
          f"{'after deg / mm (median)':>24s}  chosen")  # fmt: skip
    for item in args.starts.split(","):
        deg, mm = (float(v) for v in item.split("/"))
        rows = [trial(cfg, s, args.scale, args.evaluations, args.ideal_robot, (deg, mm))
                for s in range(args.trials)]  # fmt: skip
        a0, o0 = np.array([r["before"] for r in rows]).T
        a1, o1 = np.array([r["after"] for r in rows]).T
        sa, so = (
            np.array([r["std_axis_deg"] for r in rows]),
            np.array([r["std_offset_mm"] for r in rows]),
        )
        res = {
            "not_worse": float(np.mean((a1 <= a0 + 2 * sa) & (o1 <= o0 + 2 * so))),
            "better": float(np.mean((a1 < a0) & (o1 < o0))),
            "within_2std": float(np.mean((a1 <= 2 * sa) & (o1 <= 2 * so))),
            "after_median": [float(np.median(a1)), float(np.median(o1))],
            "std_median": [float(np.median(sa)), float(np.median(so))],
            "chosen": [r["chosen"] for r in rows],
        }
        out[item] = res
        ch = {c: res["chosen"].count(c) for c in ("start", "shift", "energy")}
        print(f"{item:>15s} {100 * res['not_worse']:9.0f}% {100 * res['better']:6.0f}% "
              f"{100 * res['within_2std']:12.0f}% {res['after_median'][0]:12.4f} / "
              f"{res['after_median'][1]:.3f}  {ch}", flush=True)  # fmt: skip
    return out


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--trials", type=int, default=50)
    ap.add_argument("--scale", type=float, default=0.1)
    ap.add_argument("--evaluations", type=int, default=24)
    ap.add_argument("--ideal-robot", action="store_true")
    ap.add_argument("--starts", help="start errors DEG/MM,...: a sweep instead of the table")
    args = ap.parse_args()
    cfg = default_config()
    if args.starts:
        save_results("photometric_starts", {"args": vars(args), "starts": start_sweep(cfg, args)})
        return
    t0 = time.perf_counter()
    rows = []
    for s in range(args.trials):
        rows.append(trial(cfg, s, args.scale, args.evaluations, args.ideal_robot))
        print(
            f"  trial {s}: {rows[-1]['after'][0]:.4f} deg {rows[-1]['after'][1]:.3f} mm", flush=True
        )
    dt = time.perf_counter() - t0
    robot = "ideal robot" if args.ideal_robot else "robot with kinematic errors and repeatability"
    print(f"photometric axis refinement, {args.trials} trials, scale {args.scale}, {robot}")
    print(
        f"{'stage':8s} {'deg med':>8s} {'deg p90':>8s} {'mm med':>8s} {'mm p90':>8s} {'E med':>8s}"
    )
    table = {}
    for stage, ekey in (("before", "E_before"), ("shift", "E_shift"), ("after", "E_after")):
        a = np.array([r[stage][0] for r in rows])
        o = np.array([r[stage][1] for r in rows])
        e = np.array([r[ekey] for r in rows])
        table[stage] = {
            "axis_median_deg": round(float(np.median(a)), 4),
            "axis_p90_deg": round(float(np.percentile(a, 90)), 4),
            "offset_median_mm": round(float(np.median(o)), 3),
            "offset_p90_mm": round(float(np.percentile(o, 90)), 3),
            "E_median_dn": round(float(np.median(e)), 1),
        }
        t = table[stage]
        print(
            f"{stage:8s} {t['axis_median_deg']:8.4f} {t['axis_p90_deg']:8.4f} "
            f"{t['offset_median_mm']:8.3f} {t['offset_p90_mm']:8.3f} {t['E_median_dn']:8.1f}"
        )
    ev = np.median([r["evaluations"] for r in rows])
    std = np.median([r["std_tilt_deg"] for r in rows])
    print(
        f"median rig evaluations {ev:.0f} (4 captures each); median reported tilt std "
        f"{std:.4f} deg; {dt / args.trials:.1f} s per trial"
    )
    save_results(
        "photometric" + ("_ideal" if args.ideal_robot else ""),
        {"args": vars(args), "table": table, "trials": rows},
    )


if __name__ == "__main__":
    main()
