"""Benchmark: every analytic model fitted to shipped measured materials (a table like Ngan,
Durand and Matusik 2005's), with the time of each fit.

Run:  .venv/bin/python benchmarks/bench_fit.py [--materials NAME ...]

Each material's cube is tabulated at the MERL cells' centres and every model of
``robogonio.brdf.fit.FIT_MODELS`` is fitted to it (20,000 cells with both elevations under
80 deg). Printed: the cosine-weighted log error (the mean of R, G and B's) per material and
model, the best model per material, and the median time per fit. Writes
benchmarks/results/fit.json.
"""

from __future__ import annotations

import argparse
import os

import numpy as np

from _results import save_results
from robogonio.brdf.fit import FIT_MODELS, fit_brdf
from robogonio.brdf.nearest import tabulate
from robogonio.io.materials import load_material

MATERIALS = [
    "merl/alum-bronze", "merl/blue-acrylic", "merl/chrome", "merl/gold-metallic-paint",
    "merl/gray-plastic", "merl/nickel", "merl/pink-fabric", "merl/red-specular-plastic",
    "merl/specular-violet-phenolic", "merl/white-diffuse-bball", "rgl/paper_blue_rgb",
    "rgl/satin_gold_rgb",
]  # fmt: skip


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--materials", nargs="+", default=MATERIALS)
    args = ap.parse_args()
    models = list(FIT_MODELS)
    print(f"load {os.getloadavg()[0]:.2f}; cosine-weighted log error, mean of R, G, B")
    print(f"{'material':32s} " + " ".join(f"{m[:13]:>13s}" for m in models) + "  best")
    res, times = {}, []
    for name in args.materials:
        cube = tabulate(load_material(name))
        fits = {m: fit_brdf(cube, m) for m in models}
        errs = {m: float(np.mean(f.log_error)) for m, f in fits.items()}
        times += [f.seconds for f in fits.values()]
        res[name] = {m: f.to_dict() for m, f in fits.items()}
        best = min(errs, key=errs.get)
        print(f"{name:32s} " + " ".join(f"{errs[m]:13.3f}" for m in models) + f"  {best}")
    print(f"time per fit: median {np.median(times):.1f} s, max {np.max(times):.1f} s "
          f"({len(times)} fits)")  # fmt: skip
    save_results("fit", res)


if __name__ == "__main__":
    main()
