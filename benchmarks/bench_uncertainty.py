"""Benchmark: how often the samples' stated uncertainty covers their true error.

Run:  .venv/bin/python benchmarks/bench_uncertainty.py [--step-deg 15] [--scale 0.04]
          [--seeds 3] [--materials rgl/paper_white_rgb,...] [--out uncertainty_15deg]

For each twin seed (a cell with its own Spectralon panel, camera mounting, bulbs and error
sources) the Spectralon and each material are scanned and reduced with the measured (PTFE)
reference and the nominal geometry (``[uncertainty]``'s nominal position tolerances). For
every valid sample and channel the truth at the reported directions is compared with the
stated uncertainty: the fraction within 2 u (the goal: 95 +- 3 %), per material, per seed
and pooled over the seeds, per region (diffuse, highlight within 10 deg of the mirror
direction, grazing beyond 70 deg), next to the same fraction for the noise-only
uncertainty the reduction stated before its budget. Also the median expanded uncertainty
(k = 2), the median true error and the budget's median terms in each region.
Writes benchmarks/results/<out>.
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np

from _results import save_results
from robogonio.acquire import AcquireOptions, acquire_twin
from robogonio.brdf.budget import regions
from robogonio.config import default_config
from robogonio.io.materials import load_material
from robogonio.plan import make_plan
from robogonio.rig.sim.twin import TwinParams
from robogonio.workflows.reduce import reduce_sessions

MATERIALS = [
    "rgl/paper_white_rgb",
    "rgl/paper_blue_rgb",
    "rgl/acrylic_felt_green_rgb",
    "rgl/satin_gold_rgb",
    "rgl/ilm_l3_37_metallic_rgb",
    "rgl/colodur_azure_4e_rgb",
]


def _inside(samples, truth, u):
    """Per sample and channel: whether the truth is within 2 u, and the valid mask."""
    f = truth(samples.wi, samples.wo)
    ok = samples.valid & np.isfinite(u) & (f > 0)
    inside = np.abs(samples.values - f) <= 2 * u * np.abs(samples.values)
    rel = np.abs(samples.values / np.where(f > 0, f, np.nan) - 1)
    return inside, ok, rel


def _scan(plan, kind, root, seed, params, material=None):
    kw = {"material": material} if material else {}
    opts = AcquireOptions(progress=False)
    acquire_twin(plan, kind, root, seed=seed, params=params, options=opts, **kw)


def _one(plan, params, seed, materials, d: Path) -> dict:
    ref = d / f"s{seed}"
    _scan(plan, "spectralon", ref, seed, params)
    out = {}
    for name in materials:
        root = d / f"{name.replace('/', '_')}_{seed}"
        _scan(plan, "material", root, seed, params, material=name)
        samples, rep = reduce_sessions(root, ref, corrected_reference=True)
        truth = load_material(name)
        ins, ok, rel = _inside(samples, truth, samples.rel_unc)
        ins0, ok0, _ = _inside(samples, truth, samples.budget.terms["noise"])
        reg = regions(samples.wi, samples.wo)
        out[name] = {
            "inside": ins, "ok": ok, "inside_noise_only": ins0, "ok_noise_only": ok0,
            "rel": rel, "u": samples.rel_unc, "regions": reg,
            "budget": rep["uncertainty"]["regions"],
        }  # fmt: skip
    return out


def _frac(inside, ok, sel=None):
    m = ok if sel is None else ok & sel[:, None]
    return float(inside[m].mean()) if m.any() else None


def _summarise(runs: list, name: str) -> dict:
    rs = [r[name] for r in runs]
    cat = {k: np.concatenate([r[k] for r in rs]) for k in ("inside", "ok", "rel", "u")}
    for k in ("inside_noise_only", "ok_noise_only"):
        cat[k] = np.concatenate([r[k] for r in rs])
    reg = {k: np.concatenate([r["regions"][k] for r in rs]) for k in rs[0]["regions"]}
    ok = cat["ok"]
    return {
        "coverage_k2": round(_frac(cat["inside"], ok), 4),
        "coverage_k2_per_seed": [round(_frac(r["inside"], r["ok"]), 4) for r in rs],
        "coverage_k2_per_channel": [
            round(float(cat["inside"][ok[:, c], c].mean()), 4) for c in range(3)
        ],
        "coverage_k2_regions": {
            k: None
            if _frac(cat["inside"], ok, m) is None
            else round(_frac(cat["inside"], ok, m), 4)
            for k, m in reg.items()
        },
        "coverage_k2_noise_only": round(_frac(cat["inside_noise_only"], cat["ok_noise_only"]), 4),
        "median_expanded_k2": round(float(2 * np.median(cat["u"][ok])), 5),
        "median_expanded_k2_regions": {
            k: round(float(2 * np.median(cat["u"][ok & m[:, None]])), 5)
            for k, m in reg.items()
            if (ok & m[:, None]).any()
        },
        "median_rel_err": round(float(np.median(cat["rel"][ok])), 5),
        "samples": int(ok.sum()),
        "budget_first_seed": rs[0]["budget"],
    }


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--step-deg", type=float, default=15.0)
    ap.add_argument("--scale", type=float, default=0.04)
    ap.add_argument("--seeds", type=int, default=3)
    ap.add_argument("--materials", default=",".join(MATERIALS))
    ap.add_argument("--out", default=None)
    args = ap.parse_args()
    materials = args.materials.split(",")
    plan = make_plan(default_config(), step_deg=args.step_deg)
    params = TwinParams(scale=args.scale)
    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory() as d:
        runs = [_one(plan, params, 3 + s, materials, Path(d)) for s in range(args.seeds)]
    res = {"step_deg": args.step_deg, "scale": args.scale, "seeds": args.seeds, "materials": {}}
    print(f"{'material':32s} {'within 2u':>9s} {'per seed':>22s} {'diffuse':>8s} {'highl.':>7s} "
          f"{'grazing':>8s} {'noise-only':>10s} {'U(k=2)':>7s} {'|err|':>6s}")  # fmt: skip
    for name in materials:
        s = _summarise(runs, name)
        res["materials"][name] = s
        r = s["coverage_k2_regions"]

        def pct(v):
            return "  -  " if v is None else f"{100 * v:5.1f}"

        seeds = " ".join(pct(v) for v in s["coverage_k2_per_seed"])
        print(
            f"{name:32s} {pct(s['coverage_k2']):>9s} {seeds:>22s} {pct(r['diffuse']):>8s} "
            f"{pct(r['highlight']):>7s} {pct(r['grazing']):>8s} "
            f"{pct(s['coverage_k2_noise_only']):>10s} {100 * s['median_expanded_k2']:6.2f}% "
            f"{100 * s['median_rel_err']:5.2f}%"
        )
    res["compute_s"] = round(time.perf_counter() - t0, 1)
    out = args.out or f"uncertainty_{args.step_deg:g}deg"
    save_results(out, res)
    print(f"(percent of valid samples and channels; {res['compute_s']:.0f} s)")


if __name__ == "__main__":
    main()
