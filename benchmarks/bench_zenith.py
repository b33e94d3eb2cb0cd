"""Benchmark: the zenith bulb's uncertainty against its neighbour's and its direct value.

Run:  .venv/bin/python benchmarks/bench_zenith.py [--step-deg 15] [--materials a,b,...]

Every (stop, bulb) pair of a nominal plan, valued by the material's truth, goes through the
budget (``robogonio.brdf.budget``) with the stated levels. Printed per material: the median
combined uncertainty of the zenith bulb's samples (every theta_i = 0 sample) and of the
bulb next to it, and the zenith samples' camera- and bulb-direction terms over their direct
construction (the position's sigma times the truth's own gradient by central differences),
as the 5th, 50th and 95th percentiles. Writes benchmarks/results/zenith.json.

The direct construction is meaningful for the analytic materials: the neural fits fold
phi_d into [0, pi) and jump where it crosses 0 = pi, which every move of the zenith bulb
does, so their truth's gradient there is the jump's (issue 26), not the material's.

Measured at the session start's budget (coordinates on the canonical frame, numerical
Jacobians), 15 deg: zenith u median conductor 1108, plastic 190, satin_gold 350,
paper_white 47.9, against 0.013 / 0.011 / 0.012 / 0.011 at the next bulb; the conductor's
bulb term over its direct value p50 608.
"""

from __future__ import annotations

import argparse

import numpy as np

from _results import save_results
from robogonio.brdf import budget as B
from robogonio.brdf.reduction import directions
from robogonio.config import default_config
from robogonio.io.materials import load_material
from robogonio.plan import make_plan
from robogonio.plan.lights import light_positions

MATERIALS = ["conductor", "plastic", "rgl/satin_gold_rgb", "rgl/paper_white_rgb"]


def grid(step_deg):
    cfg = default_config()
    cams = make_plan(cfg, step_deg=step_deg).stops.cam2sample[:, :3, 3]
    bulbs = light_positions(cfg.lights)
    ci, bi = (a.ravel() for a in np.meshgrid(range(len(cams)), range(len(bulbs)), indexing="ij"))
    return cams[ci], bulbs[bi], bi


def direct(truth, cam, bulb, which, sigma, h=0.05):
    g = np.zeros((len(cam), 3))
    for a in range(3):
        d = np.eye(3)[a] * h
        p, m = ((cam + d, bulb), (cam - d, bulb)) if which == "cam" else (
            (cam, bulb + d), (cam, bulb - d))  # fmt: skip
        with np.errstate(divide="ignore", invalid="ignore"):
            g[:, a] = (np.log(truth(*directions(*p))[:, 0])
                       - np.log(truth(*directions(*m))[:, 0])) / (2 * h)  # fmt: skip
    return sigma * np.linalg.norm(g, axis=1)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--step-deg", type=float, default=15.0)
    ap.add_argument("--materials", default=",".join(MATERIALS))
    args = ap.parse_args()
    cam, bulb, bi = grid(args.step_deg)
    wi, wo = directions(cam, bulb)
    lv = B.UncertaintyLevels()
    res = {"step_deg": args.step_deg, "materials": {}}
    print(f"{'material':24s} {'zenith u':>9s} {'next u':>8s}  "
          f"{'bulb term / direct p5 p50 p95':>30s}  {'camera term / direct':>22s}")  # fmt: skip
    for name in args.materials.split(","):
        truth = load_material(name)
        f = truth(wi, wo)
        ok = (wi[:, 2] > 0.05) & (wo[:, 2] > 0.05) & np.all(f > 0, axis=1)
        n = len(f)
        inp = B.BudgetInputs(
            wi, wo, cam, bulb, f, np.repeat(ok[:, None], 3, 1), np.full((n, 3), 1e-3),
            np.full((n, 3), 0.3), np.full((n, 3), 0.5), 16000.0, np.full((n, 3), 1 / np.pi),
            np.full((n, 3), 1 / np.pi),
        )  # fmt: skip
        b = B.budget(inp, lv)
        zen, nxt = ok & (bi == bi.max()), ok & (bi == bi.max() - 1)
        row = {"zenith_u_median": float(np.median(b.combined[zen, 0])),
               "next_u_median": float(np.median(b.combined[nxt, 0]))}  # fmt: skip
        for term, which, sigma in (("bulb_direction", "bulb", lv.bulb_position_mm),
                                   ("camera_direction", "cam", lv.camera_position_mm)):  # fmt: skip
            want = direct(truth, cam[zen], bulb[zen], which, sigma)
            keep = want > 1e-9
            r = b.terms[term][zen, 0][keep] / want[keep]
            row[f"{term}_over_direct_p5_p50_p95"] = [
                round(float(v), 3) for v in np.percentile(r, [5, 50, 95])
            ]
        res["materials"][name] = row
        pb, pc = row["bulb_direction_over_direct_p5_p50_p95"], row[
            "camera_direction_over_direct_p5_p50_p95"]  # fmt: skip
        print(f"{name:24s} {row['zenith_u_median']:9.4f} {row['next_u_median']:8.4f}  "
              f"{pb[0]:9.2f} {pb[1]:6.2f} {pb[2]:6.2f}           "
              f"{pc[0]:6.2f} {pc[1]:6.2f} {pc[2]:6.2f}")  # fmt: skip
    save_results("zenith", res)


if __name__ == "__main__":
    main()
