"""Benchmark: the sensor's departure from linear, fitted on the scan, against the twin's.

Run:  .venv/bin/python benchmarks/bench_linearity.py [--step-deg 30] [--scale 0.05]
          [--seeds 0,1,2,3] [--nonlinearity 0.002]

For each seed, a twin (its sensor's departure drawn in +-``--nonlinearity``) takes a
Spectralon scan, with its linearity frames (``ExposurePolicy.linearity_frames``), and a
material scan; the reduction fits the departure to both sessions' pairs of frames
(``robogonio.brdf.linearity``). Printed per seed: the twin's true departure, the fit, its
standard error, their difference in standard errors, the fit's chi-square per degree of
freedom, and what the linearity frames cost the Spectralon scan in modeled robot time
(their exposures and readouts) against the scan's whole. Writes
benchmarks/results/linearity.json.
"""

from __future__ import annotations

import argparse
import json
import tempfile
from pathlib import Path

from _results import save_results
from robogonio.acquire import AcquireOptions, Session, acquire_twin, modeled_robot_time
from robogonio.config import default_config
from robogonio.plan import make_plan
from robogonio.rig.sim.twin import TwinParams
from robogonio.workflows.reduce import reduce_sessions

MATERIAL = "rgl/paper_blue_rgb"


def one(plan, params, seed: int, d: Path) -> dict:
    """One twin's fit against its truth, and the frames' cost."""
    ref, mat = d / f"s{seed}", d / f"m{seed}"
    opts = AcquireOptions(progress=False)
    acquire_twin(plan, "spectralon", ref, seed=seed, params=params, options=opts)
    acquire_twin(plan, "material", mat, material=MATERIAL, seed=seed, params=params, options=opts)
    _, rep = reduce_sessions(mat, ref)
    true = json.loads((ref / "truth" / "truth.json").read_text())["nonlinearity"]
    with Session.open(ref) as s:
        recs = s.captures()
    extra = [max(r.exposures_s) for r in recs if max(r.exposures_s) >= 2 * r.exposures_s[0]]
    cost = sum(extra) + len(extra) * plan.config.capture.readout_s
    fit = rep["linearity"]
    return {
        "seed": seed,
        "true": true,
        "fit": fit,
        "error_over_std": None if fit is None else (fit["coefficient"] - true) / fit["std"],
        "linearity_frames": len(extra),
        "frames_robot_s": round(cost, 2),
        "scan_robot_s": round(modeled_robot_time(plan, "spectralon", ref)["total_s"], 1),
    }


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--step-deg", type=float, default=30.0)
    ap.add_argument("--scale", type=float, default=0.05)
    ap.add_argument("--seeds", default="0,1,2,3")
    ap.add_argument("--nonlinearity", type=float, default=None,
                    help="the twin's level (default: its own, 0.002)")  # fmt: skip
    args = ap.parse_args()
    plan = make_plan(default_config(), step_deg=args.step_deg)
    params = TwinParams(scale=args.scale)
    if args.nonlinearity is not None:
        params = params.varied(sensor={"nonlinearity": args.nonlinearity})
    print(f"{'seed':>4s} {'true a':>9s} {'fitted':>9s} {'std':>8s} {'err/std':>7s} "
          f"{'chi2/dof':>8s} {'frames':>6s} {'their robot s':>13s} "
          f"{'of the scan':>11s}")  # fmt: skip
    rows = []
    with tempfile.TemporaryDirectory() as d:
        for seed in (int(s) for s in args.seeds.split(",")):
            r = one(plan, params, seed, Path(d))
            rows.append(r)
            f = r["fit"] or {"coefficient": float("nan"), "std": float("nan"),
                             "chi2_per_dof": float("nan")}  # fmt: skip
            z = float("nan") if r["error_over_std"] is None else r["error_over_std"]
            print(f"{seed:4d} {r['true']:9.5f} {f['coefficient']:9.5f} {f['std']:8.5f} "
                  f"{z:7.2f} {f['chi2_per_dof']:8.2f} {r['linearity_frames']:6d} "
                  f"{r['frames_robot_s']:13.2f} {r['scan_robot_s']:9.1f} s",
                  flush=True)  # fmt: skip
    save_results("linearity", {"step_deg": args.step_deg, "scale": args.scale,
                               "material": MATERIAL, "runs": rows})  # fmt: skip


if __name__ == "__main__":
    main()
