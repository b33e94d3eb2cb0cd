"""Benchmark: every arm's inverse kinematics and the full plan, per model.

Run:  .venv/bin/python benchmarks/bench_ik.py [--poses 10000] [--models NAME ...]

Per model of ``robogonio.plan.arms.ARM_MODELS``: random joints within the limits (each
joint within +-180 deg), their flange poses by the arm's forward kinematics, every IK
solution of each pose (``Kinematics.branches``). Printed: the round trip (for each pose,
the smallest joint distance between the joints it came from and one of its solutions,
whole turns aside: the worst and the 99.9th percentile, rad), the largest position error of
any solution's forward kinematics, mm, the solutions per pose, and the time per pose. Then
the default 7.5 deg hemisphere planned with every stop and move checked (the arm's own
centre), its time and worst margins. Writes benchmarks/results/ik.json.
"""

from __future__ import annotations

import argparse
import os
import time

import numpy as np

from _results import save_results
from robogonio.config import default_config
from robogonio.plan.arms import ARM_MODELS, config_for_arm, kinematics_for, robot_config_for
from robogonio.plan.planner import make_plan


def _round_trip(kin, n, rng) -> dict:
    lo, hi = np.maximum(kin.limits[:, 0], -np.pi), np.minimum(kin.limits[:, 1], np.pi)
    q = rng.uniform(lo, hi, (n, 6))
    T = kin.forward(q)
    t0 = time.perf_counter()
    sol = kin.branches(T)
    per_pose_us = (time.perf_counter() - t0) / n * 1e6
    ok = np.isfinite(sol).all(axis=-1)
    d = np.abs(np.angle(np.exp(1j * (np.nan_to_num(sol) - q[:, None])))).max(axis=-1)
    back = np.where(ok, d, np.inf).min(axis=1)
    fk = kin.forward(np.where(ok[..., None], sol, 0.0))[..., :3, 3]
    err = np.linalg.norm(fk - T[:, None, :3, 3], axis=-1)[ok]
    counts = ok.sum(axis=1)
    return {"poses": n, "round_trip_max_rad": float(back.max()),
            "round_trip_p999_rad": float(np.percentile(back, 99.9)),
            "fk_error_max_mm": float(err.max()),
            "solutions": {int(k): int((counts == k).sum()) for k in np.unique(counts)},
            "us_per_pose": round(per_pose_us, 1)}  # fmt: skip


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--poses", type=int, default=10_000)
    ap.add_argument("--models", nargs="+", default=list(ARM_MODELS))
    args = ap.parse_args()
    rng = np.random.default_rng(20261223)
    print(f"load {os.getloadavg()[0]:.2f}; {args.poses} random poses per model")
    res = {}
    for name in args.models:
        cfg = config_for_arm(default_config(), name) if ARM_MODELS[name].centre_mm else None
        kin = kinematics_for(robot_config_for(name))
        r = _round_trip(kin, args.poses, rng)
        line = (f"{name:18s} round trip max {r['round_trip_max_rad']:.1e} rad, FK of every "
                f"solution {r['fk_error_max_mm']:.1e} mm, {r['us_per_pose']:.0f} us a pose, "
                f"solutions per pose {r['solutions']}")  # fmt: skip
        if cfg is not None or name == default_config().robot.model:
            cfg = cfg or default_config()
            t0 = time.perf_counter()
            plan = make_plan(cfg, step_deg=7.5)
            r["plan_7.5_s"] = round(time.perf_counter() - t0, 2)
            r["plan_worst_singularity_deg"] = round(
                float(np.degrees(plan.ik.wrist_margin.min())), 1
            )
            r["plan_worst_joint_deg"] = round(float(np.degrees(plan.ik.limit_margin.min())), 1)
            r["plan_stops"] = len(plan.ik.joints)
            line += (f"; 7.5 deg plan ({r['plan_stops']} stops, every stop and move checked) "
                     f"{r['plan_7.5_s']} s, worst margins {r['plan_worst_singularity_deg']} / "
                     f"{r['plan_worst_joint_deg']} deg")  # fmt: skip
        else:
            line += "; no default hemisphere (reach)"
        print(line, flush=True)
        res[name] = r
    save_results("ik", {"load": os.getloadavg()[0], "models": res})


if __name__ == "__main__":
    main()
