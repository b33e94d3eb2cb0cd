"""Benchmark: the cell's stray light through a light trap, against the twin's, and its removal.

Run:  .venv/bin/python benchmarks/bench_stray.py [--step-deg 30] [--scale 0.05]
          [--seeds 0,1,2,3,4,5] [--levels 1,3,10] [--materials rgl/paper_blue_rgb,...]

For each seed and each level (the twin's stray light, its default times the level, while
the reduction's stated level stays), a twin takes a Spectralon scan, a light-trap scan
(``robogonio.plan.trap``) and a scan of each material. ``measure_stray`` fits the stray
light's fraction from the trap against the Spectralon (``robogonio.brdf.stray``), and each
material is reduced twice: with the stated level only (uncorrected), and with the trap's
fit (removed). Printed per level: the trap's error over its std (median and worst over the
seeds) and its std relative to the truth; per material and level, the median signed
``ln`` error of the darkest channel and the coverage (truth within 2 u) without and with
the trap; and what the trap scan costs in modeled robot time against the Spectralon scan.
Writes benchmarks/results/stray.json.
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
from pathlib import Path

import numpy as np

from _results import save_results
from robogonio.acquire import AcquireOptions, acquire_twin, modeled_robot_time
from robogonio.config import default_config
from robogonio.io.calibration import CellCalibration
from robogonio.io.materials import load_material
from robogonio.plan import make_plan
from robogonio.rig.sim.twin import TwinParams
from robogonio.workflows.reduce import measure_stray, reduce_sessions

MATERIALS = ["rgl/paper_blue_rgb", "rgl/acrylic_felt_green_rgb", "merl/blue-metallic-paint"]


def _scores(samples, truth) -> dict:
    """The darkest channel's median signed ln error, and the coverage of every channel."""
    f = truth(samples.wi, samples.wo)
    ok = samples.valid & (f > 0)
    dark = int(np.argmin(np.nanmedian(np.where(ok, samples.values, np.nan), axis=0)))
    err = np.log(samples.values[ok[:, dark], dark] / f[ok[:, dark], dark])
    z = np.abs(samples.values / np.where(f > 0, f, np.nan) - 1) / samples.rel_unc
    return {"dark_channel": dark, "median_ln_error": float(np.median(err)),
            "coverage": float(np.mean(z[ok] <= 2))}  # fmt: skip


def one(plan, params, seed: int, materials, d: Path) -> dict:
    """One twin: the trap's fit against the truth and each material without and with it."""
    ref, trap = d / f"s{seed}", d / f"t{seed}"
    opts = AcquireOptions(progress=False)
    acquire_twin(plan, "spectralon", ref, seed=seed, params=params, options=opts)
    acquire_twin(plan, "light_trap", trap, seed=seed, params=params, options=opts)
    fit, rep = measure_stray(trap, ref)
    true = json.loads((trap / "truth" / "truth.json").read_text())["stray_fraction"]
    cal = CellCalibration(stray_fraction=fit.fraction, stray_std=fit.std)
    out = {
        "seed": seed,
        "true": true,
        "fit": rep["stray_fraction"],
        "std": rep["stray_std"],
        "chi2_per_dof": rep["chi2_per_dof"],
        "error_over_std": ((fit.fraction - true) / fit.std).tolist(),
        "trap_robot_s": modeled_robot_time(plan, "light_trap", trap)["total_s"],
        "spectralon_robot_s": modeled_robot_time(plan, "spectralon", ref)["total_s"],
        "materials": {},
    }
    for name in materials:
        mat = d / f"{name.replace('/', '_')}_{seed}"
        acquire_twin(plan, "material", mat, material=name, seed=seed, params=params,
                     options=opts)  # fmt: skip
        truth = load_material(name)
        out["materials"][name] = {
            label: _scores(reduce_sessions(mat, ref, c)[0], truth)
            for label, c in (("stated", None), ("trap", cal))
        }
    return out


def _summary(level: float, rows: list, materials) -> list[str]:
    z = np.abs(np.array([r["error_over_std"] for r in rows]))
    rel = np.array([np.array(r["std"]) / r["true"] for r in rows])
    cost = np.array([r["trap_robot_s"] / r["spectralon_robot_s"] for r in rows])
    lines = [
        f"level {level:g}: trap |error| / std median {np.median(z):.2f}, worst {z.max():.2f}; "
        f"std / truth median {np.median(rel):.3f}; trap scan {np.median(cost) * 100:.0f} % of "
        f"the Spectralon scan's robot time ({np.median([r['trap_robot_s'] for r in rows]):.0f} s)"
    ]
    for name in materials:
        cell = {k: [r["materials"][name][k] for r in rows] for k in ("stated", "trap")}
        e = {k: np.median([v["median_ln_error"] for v in cell[k]]) for k in cell}
        c = {k: np.median([v["coverage"] for v in cell[k]]) for k in cell}
        lines.append(
            f"  {name:<28} darkest channel's median ln error {e['stated']:+.4f} -> "
            f"{e['trap']:+.4f}; coverage (median over twins) {c['stated']:.3f} -> {c['trap']:.3f}"
        )
    return lines


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--step-deg", type=float, default=30.0)
    ap.add_argument("--scale", type=float, default=0.05)
    ap.add_argument("--seeds", default="0,1,2,3,4,5")
    ap.add_argument("--levels", default="1,3,10")
    ap.add_argument("--materials", default=",".join(MATERIALS))
    args = ap.parse_args()
    seeds = [int(s) for s in args.seeds.split(",")]
    levels = [float(v) for v in args.levels.split(",")]
    materials = args.materials.split(",")
    plan = make_plan(default_config(), step_deg=args.step_deg)
    base = TwinParams(scale=args.scale)
    t0, results = time.perf_counter(), {}
    for level in levels:
        params = base.varied(bulbs={"stray_fraction": base.bulbs.stray_fraction * level})
        rows = []
        for seed in seeds:
            with tempfile.TemporaryDirectory() as d:
                rows.append(one(plan, params, seed, materials, Path(d)))
        results[f"{level:g}"] = rows
        print("\n".join(_summary(level, rows, materials)), flush=True)
    out = {"step_deg": args.step_deg, "scale": args.scale, "seeds": seeds, "levels": results}
    save_results("stray", {**out, "compute_s": round(time.perf_counter() - t0, 1)})


if __name__ == "__main__":
    main()
