"""Benchmark: the RGL export in Mitsuba 3, for shipped materials.

Run:  .venv/bin/python benchmarks/bench_rgl.py [--materials NAME ...]

For each material: its cube (tabulated at the MERL cells' centres) is exported as an RGL
``.bsdf``; Mitsuba 3 (``scalar_rgb``) loads it in its ``measured`` material and evaluates
it at 4,096 random pairs with both elevations under 80 deg. Printed per material: the
relative error of Mitsuba's evaluation against the source cube and against the continuous
material (median and 95th percentile, per channel), the largest relative difference
between Mitsuba and the project's own reader of the file (99.9th percentile), the file's
size and the export's time. Writes benchmarks/results/rgl.json.
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time
from pathlib import Path

import numpy as np

from _results import save_results
from robogonio.brdf.merl import MerlBRDF
from robogonio.brdf.nearest import tabulate
from robogonio.io.materials import load_material
from robogonio.io.rgl import RGLBRDF, write_rgl

MATERIALS = ["lambertian:0.5", "plastic", "merl/gold-metallic-paint", "merl/alum-bronze",
             "merl/chrome", "rgl/satin_gold_rgb"]  # fmt: skip


def _pairs(n=4096, seed=1):
    rng = np.random.default_rng(seed)
    th = np.arccos(rng.uniform(np.cos(np.radians(80)), 1, (2, n)))
    ph = rng.uniform(0, 2 * np.pi, (2, n))
    w = np.stack([np.sin(th) * np.cos(ph), np.sin(th) * np.sin(ph), np.cos(th)], -1)
    return w[0], w[1]


def _stats(got, ref) -> dict:
    ok = (ref > 0).all(axis=1)
    rel = np.abs(got[ok] / ref[ok] - 1)
    return {"median": np.median(rel, axis=0).round(4).tolist(),
            "p95": np.percentile(rel, 95, axis=0).round(4).tolist()}  # fmt: skip


def main() -> None:
    import mitsuba as mi

    mi.set_variant("scalar_rgb")
    mi.set_log_level(mi.LogLevel.Warn)
    ap = argparse.ArgumentParser()
    ap.add_argument("--materials", nargs="+", default=MATERIALS)
    args = ap.parse_args()
    wi, wo = _pairs()
    print(f"load {os.getloadavg()[0]:.2f}; Mitsuba {mi.__version__}, 4,096 pairs under 80 deg")
    res = {}
    with tempfile.TemporaryDirectory() as tmp:
        for name in args.materials:
            brdf = load_material(name)
            src = MerlBRDF(tabulate(brdf))
            path = Path(tmp) / "m.bsdf"
            t0 = time.perf_counter()
            write_rgl(path, src, description=name)
            seconds = time.perf_counter() - t0
            bsdf = mi.load_dict({"type": "measured", "filename": str(path)})
            ctx, got = mi.BSDFContext(), []
            for a, b in zip(wi, wo, strict=True):
                si = mi.SurfaceInteraction3f()
                si.wi = mi.Vector3f(*a)
                got.append(np.array(bsdf.eval(ctx, si, mi.Vector3f(*b))) / b[2])
            got = np.array(got)
            own = RGLBRDF(path)(wi, wo)
            gap = np.abs(got / np.where(own > 0, own, 1) - 1)
            r = {
                "vs_cube": _stats(got, src(wi, wo)),
                "vs_material": _stats(got, brdf(wi, wo)),
                "vs_own_reader_p999": float(np.percentile(gap, 99.9)),
                "mb": round(path.stat().st_size / 1e6, 2),
                "export_s": round(seconds, 2),
            }
            res[name] = r
            c, m = r["vs_cube"], r["vs_material"]
            print(f"{name:28s} vs cube median {_pct(c['median'])}, p95 {_pct(c['p95'])}; vs "
                  f"material {_pct(m['median'])}, {_pct(m['p95'])}; Mitsuba vs own reader "
                  f"{r['vs_own_reader_p999']:.1e}; {r['mb']} MB, {seconds:.1f} s")  # fmt: skip
    save_results("rgl", res)


def _pct(v) -> str:
    return "/".join(f"{100 * x:.1f}" for x in v) + " %"


if __name__ == "__main__":
    main()
