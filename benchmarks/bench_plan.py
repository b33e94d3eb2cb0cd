"""Benchmark: planning the default 7.5 deg grid and a 2.5 deg grid (about 2,400 stops).

Run:  .venv/bin/python benchmarks/bench_plan.py [--repeat N] [--optimise-centre]

Prints wall time of ``make_plan`` (best of N, full checks: IK of every roll and
branch, FK check, collision checks of every stop and move in both orders), the
modeled scan duration of both capture orders and the worst margins, and writes
them to benchmarks/results/plan.json as the baseline to compare against.
"""

from __future__ import annotations

import argparse
import platform
import time

from _results import save_results
from robogonio.config import default_config
from robogonio.plan import make_plan, optimise_centre
from robogonio.render.text import format_duration


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--optimise-centre", action="store_true", help="also time the centre search")
    args = ap.parse_args()
    cfg = default_config()
    rows = []
    for step in (7.5, 2.5):
        times = []
        for _ in range(args.repeat):
            t0 = time.perf_counter()
            plan = make_plan(cfg, step_deg=step)
            times.append(time.perf_counter() - t0)
        s = plan.summary()
        rows.append(
            {
                "step_deg": step,
                "stops": s["stops"],
                "captures": s["captures"],
                "plan_s": round(min(times), 3),
                "per_stop_s": s["duration_s"]["per-stop"],
                "per_light_s": s["duration_s"]["per-light"],
                "worst_wrist_margin_deg": round(s["worst_wrist_margin_deg"], 2),
                "worst_joint_margin_deg": round(s["worst_joint_margin_deg"], 2),
            }
        )
    print(
        f"{'grid':>8} {'stops':>6} {'captures':>9} {'plan (s)':>9} {'per-stop':>12} "
        f"{'per-light':>12} {'|q5| min':>9} {'joint min':>9}"
    )
    for r in rows:
        print(
            f"{r['step_deg']:>6} d {r['stops']:>6} {r['captures']:>9} {r['plan_s']:>9.2f} "
            f"{format_duration(r['per_stop_s']):>12} {format_duration(r['per_light_s']):>12} "
            f"{r['worst_wrist_margin_deg']:>9.1f} {r['worst_joint_margin_deg']:>9.1f}"
        )
    out = {
        "machine": platform.processor() or platform.machine(),
        "python": platform.python_version(),
        "rows": rows,
    }
    if args.optimise_centre:
        t0 = time.perf_counter()
        res = optimise_centre(cfg)
        out["centre_search"] = {**res, "search_s": round(time.perf_counter() - t0, 1)}
        print(
            f"centre search: {res['centre_mm']} mm, worst margin "
            f"{res['worst_margin_deg']:.2f} deg, {res['evaluated']} centres in "
            f"{out['centre_search']['search_s']} s"
        )
    save_results("plan", out)


if __name__ == "__main__":
    main()
