"""Benchmark: the stated uncertainty against twins whose errors are not the stated ones.

Run:  .venv/bin/python benchmarks/bench_mismatch.py [--step-deg 30] [--scale 0.03]
          [--twins 20] [--levels 0.5,1,1.5,2] [--sources all,bulbs,camera,...]
          [--materials rgl/paper_white_rgb,...] [--calibrated [--calib-scale 0.0625]]
          [--first-twin 0] [--trap] [--work DIR] [--out mismatch_30deg]

Each point of the sweep is a world (``robogonio.rig.sim.world``) whose error sources of one
group (``SOURCES``), or of all together, are the twin's defaults times a level, while the
reduction keeps its stated levels (``[uncertainty]``). The geometry is the nominal rig's, or
with ``--calibrated`` each twin's own calibration: an artifact scan and a mirror scan (at
``--calib-scale``, where the spheres' outlines are wide enough to fit), the camera poses
from the artifact (each stop's covariance with them) and the bulbs through the mirror, with
the twin's own intrinsics (as a checkerboard calibration gives them: the artifact's and
the mirror's figures without an intrinsics error) and the nominal camera-to-flange. For each of
``--twins`` seeds (its own panel, mounting, bulbs, robot and error draws; the certificate's
error drawn once per twin and common to all its samples) the Spectralon and every material
are scanned and reduced. Printed per point: the per-twin coverage (truth within 2 u, over
the materials' valid samples) as its median and 10th to 90th percentile across twins, the
pooled coverage, the median |error| / u, and how often the truth-free check
(``robogonio.brdf.consistency``) says the stated levels are too small. With ``--trap`` each
twin also takes a light-trap scan, and its stray light, measured (``measure_stray``), is
removed by the reduction (the stated level otherwise stays, uncorrected). Writes
benchmarks/results/<out>.json.
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import json
import tempfile
import time
from pathlib import Path

import numpy as np

from _results import save_results
from robogonio.acquire import AcquireOptions, acquire_twin
from robogonio.brdf.consistency import consistency
from robogonio.calib.intrinsics import CameraIntrinsics
from robogonio.config import default_config
from robogonio.io.atomic import write_json
from robogonio.io.calibration import CellCalibration, write_intrinsics
from robogonio.io.materials import load_material
from robogonio.plan import make_plan
from robogonio.rig.sim.twin import TwinParams
from robogonio.workflows.calibration import (
    calibrate_artifact_session,
    calibrate_mirror_session,
    combined_calibration,
    twin_annotation,
)
from robogonio.workflows.reduce import measure_stray, reduce_sessions

MATERIALS = [
    "rgl/paper_white_rgb",
    "rgl/paper_blue_rgb",
    "rgl/acrylic_felt_green_rgb",
    "rgl/satin_gold_rgb",
    "merl/blue-metallic-paint",
]
#: The twin's levels scaled together for each source: (group, field) of ``TwinParams``.
SOURCES = {
    "bulbs": (("bulbs", "bulb_sigma_mm"), ("bulbs", "arch_shift_mm")),
    "camera": (("camera", "cam_offset_sigma_mm"), ("camera", "cam_rotation_sigma_deg"),
               ("robot", "link_sigma_mm"), ("robot", "offset_sigma_deg")),
    "reference": (("references", "reference_rel_unc"), ("references", "certificate_offset_rel")),
    "height": (("sample", "sample_height_sigma_mm"),),
    "stray": (("bulbs", "stray_fraction"),),
    "sensor": (("sensor", "nonlinearity"), ("sensor", "black_drift_dn"),
               ("sensor", "read_noise_e")),
}  # fmt: skip
SOURCES["all"] = tuple(f for fs in SOURCES.values() for f in fs)


def world(base: TwinParams, source: str, level: float) -> TwinParams:
    """``base`` with the levels of ``source`` times ``level``."""
    tables: dict = {}
    for group, name in SOURCES[source]:
        tables.setdefault(group, {})[name] = getattr(getattr(base, group), name) * level
    return base.varied(**tables)


def _scan(plan, kind, root: Path, seed, params, **kw) -> None:
    """Acquire a twin session, or finish one already in ``root`` (a sweep run again on the
    same ``--work`` folder takes only what it lacks).
    """
    resume = (root / "session.json").exists()
    opts = AcquireOptions(progress=False, resume=resume)
    acquire_twin(plan, kind, root, seed=seed, params=params, options=opts, **kw)


def _camera_folder(folder: Path, session: Path, cfg) -> Path:
    """A calibration folder with the twin's own intrinsics for ``session``'s images and the
    nominal camera-to-flange.
    """
    t = json.loads((session / "truth" / "truth.json").read_text())
    h, w = t["image_shape"]
    folder.mkdir(parents=True, exist_ok=True)
    write_intrinsics(folder / "intrinsics.json", CameraIntrinsics(
        K=np.array(t["K"]), distortion=np.array(t["distortion"]), image_size=(w, h)))  # fmt: skip
    write_json(folder / "handeye.json", {"cam2flange": cfg.camera.cam2flange.tolist()})
    return folder


def calibrate_twin(plan, params, seed, d: Path, calib_scale: float, ref: Path):
    """The twin's calibration (see the module's description) for sessions like ``ref``."""
    cp = params.varied(scale=calib_scale)
    art, mir = d / f"art{seed}", d / f"mir{seed}"
    _scan(plan, "artifact", art, seed, cp)
    _scan(plan, "mirror", mir, seed, cp)
    cfg = default_config()
    cal = _camera_folder(d / f"cal{seed}", art, cfg)
    poses, bulbs = art / "calibration" / "poses.json", mir / "calibration" / "bulbs.json"
    if not poses.exists():
        calibrate_artifact_session(art, twin_annotation(art), calibration=cal)
    if not bulbs.exists():
        calibrate_mirror_session(mir, calibration=cal, poses=poses)
    own = _camera_folder(d / f"own{seed}", ref, cfg)
    return combined_calibration(own, poses=poses, bulbs=bulbs)


def kept_calibration(d: Path, seed: int):
    """The calibration ``calibrate_twin`` made for the twin ``seed`` in a ``--work`` folder."""
    art, mir = d / f"art{seed}", d / f"mir{seed}"
    return combined_calibration(d / f"own{seed}", poses=art / "calibration" / "poses.json",
                                bulbs=mir / "calibration" / "bulbs.json")  # fmt: skip


def kept_arguments(ap, twins: int, materials) -> None:
    """The options of a benchmark that reads a calibrated ``--work`` folder's twins."""
    ap.add_argument("--work", type=Path, required=True)
    ap.add_argument("--twins", type=int, default=twins)
    ap.add_argument("--first-twin", type=int, default=0)
    ap.add_argument("--materials", default=",".join(materials))


def one_twin(plan, params, seed, materials, d: Path, calib_scale=None, trap=False) -> dict:
    ref = d / f"s{seed}"
    _scan(plan, "spectralon", ref, seed, params)
    cal = None if calib_scale is None else calibrate_twin(plan, params, seed, d, calib_scale, ref)
    if trap:  # the cell's stray light through a light trap, removed by the reduction
        _scan(plan, "light_trap", d / f"t{seed}", seed, params)
        fit, _ = measure_stray(d / f"t{seed}", ref, cal)
        cal = dataclasses.replace(cal or CellCalibration(), stray_fraction=fit.fraction,
                                  stray_std=fit.std)  # fmt: skip
    inside, n, z, flags, ratios, per = 0, 0, [], [], [], {}
    for name in materials:
        root = d / f"{name.replace('/', '_')}_{seed}"
        _scan(plan, "material", root, seed, params, material=name)
        s, _ = reduce_sessions(root, ref, cal, corrected_reference=True)
        f = load_material(name)(s.wi, s.wo)
        ok = s.valid & np.isfinite(s.rel_unc) & (f > 0)
        zz = np.abs(s.values / np.where(f > 0, f, np.nan) - 1) / s.rel_unc
        inside += int(np.sum(zz[ok] <= 2))
        n += int(ok.sum())
        per[name] = round(float(np.mean(zz[ok] <= 2)), 4)
        z.append(zz[ok])
        check = consistency(s)
        flags.append(bool(check["flagged"]))
        ratios.append(check["all"].get("robust_ratio", np.nan))
    return {"coverage": inside / n, "z": np.concatenate(z), "flagged": flags, "ratio": ratios,
            "per_material": per}  # fmt: skip


@contextlib.contextmanager
def _work(folder, source: str, level: float, many: bool):
    """The sweep point's folder: ``folder`` (its ``source_level`` subfolder when the sweep
    has several points), kept; or a temporary one.
    """
    if folder is None:
        with tempfile.TemporaryDirectory() as d:
            yield d
        return
    d = Path(folder) / f"{source}_{level:g}" if many else Path(folder)
    d.mkdir(parents=True, exist_ok=True)
    yield d


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--step-deg", type=float, default=30.0)
    ap.add_argument("--scale", type=float, default=0.03)
    ap.add_argument("--twins", type=int, default=20)
    ap.add_argument("--levels", default="0.5,1,1.5,2")
    ap.add_argument("--sources", default="all")
    ap.add_argument("--materials", default=",".join(MATERIALS))
    ap.add_argument("--calibrated", action="store_true")
    ap.add_argument("--calib-scale", type=float, default=0.0625)
    ap.add_argument("--first-twin", type=int, default=0)
    ap.add_argument("--trap", action="store_true", help="each twin's stray light measured")
    ap.add_argument(
        "--work",
        type=Path,
        default=None,
        help="keep the sessions here (a folder per point when there are several) and reuse "
        "those already taken; default: a temporary folder",
    )
    ap.add_argument("--out", default=None)
    args = ap.parse_args()
    materials, levels = args.materials.split(","), [float(v) for v in args.levels.split(",")]
    plan = make_plan(default_config(), step_deg=args.step_deg)
    # The certificate's error drawn once per twin, common to every sample: half the panel's
    # stated variance as that offset, half as the smooth field.
    half = 0.01 / np.sqrt(2)
    base = TwinParams(scale=args.scale).varied(
        references={"reference_rel_unc": half, "certificate_offset_rel": half}
    )
    calib = args.calib_scale if args.calibrated else None
    res = {"step_deg": args.step_deg, "scale": args.scale, "twins": args.twins,
           "first_twin": args.first_twin, "materials": materials,
           "geometry": "calibrated" if calib else "nominal", "calib_scale": calib,
           "light_trap": args.trap, "points": []}  # fmt: skip
    print(f"{'source':10s} {'level':>5s} {'per-twin coverage: median [p10, p90]':>38s} "
          f"{'pooled':>7s} {'med |z|':>8s} {'check flags':>12s} {'ratio':>6s}")  # fmt: skip
    t0 = time.perf_counter()
    many = len(args.sources.split(",")) * len(levels) > 1
    for source in args.sources.split(","):
        for level in levels:
            params = world(base, source, level)
            with _work(args.work, source, level, many) as d:
                runs = [one_twin(plan, params, 100 + k, materials, Path(d), calib, args.trap)
                        for k in range(args.first_twin, args.first_twin + args.twins)]  # fmt: skip
            cov = np.array([r["coverage"] for r in runs])
            z = np.concatenate([r["z"] for r in runs])
            flags = np.array([r["flagged"] for r in runs])  # (twins, materials)
            p = {
                "source": source, "level": level,
                "coverage_per_twin": [round(float(c), 4) for c in cov],
                "coverage_median": round(float(np.median(cov)), 4),
                "coverage_p10_p90": [round(float(v), 4) for v in np.percentile(cov, [10, 90])],
                "coverage_pooled": round(float(np.mean(z <= 2)), 4),
                "median_abs_z": round(float(np.median(z)), 4),
                "flag_rate_per_scan": round(float(flags.mean()), 4),
                "flag_rate_per_twin_any": round(float(flags.any(axis=1).mean()), 4),
                "check_ratio_per_scan": [[round(float(v), 3) for v in r["ratio"]] for r in runs],
                "check_ratio_median": round(float(np.nanmedian([r["ratio"] for r in runs])), 3),
                "coverage_per_material": {
                    m: {"median": float(np.median([r["per_material"][m] for r in runs])),
                        "p10_p90": [float(v) for v in np.percentile(
                            [r["per_material"][m] for r in runs], [10, 90])]}
                    for m in materials
                },
                # Each twin's own figures, so that sweeps over other twins merge exactly
                # (benchmarks/merge_mismatch.py).
                "per_twin": [{"coverage_per_material": r["per_material"],
                              "median_abs_z": round(float(np.median(r["z"])), 4),
                              "valid": len(r["z"]), "flagged": r["flagged"]}
                             for r in runs],
            }  # fmt: skip
            res["points"].append(p)
            lo, hi = p["coverage_p10_p90"]
            print(f"{source:10s} {level:5.2f} {100 * p['coverage_median']:20.1f} % "
                  f"[{100 * lo:5.1f}, {100 * hi:5.1f}] {100 * p['coverage_pooled']:6.1f}% "
                  f"{p['median_abs_z']:8.3f} {100 * p['flag_rate_per_scan']:10.1f} % "
                  f"{p['check_ratio_median']:6.2f}",
                  flush=True)  # fmt: skip
    res["compute_s"] = round(time.perf_counter() - t0, 1)
    geo = "_calibrated" if calib else ""
    save_results(args.out or f"mismatch_{args.step_deg:g}deg{geo}", res)
    print(
        f"({res['compute_s']:.0f} s; check flags: share of scans whose repeated "
        "measurements scatter beyond the stated uncertainty)"
    )


if __name__ == "__main__":
    main()
