"""Benchmark: accuracy of reduced samples against the twin's truth.

Run:  .venv/bin/python benchmarks/bench_reduce.py [--material NAME] [--step-deg 15] [--scale 0.06]

Acquires a material session and a Spectralon session on the twin, reduces them
with the nominal geometry (no calibration yet), and prints the median and 90th
percentile relative error of the valid samples per channel, for the plain
ratio (Spectralon as 1/pi) and for the measured (PTFE) reference, with the
fraction of samples masked by the noise floor. Writes benchmarks/results/reduce.json.
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np

from _results import save_results
from robogonio.acquire import AcquireOptions, acquire_twin
from robogonio.config import default_config
from robogonio.io.materials import load_material
from robogonio.plan import make_plan
from robogonio.rig.sim.twin import TwinParams
from robogonio.workflows.reduce import reduce_sessions


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--material", default="merl/gold-metallic-paint")
    ap.add_argument("--step-deg", type=float, default=15.0)
    ap.add_argument("--scale", type=float, default=0.06)
    ap.add_argument("--seed", type=int, default=3)
    args = ap.parse_args()
    plan = make_plan(default_config(), step_deg=args.step_deg)
    params = TwinParams(scale=args.scale)
    truth = load_material(args.material)
    out = {"material": args.material, "step_deg": args.step_deg, "scale": args.scale}
    with tempfile.TemporaryDirectory() as d:
        m, s = Path(d) / "m", Path(d) / "s"
        t0 = time.perf_counter()
        acquire_twin(
            plan,
            "material",
            m,
            material=args.material,
            seed=args.seed,
            params=params,
            options=AcquireOptions(progress=False),
        )
        acquire_twin(
            plan,
            "spectralon",
            s,
            seed=args.seed,
            params=params,
            options=AcquireOptions(progress=False),
        )
        out["acquire_s"] = round(time.perf_counter() - t0, 1)
        for corrected in (False, True):
            t0 = time.perf_counter()
            samples, rep = reduce_sessions(m, s, corrected_reference=corrected)
            el = time.perf_counter() - t0
            rel = np.abs(samples.values / truth(samples.wi, samples.wo) - 1)
            rel = np.where(samples.valid, rel, np.nan)
            key = "measured_reference" if corrected else "lambertian_reference"
            out[key] = {
                "median_rel_err": np.nanmedian(rel, axis=0).round(4).tolist(),
                "p90_rel_err": np.nanpercentile(rel, 90, axis=0).round(4).tolist(),
                "masked": rep["masked_fraction_per_channel"],
                "samples": len(samples),
                "reduce_s": round(el, 2),
            }
            print(
                f"{key:21s} {len(samples)} samples in {el:.1f} s: median relative error "
                f"R G B {out[key]['median_rel_err']}, 90th percentile "
                f"{out[key]['p90_rel_err']}, masked {rep['masked_fraction_per_channel']}"
            )
    save_results("reduce", out)


if __name__ == "__main__":
    main()
