"""Benchmark of the BRDF core: 1-NN fill, PCA prior build, reconstruction, accuracy.

Run:  .venv/bin/python benchmarks/bench_brdf.py [--no-build]

- 1-NN fill of 3,900 samples (goal: under 0.5 s);
- PCA prior build from the 100 MERL fits, in a fresh process with an empty cache:
  wall time and peak memory (goals: under 60 s and 1.5 GB);
- reconstruction once the prior is loaded (goal: under 0.2 s), for the default plan's
  3,284 samples and for 20 samples;
- errors against the truth: a training material from dense samples, and materials
  left out of the training set (RGL fits) from the default plan's directions and from
  the 20 optimal directions; log-RMSE of the cosine-weighted values and relative RMSE
  (RMS error of the cosine-weighted values over their RMS), for PCA and for 1-NN.
Writes benchmarks/results/brdf.json.
"""

from __future__ import annotations

import argparse
import resource
import subprocess
import sys
import tempfile
import time

import numpy as np

from _results import save_results
from robogonio.brdf.merl import lookup
from robogonio.brdf.nearest import cell_directions, fill_nearest
from robogonio.brdf.pca import reconstruct, select_directions
from robogonio.brdf.reduction import directions
from robogonio.brdf.samples import Samples
from robogonio.config import default_config
from robogonio.frames import cartesian_from_spherical
from robogonio.io.materials import load_material
from robogonio.io.prior import load_or_build_prior
from robogonio.plan import make_plan

MATERIALS = [
    "merl/gold-metallic-paint",
    "rgl/paper_white_rgb",
    "rgl/satin_gold_rgb",
    "rgl/acrylic_felt_green_rgb",
    "rgl/ilm_l3_37_metallic_rgb",
    "rgl/cm_toxic_green_rgb",
]


def best(fn, n=5):
    ts = []
    for _ in range(n):
        t0 = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t0)
    return min(ts)


def test_pairs(n=20000, seed=2):
    rng = np.random.default_rng(seed)
    th = np.arccos(rng.uniform(0.1, 1, (2, n)))
    ph = rng.uniform(-np.pi, np.pi, (2, n))
    return cartesian_from_spherical(1, th[0], ph[0]), cartesian_from_spherical(1, th[1], ph[1])


def errors(cube, f, wi, wo):
    """log-RMSE of cosine-weighted values, and their relative RMSE, over filled cells."""
    est, tr = lookup(cube, wi, wo), f(wi, wo)
    cw = (wi[:, 2] * wo[:, 2])[:, None]
    ok = np.isfinite(est)
    lr = np.sqrt(np.mean((np.log1p(est * cw)[ok] - np.log1p(tr * cw)[ok]) ** 2))
    rel = np.sqrt(np.mean(((est - tr) * cw)[ok] ** 2)) / np.sqrt(np.mean((tr * cw)[ok] ** 2))
    return float(lr), float(rel)


def build_in_fresh_process() -> dict:
    with tempfile.TemporaryDirectory() as d:
        code = (
            "import time, resource; from robogonio.io.prior import load_or_build_prior; "
            f"t=time.perf_counter(); p=load_or_build_prior(cache={d!r}); "
            "print(time.perf_counter()-t, p.k, resource.getrusage(resource.RUSAGE_SELF)"
            ".ru_maxrss)"
        )
        out = subprocess.run(
            [sys.executable, "-c", code], capture_output=True, text=True, check=True
        ).stdout.split()
    return {
        "build_s": round(float(out[0]), 1),
        "components": int(out[1]),
        "peak_memory_gb": round(int(out[2]) / 1e6, 2),
    }


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--no-build", action="store_true", help="skip the fresh prior build")
    args = ap.parse_args()
    res = {}
    cell_directions()
    # 1-NN fill of 3,900 samples.
    rng = np.random.default_rng(1)
    th = np.arccos(rng.uniform(0.05, 1, (2, 3900)))
    ph = rng.uniform(-np.pi, np.pi, (2, 3900))
    wi, wo = cartesian_from_spherical(1, th[0], ph[0]), cartesian_from_spherical(1, th[1], ph[1])
    s3900 = Samples.from_arrays(wi, wo, load_material("plastic")(wi, wo))
    res["nearest_fill_3900_s"] = round(best(lambda: fill_nearest(s3900)), 3)
    print(f"1-NN fill of 3,900 samples: {res['nearest_fill_3900_s']:.3f} s (goal 0.5 s)")
    if not args.no_build:
        res["prior"] = build_in_fresh_process()
        print(
            f"prior build (100 MERL fits, fresh process): {res['prior']['build_s']} s, "
            f"{res['prior']['components']} components, peak memory "
            f"{res['prior']['peak_memory_gb']} GB (goals 60 s, 1.5 GB)"
        )
    prior = load_or_build_prior()
    # Default plan's directions.
    plan = make_plan(default_config())
    cam = plan.ik.cam2base[:, :3, 3] - plan.sample2base[:3, 3]
    pwi, pwo = directions(cam[plan.schedule.stop], plan.light_pos_sample[plan.schedule.light])
    owi, owo, cond = select_directions(prior, 20)
    res["condition_number_20"] = round(float(cond[-1]), 2)
    f = load_material("plastic")
    sp = Samples.from_arrays(pwi, pwo, f(pwi, pwo))
    s20 = Samples.from_arrays(owi, owo, f(owi, owo))
    res["reconstruct_plan_s"] = round(best(lambda: reconstruct(prior, sp)), 3)
    res["reconstruct_20_s"] = round(best(lambda: reconstruct(prior, s20)), 3)
    print(
        f"PCA reconstruction, prior loaded: {res['reconstruct_plan_s']:.3f} s from "
        f"{len(sp)} samples, {res['reconstruct_20_s']:.3f} s from 20 (goal 0.2 s)"
    )
    twi, two = test_pairs()
    rows = []
    dwi, dwo = test_pairs(30000, seed=9)
    for name in MATERIALS:
        f = load_material(name)
        row = {"material": name, "in_training": name.startswith("merl/")}
        if row["in_training"]:
            dense = Samples.from_arrays(dwi, dwo, f(dwi, dwo))
            row["pca_dense"] = errors(reconstruct(prior, dense), f, twi, two)
        samples = Samples.from_arrays(pwi, pwo, f(pwi, pwo))
        row["pca_plan"] = errors(reconstruct(prior, samples), f, twi, two)
        row["nearest_plan"] = errors(fill_nearest(samples), f, twi, two)
        row["pca_20"] = errors(
            reconstruct(prior, Samples.from_arrays(owi, owo, f(owi, owo))), f, twi, two
        )
        rows.append(row)
    res["errors"] = rows
    print(f"\n{'material':30s} {'fill':14s} {'log-RMSE':>9s} {'rel RMSE':>9s}")
    for r in rows:
        for key, label in (
            ("pca_dense", "PCA dense"),
            ("pca_plan", "PCA plan"),
            ("nearest_plan", "1-NN plan"),
            ("pca_20", "PCA 20 opt"),
        ):
            if key in r:
                lr, rel = r[key]
                tag = r["material"] + (" (training)" if r["in_training"] else "")
                print(f"{tag:30s} {label:14s} {lr:9.4f} {rel:9.3f}")
    print(
        f"this process peak memory "
        f"{resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1e6:.2f} GB"
    )
    save_results("brdf", res)


if __name__ == "__main__":
    main()
