"""Benchmark: time and peak memory of Liang and Mao's hand-eye against the number of poses.

Run:  .venv/bin/python benchmarks/bench_handeye_scale.py [--poses 10 114 300 1000]

Every pair of poses is a motion, so n poses give n (n - 1) / 2 motions. Each size runs in a
fresh process (peak resident memory from ``getrusage``; the baseline of a process that only
imports is printed beside it); the data are exact robot poses and board poses with 0.05 deg /
0.2 mm noise, and the error against the true camera-to-flange is printed too. Goal (issue 12):
time and memory at most linear in the pairs, 1,000 poses in under 10 s and 500 MB.
Writes benchmarks/results/handeye_scale.json.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys

from _results import save_results

CHILD = r"""
import json, resource, sys, time
import numpy as np
from scipy.spatial.transform import Rotation
from robogonio.calib.handeye import hand_eye
from robogonio.frames import invert_transform, rotation_angle_between, transform_from_rotation

n = int(sys.argv[1])
rng = np.random.default_rng(n)
X = transform_from_rotation(Rotation.from_rotvec([0.02, -0.03, 0.01]), [2.0, -1.5, 121.0])
board = transform_from_rotation(Rotation.from_rotvec([0, 0, 0.3]), [550.0, 0, 75])
R = Rotation.from_rotvec(rng.normal(0, 0.5, (n, 3))) * Rotation.from_euler("y", 180, degrees=True)
F = np.stack([transform_from_rotation(r, p) for r, p in
              zip(R, rng.uniform([400, -200, 300], [700, 200, 600], (n, 3)))])
T = invert_transform(F @ X) @ board
dR = Rotation.from_rotvec(np.radians(rng.normal(0, 0.05, (n, 3)))).as_matrix()
T[:, :3, :3] = dR @ T[:, :3, :3]
T[:, :3, 3] += rng.normal(0, 0.2, (n, 3))
base = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
t0 = time.perf_counter()
r = hand_eye(F, T, "liang-mao")
dt = time.perf_counter() - t0
peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
print(json.dumps({"poses": n, "pairs": n * (n - 1) // 2, "seconds": dt, "peak_mb": peak,
                  "before_mb": base,
                  "error_deg": float(np.degrees(rotation_angle_between(r.cam2flange, X))),
                  "error_mm": float(np.linalg.norm(r.cam2flange[:3, 3] - X[:3, 3]))}))
"""


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--poses", type=int, nargs="+", default=[10, 114, 300, 1000])
    args = ap.parse_args()
    rows = []
    print(
        f"{'poses':>6} {'pairs':>8} {'s':>7} {'us/pair':>8} {'peak MB':>8} {'import MB':>9}"
        f" {'err deg':>8} {'err mm':>7}"
    )
    for n in args.poses:
        out = subprocess.run(
            [sys.executable, "-c", CHILD, str(n)], check=True, capture_output=True, text=True
        ).stdout
        r = json.loads(out)
        rows.append(r)
        print(
            f"{n:6d} {r['pairs']:8d} {r['seconds']:7.3f} {1e6 * r['seconds'] / r['pairs']:8.2f}"
            f" {r['peak_mb']:8.0f} {r['before_mb']:9.0f} {r['error_deg']:8.4f}"
            f" {r['error_mm']:7.3f}"
        )
    save_results("handeye_scale", {"rows": rows})


if __name__ == "__main__":
    main()
