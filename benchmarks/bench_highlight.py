"""Benchmark: a highlight pass after a few-capture plan, on glossy materials.

Run:  .venv/bin/python benchmarks/bench_highlight.py [--captures 40] [--minutes 0 0.25 0.5 1]

``robogonio plan --captures N --highlight-minutes M``: N captures chosen for the whole
cube, then captures where the prior's reconstruction of the highlight (cells within 10 deg
of the mirror direction, ``theta_h < 10``) is least certain, within M minutes of modeled
robot time. At sample level (``robogonio.workflows.score.plan_samples``, 1 % noise) on glossy RGL
fits outside the prior's training set, prints the PCA fill's log-RMSE of the highlight and
of the whole cube per budget, and the highlight's improvement per minute against M = 0.
Writes benchmarks/results/highlight.json.
"""

from __future__ import annotations

import argparse

import numpy as np

from _results import save_results
from robogonio.brdf.blend import fill_pca
from robogonio.config import default_config
from robogonio.io.materials import load_material
from robogonio.io.prior import load_or_build_prior
from robogonio.plan.captures import HIGHLIGHT_DEG, plan_captures
from robogonio.workflows.score import cube_errors, plan_samples, true_cube

GLOSSY = [
    "rgl/satin_gold_rgb",
    "rgl/satin_blue_rgb",
    "rgl/ilm_l3_37_metallic_rgb",
    "rgl/vch_silk_blue_rgb",
    "rgl/cc_amber_citrine_rgb",
    "rgl/irid_flake_paint1_rgb",
]


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--captures", type=int, default=40)
    ap.add_argument("--minutes", type=float, nargs="+", default=[0.0, 0.25, 0.5, 1.0])
    args = ap.parse_args()
    cfg, prior = default_config(), load_or_build_prior()
    plans, plain = {}, {}
    for m in args.minutes:
        plan, _ = plan_captures(cfg, args.captures, prior, m)
        plans[m] = plan
        n = int(plan.keep.sum())
        plain[m], _ = plan_captures(cfg, n, prior)  # as many captures, for the whole cube
        print(
            f"M = {m:4.2f} min: {n} captures at {len(plan.stops)} stops, material scan "
            f"{plan.durations['per-stop']['total_s'] / 60:.2f} min modeled (the same count "
            f"for the whole cube: {plain[m].durations['per-stop']['total_s'] / 60:.2f} min)"
        )
    head = "".join(f"  M={m:<4g} hl / all" for m in args.minutes)
    print(f"\n{'material':30s}{head}")
    rows = []
    for name in GLOSSY:
        f = load_material(name)
        truth = true_cube(f)
        row = {"material": name, "highlight": {}, "cube": {}, "same_count_highlight": {}}
        for m, plan in plans.items():
            cube = fill_pca(prior, plan_samples(plan, f))
            row["highlight"][str(m)] = float(
                np.mean(cube_errors(cube, truth, HIGHLIGHT_DEG)["log_rmse"])
            )
            row["cube"][str(m)] = float(np.mean(cube_errors(cube, truth)["log_rmse"]))
            same = fill_pca(prior, plan_samples(plain[m], f))
            row["same_count_highlight"][str(m)] = float(
                np.mean(cube_errors(same, truth, HIGHLIGHT_DEG)["log_rmse"])
            )
        rows.append(row)
        cells = "".join(
            f"  {row['highlight'][str(m)]:6.3f} {row['cube'][str(m)]:6.3f}" for m in args.minutes
        )
        print(f"{name:30s}{cells}", flush=True)
    base = str(args.minutes[0])
    gains = {}
    for m, plan in plans.items():
        if m == args.minutes[0]:
            continue
        extra = (
            plan.durations["per-stop"]["total_s"]
            - plans[args.minutes[0]].durations["per-stop"]["total_s"]
        ) / 60
        rel = [1 - r["highlight"][str(m)] / r["highlight"][base] for r in rows]
        same = [1 - r["same_count_highlight"][str(m)] / r["highlight"][base] for r in rows]
        gains[str(m)] = {
            "extra_minutes": extra,
            "highlight_gain_median": float(np.median(rel)),
            "same_count_whole_cube_gain_median": float(np.median(same)),
        }
        print(
            f"M = {m:g}: +{extra:.2f} min, highlight log-RMSE lower by {np.median(rel):.1%} "
            f"(median over materials; {np.median(rel) / max(extra, 1e-9):.1%} per minute); "
            f"as many captures chosen for the whole cube: {np.median(same):.1%}"
        )
    save_results(
        "highlight",
        {
            "captures": args.captures,
            "minutes": args.minutes,
            "modeled_minutes": {
                str(m): p.durations["per-stop"]["total_s"] / 60 for m, p in plans.items()
            },
            "gains": gains,
            "materials": rows,
        },
    )


if __name__ == "__main__":
    main()
