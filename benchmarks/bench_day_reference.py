"""Benchmark: a few-capture material scan against the day's reference of another plan.

Run:  .venv/bin/python benchmarks/bench_day_reference.py [--captures 40] [--day-step-deg 7.5]

On the twin (scale 0.125): a few-capture plan's material scan and its own Spectralon scan,
and the day's Spectralon scan of the dense grid. Reduces the material against each
(``reduce --reference`` and ``reduce --reference-of-day``, with the PTFE model and with
1/pi; nominal geometry), and prints how far the day's reference puts the samples from the
plan's own (median and 90th percentile of the relative difference per channel), both
against the truth at the nominal directions, and the interpolation's leave-one-out error.
Writes benchmarks/results/day_reference.json.
"""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

import numpy as np

from _results import save_results
from robogonio.acquire import AcquireOptions, acquire_twin
from robogonio.config import default_config
from robogonio.io.materials import load_material
from robogonio.io.prior import load_or_build_prior
from robogonio.plan import make_plan
from robogonio.plan.captures import plan_captures
from robogonio.rig.sim.twin import TwinParams
from robogonio.workflows.reduce import DayReference, reduce_sessions


def errors(samples, truth) -> dict:
    ok = samples.valid
    with np.errstate(divide="ignore"):  # a true value of 0 (a channel of a dark fit)
        rel = np.abs(samples.values / truth(samples.wi, samples.wo) - 1)
    return {
        "median": [float(np.median(rel[ok[:, c], c])) for c in range(3)],
        "p90": [float(np.percentile(rel[ok[:, c], c], 90)) for c in range(3)],
    }


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--captures", type=int, default=40)
    ap.add_argument("--day-step-deg", type=float, default=7.5)
    ap.add_argument("--material", default="rgl/paper_blue_rgb")
    args = ap.parse_args()
    cfg, prior = default_config(), load_or_build_prior()
    few, _ = plan_captures(cfg, args.captures, prior)
    dense = make_plan(cfg, step_deg=args.day_step_deg)
    params, opts = TwinParams(scale=0.125), AcquireOptions(progress=False)
    truth = load_material(args.material)
    out = {"captures": args.captures, "day_step_deg": args.day_step_deg, "rows": []}
    with tempfile.TemporaryDirectory() as d:
        m, s, day = Path(d) / "m", Path(d) / "s", Path(d) / "day"
        kw = {"seed": 1, "params": params, "options": opts}
        acquire_twin(few, "material", m, material=args.material, **kw)
        acquire_twin(few, "spectralon", s, **kw)
        acquire_twin(dense, "spectralon", day, **kw)
        for corrected in (True, False):
            own, _ = reduce_sessions(m, s, corrected_reference=corrected)
            ref, rep = reduce_sessions(m, DayReference(day), corrected_reference=corrected)
            diff = np.abs(ref.values / own.values - 1)
            row = {
                "reference_model": "PTFE" if corrected else "1/pi",
                "diff_median": np.nanmedian(diff, axis=0).tolist(),
                "diff_p90": np.nanpercentile(diff, 90, axis=0).tolist(),
                "own_plan_vs_truth": errors(own, truth),
                "day_vs_truth": errors(ref, truth),
                "leave_one_out": rep["reference_of_another_plan"],
            }
            out["rows"].append(row)
            print(
                f"{row['reference_model']:5s}: day's reference against the plan's own: median "
                + " / ".join(f"{v:.2%}" for v in row["diff_median"])
                + ", 90 % "
                + " / ".join(f"{v:.2%}" for v in row["diff_p90"])
                + f"; interpolation leave-one-out median "
                f"{row['leave_one_out']['leave_one_out_rel_rms_median']:.2%}"
            )
            for key in ("own_plan_vs_truth", "day_vs_truth"):
                e = row[key]
                print(
                    f"       {key}: median "
                    + " / ".join(f"{v:.2%}" for v in e["median"])
                    + ", 90 % "
                    + " / ".join(f"{v:.2%}" for v in e["p90"])
                )
    save_results("day_reference", out)


if __name__ == "__main__":
    main()
