"""Benchmark: every camera frame a material and a Spectralon scan take on the twin.

Run:  .venv/bin/python benchmarks/bench_frames.py [--step-deg 15] [--scale 0.125]

Counts the frames at the simulated camera itself (kept, dark and trial frames, and their
exposures), so it measures any version of the acquisition alike, including one from
before trial frames were journaled: run it in a checkout of that version for an A/B.
Prints the counts and the reduced samples' error against the truth at their nominal
directions. Writes benchmarks/results/frames.json.
"""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

import numpy as np

import robogonio.rig.sim.twin as twin
from _results import save_results
from robogonio.acquire import AcquireOptions, Session, acquire_twin
from robogonio.config import default_config
from robogonio.io.materials import load_material
from robogonio.plan import make_plan
from robogonio.rig.sim.twin import TwinParams
from robogonio.workflows.reduce import reduce_sessions

FRAMES: list = []


def _count_frames() -> None:
    """Wrap the simulated camera's ``capture`` to record each frame's exposure."""
    orig = twin.SimCamera.capture

    def capture(self):
        FRAMES.append(self.exposure_s)
        return orig(self)

    twin.SimCamera.capture = capture


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--step-deg", type=float, default=15.0)
    ap.add_argument("--scale", type=float, default=0.125)
    ap.add_argument("--material", default="rgl/paper_blue_rgb")
    args = ap.parse_args()
    _count_frames()
    plan = make_plan(default_config(), step_deg=args.step_deg)
    params, truth = TwinParams(scale=args.scale), load_material(args.material)
    out = {"material": args.material, "step_deg": args.step_deg, "scale": args.scale}
    with tempfile.TemporaryDirectory() as d:
        m, s = Path(d) / "m", Path(d) / "s"
        for kind, root, kw in (("material", m, {"material": args.material}), ("spectralon", s, {})):
            FRAMES.clear()
            opts = AcquireOptions(progress=False)
            acquire_twin(plan, kind, root, seed=0, params=params, options=opts, **kw)
            with Session.open(root) as ss:
                kept = [e for r in ss.captures() for e in r.exposures_s]
                darks = len(ss.darks())
            out[kind] = {
                "frames": len(FRAMES),
                "kept": len(kept),
                "darks": darks,
                "trials": len(FRAMES) - len(kept) - darks,
                "kept_exposure_s": float(sum(kept)),
                "all_exposure_s": float(sum(FRAMES)),
            }
            print(kind, out[kind], flush=True)
        samples, report = reduce_sessions(m, s, corrected_reference=True)
    ok = samples.valid
    with np.errstate(divide="ignore"):  # a true value of 0 (a channel of a dark fit)
        rel = np.abs(samples.values / truth(samples.wi, samples.wo) - 1)
    out["rel_err_median"] = [float(np.median(rel[ok[:, c], c])) for c in range(3)]
    out["rel_err_p90"] = [float(np.percentile(rel[ok[:, c], c], 90)) for c in range(3)]
    out["median_rel_unc"] = report["median_rel_unc"]
    print("samples: median", out["rel_err_median"], "p90", out["rel_err_p90"])
    save_results("frames", out)


if __name__ == "__main__":
    main()
