"""Benchmark: each scan's device floor and the software's share of its robot time.

Run:  .venv/bin/python benchmarks/bench_floor.py [--step-deg 15]
      [--kinds spectralon,material,mirror]

On the twin (scale 0.125, paper_blue): one session of each kind along the grid's plan, and
its modeled robot time split by ``robogonio.acquire.modeled_robot_time`` into the floor
(moves, settling, bulb switching, kept exposures and readouts at the devices' stated values)
and the software's share (trial exposures, retakes, waits, and the computation and writing
between captures that the runner measured; the twin's rendering excluded). Prints the wall
and CPU time of each acquisition beside it. Writes benchmarks/results/floor_{STEP}deg.json
(the rows of kinds not run kept from its last run).
"""

from __future__ import annotations

import argparse
import json
import os
import tempfile
import time
from pathlib import Path

from _results import save_results
from robogonio.acquire import AcquireOptions, acquire_twin, modeled_robot_time
from robogonio.config import default_config
from robogonio.plan import make_plan
from robogonio.rig.sim.twin import TwinParams


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--step-deg", type=float, default=15.0)
    ap.add_argument("--kinds", default="spectralon,material,mirror")
    ap.add_argument("--material", default="rgl/paper_blue_rgb")
    args = ap.parse_args()
    plan = make_plan(default_config(), step_deg=args.step_deg)
    print(f"load {os.getloadavg()[0]:.2f}; {args.step_deg:g} deg grid, {args.material}")
    out = {"step_deg": args.step_deg, "material": args.material, "rows": []}
    with tempfile.TemporaryDirectory() as d:
        for kind in args.kinds.split(","):
            root = Path(d) / kind
            t, c = time.perf_counter(), time.process_time()
            acquire_twin(plan, kind, root, material=args.material, params=TwinParams(),
                         options=AcquireOptions(progress=False))  # fmt: skip
            wall, cpu = time.perf_counter() - t, time.process_time() - c
            m = modeled_robot_time(plan, kind, root)
            row = {"kind": kind, "wall_s": wall, "cpu_s": cpu, **m}
            out["rows"].append(row)
            per = m["computation_s"] / max(m["frames"], 1) * 1e3
            print(f"{kind:10s} floor {m['floor_s']:7.1f} s, software {m['software_s']:6.1f} s "
                  f"({m['software_share']:.1%}: trials {m['trial_exposure_s']:.1f} s, "
                  f"computation {m['computation_s']:.1f} s = {per:.0f} ms a frame, retakes "
                  f"{m['retake_s']:.1f} s, waits {m['waits_s']:.1f} s); acquisition "
                  f"{wall:.1f} s wall, {cpu:.1f} s CPU")  # fmt: skip
    # Rows of kinds not run this time are kept from the file's last run of the same grid.
    name = f"floor_{args.step_deg:g}deg"
    path = Path(__file__).parent / "results" / f"{name}.json"
    if path.exists():
        old = json.loads(path.read_text())
        if old.get("material") == args.material:
            ran = {r["kind"] for r in out["rows"]}
            out["rows"] = [r for r in old["rows"] if r["kind"] not in ran] + out["rows"]
    save_results(name, out)


if __name__ == "__main__":
    main()
