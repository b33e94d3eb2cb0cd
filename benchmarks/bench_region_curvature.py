"""Benchmark: the region's curvature bias, removed from the value, against the truth.

Run:  .venv/bin/python benchmarks/bench_region_curvature.py --work DIR [--twins 3]
          [--first-twin 0] [--materials rgl/satin_gold_rgb,...] [--above 0.03]
          [--out region_curvature]

``DIR`` is a calibrated sweep point's folder of ``benchmarks/bench_mismatch.py --calibrated
--work DIR`` (its twins' sessions and calibrations, seeds 100 + k). Each material is reduced
against its twin's Spectralon with its own calibration; the reduction divides each value by
its region's curvature bias where the images give it (``Budget.corrections``). For the
samples whose bias exceeds ``--above`` (in ln f), printed per twin and material: how many,
the rms log-error against the truth as reduced and with the bias put back (the value before
the correction), and the median of the corrected error over the bias, which the budget's
``ROI_RESIDUAL`` states. Writes benchmarks/results/<out>.json.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from _results import save_results
from bench_mismatch import kept_arguments, kept_calibration
from robogonio.brdf.budget import ROI_RESIDUAL
from robogonio.io.materials import load_material
from robogonio.workflows.reduce import reduce_sessions

MATERIALS = ["rgl/satin_gold_rgb", "merl/blue-metallic-paint", "rgl/paper_blue_rgb"]


def one(d: Path, seed: int, name: str, above: float) -> dict:
    """The figures of material ``name`` of twin ``seed`` in ``d``."""
    cal = kept_calibration(d, seed)
    s, _ = reduce_sessions(d / f"{name.replace('/', '_')}_{seed}", d / f"s{seed}", cal)
    fix = s.budget.corrections["roi_average"]
    with np.errstate(divide="ignore", invalid="ignore"):
        err = np.log(s.values / load_material(name)(s.wi, s.wo))
    ok = s.valid & np.isfinite(err) & np.isfinite(fix)
    err = err - np.median(err[ok])  # the certificate's common offset aside
    big = ok & (np.abs(fix) > above)
    if not big.any():
        return {"samples": 0}
    rms = lambda e: float(np.sqrt(np.mean(e[big] ** 2)))  # noqa: E731
    return {
        "samples": int(big.sum()),
        "rms_corrected": round(rms(err), 4),
        "rms_uncorrected": round(rms(err + fix), 4),
        "residual_over_bias_median": round(
            float(np.median(np.abs(err[big]) / np.abs(fix[big]))), 3
        ),
    }


def main() -> None:
    ap = argparse.ArgumentParser()
    kept_arguments(ap, 3, MATERIALS)
    ap.add_argument("--above", type=float, default=0.03)
    ap.add_argument("--out", default="region_curvature")
    args = ap.parse_args()
    seeds = [100 + k for k in range(args.first_twin, args.first_twin + args.twins)]
    res = {"work": str(args.work), "above": args.above, "roi_residual": ROI_RESIDUAL, "runs": {}}
    print(f"{'twin':>5s} {'material':26s} {'samples':>8s} {'rms corrected':>14s} "
          f"{'uncorrected':>12s} {'|error| / bias':>15s}")  # fmt: skip
    for seed in seeds:
        for name in args.materials.split(","):
            r = one(args.work, seed, name, args.above)
            res["runs"][f"{seed}/{name}"] = r
            line = f"{seed:5d} {name:26s} {r['samples']:8d}"
            if r["samples"]:
                line += (f" {r['rms_corrected']:14.4f} {r['rms_uncorrected']:12.4f}"
                         f" {r['residual_over_bias_median']:15.2f}")  # fmt: skip
            print(line)
    save_results(args.out, res)


if __name__ == "__main__":
    main()
