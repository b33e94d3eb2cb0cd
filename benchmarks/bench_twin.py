"""Benchmark: twin captures per second, and a full default scan on the simulated rig.

Run:  .venv/bin/python benchmarks/bench_twin.py [--scale 0.125] [--no-full]

1. frames per second of ``camera.capture()`` at one pose (noise only, the radiance
   is cached) and with a new pose and bulb every frame (ray casting included);
2. a full default scan (7.5 deg grid: 276 stops x 13 bulbs, 3,284 captures after
   the left-out pairs) of the material through the real acquisition path: exposure
   control, dark frames, durable TIFF writes and the journal.
Writes benchmarks/results/twin.json.
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time
from pathlib import Path

from _results import save_results
from robogonio.acquire import AcquireOptions, acquire_twin
from robogonio.config import default_config
from robogonio.plan import make_plan
from robogonio.render.text import format_duration
from robogonio.rig.sim.twin import TwinParams, make_twin


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--scale", type=float, default=TwinParams().scale)
    ap.add_argument("--material", default="merl/gold-metallic-paint")
    ap.add_argument("--no-full", action="store_true", help="skip the full scan")
    args = ap.parse_args()
    cfg = default_config()
    plan = make_plan(cfg)
    params = TwinParams(scale=args.scale)
    tw = make_twin(cfg, "material", args.material, seed=1, params=params)
    h, w = tw.image_shape
    tw.robot.move_to_joints(plan.ik.joints[100])
    tw.lights.on(6)
    tw.camera.set_exposure(0.02)
    tw.camera.capture()
    n = 40
    t0 = time.perf_counter()
    for _ in range(n):
        tw.camera.capture()
    same = n / (time.perf_counter() - t0)
    t0 = time.perf_counter()
    for i in range(n):
        tw.robot.move_to_joints(plan.ik.joints[i * 5])
        tw.lights.on(1 + i % 12)
        tw.camera.capture()
    moving = n / (time.perf_counter() - t0)
    out = {
        "scale": args.scale,
        "image_px": [h, w],
        "cores": os.cpu_count(),
        "frames_per_s_same_pose": round(same, 1),
        "frames_per_s_new_pose": round(moving, 1),
    }
    print(
        f"twin at scale {args.scale} ({w} x {h} px): {same:.1f} frames/s at one pose, "
        f"{moving:.1f} frames/s with a new pose and bulb each frame"
    )
    if not args.no_full:
        with tempfile.TemporaryDirectory() as d:
            t0 = time.perf_counter()
            r = acquire_twin(
                plan,
                "material",
                Path(d) / "scan",
                material=args.material,
                seed=1,
                params=params,
                options=AcquireOptions(progress=True),
            )
            el = time.perf_counter() - t0
        out.update(
            {
                "full_scan_captures": r["captures"],
                "full_scan_s": round(el, 1),
                "captures_per_s": round(r["captures"] / el, 2),
            }
        )
        print(
            f"full default scan: {r['captures']} captures in {format_duration(el)} "
            f"({r['captures'] / el:.1f} captures/s, exposure control and writes included)"
        )
    save_results("twin", out)


if __name__ == "__main__":
    main()
