"""Benchmark: camera poses from the sphere artifact over seeded twin trials.

Run:  .venv/bin/python benchmarks/bench_artifact.py [--trials 50] [--step 15] [--scale 0.125]

Each trial acquires an artifact session on a twin (seeded: robot kinematic
errors, true mounting and intrinsics with distortion) along the measurement
trajectory of ``--step`` deg, annotates the first image from the truth (as an
operator would click the sphere centres), and tracks every pose starting from
the nominal camera-to-flange. Two intrinsics: the true ones (as calibrated:
the pose estimator's own accuracy) and the true ones with the focal lengths
0.5 % and the principal point 2 px off (what Zhang's method reaches on these
small images), followed by the joint intrinsics refinement over the artifact
views (all four parameters, or the focal lengths alone with the principal point held),
and a principal point 1 px off. Reported: median and 90th percentile angular (deg) and
position (mm) error of the camera poses against the truth, the ray error (the largest angle
between the camera rays through the middle half of the image from the estimated and the
true (K, pose) pair: what the bulb calibration and the region of interest use), failed
images, misfit.
Writes benchmarks/results/artifact.json.
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
from pathlib import Path

import numpy as np

from _results import save_results
from robogonio.acquire import AcquireOptions, acquire_twin
from robogonio.calib.artifact import refine_intrinsics
from robogonio.calib.intrinsics import CameraIntrinsics
from robogonio.config import default_config
from robogonio.plan import make_plan
from robogonio.rig.sim.twin import TwinParams
from robogonio.workflows.calibration import calibrate_artifact_session, twin_annotation
from robogonio.workflows.score import pose_errors_against_truth


def trial(plan, seed, scale, work: Path):
    root = work / f"a{seed}"
    acquire_twin(
        plan,
        "artifact",
        root,
        seed=seed,
        params=TwinParams(scale=scale),
        options=AcquireOptions(progress=False),
    )
    truth = json.loads((root / "truth" / "truth.json").read_text())
    K, dist = np.array(truth["K"]), np.array(truth["distortion"])
    h, w = truth["image_shape"]
    res = {}
    off = K + np.array([[0.005 * K[0, 0], 0, 2], [0, 0.005 * K[1, 1], -2], [0, 0, 0]])
    pp = K + np.array([[0, 0, 1.0], [0, 0, -1.0], [0, 0, 0]])
    for name, Kc, refine in (
        ("true K", K, None),
        ("K 0.5 % off, refined", off, "all"),
        ("K 0.5 % off, f refined", off, "focal"),
        ("pp 1 px off", pp, None),
        ("pp 1 px off, f refined", pp, "focal"),
    ):
        cal = work / f"cal{seed}"
        cal.mkdir(exist_ok=True)
        intr = CameraIntrinsics(K=Kc, distortion=dist, image_size=(w, h))
        (cal / "intrinsics.json").write_text(json.dumps(intr.to_dict()))
        fits, out = calibrate_artifact_session(root, twin_annotation(root), calibration=cal)
        if refine:
            Kc, fits, _ = refine_intrinsics(fits, Kc, principal_point=refine == "all")
        e = pose_errors_against_truth(root, fits, Kc)
        res[name] = {
            "angle_deg": e["angle_deg"].tolist(),
            "position_mm": e["position_mm"].tolist(),
            "ray_deg": e["ray_deg"].tolist(),
            "failed": len(out["failed"]),
            "rms_px": [f.rms_px for f in fits if f.ok],
            "std_deg": [f.std_deg for f in fits if f.ok],
        }
    return res


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--trials", type=int, default=50)
    ap.add_argument("--step", type=float, default=15.0)
    ap.add_argument("--scale", type=float, default=0.125)
    args = ap.parse_args()
    cfg = default_config()
    plan = make_plan(cfg, step_deg=args.step)
    t0 = time.perf_counter()
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for s in range(args.trials):
            rows.append(trial(plan, s, args.scale, Path(tmp)))
            r = rows[-1]["true K"]
            print(
                f"  trial {s}: median {np.median(r['angle_deg']):.4f} deg "
                f"{np.median(r['position_mm']):.3f} mm, failed {r['failed']}",
                flush=True,
            )
    dt = time.perf_counter() - t0
    h, w = round(cfg.camera.height_px * args.scale), round(cfg.camera.width_px * args.scale)
    print(
        f"camera poses from the artifact: {args.trials} trials x {len(plan.stops)} images "
        f"({w} x {h} px), goals 0.05 deg and 0.2 mm (median)"
    )
    print(
        f"{'intrinsics':24s} {'deg med':>8s} {'deg p90':>8s} {'mm med':>8s} {'mm p90':>8s} "
        f"{'ray med':>8s} {'ray p90':>8s} {'failed':>9s} {'rms px':>7s}"
    )
    table = {}
    for name in rows[0]:
        a = np.concatenate([r[name]["angle_deg"] for r in rows])
        p = np.concatenate([r[name]["position_mm"] for r in rows])
        ray = np.concatenate([r[name]["ray_deg"] for r in rows])
        rms = np.concatenate([r[name]["rms_px"] for r in rows])
        failed = sum(r[name]["failed"] for r in rows)
        table[name] = {
            "angle_median_deg": round(float(np.median(a)), 4),
            "angle_p90_deg": round(float(np.percentile(a, 90)), 4),
            "position_median_mm": round(float(np.median(p)), 3),
            "position_p90_mm": round(float(np.percentile(p, 90)), 3),
            "ray_median_deg": round(float(np.median(ray)), 4),
            "ray_p90_deg": round(float(np.percentile(ray, 90)), 4),
            "failed_images": failed,
            "images": len(a) + failed,
            "median_rms_px": round(float(np.median(rms)), 3),
        }
        t = table[name]
        print(
            f"{name:24s} {t['angle_median_deg']:8.4f} {t['angle_p90_deg']:8.4f} "
            f"{t['position_median_mm']:8.3f} {t['position_p90_mm']:8.3f} "
            f"{t['ray_median_deg']:8.4f} {t['ray_p90_deg']:8.4f} "
            f"{failed:4d}/{t['images']:<4d} {t['median_rms_px']:6.3f}"
        )
    print(f"{dt / args.trials:.1f} s per trial (acquisition included)")
    save_results("artifact", {"args": vars(args), "table": table})


if __name__ == "__main__":
    main()
