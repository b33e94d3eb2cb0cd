"""Merge the results of ``bench_mismatch.py`` runs over different twins into one sweep.

Run:  .venv/bin/python benchmarks/merge_mismatch.py A.json B.json ... --out NAME

A sweep of 20 calibrated twins takes hours; it can run as several processes over different
twins (``--first-twin K --twins N``), each writing its own result. This joins them point by
point (source and level): the per-twin coverages and the per-scan check ratios are pooled,
the flag counts added. The median |error| / u of the samples is not: a result keeps it for
its own twins only, listed per file. Refused: results of another grid, image scale,
geometry or set of materials, and a twin counted twice in a point. Writes
benchmarks/results/NAME.json.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from _results import save_results

#: What the merged results must share.
SAME = ("step_deg", "scale", "geometry", "calib_scale", "materials")


def _twins(res: dict) -> range:
    first = int(res.get("first_twin", 0))
    return range(100 + first, 100 + first + int(res["twins"]))


def merge(results: list[dict]) -> dict:
    """One sweep from ``results`` (each a ``bench_mismatch`` result)."""
    if not results:
        raise ValueError("no result to merge")
    for r in results[1:]:
        for k in SAME:
            if r.get(k) != results[0].get(k):
                raise ValueError(f"the results differ in {k}: {r.get(k)} vs {results[0].get(k)}")
    out = {k: results[0].get(k) for k in SAME}
    out["points"] = []
    keys = sorted({(p["source"], p["level"]) for r in results for p in r["points"]})
    for source, level in keys:
        cov, ratios, flagged, twins_flagged, medz, seeds, per_twin = [], [], 0.0, 0.0, [], [], []
        for r in results:
            p = next((q for q in r["points"] if (q["source"], q["level"]) == (source, level)), None)
            if p is None:
                continue
            n = len(p["coverage_per_twin"])
            seeds += list(_twins(r))
            cov += p["coverage_per_twin"]
            ratios += [v for twin in p["check_ratio_per_scan"] for v in twin]
            flagged += p["flag_rate_per_scan"] * n * len(out["materials"])
            twins_flagged += p["flag_rate_per_twin_any"] * n
            medz.append(p["median_abs_z"])
            per_twin += p.get("per_twin", [None] * n)
        if len(seeds) != len(set(seeds)):
            raise ValueError(f"{source} at {level:g}: a twin is in two results ({sorted(seeds)})")
        c = np.array(cov)
        out["points"].append({
            "source": source, "level": level, "twins": len(c), "seeds": sorted(seeds),
            "coverage_per_twin": [round(float(v), 4) for v in c],
            "coverage_median": round(float(np.median(c)), 4),
            "coverage_p10_p90": [round(float(v), 4) for v in np.percentile(c, [10, 90])],
            "coverage_mean_over_twins": round(float(c.mean()), 4),
            "scans": len(ratios), "scans_flagged": round(flagged),
            "twins_with_a_flagged_scan": round(twins_flagged),
            "check_ratio_median": round(float(np.nanmedian(ratios)), 3),
            "median_abs_z_per_result": medz,
        })  # fmt: skip
        if all(t is not None for t in per_twin):  # every result kept its twins' own figures
            out["points"][-1]["per_twin"] = per_twin
            out["points"][-1]["coverage_per_material_median"] = {
                m: float(np.median([t["coverage_per_material"][m] for t in per_twin]))
                for m in out["materials"]
            }
    return out


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("results", nargs="+", type=Path)
    ap.add_argument("--out", required=True)
    args = ap.parse_args()
    res = merge([json.loads(p.read_text()) for p in args.results])
    print(f"{'source':10s} {'level':>5s} {'twins':>5s} "
          f"{'per-twin coverage: median [p10, p90]':>38s} {'mean':>6s} {'scans flagged':>14s} "
          f"{'twins':>6s} {'ratio':>6s}")  # fmt: skip
    for p in res["points"]:
        lo, hi = p["coverage_p10_p90"]
        print(f"{p['source']:10s} {p['level']:5.2f} {p['twins']:5d} "
              f"{100 * p['coverage_median']:20.1f} % [{100 * lo:5.1f}, {100 * hi:5.1f}] "
              f"{100 * p['coverage_mean_over_twins']:5.1f}% {p['scans_flagged']:6d} of "
              f"{p['scans']:<4d} {p['twins_with_a_flagged_scan']:6d} "
              f"{p['check_ratio_median']:6.2f}")  # fmt: skip
    save_results(args.out, res)


if __name__ == "__main__":
    main()
