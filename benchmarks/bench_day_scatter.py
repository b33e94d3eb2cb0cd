"""Benchmark: what keeps a day's reference from a material's own: the reference's scatter
from capture to capture, and its cause on the twin.

Run:  .venv/bin/python benchmarks/bench_day_scatter.py [--material rgl/paper_blue_rgb]
      [--day-deg 7.5] [--material-deg 22.5] [--scale 0.125] [--sessions DIR] [--calibrated]

On the twin (nominal geometry): a Spectralon scan on the day reference's grid, and a material
scan with its own plan's Spectralon scan on the material's grid (kept in DIR, reused).
Prints:

- the day fit's leave-one-out error on each reference (per bulb, the median over bulbs);
- the material reduced against the day's reference, against the material reduced with its
  own plan's reference (same stops): the median relative difference per channel (with a day
  grid finer than the material's, what no interpolation leaves);
- the same with both plans' camera poses measured (the twin's true poses by stop, what an
  artifact calibration of each plan approaches): the material and its own reference through
  the material plan's, the day's reference through its own (``DayReference.poses``); and
  with the camera's intrinsics measured too (the truth's);
- with ``--calibrated``, the same with the geometry calibrated as a lab would: a
  checkerboard session (intrinsics, hand-eye by reprojection) and an artifact session on each
  plan (``calibrate_artifact_session``: the camera poses by stop), the material reduced
  through its plan's, the day's reference through its own (``day_reference``);
- from the twin's truth: how far each day reference capture's region of interest lies from
  the sample's centre (the robot's pose errors under nominal geometry), and the rms change of
  the bulb's irradiance (cos theta_i / r^2) between there and the centre, per bulb about its
  mean: a per-visit error that a same-stop reference shares with the material and a
  reference of other stops does not.

Writes benchmarks/results/day_scatter_{DAY}_{MATERIAL}.json.
"""

from __future__ import annotations

import argparse
import os
from pathlib import Path

import numpy as np

from _results import save_results
from robogonio.acquire import AcquireOptions, acquire_twin
from robogonio.acquire.session import Session, open_image
from robogonio.camera import plane_points
from robogonio.config import default_config, load_config
from robogonio.frames import invert_transform
from robogonio.io.calibration import CellCalibration
from robogonio.io.truth import read_capture_truth, read_truth
from robogonio.plan import make_plan
from robogonio.rig.sim.twin import TwinParams
from robogonio.workflows.reduce import DayReference, geometry_from, reduce_sessions


def _scan(root: Path, step: float, kind: str, args) -> Path:
    if not (root / "session.json").exists():
        acquire_twin(make_plan(default_config(), step_deg=step), kind, root,
                     material=args.material, seed=1, params=TwinParams(scale=args.scale),
                     options=AcquireOptions(progress=False))  # fmt: skip
    return root


def irradiance_scatter(root: Path) -> dict:
    """Each capture's region-of-interest centre on the sample (true pose, nominal pixels)
    and the bulb's irradiance there against the centre's.
    """
    cfg = load_config(root / "plan" / "rig.toml")
    t, captures = read_truth(root), read_capture_truth(root)
    base2sample = invert_transform(np.array(t["sample2base"]))
    bulbs = np.array(t["bulbs_sample_mm"])
    true = {c: np.array(v["cam2base"]) for c, v in captures.items()}
    with Session.open(root) as s:
        recs = s.captures()
    geo = geometry_from(cfg, open_image(root / recs[0].images[0]).shape[:2], None)
    rows = []
    for r in recs:
        nominal = geo.cam2sample(r.stop, r.flange2base)
        centre = (invert_transform(nominal) @ [0.0, 0.0, 0.0, 1.0])[None, :3]
        p = plane_points(
            geo.camera, base2sample @ true[int(r.capture)], geo.camera.project(centre)
        )[0]
        b = bulbs[r.light]

        def E(x, b=b):
            v = b - np.array([x[0], x[1], 0.0])
            d = np.linalg.norm(v)
            return v[2] / d**3

        rows.append((r.light, np.log(E(p) / E(np.zeros(2))), np.linalg.norm(p)))
    a = np.array(rows)
    about = np.concatenate(
        [a[a[:, 0] == b, 1] - a[a[:, 0] == b, 1].mean() for b in np.unique(a[:, 0])]
    )
    return {
        "offset_mm_median": float(np.median(a[:, 2])),
        "offset_mm_p90": float(np.percentile(a[:, 2], 90)),
        "ln_irradiance_rms_per_bulb": float(np.sqrt(np.mean(about**2))),
    }


def true_poses(root: Path) -> dict:
    """A session's true camera poses by stop (cam2sample), from the twin's truth: what an
    artifact calibration of its plan approaches (to its 0.25 mm).
    """
    t, captures = read_truth(root), read_capture_truth(root)
    base2sample = invert_transform(np.array(t["sample2base"]))
    with Session.open(root) as s:
        stop_of = {int(r.capture): int(r.stop) for r in s.captures()}
    return {stop_of[c]: base2sample @ np.array(v["cam2base"]) for c, v in captures.items()}


def calibrated(d: Path, mat: Path, coarse: Path, dense: Path, args) -> list:
    """The day reference against the same-stop one with the geometry calibrated: intrinsics
    and hand-eye from a checkerboard session, camera poses from an artifact session on each
    plan (on the same twin cell, seed 1, as the scans).
    """
    from robogonio.plan.calibration import calibration_plan
    from robogonio.workflows.calibration import (
        calibrate_artifact_session,
        calibrate_checkerboard_session,
        combined_calibration,
        twin_annotation,
    )
    from robogonio.workflows.reduce import day_reference

    cfg, params = default_config(), TwinParams(scale=args.scale)
    cb = d / "checkerboard"
    if not (cb / "calibration" / "handeye.json").exists():
        acquire_twin(
            calibration_plan(cfg, 20, seed=1),
            "checkerboard",
            cb,
            seed=1,
            params=params,
            options=AcquireOptions(progress=False, resume=(cb / "session.json").exists()),
        )
        calibrate_checkerboard_session(cb, method="reprojection")
    poses = {}
    for name, step in (("material", args.material_deg), ("day", args.day_deg)):
        art = d / f"artifact_{step:g}"
        poses[name] = art / "calibration" / "poses.json"
        if not poses[name].exists():
            _scan(art, step, "artifact", args)
            calibrate_artifact_session(art, twin_annotation(art), calibration=cb / "calibration")
    cal = combined_calibration(cb / "calibration", poses=poses["material"])
    own, _ = reduce_sessions(mat, coarse, calibration=cal)
    day, _ = reduce_sessions(mat, day_reference(dense, poses["day"]), calibration=cal)
    ok = day.valid & own.valid
    rel = np.abs(day.values / own.values - 1)
    return [float(np.median(rel[ok[:, c], c])) for c in range(rel.shape[1])]


def _plan_digest(root: Path) -> str:
    with Session.open(root) as s:
        return s.info["plan_digest"]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--material", default="rgl/paper_blue_rgb")
    ap.add_argument("--day-deg", type=float, default=7.5)
    ap.add_argument("--material-deg", type=float, default=22.5)
    ap.add_argument("--scale", type=float, default=0.125)
    ap.add_argument("--sessions", type=Path, default=Path("out/dayloo"))
    ap.add_argument("--calibrated", action="store_true", help="also with calibrated geometry")
    args = ap.parse_args()
    print(f"load {os.getloadavg()[0]:.2f}")
    d = args.sessions
    dense = _scan(d / f"spectralon_{args.day_deg:g}", args.day_deg, "spectralon", args)
    coarse = _scan(d / f"spectralon_{args.material_deg:g}", args.material_deg, "spectralon", args)
    mat = _scan(d / f"material_{args.material_deg:g}", args.material_deg, "material", args)
    res = {"args": {k: str(v) for k, v in vars(args).items()}}
    own, _ = reduce_sessions(mat, coarse)
    for name, ref in (("day", dense), ("own", coarse)):
        s, rep = reduce_sessions(mat, DayReference(ref))
        fit = rep["reference_of_another_plan"]
        ok = s.valid & own.valid
        rel = np.abs(s.values / own.values - 1)
        res[name] = {"leave_one_out_median": fit["leave_one_out_rel_rms_median"],
                     "vs_own_plan_reference_median": [float(np.median(rel[ok[:, c], c]))
                                                      for c in range(rel.shape[1])]}  # fmt: skip
        loo, diff = fit["leave_one_out_rel_rms_median"], res[name]["vs_own_plan_reference_median"]
        pct = " / ".join(f"{v:.2%}" for v in diff)
        print(f"{name} plan's reference as the day's: leave-one-out {loo:.2%} (median over bulbs); "
              f"against the material's own plan's reference {pct}")  # fmt: skip
    # Both plans' poses measured (here: the truth's): the material and its own reference
    # through the material plan's, the day's reference through its own; then the camera's
    # intrinsics too (the truth's), which project the region through the right camera.
    t = read_truth(mat)
    h, w = (int(v) for v in t["image_shape"])
    intrinsics = {
        "K": np.array(t["K"]),
        "distortion": np.array(t["distortion"]),
        "image_size": (w, h),
    }
    day_ref = DayReference(dense, poses=true_poses(dense))
    for key, extra in (("day_with_poses", {}), ("day_with_poses_and_intrinsics", intrinsics)):
        cal = CellCalibration(stop_cam2sample=true_poses(mat), stop_plan_digest=_plan_digest(mat),
                              **extra)  # fmt: skip
        own_t, _ = reduce_sessions(mat, coarse, calibration=cal)
        day_t, _ = reduce_sessions(mat, day_ref, calibration=cal)
        ok = day_t.valid & own_t.valid
        rel = np.abs(day_t.values / own_t.values - 1)
        res[key] = [float(np.median(rel[ok[:, c], c])) for c in range(rel.shape[1])]
        pct = " / ".join(f"{v:.2%}" for v in res[key])
        what = "poses" if not extra else "poses and the camera's intrinsics"
        print(f"day reference, both plans' {what} measured (the truth's): "
              f"against the material's own plan's reference {pct}")  # fmt: skip
    if args.calibrated:
        res["day_calibrated"] = calibrated(d, mat, coarse, dense, args)
        pct = " / ".join(f"{v:.2%}" for v in res["day_calibrated"])
        print("day reference, intrinsics, hand-eye and both plans' poses calibrated: "
              f"against the material's own plan's reference {pct}")  # fmt: skip
    res["irradiance"] = irr = irradiance_scatter(dense)
    print(
        f"day reference's regions lie {irr['offset_mm_median']:.2f} mm from the centre "
        f"(median; 90 %: {irr['offset_mm_p90']:.2f} mm); the bulb's irradiance there differs "
        f"by {irr['ln_irradiance_rms_per_bulb']:.2%} rms about each bulb's mean"
    )
    save_results(f"day_scatter_{args.day_deg:g}_{args.material_deg:g}", res)


if __name__ == "__main__":
    main()
