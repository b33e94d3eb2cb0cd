"""Benchmark: bulb positions through the mirror over seeded twin trials.

Run:  .venv/bin/python benchmarks/bench_bulbs.py [--trials 50] [--step 15] [--poses perturbed]
      .venv/bin/python benchmarks/bench_bulbs.py --trials 10 --poses artifact

Each trial acquires a mirror session on a twin (seeded: bulbs 1.5 mm sigma from
nominal, robot errors, true intrinsics used as calibrated) along the
trajectory of ``--step`` deg, every bulb seen from each stop where its
reflection is in view of the 300 mm mirror. Camera poses:
``--poses artifact`` runs the full chain (an artifact session of the same
plan, calibrated by ``calibrate_artifact_session``); ``--poses perturbed``
takes the true poses with independent errors of the size the artifact
benchmark measures (0.025 deg and 0.15 mm rms per axis group), which is
cheaper; ``--poses robot`` uses the robot's reported pose and the true
mounting (what a cell without the artifact gets).
Reported: median and 90th percentile of the bulb position error (mm), split
into its radial part (along the direction from the sample centre, where the
rays through a mirror of 300 mm at 1 m meet at less than 17 deg) and its
tangential part, the direction error seen from the sample centre (deg), and
the triangulation residual. Writes benchmarks/results/bulbs_<poses>.json.
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from _results import save_results
from robogonio.acquire import AcquireOptions, acquire_twin
from robogonio.calib.intrinsics import CameraIntrinsics
from robogonio.config import default_config
from robogonio.frames import invert_transform, transform_from_rotation
from robogonio.plan import make_plan
from robogonio.rig.sim.twin import TwinParams
from robogonio.workflows.calibration import (
    calibrate_artifact_session,
    calibrate_mirror_session,
    twin_annotation,
)


def _calibration(root, truth, handeye=False):
    h, w = truth["image_shape"]
    cal = root / "calibration"
    cal.mkdir(exist_ok=True)
    intr = CameraIntrinsics(
        K=np.array(truth["K"]), distortion=np.array(truth["distortion"]), image_size=(w, h)
    )
    (cal / "intrinsics.json").write_text(json.dumps(intr.to_dict()))
    if handeye:
        (cal / "handeye.json").write_text(json.dumps({"cam2flange": truth["cam2flange"]}))


def _perturbed_poses(root, seed, path):
    truth = json.loads((root / "truth" / "truth.json").read_text())
    s2b = np.array(truth["sample2base"])
    rng = np.random.default_rng([seed, 55])
    caps = [json.loads(x) for x in (root / "truth" / "captures.jsonl").read_text().splitlines()]
    stops = {}
    from robogonio.acquire.session import Session

    with Session.open(root) as s:
        stop_of = {r.capture: r.stop for r in s.captures()}
    for c in caps:
        st = stop_of[c["capture"]]
        if st in stops:
            continue
        c2s = invert_transform(s2b) @ np.array(c["cam2base"])
        d = transform_from_rotation(
            Rotation.from_rotvec(np.radians(rng.normal(0, 0.025 / np.sqrt(3), 3))),
            rng.normal(0, 0.15 / np.sqrt(3), 3),
        )
        stops[st] = (c2s @ d).tolist()
    poses = [{"stop": st, "ok": True, "cam2sample": T} for st, T in stops.items()]
    path.write_text(json.dumps({"method": "sphere-artifact", "poses": poses}))


def trial(plan, seed, mode, work: Path):
    m = work / f"m{seed}"
    acquire_twin(
        plan, "mirror", m, seed=seed, params=TwinParams(), options=AcquireOptions(progress=False)
    )
    truth = json.loads((m / "truth" / "truth.json").read_text())
    _calibration(m, truth, handeye=(mode == "robot"))
    poses = None
    if mode == "artifact":
        a = work / f"a{seed}"
        acquire_twin(
            plan,
            "artifact",
            a,
            seed=seed,
            params=TwinParams(),
            options=AcquireOptions(progress=False),
        )
        _calibration(a, truth)
        calibrate_artifact_session(a, twin_annotation(a))
        poses = a / "calibration" / "poses.json"
    elif mode == "perturbed":
        poses = work / f"p{seed}.json"
        _perturbed_poses(m, seed, poses)
    fits, _ = calibrate_mirror_session(m, poses=poses)
    tb = np.array(truth["bulbs_sample_mm"])
    rows = []
    for f in fits:
        if f.position is None or f.status == "nominal":
            continue
        e = f.position - tb[f.bulb]
        u = tb[f.bulb] / np.linalg.norm(tb[f.bulb])
        a = f.position / np.linalg.norm(f.position)
        rows.append(
            {
                "bulb": f.bulb,
                "status": f.status,
                "error_mm": float(np.linalg.norm(e)),
                "radial_mm": float(abs(e @ u)),
                "tangential_mm": float(np.linalg.norm(e - (e @ u) * u)),
                "direction_deg": float(np.degrees(np.arccos(np.clip(a @ u, -1, 1)))),
                "rms_mm": f.rms_mm,
                "std_mm": f.std_mm,
                "radial_std_mm": f.radial_std_mm,
                "tangential_std_mm": f.tangential_std_mm,
                "direction_std_deg": f.direction_std_deg,
                "views": len(f.views),
            }
        )
    missing = [f.bulb for f in fits if f.status == "nominal"]
    return rows, missing


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--trials", type=int, default=50)
    ap.add_argument("--step", type=float, default=15.0)
    ap.add_argument("--poses", choices=("perturbed", "artifact", "robot"), default="perturbed")
    args = ap.parse_args()
    cfg = default_config()
    plan = make_plan(cfg, step_deg=args.step)
    t0 = time.perf_counter()
    rows, missing = [], []
    with tempfile.TemporaryDirectory() as tmp:
        for s in range(args.trials):
            r, miss = trial(plan, s, args.poses, Path(tmp))
            rows += r
            missing += miss
            print(
                f"  trial {s}: median error {np.median([x['error_mm'] for x in r]):.2f} mm, "
                f"tangential {np.median([x['tangential_mm'] for x in r]):.3f} mm, "
                f"bulbs not triangulated {miss}",
                flush=True,
            )
    dt = time.perf_counter() - t0
    print(
        f"bulbs through the mirror: {args.trials} trials, {args.step:g} deg trajectory, "
        f"camera poses: {args.poses}; goal 1 mm"
    )
    table = {}
    for key, label in (
        ("error_mm", "position error mm"),
        ("radial_mm", "  radial part mm"),
        ("tangential_mm", "  tangential part mm"),
        ("direction_deg", "direction error deg"),
        ("rms_mm", "triangulation rms mm"),
        ("std_mm", "reported std mm"),
        ("radial_std_mm", "  radial std mm"),
        ("direction_std_deg", "  direction std deg"),
    ):
        v = np.array([x[key] for x in rows])
        table[key] = {
            "median": round(float(np.median(v)), 4),
            "p90": round(float(np.percentile(v, 90)), 4),
            "max": round(float(np.max(v)), 4),
        }
        print(
            f"{label:24s} median {table[key]['median']:8.3f}  p90 {table[key]['p90']:8.3f}  "
            f"max {table[key]['max']:8.3f}"
        )
    # Do the reported uncertainties cover the errors? (Within 2 std: 95 % for a Gaussian.)
    cover = {
        "radial_within_2_std": float(
            np.mean([x["radial_mm"] <= 2 * x["radial_std_mm"] for x in rows])
        ),
        "direction_within_2_std": float(
            np.mean([x["direction_deg"] <= 2 * x["direction_std_deg"] for x in rows])
        ),
    }
    table["coverage"] = cover
    # The bulbs one view fixes (the zenith bulb on a coarse grid) apart from the others.
    for name, keep in (("one view", lambda x: x["views"] == 1), ("more", lambda x: x["views"] > 1)):
        sub = [x for x in rows if keep(x)]
        if sub:
            z = np.array([x["direction_deg"] / x["direction_std_deg"] for x in sub])
            table[f"direction_{name.replace(' ', '_')}"] = {
                "bulbs": len(sub),
                "error_median_deg": round(float(np.median([x["direction_deg"] for x in sub])), 4),
                "std_median_deg": round(float(np.median([x["direction_std_deg"] for x in sub])), 4),
                "within_2_std": round(float(np.mean(z <= 2)), 3),
            }
            t = table[f"direction_{name.replace(' ', '_')}"]
            print(f"  bulbs seen in {name:8s}: {t['bulbs']:3d}, direction error median "
                  f"{t['error_median_deg']:.4f} deg, std {t['std_median_deg']:.4f} deg, within 2 "
                  f"std {t['within_2_std']:.0%}")  # fmt: skip
    statuses = [x["status"] for x in rows]
    table["arch_constrained"] = statuses.count("arch-constrained")
    print(
        f"errors within two reported std: radial {cover['radial_within_2_std']:.0%}, direction "
        f"{cover['direction_within_2_std']:.0%}; arch-constrained {table['arch_constrained']} of "
        f"{len(rows)}; goal every bulb within 2 mm, median under 1 mm, direction under 0.05 deg"
    )
    bulbs_missing = sorted(set(missing))
    print(
        f"bulbs measured: {len(rows)} of {len(rows) + len(missing)}; kept nominal: "
        f"{bulbs_missing}; {dt / args.trials:.1f} s per trial"
    )
    save_results(
        f"bulbs_{args.poses}",
        {"args": vars(args), "table": table, "missing": missing},
    )


if __name__ == "__main__":
    main()
