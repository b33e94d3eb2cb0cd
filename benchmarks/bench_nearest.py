"""Benchmark: the 1-NN fill as a whole command against a plain script doing the same job.

Run:  .venv/bin/python benchmarks/bench_nearest.py [--samples 3900] [--runs 5]

Both read the same samples CSV (random pairs over the hemisphere of the ``plastic`` model)
and write a MERL binary: ``robogonio fill S.csv --method nearest`` (each sample also
searched as its reciprocal pair, partner cells shared, the albedo check, an fsynced write),
and a script written the obvious way with numpy and scipy's cKDTree (bin centres by
the Rusinkiewicz inverse, both vectors rotated to the light's azimuth, one query per cell,
no reciprocity). Whole processes, best and median of ``--runs``. Goal (issue 12): the
command at least 3x faster than the script. Writes benchmarks/results/nearest.json.
"""

from __future__ import annotations

import argparse
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from _results import save_results

PLAIN = r"""
import sys
import numpy as np
from scipy.spatial import cKDTree

data = np.genfromtxt(sys.argv[1], delimiter=",", names=True)
def vec(t, p):
    t, p = np.radians(t), np.radians(p)
    return np.stack([np.sin(t) * np.cos(p), np.sin(t) * np.sin(p), np.cos(t)], -1)
def canon(wi, wo):
    a = np.pi / 2 - np.arctan2(wi[:, 1], wi[:, 0])
    c, s = np.cos(a), np.sin(a)
    rot = lambda v: np.stack([c * v[:, 0] - s * v[:, 1], s * v[:, 0] + c * v[:, 1], v[:, 2]], -1)
    wi, wo = rot(wi), rot(wo)
    wo[:, 0] = np.abs(wo[:, 0])
    return np.hstack([wi, wo])
wi = vec(data["theta_i_deg"], data["phi_i_deg"])
wo = vec(data["theta_o_deg"], data["phi_o_deg"])
rgb = np.stack([data["r"], data["g"], data["b"]], -1)
i, j, k = np.meshgrid(np.arange(90), np.arange(90), np.arange(180), indexing="ij")
th = ((i.ravel() + 0.5) / 90) ** 2 * np.pi / 2
td = (j.ravel() + 0.5) / 90 * np.pi / 2
pd = (k.ravel() + 0.5) / 180 * np.pi
d = np.stack([np.sin(td) * np.cos(pd), np.sin(td) * np.sin(pd), np.cos(td)], -1)
cwi = np.stack([np.cos(th) * d[:, 0] + np.sin(th) * d[:, 2], d[:, 1],
                -np.sin(th) * d[:, 0] + np.cos(th) * d[:, 2]], -1)
h = np.stack([np.sin(th), np.zeros_like(th), np.cos(th)], -1)
cwo = 2 * np.sum(cwi * h, 1, keepdims=True) * h - cwi
up = (cwi[:, 2] > 0) & (cwo[:, 2] > 0)
_, nn = cKDTree(canon(wi, wo)).query(canon(cwi[up], cwo[up]), workers=-1)
cube = np.full((90 * 90 * 180, 3), -1.0)
cube[up] = rgb[nn]
with open(sys.argv[2], "wb") as f:
    f.write(np.array([90, 90, 180], "<i4").tobytes())
    scale = np.array([[1 / 1500], [1.15 / 1500], [1.66 / 1500]])
    f.write(np.ascontiguousarray(cube.T / scale).tobytes())
"""


def timed(cmd, runs):
    ts = []
    for _ in range(runs):
        t0 = time.perf_counter()
        subprocess.run(cmd, check=True, capture_output=True)
        ts.append(time.perf_counter() - t0)
    return min(ts), statistics.median(ts)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--samples", type=int, default=3900)
    ap.add_argument("--runs", type=int, default=5)
    args = ap.parse_args()
    from robogonio.brdf.samples import Samples
    from robogonio.frames import cartesian_from_spherical
    from robogonio.io.materials import load_material
    from robogonio.io.samples import write_samples

    rng = np.random.default_rng(1)
    n = args.samples
    th = np.arccos(rng.uniform(0.05, 1, (2, n)))
    ph = rng.uniform(-np.pi, np.pi, (2, n))
    wi, wo = cartesian_from_spherical(1, th[0], ph[0]), cartesian_from_spherical(1, th[1], ph[1])
    with tempfile.TemporaryDirectory() as d:
        d = Path(d)
        csv = write_samples(
            d / "s.csv", Samples.from_arrays(wi, wo, load_material("plastic")(wi, wo))
        )
        (d / "plain.py").write_text(PLAIN)
        exe = Path(sys.executable).with_name("robogonio")
        ours = timed(
            [str(exe), "fill", str(csv), "--method", "nearest", "--out", str(d / "a.binary")],
            args.runs,
        )
        plain = timed(
            [sys.executable, str(d / "plain.py"), str(csv), str(d / "b.binary")], args.runs
        )
    res = {
        "samples": n,
        "robogonio_fill_s": {"best": round(ours[0], 3), "median": round(ours[1], 3)},
        "plain_script_s": {"best": round(plain[0], 3), "median": round(plain[1], 3)},
        "speedup_median": round(plain[1] / ours[1], 2),
    }
    print(f"{n} samples, whole process, best / median of {args.runs}:")
    print(f"  robogonio fill --method nearest  {ours[0]:.3f} / {ours[1]:.3f} s")
    print(f"  plain numpy + cKDTree script      {plain[0]:.3f} / {plain[1]:.3f} s")
    print(f"  speed-up (median) {res['speedup_median']:.2f}x (goal 3x)")
    save_results("nearest", res)


if __name__ == "__main__":
    main()
