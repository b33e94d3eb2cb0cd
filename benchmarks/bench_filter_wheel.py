"""Benchmark: a monochrome camera behind a six-filter wheel on the twin, end to end.

Run:  .venv/bin/python benchmarks/bench_filter_wheel.py [--step-deg 30] [--scale 0.125]
      [--material plastic] [--bands 450 500 550 600 650 700]

Acquires a Spectralon and a material session along a hemisphere grid with the rig's camera
behind the wheel (``[hardware] camera_filter_wheel_nm``), reduces them (nominal geometry,
the reference's PTFE model at each band's wavelength), fills the nearest cube and writes it
as HDF5. Printed per band: the samples' median relative error against the twin's truth in
that band (its own law of spectra, ``robogonio.rig.sim.spectra``), their median stated
uncertainty (k = 1) and the share within twice it; then the RGB run of the same plan and
twin, for comparison, and the time of each part. Writes benchmarks/results/filter_wheel.json.
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import tempfile
import time
from pathlib import Path

import numpy as np

from _results import save_results
from robogonio.acquire import AcquireOptions, acquire_twin
from robogonio.brdf import fill_cube
from robogonio.config import default_config
from robogonio.io.cube import write_cube
from robogonio.io.materials import load_material
from robogonio.plan import make_plan
from robogonio.rig.sim.spectra import band_mix
from robogonio.rig.sim.twin import TwinParams
from robogonio.workflows.reduce import reduce_sessions


def _run(cfg, args, root: Path, mix) -> dict:
    plan = make_plan(cfg, step_deg=args.step_deg)
    opts, params = AcquireOptions(progress=False), TwinParams(scale=args.scale)
    t0 = time.perf_counter()
    acquire_twin(plan, "spectralon", root / "ref", params=params, options=opts)
    acquire_twin(plan, "material", root / "mat", material=args.material, params=params,
                 options=opts)  # fmt: skip
    t1 = time.perf_counter()
    s, _ = reduce_sessions(root / "mat", root / "ref")
    t2 = time.perf_counter()
    cube = fill_cube(s, "nearest")
    write_cube(root / "brdf.h5", cube, s.channels)
    t3 = time.perf_counter()
    f = np.asarray(load_material(args.material)(s.wi, s.wo), float)
    truth = f if mix is None else f @ mix.T
    rel = np.where(s.valid, np.abs(s.values / truth - 1), np.nan)
    return {
        "channels": [s.channels.label(c) for c in range(len(s.channels))],
        "samples": len(s),
        "valid": s.valid.mean(axis=0).round(4).tolist(),
        "median_rel_err": np.nanmedian(rel, axis=0).round(5).tolist(),
        "median_rel_unc": np.nanmedian(s.rel_unc, axis=0).round(5).tolist(),
        "within_2u": np.nanmean(np.where(s.valid, rel <= 2 * s.rel_unc, np.nan), axis=0)
        .round(4)
        .tolist(),
        "seconds": {
            "acquire": round(t1 - t0, 1),
            "reduce": round(t2 - t1, 1),
            "fill_and_write": round(t3 - t2, 1),
        },
    }


def _print(name: str, r: dict) -> None:
    t = r["seconds"]
    print(f"{name}: {r['samples']} samples; acquire {t['acquire']} s, reduce {t['reduce']} s, "
          f"fill and write {t['fill_and_write']} s")  # fmt: skip
    print(f"  {'channel':>8s} {'valid':>6s} {'median err %':>12s} {'median u %':>10s} "
          f"{'within 2u':>9s}")  # fmt: skip
    for c, label in enumerate(r["channels"]):
        print(f"  {label:>8s} {r['valid'][c]:6.3f} {100 * r['median_rel_err'][c]:12.2f} "
              f"{100 * r['median_rel_unc'][c]:10.2f} {r['within_2u'][c]:9.3f}")  # fmt: skip


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--step-deg", type=float, default=30.0)
    ap.add_argument("--scale", type=float, default=0.125, help="the twin's image scale")
    ap.add_argument("--material", default="plastic")
    ap.add_argument("--bands", type=float, nargs="+", default=[450, 500, 550, 600, 650, 700])
    args = ap.parse_args()
    print(f"load {os.getloadavg()[0]:.2f}; {args.material}, {args.step_deg:g} deg grid, "
          f"scale {args.scale:g}")  # fmt: skip
    cfg = default_config()
    wheel = dataclasses.replace(cfg, hardware=dataclasses.replace(
        cfg.hardware, camera_filter_wheel_nm=tuple(args.bands)))  # fmt: skip
    res = {"args": vars(args)}
    with tempfile.TemporaryDirectory() as tmp:
        res["wheel"] = _run(wheel, args, Path(tmp) / "wheel", band_mix(args.bands))
        _print("filter wheel", res["wheel"])
        res["rgb"] = _run(cfg, args, Path(tmp) / "rgb", None)
        _print("colour camera", res["rgb"])
    save_results("filter_wheel", res)


if __name__ == "__main__":
    main()
