"""Benchmark: where the robot time of a dense scan goes, and what the samples keep.

Run:  .venv/bin/python benchmarks/bench_exposure.py [--step-deg 15] [--scale 0.125]
      [--material rgl/paper_blue_rgb] [--mean-rel-unc 0.001 0.0005]

For each exposure target (``ExposurePolicy.mean_rel_unc``: the relative standard
uncertainty wanted of the ROI mean), acquires a material and a Spectralon session of the
grid plan on the twin, and prints the modeled robot time of each by part
(``robogonio.acquire.modeled_robot_time``: moves, settling, bulb switching, kept and trial
exposures, readouts, and the readouts hidden behind the next bulb's switch) and the
reduced samples' error against the truth at their nominal directions (median and 90th
percentile per channel; nominal geometry, as ``bench_reduce``). Writes
benchmarks/results/exposure.json (exposure_7.5deg.json for ``--step-deg 7.5``).
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np

from _results import save_results
from robogonio.acquire import AcquireOptions, ExposurePolicy, acquire_twin, modeled_robot_time
from robogonio.config import default_config
from robogonio.io.materials import load_material
from robogonio.plan import make_plan
from robogonio.rig.sim.twin import TwinParams
from robogonio.workflows.reduce import reduce_sessions


def run(plan, material, params, policy, seed) -> dict:
    truth = load_material(material)
    opts = AcquireOptions(progress=False, exposure=policy)
    with tempfile.TemporaryDirectory() as d:
        m, s = Path(d) / "m", Path(d) / "s"
        t0 = time.perf_counter()
        acquire_twin(plan, "material", m, material=material, seed=seed, params=params, options=opts)
        acquire_twin(plan, "spectralon", s, seed=seed, params=params, options=opts)
        compute_s = time.perf_counter() - t0
        times = {k: modeled_robot_time(plan, k, r) for k, r in (("material", m), ("spectralon", s))}
        samples, report = reduce_sessions(m, s, corrected_reference=True)
    ok = samples.valid
    with np.errstate(divide="ignore"):  # a true value of 0 (a channel of a dark fit)
        rel = np.abs(samples.values / truth(samples.wi, samples.wo) - 1)
    return {
        "mean_rel_unc": policy.mean_rel_unc,
        "compute_s": round(compute_s, 1),
        "robot": times,
        "rel_err_median": [float(np.median(rel[ok[:, c], c])) for c in range(3)],
        "rel_err_p90": [float(np.percentile(rel[ok[:, c], c], 90)) for c in range(3)],
        "median_rel_unc": report["median_rel_unc"],
        "masked_fraction": (1 - ok.mean(axis=0)).round(4).tolist(),
    }


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--step-deg", type=float, default=15.0)
    ap.add_argument("--scale", type=float, default=0.125)
    ap.add_argument("--material", default="rgl/paper_blue_rgb")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--mean-rel-unc", type=float, nargs="+", default=[0.001, 0.0005])
    args = ap.parse_args()
    plan = make_plan(default_config(), step_deg=args.step_deg)
    params = TwinParams(scale=args.scale)
    n = int(plan.keep.sum())
    print(f"{args.material}, {args.step_deg:g} deg grid, {n} captures, scale {args.scale}")
    rows = []
    for u in args.mean_rel_unc:
        r = run(plan, args.material, params, ExposurePolicy(mean_rel_unc=u), args.seed)
        rows.append(r)
        for kind, t in r["robot"].items():
            print(
                f"  target {u:.2%}, {kind:10s}: {t['total_s'] / 60:5.1f} min = moves "
                f"{t['moves_s']:.0f} s + settle {t['settle_s']:.0f} s + bulbs {t['lights_s']:.0f} "
                f"s + exposures {t['exposure_s']:.0f} s ({t['frames']} frames, "
                f"{t['frames'] / n:.2f} per capture) + trials {t['trial_exposure_s']:.0f} s "
                f"({t['trial_frames']} frames) + readouts {t['readout_s']:.0f} s, of which "
                f"{-t['overlap_s']:.0f} s hidden behind the next bulb's switch"
            )
        print(
            "    samples: median error "
            + " / ".join(f"{v:.2%}" for v in r["rel_err_median"])
            + ", 90 % "
            + " / ".join(f"{v:.2%}" for v in r["rel_err_p90"])
            + ", reported u "
            + " / ".join(f"{v:.3%}" for v in r["median_rel_unc"]),
            flush=True,
        )
    save_results(
        "exposure" if args.step_deg == 15 else f"exposure_{args.step_deg:g}deg",
        {"material": args.material, "step_deg": args.step_deg, "scale": args.scale, "runs": rows},
    )


if __name__ == "__main__":
    main()
