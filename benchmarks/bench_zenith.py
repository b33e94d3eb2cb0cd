"""Benchmark: the zenith bulb's uncertainty against its neighbour's and its direct value.

Run:  .venv/bin/python benchmarks/bench_zenith.py [--step-deg 15] [--materials a,b,...]

Every (stop, bulb) pair of a nominal plan, valued by the material's truth, goes through the
budget (``robogonio.brdf.budget``) with the stated levels. Printed per material: the median
combined uncertainty of the zenith bulb's samples (every theta_i = 0 sample) and of the
bulb next to it, and the zenith samples' bulb-direction and camera-pose terms over their
direct construction (the bulb position's sigma times the truth's own gradient by central
differences; the camera pose's error traced through the true camera's ray to the sample,
``robogonio.workflows.score.pose_term_from_truth``), as the 5th, 50th and 95th
percentiles, and what the samples outside 2x weigh (their term over their combined
uncertainty, the largest). Writes benchmarks/results/zenith.json.

The neural fits are one continuous function since their phi_d is no longer folded (a fold
made every zenith move jump, and their direct values meaningless): paper_white's bulb term
over its direct value p5 0.97, p50 1.09, p95 3.65; satin_gold 0.75 / 0.94 / 1.36.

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
from robogonio.workflows.score import plan_budget_inputs, pose_term_from_truth

MATERIALS = ["conductor", "plastic", "rgl/satin_gold_rgb", "rgl/paper_white_rgb"]


def direct(truth, cam, bulb, sigma, h=0.05):
    """The bulb's term built from the truth: sigma |d ln f / d bulb| by central differences."""
    g = np.zeros((len(cam), 3))
    for a in range(3):
        d = np.eye(3)[a] * h
        p, m = (cam, bulb + d), (cam, bulb - d)
        with np.errstate(divide="ignore", invalid="ignore"):
            g[:, a] = (np.log(truth(*directions(*p))[:, 0])
                       - np.log(truth(*directions(*m))[:, 0])) / (2 * h)  # fmt: skip
    return sigma * np.linalg.norm(g, axis=1)


def one(plan, truth, lv, image_slope: bool) -> dict:
    """The zenith row of one material: without the images, or with their slope."""
    inp, bi = plan_budget_inputs(plan, truth, image_slope)
    cam, bulb, ok = inp.cam, inp.bulb, inp.valid[:, 0]
    b = B.budget(inp, lv)
    zen, nxt = ok & (bi == bi.max()), ok & (bi == bi.max() - 1)
    row = {"zenith_u_median": float(np.median(b.combined[zen, 0])),
           "next_u_median": float(np.median(b.combined[nxt, 0]))}  # fmt: skip
    stated = np.diag([np.radians(lv.camera_angle_deg) ** 2] * 3 + [lv.camera_position_mm**2] * 3)
    for term, want in (
        ("bulb_direction", direct(truth, cam[zen], bulb[zen], lv.bulb_position_mm)),
        ("camera_pose", pose_term_from_truth(truth, cam[zen], bulb[zen], stated)),
    ):
        keep = want > 1e-9
        r = b.terms[term][zen, 0][keep] / want[keep]
        row[f"{term}_over_direct_p5_p50_p95"] = [
            round(float(v), 3) for v in np.percentile(r, [5, 50, 95])
        ]
        row[f"{term}_within_2x"] = round(float(np.mean((r > 0.5) & (r < 2))), 4)
        # What the samples outside 2x weigh: their term over their combined uncertainty.
        out = ~((r > 0.5) & (r < 2))
        share = b.terms[term][zen, 0][keep] / b.combined[zen, 0][keep]
        row[f"{term}_outside_2x_largest_share_of_u"] = round(
            float(np.max(share[out], initial=0)), 5
        )
    return row


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--step-deg", type=float, default=15.0)
    ap.add_argument("--materials", default=",".join(MATERIALS))
    args = ap.parse_args()
    plan = make_plan(default_config(), step_deg=args.step_deg)
    lv = B.UncertaintyLevels.stated()
    res = {"step_deg": args.step_deg, "materials": {}}
    print(f"{'material':24s} {'images':>7s} {'zenith u':>9s} {'next u':>8s}  "
          f"{'bulb term / direct p5 p50 p95':>30s}  {'camera pose / direct':>22s} "
          f"{'within 2x':>9s}")  # fmt: skip
    for name in args.materials.split(","):
        truth = load_material(name)
        rows = {"without": one(plan, truth, lv, False), "slope": one(plan, truth, lv, True)}
        res["materials"][name] = rows
        for how, row in rows.items():
            pb, pc = row["bulb_direction_over_direct_p5_p50_p95"], row[
                "camera_pose_over_direct_p5_p50_p95"]  # fmt: skip
            print(f"{name:24s} {how:>7s} {row['zenith_u_median']:9.4f} "
                  f"{row['next_u_median']:8.4f}  {pb[0]:9.2f} {pb[1]:6.2f} {pb[2]:6.2f}"
                  f"           {pc[0]:6.2f} {pc[1]:6.2f} {pc[2]:6.2f} "
                  f"{100 * row['camera_pose_within_2x']:8.0f}%  bulb within 2x "
                  f"{100 * row['bulb_direction_within_2x']:3.0f}%, outside it at most "
                  f"{100 * row['bulb_direction_outside_2x_largest_share_of_u']:.1f} % "
                  "of u")  # fmt: skip
    save_results("zenith", res)


if __name__ == "__main__":
    main()
