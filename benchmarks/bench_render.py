"""Benchmark: rendering a 512 x 512 sphere under a point light (issue goal: well under 1 s).

Run:  .venv/bin/python benchmarks/bench_render.py

Three BRDFs: a MERL cube (a Lambertian tabulated into the cube), the analytic rough
conductor, and a neural fit of a measured material. Best of five runs each, and the
environment light (96 directions) for the cube. Writes benchmarks/results/render.json.
"""

from __future__ import annotations

import time

import numpy as np

from _results import save_results
from robogonio.brdf.merl import MerlBRDF
from robogonio.io.materials import load_material
from robogonio.io.merl import MERL_SHAPE
from robogonio.render.shading import render


def best(fn, n=5) -> float:
    t = []
    for _ in range(n):
        t0 = time.perf_counter()
        fn()
        t.append(time.perf_counter() - t0)
    return min(t)


def main() -> None:
    cube = MerlBRDF(np.full((*MERL_SHAPE, 3), 0.5 / np.pi))
    rows = {
        "MERL cube, point": best(lambda: render(cube, "sphere", 512, "point")),
        "rough conductor, point": best(lambda: render(load_material("conductor"), "sphere", 512)),
        "neural fit (merl/gold-metallic-paint), point": best(
            lambda: render(load_material("merl/gold-metallic-paint"), "sphere", 512), 3
        ),
        "MERL cube, environment": best(lambda: render(cube, "sphere", 512, "environment"), 2),
    }
    for k, v in rows.items():
        print(f"{k:48s} {v:6.3f} s")
    save_results("render", {k: round(v, 4) for k, v in rows.items()})


if __name__ == "__main__":
    main()
