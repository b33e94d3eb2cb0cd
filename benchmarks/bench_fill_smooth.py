"""Benchmark: the smoothness of the PCA fill of a dense scan, against the nearest fill.

Run:  .venv/bin/python benchmarks/bench_fill_smooth.py [--step-deg 15 7.5] [--noise 0.01]

For each grid step, the dense plan's samples at sample level
(``robogonio.workflows.score.plan_samples``: the true BRDF at each capture's nominal
directions, times ``1 + noise``), on RGL materials outside the prior's training set, diffuse
and glossy. Three fills: the nearest
(``fill_nearest``), the prior's reconstruction alone (``reconstruct``) and the PCA fill held
to the samples (``fill_pca``).

Printed per fill and material:
- the cube log-RMSE per channel (``robogonio.workflows.score.cube_errors``);
- along the in-plane slices at theta_i = 0, 30 and 60 deg (theta_o from -85 to 85 deg
  in 1 deg steps, the mirror direction at +theta_i, the retro-reflection at -theta_i):
  the largest relative error against the truth (``max``), and the wiggle, the rms of the
  second difference of ``ln(f / f_true)`` over 5 deg steps (``wig``): a fill that follows
  the truth's shape has none, whatever its level.

Writes benchmarks/results/fill_smooth.json.
"""

from __future__ import annotations

import argparse

import numpy as np

from _results import save_results
from robogonio.brdf.blend import fill_pca
from robogonio.brdf.merl import lookup
from robogonio.brdf.nearest import fill_nearest
from robogonio.brdf.pca import reconstruct
from robogonio.config import default_config
from robogonio.io.materials import load_material
from robogonio.io.prior import load_or_build_prior
from robogonio.plan import make_plan
from robogonio.workflows.score import cube_errors, plan_samples, true_cube

DIFFUSE = [
    "rgl/paper_blue_rgb",
    "rgl/paper_white_rgb",
    "rgl/acrylic_felt_green_rgb",
    "rgl/cardboard_rgb",
    "rgl/leaf_maple_rgb",
]
GLOSSY = ["rgl/satin_blue_rgb", "rgl/ilm_l3_37_metallic_rgb"]
THETA_I_DEG = (0.0, 30.0, 60.0)
THETA_O_DEG = np.arange(-85.0, 85.5, 1.0)
#: The wiggle's step along theta_o, degrees.
WIGGLE_STEP_DEG = 5


def in_plane(theta_i_deg: float):
    """Light at theta_i on the -x side, views from -85 to 85 deg in the plane of incidence."""
    ti, to = np.radians(theta_i_deg), np.radians(THETA_O_DEG)
    wi = np.broadcast_to([-np.sin(ti), 0.0, np.cos(ti)], (len(to), 3))
    wo = np.stack([np.sin(to), np.zeros_like(to), np.cos(to)], axis=-1)
    return wi, wo


def slice_errors(cube, truth) -> dict:
    """Per theta_i: the largest |relative error| and the wiggle, per channel (module doc)."""
    out = {}
    for t in THETA_I_DEG:
        wi, wo = in_plane(t)
        f, g = lookup(cube, wi, wo), lookup(truth, wi, wo)
        lr = np.log(np.clip(f, 1e-9, None) / np.clip(g, 1e-9, None))
        rel = np.abs(f / np.clip(g, 1e-9, None) - 1)
        s = lr[::WIGGLE_STEP_DEG]
        wig = np.sqrt(np.mean((s[2:] - 2 * s[1:-1] + s[:-2]) ** 2, axis=0))
        out[f"{t:g}"] = {"max": rel.max(axis=0).round(4).tolist(), "wig": wig.round(4).tolist()}
    return out


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--step-deg", type=float, nargs="+", default=[15.0, 7.5])
    ap.add_argument("--noise", type=float, default=0.01)
    ap.add_argument("--materials", nargs="+", default=DIFFUSE + GLOSSY)
    args = ap.parse_args()
    cfg, prior = default_config(), load_or_build_prior()
    fills = {
        "nearest": lambda s: fill_nearest(s),
        "prior": lambda s: reconstruct(prior, s),
        "pca": lambda s: fill_pca(prior, s),
    }
    results = {"noise": args.noise, "steps": {}}
    for step in args.step_deg:
        plan = make_plan(cfg, step_deg=step)
        print(f"\n{step:g} deg grid: {len(plan.schedule.stop)} captures")
        print(
            f"{'material':28s} {'fill':8s} {'log-RMSE R G B':22s}"
            + "".join(f"  ti={t:<3g} max % / wig % (G)" for t in THETA_I_DEG)
        )
        rows = {}
        for name in args.materials:
            f = load_material(name)
            truth = true_cube(f)
            s = plan_samples(plan, f, args.noise)
            rows[name] = {}
            for label, fill in fills.items():
                cube = fill(s)
                r = {"log_rmse": cube_errors(cube, truth)["log_rmse"]}
                r["slices"] = slice_errors(cube, truth)
                rows[name][label] = r
                sl = "".join(
                    f"  {100 * r['slices'][f'{t:g}']['max'][1]:13.1f} / "
                    f"{100 * r['slices'][f'{t:g}']['wig'][1]:5.2f}     "
                    for t in THETA_I_DEG
                )
                lr = " ".join(f"{v:.3f}" for v in r["log_rmse"])
                print(f"{name.split('/')[-1]:28s} {label:8s} {lr:22s}{sl}", flush=True)
        results["steps"][f"{step:g}"] = rows
    save_results("fill_smooth", results)


if __name__ == "__main__":
    main()
