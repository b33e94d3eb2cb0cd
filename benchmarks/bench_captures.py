"""Benchmark: few-capture plans against the dense 7.5 deg scan, per material.

Run:  .venv/bin/python benchmarks/bench_captures.py [--captures 10 20 40 80] [--noise 0.01]

For N captures (``robogonio plan --captures N``: chosen for the PCA prior of the 100 MERL
fits, in a short tour) and for the dense 7.5 deg plan, the samples are the true BRDF at
each capture's nominal directions (``robogonio.workflows.score.plan_samples``: the plan's camera
stop and bulb, the sample centre), times ``1 + noise`` drawn per sample and channel
(``--noise``: relative, k = 1; the reduction's own errors on the twin are 0.05 % to 0.2 %
median). The materials are RGL fits
outside the prior's training set, diffuse and glossy. Each fill is scored by the cube
log-RMSE of ``robogonio.workflows.score.cube_errors`` (mean over channels) against the true cube.
The PCA fill is ``robogonio.brdf.blend.fill_pca`` (the prior held to the samples where
they are dense); the dense scan is scored by the better of its 1-NN and PCA fills, and
the prior's reconstruction alone is printed beside them.

What this leaves out: the image chain (exposure, calibration, ROI), which the demo runs
(``robogonio demo --captures N``); the sample-level errors it adds are an order of
magnitude below the fills' errors here.

Prints, per N: the modeled robot time of the material scan (``plan.json``'s per-stop
duration), and per material the PCA fill's log-RMSE and its ratio to the dense scan's.
Writes benchmarks/results/captures.json and captures.png.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

from _results import save_results
from robogonio.brdf.blend import fill_pca
from robogonio.brdf.nearest import fill_nearest
from robogonio.brdf.pca import reconstruct
from robogonio.config import default_config
from robogonio.io.materials import load_material
from robogonio.io.prior import load_or_build_prior
from robogonio.plan import make_plan
from robogonio.plan.captures import plan_captures
from robogonio.workflows.score import cube_errors, plan_samples, true_cube

MATERIALS = [
    "rgl/paper_blue_rgb",
    "rgl/paper_white_rgb",
    "rgl/acrylic_felt_green_rgb",
    "rgl/cardboard_rgb",
    "rgl/cm_white_rgb",
    "rgl/leaf_maple_rgb",
    "rgl/satin_gold_rgb",
    "rgl/satin_blue_rgb",
    "rgl/ilm_l3_37_metallic_rgb",
    "rgl/cc_amber_citrine_rgb",
    "rgl/vch_silk_blue_rgb",
    "rgl/colodur_azure_4e_rgb",
]
#: The goal: 40 captures, material scan under this many modeled minutes, PCA fill within
#: this factor of the dense scan's log-RMSE.
GOAL_CAPTURES, GOAL_MINUTES, GOAL_RATIO = 40, 3.0, 1.5


def score(cube, truth) -> float:
    return float(np.mean(cube_errors(cube, truth)["log_rmse"]))


def plot(rows, minutes, out: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(1, 2, figsize=(11, 4.2))
    ns = sorted(minutes)
    for r in rows:
        ax[0].plot([minutes[n] for n in ns], [r["pca"][str(n)] for n in ns], "o-", lw=1, ms=3)
        ax[1].plot(
            ns,
            [r["pca"][str(n)] / r["dense"] for n in ns],
            "o-",
            lw=1,
            ms=3,
            label=r["material"].split("/")[-1],
        )
    dense_min = rows[0]["dense_minutes"]
    ax[0].set_prop_cycle(None)
    for r in rows:  # each material's dense scan, in its colour
        ax[0].plot([dense_min], [r["dense"]], "x", ms=6)
    ax[0].axvline(dense_min, color="k", ls=":", label=f"dense 7.5 deg (x): {dense_min:.0f} min")
    ax[0].set(
        xscale="log",
        xlabel="modeled robot time of the material scan, min",
        ylabel="cube log-RMSE (PCA fill)",
        title="error against robot time",
    )
    ax[0].legend(fontsize=7)
    ax[1].axhline(GOAL_RATIO, color="k", ls="--", lw=1, label=f"goal {GOAL_RATIO}x")
    ax[1].set(
        xscale="log",
        xlabel="captures",
        ylabel="log-RMSE / dense scan's",
        title="against the dense 7.5 deg scan",
    )
    ax[1].legend(fontsize=6, ncol=2)
    fig.tight_layout()
    fig.savefig(out, dpi=120)
    print(f"written {out}")


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--captures", type=int, nargs="+", default=[10, 20, 40, 80])
    ap.add_argument("--noise", type=float, default=0.01, help="relative sample noise, k = 1")
    args = ap.parse_args()
    cfg = default_config()
    prior = load_or_build_prior()
    dense = make_plan(cfg, step_deg=7.5)
    dense_min = dense.durations["per-stop"]["total_s"] / 60
    plans, minutes, design_s = {}, {}, {}
    for n in args.captures:
        t0 = time.perf_counter()
        plans[n], _ = plan_captures(cfg, n, prior)
        design_s[n] = round(time.perf_counter() - t0, 1)
        minutes[n] = plans[n].durations["per-stop"]["total_s"] / 60
        print(
            f"N = {n:3d}: {len(plans[n].stops):3d} stops, material scan {minutes[n]:.2f} min "
            f"modeled (planned in {design_s[n]} s)"
        )
    print(f"dense 7.5 deg: {int(dense.keep.sum())} captures, {dense_min:.1f} min modeled")
    head = "".join(f" {'N=' + str(n):>7s} {'ratio':>6s}" for n in args.captures)
    print(f"\n{'material':30s} {'dense':>7s}{head}")
    rows = []
    for name in MATERIALS:
        f = load_material(name)
        truth = true_cube(f)
        s = plan_samples(dense, f, args.noise)
        fills = {
            "nearest": score(fill_nearest(s), truth),
            "pca-prior": score(reconstruct(prior, s), truth),
            "pca": score(fill_pca(prior, s), truth),
        }
        dense_err = min(fills["nearest"], fills["pca"])
        row = {"material": name, "dense": dense_err, "dense_minutes": dense_min, "pca": {}}
        row["dense_fills"] = fills
        for n in args.captures:
            row["pca"][str(n)] = score(
                fill_pca(prior, plan_samples(plans[n], f, args.noise, seed=n)), truth
            )
        rows.append(row)
        cells = "".join(
            f" {row['pca'][str(n)]:7.3f} {row['pca'][str(n)] / dense_err:6.2f}"
            for n in args.captures
        )
        print(
            f"{name:30s} {dense_err:7.3f}{cells}   dense: nearest {fills['nearest']:.3f}, "
            f"prior alone {fills['pca-prior']:.3f}, pca {fills['pca']:.3f}",
            flush=True,
        )
    goal = None
    if GOAL_CAPTURES in plans:
        ratios = [r["pca"][str(GOAL_CAPTURES)] / r["dense"] for r in rows]
        goal = {
            "captures": GOAL_CAPTURES,
            "minutes": minutes[GOAL_CAPTURES],
            "minutes_goal": GOAL_MINUTES,
            "ratio_goal": GOAL_RATIO,
            "ratio_median": float(np.median(ratios)),
            "ratio_max": float(np.max(ratios)),
            "materials_within": int(np.sum(np.array(ratios) <= GOAL_RATIO)),
            "materials": len(rows),
        }
        print(
            f"\ngoal: {GOAL_CAPTURES} captures in {minutes[GOAL_CAPTURES]:.2f} min (goal "
            f"< {GOAL_MINUTES}); log-RMSE ratio to the dense scan median "
            f"{goal['ratio_median']:.2f}, max {goal['ratio_max']:.2f}; "
            f"{goal['materials_within']} of {len(rows)} materials within {GOAL_RATIO}x"
        )
    out = Path(__file__).parent / "results"
    plot(rows, minutes, out / "captures.png")
    save_results(
        "captures",
        {
            "noise": args.noise,
            "dense_minutes": dense_min,
            "minutes": {str(n): m for n, m in minutes.items()},
            "design_s": {str(n): v for n, v in design_s.items()},
            "stops": {str(n): len(p.stops) for n, p in plans.items()},
            "goal": goal,
            "materials": rows,
        },
    )


if __name__ == "__main__":
    main()
