"""Benchmark: what the ABB driver adds to each move, over HTTP, against a replayed controller.

Run:  .venv/bin/python benchmarks/bench_rws.py [--moves 40] [--latency-ms 0 10 30]

Each online move is: the motion-program library's start sequence ($RAMDISK, execution
state, controller state, event log, reset of the program pointer, upload, task list,
start), the polls while the robot moves, and two reads to verify the joints and the flange
pose. The check of the next move and the acquisition's per-capture reads use the verified
values (the robot stands still at a fine point until the next program); only the first
move of a session reads where the robot stands. The replayed
controller answers each request after ``latency`` (a real IRC5 takes some milliseconds per
RWS request; measure yours with this script's numbers in mind). The robot's own motion is
one poll here, so the figures are the driver's fixed cost per stop; the last column puts it
beside the modelled robot time of the default 7.5 deg plan (per-stop order).
Writes benchmarks/results/rws.json.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parents[1] / "tests" / "rig"))

from rws_replay import Exchange, ReplayController, execution, motion_start, reads

from _results import save_results
from robogonio.config import default_config
from robogonio.plan import make_plan
from robogonio.rig.abb_robot import ABBRobot, open_rws


def script_for(kin, joints) -> list[Exchange]:
    out = [reads(np.degrees(joints[0]), kin.forward(joints[0]))[0]]  # the first move's check
    for b in joints[1:]:
        out += [
            *motion_start(),
            Exchange("GET", "/rw/rapid/execution", body=execution("running")),
            Exchange("GET", "/rw/rapid/execution", body=execution("stopped")),
            *reads(np.degrees(b), kin.forward(b)),
        ]
    return out


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--moves", type=int, default=40)
    ap.add_argument("--latency-ms", type=float, nargs="+", default=[0.0, 10.0, 30.0])
    args = ap.parse_args()
    plan = make_plan(default_config())
    visits = plan.schedules["per-stop"].robot_visits()
    joints = plan.ik.joints[visits[: args.moves + 1]]
    stops = plan.schedules["per-stop"].stop
    per_stop = [int(np.sum(stops == v)) for v in visits[: args.moves + 1]]
    robot_s = plan.durations["per-stop"]["total_s"]
    rows = []
    print(
        f"{'latency ms':>10} {'requests/move':>14} {'s/move':>8} "
        f"{'plan moves':>10} {'overhead min':>12} {'of robot time':>14}"
    )
    for lat in args.latency_ms:
        with ReplayController(script_for(plan.kinematics, joints), latency_s=lat / 1000) as ctl:
            rws = open_rws(ctl.url, credentials=(ctl.user, ctl.password))
            robot = ABBRobot(plan.config, allowed=plan.ik.joints, rws=rws, poll_s=0.0)
            t0 = time.perf_counter()
            for q, k in zip(joints[1:], per_stop[1:], strict=True):
                robot.move_to_joints(q)
                for _ in range(k):  # what the acquisition reads per capture
                    robot.flange_pose(), robot.joints()
            dt = (time.perf_counter() - t0) / (len(joints) - 1)
            ctl.check()
            n_req = (len(ctl.requests) - 1) / (len(joints) - 1)
        total = dt * len(visits)
        rows.append(
            {
                "latency_ms": lat,
                "requests_per_move": n_req,
                "s_per_move": dt,
                "moves": len(visits),
                "overhead_s": total,
                "fraction_of_robot_time": total / robot_s,
            }
        )
        print(
            f"{lat:10.0f} {n_req:14.1f} {dt:8.3f} {len(visits):10d} {total / 60:12.2f} "
            f"{100 * total / robot_s:13.1f}%"
        )
    print(
        f"modelled robot time of the plan: {robot_s / 60:.1f} min; the acquisition's reads "
        f"({len(stops)} captures, {np.mean(per_stop):.1f} per stop) are in the figures"
    )
    save_results("rws", {"plan_robot_time_s": robot_s, "rows": rows})


if __name__ == "__main__":
    main()
