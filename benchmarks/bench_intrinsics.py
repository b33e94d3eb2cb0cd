"""Benchmark: the intrinsics' stated uncertainty, on real images and on the twin.

Run:  .venv/bin/python benchmarks/bench_intrinsics.py [--splits 10] [--twins 20]
          [--scales 0.1,0.25] [--data ../shared/data/handeye/kuka_2]

``calibrate_intrinsics`` states the covariance of the focal lengths, principal point and
distortion from Zhang's fit (``intrinsics_covariance``). Two checks that it says what the
fit does:

- real images (``kuka_2``: 28 images, 1920 x 1200, of a 24 x 17 board of 15 mm squares):
  the images are split at random into two halves of 14, each half calibrated on its own; the
  halves' difference of each parameter over the root of their stated variances' sum is a
  unit normal where the stated std is right (no truth needed). Printed: the rms of those
  ratios over the splits, per parameter (the splits share images across draws, so they are
  not independent: the rms of 10 splits is a rough figure), over the stated std (the
  jackknife's over the views, at least the fit's) and over the fit's alone;
- the twin (a 16-view checkerboard session per seed, ``calibration_plan(cfg, 16, seed=2)``):
  each parameter's true error over its stated std (and the fit's), the rms and the mean
  over twins, per image scale.

Writes benchmarks/results/intrinsics.json.
"""

from __future__ import annotations

import argparse
import json
import tempfile
from pathlib import Path

import numpy as np

from _results import save_results
from robogonio.acquire import AcquireOptions, acquire_twin
from robogonio.calib.intrinsics import calibrate_intrinsics
from robogonio.config import default_config
from robogonio.plan.calibration import calibration_plan
from robogonio.rig.sim.twin import TwinParams
from robogonio.targets import Board
from robogonio.workflows.calibration import calibrate_checkerboard_session
from robogonio.workflows.lab_images import detect_images, image_files

DATA = Path(__file__).resolve().parents[2] / "shared" / "data" / "handeye" / "kuka_2"
PARAMS = ("fx", "fy", "cx", "cy")


def _values(intr) -> np.ndarray:
    K = intr.K
    return np.array([K[0, 0], K[1, 1], K[0, 2], K[1, 2]])


def _std(intr, fit: bool = False) -> np.ndarray:
    """The stated std (the jackknife's over the views, at least the fit's) or the fit's."""
    std = intr.fit_std if fit else intr.std
    return np.array([std[p] for p in PARAMS])


def _rms(z) -> dict:
    return dict(zip(PARAMS, np.sqrt(np.mean(np.square(z), axis=0)).round(2).tolist(), strict=True))


def _half(corners, keep: set, size, board):
    """Zhang on the images ``keep`` alone."""
    return calibrate_intrinsics(
        [c if i in keep else None for i, c in enumerate(corners)], size, board
    )


def real_splits(data: Path, splits: int, seed: int = 0) -> dict:
    """The split-half check on a lab's images."""
    board = Board(24, 17, 15.0)
    files = image_files(data)
    corners, not_used, size = detect_images(files, board, None)
    whole = calibrate_intrinsics(corners, size, board)
    found = [i for i, c in enumerate(corners) if c is not None]
    rng = np.random.default_rng(seed)
    z, zf = [], []
    for _ in range(splits):
        pick = rng.permutation(found)
        half = len(pick) // 2
        a, b = (_half(corners, set(p.tolist()), size, board) for p in (pick[:half], pick[half:]))
        z.append((_values(a) - _values(b)) / np.hypot(_std(a), _std(b)))
        zf.append((_values(a) - _values(b)) / np.hypot(_std(a, True), _std(b, True)))
    return {
        "images": len(found),
        "not_used": len(not_used),
        "whole": dict(zip(PARAMS, _values(whole).round(3).tolist(), strict=True)),
        "whole_std": dict(zip(PARAMS, _std(whole).round(4).tolist(), strict=True)),
        "whole_fit_std": dict(zip(PARAMS, _std(whole, True).round(4).tolist(), strict=True)),
        "rms_px": round(whole.rms_px, 4),
        "splits": splits,
        "difference_over_std_rms": _rms(z),
        "difference_over_fit_std_rms": _rms(zf),
    }


def twin_errors(twins: int, scale: float, work: Path) -> dict:
    """The true errors over the stated std on ``twins`` twin sessions at ``scale``."""
    cfg = default_config()
    plan = calibration_plan(cfg, 16, seed=2)
    z, zf = [], []
    for seed in range(twins):
        root = work / f"s{seed}_{scale:g}"
        acquire_twin(plan, "checkerboard", root, seed=seed, params=TwinParams(scale=scale),
                     options=AcquireOptions(progress=False))  # fmt: skip
        intr = calibrate_checkerboard_session(root)["intrinsics"]
        t = json.loads((root / "truth" / "truth.json").read_text())
        Kt = np.array(t["K"])
        truth = np.array([Kt[0, 0], Kt[1, 1], Kt[0, 2], Kt[1, 2]])
        z.append((_values(intr) - truth) / _std(intr))
        zf.append((_values(intr) - truth) / _std(intr, True))
    z = np.array(z)
    return {
        "twins": twins,
        "scale": scale,
        "error_over_std_rms": _rms(z),
        "error_over_fit_std_rms": _rms(zf),
        "error_over_std_mean": dict(zip(PARAMS, z.mean(axis=0).round(2).tolist(), strict=True)),
        "error_over_std_largest": round(float(np.abs(z).max()), 2),
    }


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--splits", type=int, default=10)
    ap.add_argument("--twins", type=int, default=20)
    ap.add_argument("--scales", default="0.1,0.25")
    ap.add_argument("--data", type=Path, default=DATA, help="the kuka_2 folder")
    args = ap.parse_args()
    res: dict = {"real": None, "twin": []}
    if args.data.is_dir():
        res["real"] = real_splits(args.data, args.splits)
        r = res["real"]
        print(f"real images ({r['images']}, RMS {r['rms_px']} px): whole set {r['whole']}, "
              f"stated std {r['whole_std']}, the fit's {r['whole_fit_std']}")  # fmt: skip
        print(f"  halves' difference over their stated std, rms over {r['splits']} splits: "
              f"{r['difference_over_std_rms']}; over the fit's "
              f"{r['difference_over_fit_std_rms']} (1 where the std is right)")  # fmt: skip
    else:
        print(f"no real images at {args.data}: the twin only")
    with tempfile.TemporaryDirectory() as tmp:
        for scale in (float(s) for s in args.scales.split(",")):
            t = twin_errors(args.twins, scale, Path(tmp))
            res["twin"].append(t)
            print(f"twin at scale {scale:g} ({t['twins']} twins): true error over stated std, "
                  f"rms {t['error_over_std_rms']}, mean {t['error_over_std_mean']}, largest "
                  f"{t['error_over_std_largest']}; over the fit's std, rms "
                  f"{t['error_over_fit_std_rms']}")  # fmt: skip
    save_results("intrinsics", res)


if __name__ == "__main__":
    main()
