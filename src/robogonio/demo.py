"""The whole instrument on the simulated rig, in one call (paper Table 1).

``run_demo`` goes through every step a real scan takes, with the same code
and the same session files: plan -> checkerboard captures -> intrinsics and
hand-eye -> photometric axis refinement -> artifact captures and camera poses
-> mirror captures and bulb positions -> Spectralon scan -> material scan ->
reduction -> nearest and PCA fills. The twin's truth is read only afterwards,
by ``robogonio.score``, to say how far each result is from it; the one place
the twin stands in for the operator is the click on the sphere centres of the
first artifact image (``twin_annotation``).

Each step's compute time is measured; its robot time is modeled from the
plan (moves, settling, bulb switching, exposures).
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from robogonio.io.atomic import write_json

__all__ = ["DEFAULT_MATERIAL", "run_demo", "summary_table"]

DEFAULT_MATERIAL = "rgl/paper_blue_rgb"  # not in the PCA prior's training set


def _robot_seconds(plan, kind, exposures=None) -> float:
    """Modeled robot time of one session of ``kind`` along ``plan``."""
    from robogonio.acquire.runner import kind_schedule
    from robogonio.plan.schedule import Schedule, schedule_duration_s

    s, k = kind_schedule(plan, kind)
    d = schedule_duration_s(Schedule("per-stop", s, k), plan.ik.joints, plan.config)
    if exposures is not None:  # the exposures actually taken instead of the nominal ones
        c = plan.config.capture
        d["images_s"] = float(sum(exposures)) + c.readout_s * len(exposures)
        d["total_s"] = d["moves_s"] + d["settle_s"] + d["lights_s"] + d["images_s"]
    return float(d["total_s"])


def _exposures(root) -> list:
    from robogonio.acquire.session import Session

    with Session.open(root) as s:
        return [e for r in s.captures() for e in r.exposures_s]


class _Steps:
    def __init__(self, log):
        self.rows, self.log = [], log

    def run(self, name, fn, robot=None):
        self.log(f"[{len(self.rows) + 1:2d}] {name} ...")
        t0 = time.perf_counter()
        out = fn()
        dt = time.perf_counter() - t0
        r = robot(out) if callable(robot) else robot
        self.rows.append({"step": name, "compute_s": round(dt, 2), "robot_s": r})
        self.log(
            f"     done in {dt:.1f} s" + (f" (robot time modeled {r / 60:.1f} min)" if r else "")
        )
        return out


def run_demo(
    out,
    material: str = DEFAULT_MATERIAL,
    seed: int = 0,
    step_deg: float = 15.0,
    scale: float = 0.125,
    calibration_poses: int = 20,
    log=print,
    progress: bool = False,
) -> dict:
    """Run the instrument on the twin into ``out``; return the summary (also summary.json)."""
    from robogonio.acquire import acquire_twin
    from robogonio.brdf.models import load_material
    from robogonio.brdf.nearest import fill_nearest
    from robogonio.brdf.pca import load_or_build_prior, reconstruct
    from robogonio.calibrate import (
        calibrate_artifact_session,
        calibrate_checkerboard_session,
        calibrate_mirror_session,
        combined_calibration,
        refine_axis_session,
        twin_annotation,
    )
    from robogonio.config import default_config
    from robogonio.io import write_merl, write_samples
    from robogonio.io.plan import write_plan
    from robogonio.plan import make_plan
    from robogonio.plan.calibration import calibration_stops
    from robogonio.reduce import reduce_sessions
    from robogonio.rig.sim.twin import TwinParams

    out = Path(out)
    if (out / "summary.json").exists():
        raise ValueError(f"{out} already holds a demo run; choose another --out")
    brdf = load_material(material)  # fails early on an unknown material
    out.mkdir(parents=True, exist_ok=True)
    ses = out / "sessions"
    cfg = default_config()
    params = TwinParams(scale=scale)
    steps = _Steps(log)
    kw = {"seed": seed, "params": params, "progress": progress}

    def acquire(name, p, kind, root, **extra):
        return steps.run(
            name,
            lambda: acquire_twin(p, kind, root, **kw, **extra),
            robot=lambda _: _robot_seconds(p, kind, _exposures(root)),
        )

    plan = steps.run("plan the hemisphere", lambda: make_plan(cfg, step_deg=step_deg))
    write_plan(plan, out / "plan")
    cb_plan = make_plan(cfg, stops=calibration_stops(cfg, calibration_poses, seed=seed))
    cb = ses / "checkerboard"
    acquire("checkerboard captures", cb_plan, "checkerboard", cb)
    board = steps.run(
        "intrinsics and hand-eye (Liang-Mao, reprojection refinement)",
        lambda: calibrate_checkerboard_session(cb, method="reprojection"),
    )
    refine, photo = steps.run(
        "photometric refinement of the optical axis",
        lambda: refine_axis_session(cb, max_evaluations=6),
        robot=lambda r: (
            r[1]["moves"] * (cfg.robot.settle_s + 1.0)
            + 2 * r[1]["moves"] * (cfg.capture.exposure_s + cfg.capture.readout_s)
        ),
    )
    cal = cb / "calibration"
    art = ses / "artifact"
    acquire("artifact captures", plan, "artifact", art)
    _, poses = steps.run(
        "camera poses from the artifact",
        lambda: calibrate_artifact_session(art, twin_annotation(art), calibration=cal),
    )
    mir = ses / "mirror"
    acquire("mirror captures", plan, "mirror", mir)
    _, bulbs = steps.run(
        "bulb positions through the mirror",
        lambda: calibrate_mirror_session(
            mir, calibration=cal, poses=art / "calibration" / "poses.json"
        ),
    )
    ref, mat = ses / "spectralon", ses / "material"
    acquire("Spectralon scan", plan, "spectralon", ref)
    acquire(f"material scan ({material})", plan, "material", mat, material=material)
    calibration = combined_calibration(
        cal, poses=art / "calibration" / "poses.json", bulbs=mir / "calibration" / "bulbs.json"
    )
    write_json(out / "calibration.json", calibration, indent=1)
    samples, red = steps.run(
        "reduction to BRDF samples",
        lambda: reduce_sessions(mat, ref, calibration, corrected_reference=True),
    )
    write_samples(out / "samples.csv", samples)
    nearest = steps.run("nearest-neighbour fill", lambda: fill_nearest(samples))
    write_merl(out / "brdf_nearest.binary", nearest)
    prior = steps.run("PCA prior (cached after the first run)", load_or_build_prior)
    pca = steps.run("PCA fill", lambda: reconstruct(prior, samples))
    write_merl(out / "brdf_pca.binary", pca)

    # Scoring against the truth (not part of the pipeline).
    from robogonio import score

    truth_cube = score.true_cube(brdf)
    summary = {
        "material": material,
        "seed": seed,
        "step_deg": step_deg,
        "image_size": [round(cfg.camera.width_px * scale), round(cfg.camera.height_px * scale)],
        "steps": steps.rows,
        "totals": {
            "compute_s": round(sum(r["compute_s"] for r in steps.rows), 1),
            "robot_s": round(sum(r["robot_s"] or 0 for r in steps.rows), 1),
        },
        "plan": {"stops": len(plan.stops), "captures": int(plan.keep.sum())},
        "calibration": {
            "intrinsics_rms_px": board["intrinsics"].rms_px,
            "photometric_energy": [refine.energy_before, refine.energy_after],
            "pose_images_failed": len(poses["failed"]),
            "bulbs_nominal_kept": bulbs["nominal_bulbs"],
        },
        "reduction": {k: red[k] for k in ("pairs", "valid_per_channel", "median_rel_unc")},
        "errors": {
            "handeye": score.handeye_errors(cb, board["cam2flange"]),
            "handeye_after_photometric": score.handeye_errors(cb, refine.cam2flange),
            "optical_axis_after_photometric": photo.get("truth", {}).get("axis_error_after"),
            "camera_poses": score.pose_errors(art, art / "calibration" / "poses.json"),
            "bulbs": score.bulb_errors(mir, mir / "calibration" / "bulbs.json"),
            "samples": score.sample_errors(mat, samples, brdf),
            "nearest_cube": score.cube_errors(nearest, truth_cube),
            "pca_cube": score.cube_errors(pca, truth_cube),
        },
    }
    write_json(out / "summary.json", summary, indent=2)
    figures = steps.run(
        "renderings, plots and report",
        lambda: _figures(out, plan, samples, brdf, truth_cube, nearest, pca, mat, cb),
    )
    from robogonio.render.report import write_report

    summary["steps"] = steps.rows
    summary["totals"]["compute_s"] = round(sum(r["compute_s"] for r in steps.rows), 1)
    write_json(out / "summary.json", summary, indent=2)
    write_report(out / "report.html", summary, figures)
    return summary


def _figures(out, plan, samples, brdf, truth_cube, nearest, pca, mat_root, cb_root):
    """Renderings (Fig. 9), BRDF plots, trajectory (Fig. 3), Fig. 6 and a sweep (Fig. 4)."""
    import cv2

    from robogonio.acquire.session import Session, read_image
    from robogonio.brdf.merl import MerlBRDF
    from robogonio.render import plots
    from robogonio.render.shading import render, tonemap

    fig = out / "figures"
    fig.mkdir(exist_ok=True)
    items = []
    brdfs = {"truth": brdf, "nearest": MerlBRDF(nearest), "PCA": MerlBRDF(pca)}
    for obj, light, size in (
        ("sphere", "point", 320),
        ("torus", "point", 320),
        ("sphere", "environment", 192),
    ):
        imgs = {k: render(b, obj, size, light) for k, b in brdfs.items()}
        lit = imgs["truth"][imgs["truth"].max(axis=-1) > 0]
        white = float(np.percentile(lit, 99)) if len(lit) else 1.0
        row = np.hstack([tonemap(imgs[k], white) for k in brdfs])
        p = fig / f"render_{obj}_{light}.png"
        cv2.imwrite(str(p), row[..., ::-1])
        items.append(("Renderings", f"{obj}, {light} light: truth | nearest fill | PCA fill", p))
    cubes = {"truth": truth_cube, "nearest": nearest, "PCA": pca}
    items.append(
        (
            "BRDF plots",
            "in-plane slices, measured samples over the fills (green)",
            plots.plot_polar_slices(samples, brdfs, fig / "polar.png"),
        )
    )
    items.append(
        (
            "BRDF plots",
            "theta_h x theta_d at phi_d = 90 deg",
            plots.plot_half_diff(cubes, fig / "half_diff.png"),
        )
    )
    items.append(("BRDF plots", "directional albedo", plots.plot_albedo(cubes, fig / "albedo.png")))
    items.append(
        (
            "BRDF plots",
            "coverage of the measurements",
            plots.plot_coverage(samples, fig / "coverage.png"),
        )
    )
    items.append(
        (
            "Instrument",
            "trajectory (Fig. 3)",
            plots.plot_trajectory(plan, fig / "trajectory.png"),
        )
    )
    f6 = cb_root / "calibration" / "fig6_difference.png"
    if f6.exists():
        items.append(("Instrument", "photometric refinement: difference images (Fig. 6)", f6))
    with Session.open(mat_root) as s:
        recs = s.captures()
    stop = recs[len(recs) // 2].stop
    sweep = [read_image(mat_root / r.images[0]) for r in recs if r.stop == stop]
    items.append(
        (
            "Instrument",
            f"the material under the sweep of bulbs from stop {stop} (Fig. 4)",
            plots.sweep_image(sweep, fig / "sweep.png"),
        )
    )
    return items


def summary_table(s: dict) -> str:
    """The summary as a short terminal table."""
    lines = [f"robogonio demo: {s['material']} (seed {s['seed']}, {s['step_deg']:g} deg grid)"]
    lines.append(f"  {'step':58s} {'compute':>9s} {'robot':>9s}")
    for r in s["steps"]:
        rob = f"{r['robot_s'] / 60:6.1f} min" if r["robot_s"] else ""
        lines.append(f"  {r['step'][:58]:58s} {r['compute_s']:7.1f} s {rob:>9s}")
    t = s["totals"]
    lines.append(f"  {'total':58s} {t['compute_s']:7.1f} s {t['robot_s'] / 60:6.1f} min")
    e = s["errors"]
    he, cp, bu = e["handeye"], e["camera_poses"], e["bulbs"]
    lines.append("  against the twin's truth:")
    lines.append(
        f"    hand-eye {he['rotation_deg']:.4f} deg / {he['translation_mm']:.3f} mm; after the "
        f"photometric refinement {e['handeye_after_photometric']['rotation_deg']:.4f} deg / "
        f"{e['handeye_after_photometric']['translation_mm']:.3f} mm"
    )
    if cp.get("images"):
        lines.append(
            f"    camera poses (median of {cp['images']}) {cp['angle_median_deg']:.4f} deg / "
            f"{cp['position_median_mm']:.3f} mm"
        )
    if bu.get("bulbs"):
        lines.append(
            f"    bulbs ({bu['bulbs']} triangulated) median {bu['position_median_mm']:.2f} mm, "
            f"direction {bu['direction_median_deg']:.3f} deg"
        )
    sm = e["samples"]
    lines.append(
        "    samples: median relative error "
        + " / ".join(f"{v:.2%}" for v in sm["rel_err_median"])
        + " (R/G/B), 90 %: "
        + " / ".join(f"{v:.2%}" for v in sm["rel_err_p90"])
        + ", masked "
        + " / ".join(f"{v:.1%}" for v in sm["masked_fraction"])
    )
    for k in ("nearest_cube", "pca_cube"):
        lines.append(
            f"    {k.replace('_', ' ')}: log-RMSE "
            + " / ".join(f"{v:.3f}" for v in e[k]["log_rmse"])
        )
    return "\n".join(lines)
