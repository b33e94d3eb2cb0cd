"""Benchmark: how coarse the day's Spectralon scan may be for a dense material scan.

Run:  .venv/bin/python benchmarks/bench_reference_design.py [--step-deg 7.5]
      [--day-steps 30,22.5,15] [--material rgl/paper_blue_rgb] [--scale 0.125]

On the twin: a material scan and its own Spectralon scan on the ``--step-deg`` grid (the
dense reference), and a Spectralon scan on each coarser grid of ``--day-steps``. The material
is reduced against the dense reference and against each coarse one as the day's reference
(``reduce --reference-of-day``: per bulb a quadratic over the view plus its residuals
interpolated; the PTFE model; nominal geometry). Prints, per coarse grid, its modeled robot
time and how far its samples lie from the dense reference's (median and 90th percentile of
the relative difference per channel), and the interpolation's leave-one-out error.
Writes benchmarks/results/reference_design.json.
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time
from pathlib import Path

import numpy as np

from _results import save_results
from robogonio.acquire import AcquireOptions, acquire_twin, modeled_robot_time
from robogonio.config import default_config
from robogonio.io.materials import load_material
from robogonio.plan import make_plan
from robogonio.rig.sim.twin import TwinParams
from robogonio.workflows.reduce import DayReference, reduce_sessions


def _pct(v) -> str:
    return " / ".join(f"{x:.2%}" for x in v)


def _against_truth(samples, truth) -> list:
    """Median relative error of the valid samples against the truth, per channel."""
    with np.errstate(divide="ignore", invalid="ignore"):
        rel = np.abs(samples.values / truth(samples.wi, samples.wo) - 1)
    return [float(np.median(rel[samples.valid[:, c], c])) for c in range(rel.shape[1])]


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--step-deg", type=float, default=7.5)
    ap.add_argument("--day-steps", default="30,22.5,15")
    ap.add_argument("--material", default="rgl/paper_blue_rgb")
    ap.add_argument("--scale", type=float, default=0.125)
    ap.add_argument("--seed", type=int, default=1)
    args = ap.parse_args()
    cfg = default_config()
    t0 = time.time()
    dense = make_plan(cfg, step_deg=args.step_deg)
    kw = {
        "seed": args.seed,
        "params": TwinParams(scale=args.scale),
        "options": AcquireOptions(progress=False),
    }
    print(f"load {os.getloadavg()[0]:.2f}; material {args.material}, {args.step_deg:g} deg grid")
    out = {"step_deg": args.step_deg, "material": args.material, "scale": args.scale, "rows": []}
    with tempfile.TemporaryDirectory() as d:
        m, s = Path(d) / "m", Path(d) / "s"
        acquire_twin(dense, "material", m, material=args.material, **kw)
        acquire_twin(dense, "spectralon", s, **kw)
        own, _ = reduce_sessions(m, s)
        truth = load_material(args.material)
        out["dense_vs_truth_median"] = _against_truth(own, truth)
        t_own = modeled_robot_time(dense, "spectralon", s)["total_s"]
        out["dense_reference_min"] = t_own / 60
        print(f"dense reference ({args.step_deg:g} deg): {len(dense.stops)} stops, "
              f"{len(dense.schedule)} captures, {t_own / 60:.1f} min of robot time; samples "
              f"against the truth: median {_pct(out['dense_vs_truth_median'])}")  # fmt: skip
        for step in (float(x) for x in args.day_steps.split(",")):
            plan = make_plan(cfg, step_deg=step)
            day = Path(d) / f"day{step:g}"
            acquire_twin(plan, "spectralon", day, **kw)
            t = modeled_robot_time(plan, "spectralon", day)["total_s"]
            ref, rep = reduce_sessions(m, DayReference(day))
            diff = np.abs(ref.values / own.values - 1)
            loo = rep["reference_of_another_plan"]
            row = {
                "day_step_deg": step,
                "stops": len(plan.stops),
                "captures": len(plan.schedule),
                "robot_min": t / 60,
                "diff_median": np.nanmedian(diff, axis=0).tolist(),
                "diff_p90": np.nanpercentile(diff, 90, axis=0).tolist(),
                "leave_one_out_median": loo["leave_one_out_rel_rms_median"],
                "vs_truth_median": _against_truth(ref, truth),
            }
            out["rows"].append(row)
            print(f"{step:5g} deg: {row['stops']:3d} stops, {row['captures']:4d} captures, "
                  f"{row['robot_min']:4.1f} min; against the dense reference: median "
                  f"{_pct(row['diff_median'])}, 90 % {_pct(row['diff_p90'])}; leave-one-out "
                  f"median {row['leave_one_out_median']:.2%}; against the truth: median "
                  f"{_pct(row['vs_truth_median'])}")  # fmt: skip
    out["wall_s"] = time.time() - t0
    save_results("reference_design", out)


if __name__ == "__main__":
    main()
