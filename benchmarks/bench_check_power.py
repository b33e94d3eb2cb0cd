"""Benchmark: how often the truth-free check flags a statement that is too small.

Run:  .venv/bin/python benchmarks/bench_check_power.py --work DIR [--twins 20]
          [--first-twin 0] [--materials rgl/paper_white_rgb,...] [--understate 1,1.25,1.5,2]
          [--out check_power]

``DIR`` is a calibrated sweep point's folder of ``benchmarks/bench_mismatch.py --calibrated
--work DIR`` (its twins' sessions and calibrations, seeds 100 + k). Each twin's materials are
reduced against its Spectralon with its own calibration, as the sweep reduces them. The
check (``robogonio.brdf.consistency``) then sees the stated unshared terms (the random terms,
each stop's camera pose, each bulb's position) divided by each factor of ``--understate``:
a statement that many times smaller than the one the budget made, set against the twin's
own scatter. The factor 1 is the sweep's own check. Printed per factor: the share of scans
flagged, the share of twins with any scan flagged, and the median robust ratio. Writes
benchmarks/results/<out>.json.

This measures what the check can see: the terms it compares. A world whose certificate,
stray light or non-linearity is larger than stated leaves its pairs' differences as they
are, and no check of this kind flags it (``docs/uncertainty.md``).
"""

from __future__ import annotations

import argparse
import dataclasses
from pathlib import Path

import numpy as np

from _results import save_results
from bench_mismatch import MATERIALS, kept_arguments, kept_calibration
from robogonio.brdf.budget import RANDOM
from robogonio.brdf.consistency import consistency
from robogonio.workflows.reduce import reduce_sessions

#: The terms the check compares between two samples (``consistency``'s unshared part).
UNSHARED = (*RANDOM, "camera_pose", "bulb_direction")


def understated(samples, factor: float):
    """``samples`` whose budget states the unshared terms ``factor`` times smaller."""
    b = samples.budget
    terms = {t: (v / factor if t in UNSHARED else v) for t, v in b.terms.items()}
    loads = {t: (v / factor if t in UNSHARED else v) for t, v in b.loadings.items()}
    return dataclasses.replace(samples, budget=dataclasses.replace(b, terms=terms, loadings=loads))


def twin_checks(d: Path, seed: int, materials, factors) -> dict:
    """Per factor, the check of each material of the twin ``seed`` in ``d``."""
    cal = kept_calibration(d, seed)
    out = {f: {"flagged": [], "ratio": []} for f in factors}
    for name in materials:
        root = d / f"{name.replace('/', '_')}_{seed}"
        s, _ = reduce_sessions(root, d / f"s{seed}", cal, corrected_reference=True)
        for f in factors:
            c = consistency(understated(s, f))
            out[f]["flagged"].append(bool(c["flagged"]))
            out[f]["ratio"].append(float(c["all"].get("robust_ratio", np.nan)))
    return out


def main() -> None:
    ap = argparse.ArgumentParser()
    kept_arguments(ap, 20, MATERIALS)
    ap.add_argument("--understate", default="1,1.25,1.5,2")
    ap.add_argument("--out", default="check_power")
    args = ap.parse_args()
    materials = args.materials.split(",")
    factors = [float(v) for v in args.understate.split(",")]
    seeds = [100 + k for k in range(args.first_twin, args.first_twin + args.twins)]
    runs = [twin_checks(args.work, seed, materials, factors) for seed in seeds]
    res = {"work": str(args.work), "seeds": seeds, "materials": materials, "factors": {}}
    print(f"{'understated':>11s} {'scans flagged':>14s} {'twins with a flag':>18s} "
          f"{'median ratio':>13s}")  # fmt: skip
    for f in factors:
        flags = np.array([r[f]["flagged"] for r in runs])  # (twins, materials)
        ratio = np.array([r[f]["ratio"] for r in runs])
        row = {
            "flag_rate_per_scan": round(float(flags.mean()), 4),
            "flag_rate_per_twin_any": round(float(flags.any(axis=1).mean()), 4),
            "ratio_median": round(float(np.nanmedian(ratio)), 3),
            "ratio_p10_p90": [round(float(v), 3) for v in np.nanpercentile(ratio, [10, 90])],
            "ratio_per_scan": np.round(ratio, 3).tolist(),
        }
        res["factors"][f"{f:g}"] = row
        scans, twins = 100 * row["flag_rate_per_scan"], 100 * row["flag_rate_per_twin_any"]
        print(f"{f:11.2f} {scans:13.1f}% {twins:17.1f}% {row['ratio_median']:13.2f}")
    save_results(args.out, res)


if __name__ == "__main__":
    main()
