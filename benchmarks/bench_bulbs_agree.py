"""Benchmark: the bulbs against each other without the truth, and against the truth.

Run:  .venv/bin/python benchmarks/bench_bulbs_agree.py DEMO_DIR [--material NAME]

DEMO_DIR is a finished ``robogonio demo`` folder. Its material and Spectralon sessions are
reduced again with its ``calibration.json``; printed per bulb: the truth-free check
(``robogonio.brdf.consistency.bulb_agreement``: pairs, offset per channel, its standard
errors, the samples' stated uncertainty, the verdict), and the median of the samples'
value over the twin's truth at their reported directions, per channel (what the check
should find). Writes benchmarks/results/bulbs_agree.json.

Measured on the 15 deg demo (paper_blue, seed 0, scale 0.125): 5 bulbs (2, 4, 8, 10, 12)
share configurations with others, none is flagged (bulb 2 +2.4 % R at 7 standard errors
against a stated 3.4 %); against the truth every bulb lies within -1.0 and +1.3 %, the
zenith bulb (12) at -0.02 / -0.62 / -1.01 %.
"""

from __future__ import annotations

import argparse
import json
import os
from pathlib import Path

import numpy as np

from _results import save_results
from robogonio.brdf.consistency import bulb_agreement
from robogonio.io.materials import load_material
from robogonio.workflows.reduce import reduce_sessions


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("demo", type=Path)
    ap.add_argument("--material", default=None, help="default: the demo's own")
    args = ap.parse_args()
    d = args.demo
    material = args.material or json.loads((d / "summary.json").read_text())["material"]
    s, _ = reduce_sessions(d / "sessions" / "material", d / "sessions" / "spectralon",
                           d / "calibration.json")  # fmt: skip
    check = bulb_agreement(s)
    f = np.asarray(load_material(material)(s.wi, s.wo), float)
    ok = s.valid & (f > 0)
    ratio = np.where(ok, s.values / np.where(f > 0, f, 1.0) - 1, np.nan)
    print(f"load {os.getloadavg()[0]:.2f}; {material}: {check['says']}")
    print(f"{'bulb':>4s} {'pairs':>5s} {'offset %':>22s} {'z':>20s} {'stated u %':>20s} "
          f"{'vs truth, median %':>22s}")  # fmt: skip
    truth = {}
    for b in np.unique(s.light):
        m = s.light == b
        med = [float(np.nanmedian(ratio[m, c])) for c in range(3)]
        truth[str(int(b))] = med
        r = check["bulbs"].get(str(int(b)))
        cells = ("", "", "") if r is None else (
            " / ".join(f"{100 * v:+.2f}" for v in r["offset_rel"]),
            " / ".join(f"{v:+.1f}" for v in r["z"]),
            " / ".join(f"{100 * v:.2f}" for v in r["stated_rel_unc"]),
        )  # fmt: skip
        print(f"{int(b):4d} {'' if r is None else r['pairs']:>5} {cells[0]:>22s} {cells[1]:>20s} "
              f"{cells[2]:>20s} {' / '.join(f'{100 * v:+.2f}' for v in med):>22s}")  # fmt: skip
    save_results("bulbs_agree", {"demo": str(d), "material": material, "check": check,
                                 "median_vs_truth": truth})  # fmt: skip


if __name__ == "__main__":
    main()
