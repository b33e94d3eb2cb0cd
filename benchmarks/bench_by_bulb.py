"""Benchmark: a demo's samples against the truth, bulb by bulb, and the twin's panel where
the zenith bulb lights it.

Run:  .venv/bin/python benchmarks/bench_by_bulb.py DEMO_DIR [DEMO_DIR ...]
      [--material rgl/paper_blue_rgb] [--seed 0]

For each demo folder (``robogonio demo --out DEMO_DIR``): the signed and absolute median
relative error of the valid samples against the material's truth, for the zenith bulb (the
theta_i = 0 samples), bulb 1 (the lowest bulb the mirror can see) and the others, and which
bulbs the mirror calibration kept nominal. Then the twin's Spectralon panel against the PTFE
model at theta_i = 0 for the demo's seed: the departure the theta_i = 0 samples carry.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from robogonio.config import default_config
from robogonio.io.materials import load_material
from robogonio.io.samples import read_samples
from robogonio.rig.sim.twin import TwinParams, make_twin


def _pct(v) -> str:
    return " / ".join(f"{x:+.2%}" for x in v)


def by_bulb(folder: Path, truth, zenith: int) -> None:
    s = read_samples(folder / "samples.csv")
    light = np.loadtxt(folder / "samples.csv", delimiter=",", skiprows=1, usecols=2).astype(int)
    with np.errstate(divide="ignore", invalid="ignore"):
        rel = s.values / truth(s.wi, s.wo) - 1
    nominal = json.loads((folder / "sessions/mirror/calibration/bulbs.json").read_text())
    print(f"{folder}: bulbs kept nominal {nominal['nominal_bulbs']}")
    groups = (("zenith bulb", light == zenith), ("bulb 1", light == 1),
              ("the others", (light != zenith) & (light != 1)))  # fmt: skip
    for name, m in groups:
        ok = m[:, None] & s.valid & np.isfinite(rel)
        med = [float(np.median(rel[ok[:, c], c])) for c in range(rel.shape[1])]
        absm = [float(np.median(np.abs(rel[ok[:, c], c]))) for c in range(rel.shape[1])]
        print(f"  {name:11s} {int(m.sum()):5d} samples: signed median {_pct(med)}, "
              f"absolute median {' / '.join(f'{x:.2%}' for x in absm)}")  # fmt: skip


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("demos", nargs="+", type=Path)
    ap.add_argument("--material", default="rgl/paper_blue_rgb")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    cfg = default_config()
    truth = load_material(args.material)
    for d in args.demos:
        by_bulb(d, truth, cfg.lights.top_bulb)
    panel = make_twin(cfg, "spectralon", seed=args.seed, params=TwinParams(scale=0.02))
    ref = panel.scene.reference
    th = np.radians([0.0, 15.0, 30.0, 45.0, 60.0, 75.0])
    wo = np.stack([np.sin(th), np.zeros_like(th), np.cos(th)], -1)
    wi = np.broadcast_to([0.0, 0.0, 1.0], wo.shape)
    dev = ref(wi, wo) / np.asarray(ref.base(wi, wo)) - 1
    print(f"the twin's panel over the PTFE model at theta_i = 0 (seed {args.seed}):")
    for t, row in zip(np.degrees(th), dev, strict=True):
        print(f"  theta_o {t:4.0f} deg: {_pct(row)}")


if __name__ == "__main__":
    main()
