"""What a command prints: its result as a few lines of text, and progress on a terminal.

Each function takes what a workflow returned and gives the lines the CLI prints (the same
results are printed as JSON with ``--json``). Figures are rounded for reading; the files
hold them in full.
"""

from __future__ import annotations

import textwrap

import numpy as np

from robogonio.progress import terminal_progress
from robogonio.render.notices import notices

__all__ = [
    "acquire_text",
    "artifact_text",
    "bulbs_text",
    "cell_text",
    "checkerboard_text",
    "combine_text",
    "demo_text",
    "dry_run_text",
    "fill_text",
    "format_duration",
    "handeye_images_text",
    "handeye_text",
    "images_text",
    "plan_text",
    "prior_select_text",
    "prior_text",
    "reduce_text",
    "refine_text",
    "session_text",
    "terminal_progress",
]


def format_duration(s: float) -> str:
    """``1 h 05 min`` or ``4 min 07 s``."""
    h, rem = divmod(round(s), 3600)
    m, sec = divmod(rem, 60)
    return f"{h} h {m:02d} min" if h else f"{m} min {sec:02d} s"


def _singularity(s: dict) -> str:
    """What a plan's singularity margin measures, by its arm's family."""
    from robogonio.arms import arm_model

    try:
        family = arm_model(s.get("robot", "")).family
    except ValueError:
        family = "opw"
    return "(wrist |q5|)" if family == "opw" else "(wrist, elbow, shoulder)"


def plan_text(s: dict, durations: dict) -> list[str]:
    """A plan's summary (``robogonio.io.plan.plan_summary`` with ``planning_s``, ``files``
    and, after a centre search, ``centre_search``) and its modeled durations per order.
    """
    jm = ", ".join(f"J{i + 1} {v:.1f}" for i, v in enumerate(s["worst_joint_margin_per_axis_deg"]))
    left = ", ".join(f"{n} {r}" for r, n in s["pairs_left_out"].items()) or "none"
    lines = [
        f"robogonio plan: {s['stops']} stops, {s['lights']} lights, {s['captures']} captures "
        f"(left out: {left})",
        f"  centre {s['centre_mm']} mm, radius {s['radius_mm']} mm, steps "
        f"{s['step_deg']['elevation']} / {s['step_deg']['azimuth']} deg (elevation / azimuth)",
        f"  reachable by the {s.get('robot', 'robot')}: every stop; worst singularity margin "
        f"{_singularity(s)} {s['worst_wrist_margin_deg']:.1f} deg,"
        f" worst joint-limit margin {s['worst_joint_margin_deg']:.1f} deg at {s['worst_stop']}",
        f"  worst margin per joint: {jm} deg",
        f"  safety: every stop and move clear of the keep-out volumes; FK check "
        f"{s['max_fk_error_mm']:.1e} mm",
    ]
    if "design" in s:
        d = s["design"]
        first, last = d["expected_rms_first_last"]
        lines[1] = (
            f"  few-capture design: {d['captures']} captures at {d['stops']} stops, chosen from "
            f"{d['candidates']} for the PCA fill (expected error of the mapped cube "
            f"{first:.3f} after the first, {last:.3f} after the last); centre {s['centre_mm']} mm"
        )
    for order, d in durations.items():
        mark = "*" if order == s["order"] else " "
        lines.append(
            f"  {mark} {order:9s} {format_duration(d['total_s']):>13s}  (moves "
            f"{d['moves_s']:.0f} s, settle {d['settle_s']:.0f} s, lights {d['lights_s']:.0f} s,"
            f" images {d['images_s']:.0f} s, readouts hidden {-d.get('overlap_s', 0.0):.0f} s)"
        )
    if "centre_search" in s:
        c = s["centre_search"]
        lines.append(
            f"  centre search: best {c['centre_mm']} mm, worst margin "
            f"{c['worst_margin_deg']:.1f} deg over {c['evaluated']} centres"
        )
    names = ", ".join(str(p).rsplit("/", 1)[-1] for p in s["files"].values())
    lines.append(f"  planned in {s['planning_s']:.2f} s; files: {names}")
    return lines


def dry_run_text(r: dict, kind: str) -> list[str]:
    """A dry run of the real cell (``robogonio.acquire.dry_run``)."""
    return [
        f"robogonio acquire --dry-run: {r['captures']} {kind} captures, {r['moves']} robot "
        f"moves, {r['light_commands']} light commands, all checked and none sent; the commands "
        f"are in {r['commands_file']}"
    ]


def acquire_text(s: dict, kind: str) -> list[str]:
    """An acquisition's summary."""
    return [
        f"robogonio acquire: {s['captures']} {kind} captures in {s['session']} ({s['acquired']} "
        f"taken now, {s['already_done']} already done, {s['seconds']:.1f} s)"
    ]


def cell_text(report) -> list[str]:
    """The cell check (``robogonio.rig.check.CellReport``)."""
    head = "robogonio cell: " + ("ready" if report.ok else "not ready")
    return [head] + ["  " + line for line in report.lines()]


def session_text(report, action: str) -> list[str]:
    """A session's check or repair (``robogonio.acquire.repair``)."""
    head = {"check": "sound" if report.ok else "damaged", "repair": "repaired"}[action]
    if action == "repair" and not report.ok:
        head = "repaired in part"
    return [f"robogonio session {action}: {report.root} {head}"] + [
        "  " + line for line in report.lines()
    ]


def prior_text(prior) -> list[str]:
    """The PCA prior's size."""
    size = f"{prior.k} components from {len(prior.names)} materials over {len(prior.flat)}"
    return [f"robogonio prior: {size} cells (cached)"]


def materials_text(names) -> list[str]:
    """The shipped materials by group, several to a line."""
    groups: dict = {}
    for n in names:
        g, _, rest = n.partition("/")
        groups.setdefault(g if rest else "analytic", []).append(n)
    what = {
        "analytic": "analytic models (lambertian:ALBEDO takes an albedo)",
        "merl": "neural fits of MERL measurements (the PCA prior's training set)",
        "rgl": "neural fits of RGL measurements (outside the prior's training set)",
    }
    lines = []
    for g, items in groups.items():
        lines.append(f"{what.get(g, g)}: {len(items)}")
        width = max(len(i) for i in items) + 2
        per = max(1, 96 // width)
        for k in range(0, len(items), per):
            lines.append("  " + "".join(i.ljust(width) for i in items[k : k + per]).rstrip())
    return lines


def reduce_text(report: dict) -> list[str]:
    """A reduction's report (``robogonio.workflows.reduce.reduce_sessions``)."""
    labels = report.get("channels", ["R", "G", "B"])
    masked = ", ".join(
        f"{c} {100 * v:.1f} %"
        for c, v in zip(labels, report["masked_fraction_per_channel"], strict=True)
    )
    mid = len(labels) // 2  # the channel the regions' medians are quoted in (G of R, G, B)
    ref = "measured" if report["corrected_reference"] else "Lambertian"
    lines = [
        f"robogonio reduce: {report['pairs']} samples to {report['out']} ({report['geometry']} "
        f"geometry, {ref} reference); masked by the noise floor: {masked}"
    ]
    u = report.get("uncertainty")
    if u:
        reg = ", ".join(
            f"{k} {100 * r['median']['combined'][mid]:.2f} %"
            for k, r in u["regions"].items()
            if r["median"]["combined"][mid] is not None
        )
        dom = ", ".join(f"{k.replace('_', ' ')} {v}" for k, v in u["dominant"].items())
        lines.append(
            f"  uncertainty (k = 1, {labels[mid]}, median): {reg}; expanded (k = 2) "
            f"{100 * u['median_expanded_k2']:.2f} % over all channels; dominant term: {dom}"
        )
        fb = {k: v for k, v in u.get("fallback", {}).items() if v}
        if fb:
            what = ", ".join(f"{k.replace('_', ' ')} {v}" for k, v in fb.items())
            lines.append(f"  terms at their conservative fallback (samples x channels): {what}")
        if u.get("check"):
            lines.append(f"  check on the repeated measurements: {u['check']['says']}")
            bulbs = u["check"].get("bulbs")
            if bulbs:
                lines.append(f"  check of the bulbs against each other: {bulbs['says']}")
        if report.get("budget_out"):
            lines.append(f"  every sample's budget: {report['budget_out']}")
    stray = report.get("stray_light")
    if stray and "stray_std" in stray:
        lines.append(
            "  stray light through the light trap, removed: "
            + ", ".join(f"{v:.3g}" for v in stray["stray_fraction"])
            + f" of a white diffuser's radiance ({stray['source']})"
        )
    elif stray:
        lines.append(
            f"  stray light not measured (no light trap in the calibration): the stated level "
            f"{stray['stray_fraction']:.2g} is in the budget, not removed"
        )
    day = report.get("reference_of_another_plan")
    if day:
        lines.append(
            f"  reference of another plan ({day['session']}), fitted per bulb: leave-one-out "
            f"error median {day['leave_one_out_rel_rms_median']:.3%}, max "
            f"{day['leave_one_out_rel_rms_max']:.3%} (in the samples' uncertainty)"
        )
    return lines


def fill_text(n_samples: int, out, method: str, cube, seconds: float) -> list:
    """A filled cube: its cells, and its directional albedo (``energy_check``)."""
    from robogonio.brdf.checks import energy_check

    energy = energy_check(cube)
    filled = int(np.isfinite(cube).all(axis=-1).sum())
    over = energy["over_1_at_deg"]
    return [
        f"robogonio fill: {n_samples} samples -> {out} ({method}, {filled} of "
        f"{cube[..., 0].size} cells filled, the rest below the horizon; {seconds:.2f} s)",
        f"  directional albedo max {energy['albedo_max']:.3f}"
        + (
            f"; above 1 at incidence {', '.join(f'{t:.0f}' for t in over)} deg"
            if over
            else "; energy conserving at every incidence checked"
        ),
    ]


def prior_select_text(rows: list, cond) -> list[str]:
    """The selected directions (``select_directions_table``), one per line."""
    head = f"the best {len(rows)} directions (condition number {cond[-1]:.1f})"
    lines = [f"robogonio prior select: {head}"]
    for n, r in enumerate(rows):
        lines.append(
            f"  {n:3d}  light theta {r['theta_i_deg']:6.2f} phi {r['phi_i_deg']:7.2f}   "
            f"camera theta {r['theta_o_deg']:6.2f} phi {r['phi_o_deg']:7.2f}  deg"
        )
    return lines


def _handeye_lines(X, method: str, he=None, rms=None) -> list[str]:
    from robogonio.frames import rotation_angle_between

    lines = [
        f"  cam2flange ({method}): t = {np.round(X[:3, 3], 3).tolist()} mm, "
        f"{np.degrees(rotation_angle_between(np.eye(4), X)):.3f} deg from the flange axes"
    ]
    if rms is not None:
        lines.append(
            f"  reprojection RMS per image: median {np.median(rms):.3f} px, max {rms.max():.3f} px"
        )
    elif he is not None:
        lines.append(
            f"  residuals per pose: rotation max {he.rotation_residual_deg.max():.3f} deg, "
            f"translation max {he.translation_residual_mm.max():.3f} mm"
        )
    return lines


def _camera_matrix_text(intr) -> str:
    """``fx 812.31 +- 0.26 ... px``: the focal lengths and principal point, each with its
    standard uncertainty where the fit gave one.
    """
    K, std = intr.K, intr.std
    values = {"fx": K[0, 0], "fy": K[1, 1], "cx": K[0, 2], "cy": K[1, 2]}
    parts = [f"{k} {v:.2f}" + (f" +- {std[k]:.2f}" if k in std else "") for k, v in values.items()]
    return " ".join(parts) + " px"


def checkerboard_text(r: dict, step: str, method: str, folder) -> list[str]:
    """A checkerboard session's calibration (``calibrate_checkerboard_session``)."""
    intr = r["intrinsics"]
    lines = [
        f"robogonio calibrate: board found in {len(intr.used)} of "
        f"{len(intr.used) + len(intr.rejected)} captures"
        + (f" (not found: {list(intr.rejected)})" if intr.rejected else ""),
        *(f"  capture {c}: {w}" for c, w in r["report"].get("why_rejected", {}).items()),
        f"  intrinsics: {_camera_matrix_text(intr)}, distortion "
        f"{np.round(intr.distortion, 4).tolist()}, RMS {intr.rms_px:.3f} px",
    ]
    if step == "handeye":
        lines += _handeye_lines(r["cam2flange"], method, r["handeye"], r.get("reprojection_rms_px"))
    return [*lines, f"  written to {folder}"]


def images_text(intr, rec: dict, out) -> list[str]:
    """Intrinsics from a lab's own images (``calibrate_images``)."""
    lines = [
        f"robogonio calibrate intrinsics: board found in {len(rec['images'])} of "
        f"{len(rec['images']) + len(rec['not_used'])} images; RMS {intr.rms_px:.3f} px",
        f"  {_camera_matrix_text(intr)}, distortion {np.round(intr.distortion, 4).tolist()}",
    ]
    lines += [f"  {name}: not used: {why}" for name, why in rec["not_used"].items()]
    worst = sorted(rec["images"].items(), key=lambda kv: -kv[1])[:3]
    lines.append("  largest errors: " + ", ".join(f"{n} {v:.3f} px" for n, v in worst))
    return [*lines, f"  written to {out}" if out else "  (not written: --out F.json or F.yml)"]


def handeye_images_text(rec: dict, out) -> list[str]:
    """Hand-eye from a lab's images and robot poses (``handeye_from_images``), with the
    quality figures of ``robogonio.calib.handeye_report``.
    """
    X, q = np.array(rec["cam2flange"]), rec["quality"]
    lines = [
        f"robogonio calibrate handeye ({rec['method']}): {len(rec['images'])} image and pose "
        f"pairs used, {len(rec['not_used'])} left out; cam2flange t = "
        f"{np.round(X[:3, 3], 3).tolist()} mm",
        f"  AX = XB over pose pairs: median {q['ax_xb_deg_median']:.4f} deg, "
        f"{q['ax_xb_mm_median']:.3f} mm; board in the base: spread max "
        f"{q['board_spread_deg_max']:.4f} deg, {q['board_spread_mm_max']:.3f} mm",
        f"  reprojection through the reported poses: median {q['reprojection_px_median']:.3f} "
        f"px; cross-validated on held-out images: median {q['cross_validated_px_median']:.3f} "
        f"px, mean {q['cross_validated_px_mean']:.3f} px",
    ]
    if rec.get("diagnosis"):
        lines.append(f"  {rec['diagnosis']}")
    rp = rec.get("reprojection")
    if rp:
        seen = rp.get("prior_chi2_per_dof_by_sigma")
        how = f" (the robot prior's chi2/dof by sigma {seen})" if seen else ""
        lines.append(
            f"  reprojection refinement: robot sigma {rp['robot_sigma_mm']} mm, its "
            f"corrections consistent with it{how}; held-out error {rp['cross_validated_px']} px"
        )
        if "edge" in rp:
            lines.append(f"  {rp['edge']}")
        if "not_used" in rp:
            lines.append(f"  {rp['not_used']}")
    if "fit_px_median" in q:
        lines.append(
            f"  its own fit through the poses it corrected: median {q['fit_px_median']:.3f} px; "
            f"robot corrections median {q['robot_correction_mm_median']:.3f} mm / "
            f"{q['robot_correction_deg_median']:.4f} deg, max {q['robot_correction_mm_max']:.3f}"
            f" mm / {q['robot_correction_deg_max']:.4f} deg (per pose in the file written)"
        )
    if rec.get("dropped_outliers"):
        lines.append(f"  outlier poses left out (--drop-outliers): {rec['dropped_outliers']}")
    if rec["outlier_images"]:
        lines.append(
            f"  outlier poses (check them, or leave them out with --drop-outliers): "
            f"{rec['outlier_images']}"
        )
    lines += [f"  {n}: not used: {why}" for n, why in rec["not_used"].items()]
    return [*lines, f"  written to {out}" if out else "  (not written: --out H.json)"]


def handeye_text(he, method: str, out) -> list[str]:
    """Hand-eye from a pose file (``handeye_from_pose_file``)."""
    n = len(he.rotation_residual_deg)
    return [
        f"robogonio calibrate handeye ({method}, {n} poses):",
        *_handeye_lines(he.cam2flange, method, he),
        f"  written to {out}",
    ]


def refine_text(r, out: dict, truth: dict | None, folder) -> list[str]:
    """The photometric refinement (``refine_axis_session``), and its error against the
    twin's truth when there is one (``robogonio.workflows.score.axis_errors``).
    """
    lines = [
        f"robogonio calibrate refine: E {r.energy_before:.1f} -> {r.energy_after:.1f} DN in "
        f"{r.evaluations} rig evaluations ({out['moves']} moves); model misfit "
        f"{r.shift_residual_px:.3f} px, tilt std {r.tilt_std_deg[0]:.4f} / "
        f"{r.tilt_std_deg[1]:.4f} deg, offset std {r.offset_std_mm[0]:.3f} / "
        f"{r.offset_std_mm[1]:.3f} mm"
    ]
    if not r.improved:
        lines.append(
            "  the refinement found no energy lower than the hand-eye estimate's by more than "
            "the energy's own noise: that estimate is kept unchanged (more frames per image, "
            "--frames, lower the noise)"
        )
    elif r.chosen == "shift":
        lines.append(
            "  kept the shift stage's estimate: the energy stage lowered the energy by no more "
            "than its noise"
        )
    if truth is not None:
        b, a = truth["axis_error_before"], truth["axis_error_after"]
        lines.append(
            f"  against the twin's truth: optical axis {b['deg']:.4f} -> {a['deg']:.4f} deg, "
            f"lateral offset {b['mm']:.3f} -> {a['mm']:.3f} mm"
        )
    return [*lines, f"  written to {folder / 'photometric.json'} and fig6_difference.png"]


def artifact_text(fits, out: dict, truth: dict | None, folder) -> list[str]:
    """Camera poses from the artifact (``calibrate_artifact_session``), and their errors
    against the twin's truth (``robogonio.workflows.score.pose_errors_against_truth``).
    """
    lines = []
    if out["refined_intrinsics"]:
        K1 = np.array(out["K"])
        lines.append(
            f"  intrinsics refined with the artifact views: fx {K1[0, 0]:.2f} fy {K1[1, 1]:.2f}"
            f" cx {K1[0, 2]:.2f} cy {K1[1, 2]:.2f} px"
        )
    good = [f for f in fits if f.ok]
    lines.append(
        f"robogonio calibrate poses: {len(good)} of {len(fits)} images fitted, median misfit "
        f"{out['median_rms_px']:.3f} px, median std {out['median_std_deg']:.4f} deg / "
        f"{out['median_std_mm']:.3f} mm (camera from {out['sources']['intrinsics']})"
    )
    lines += [f"  capture {f['capture']}: not used: {f['reason']}" for f in out["failed"]]
    if truth is not None:
        a, p = truth["angle_deg"], truth["position_mm"]
        lines.append(
            f"  against the twin's truth: median {np.median(a):.4f} deg, {np.median(p):.3f} mm "
            f"(90 %: {np.percentile(a, 90):.4f} deg, {np.percentile(p, 90):.3f} mm)"
        )
    return [*lines, f"  written to {folder / 'poses.json'}"]


def bulbs_text(fits, out: dict, truth: dict | None, folder) -> list[str]:
    """Bulb positions through the mirror (``calibrate_mirror_session``), each with its error
    against the twin's truth (``robogonio.workflows.score.bulb_errors_per_bulb``).
    """
    done = [f for f in fits if f.status != "nominal"]
    arch = [f.bulb for f in fits if f.status == "arch-constrained"]
    lines = [
        f"robogonio calibrate lights: {len(done)} of {len(fits)} bulbs measured "
        f"(camera poses from {out['sources'].get('poses', 'the robot')})"
        + (
            f"; the distance of bulb(s) {arch} comes from the arch's radius within "
            f"{out['prior_sigma_mm']} mm ([lights] position_sigma_mm): the mirror's rays fix "
            "their direction, not their distance"
            if arch
            else ""
        )
    ]
    for f in fits:
        if f.status == "nominal":
            lines.append(f"  bulb {f.bulb:2d}: nominal kept: {f.reason}")
            continue
        seen = (
            f"{len(f.views)} views over {f.spread_deg:.1f} deg, rms {f.rms_mm:.3f} mm"
            if len(f.views) > 1
            else "1 view (fixed across its ray, its distance from the arch)"
        )
        line = (
            f"  bulb {f.bulb:2d}: {np.round(f.position, 2).tolist()} mm, {seen}, std "
            f"{f.std_mm:.2f} mm (direction {f.direction_std_deg:.3f} deg)"
            + (f", {len(f.outlier_views)} outlier view(s) left out" if f.outlier_views else "")
        )
        if truth is not None:
            mm, deg = truth[f.bulb]
            line += f"; truth: {mm:.2f} mm, direction {deg:.3f} deg"
        lines.append(line)
    return [*lines, f"  written to {folder / 'bulbs.json'}"]


def stray_text(report: dict, out, truth: dict | None) -> list[str]:
    """The stray light through a light trap (``calibrate_trap_session``), against the twin's
    truth (``robogonio.workflows.score.stray_against_truth``) where there is one.
    """
    f, u = report["stray_fraction"], report["stray_std"]
    lines = [
        f"robogonio calibrate stray: {report['captures']} trap captures against "
        f"{report['reference']}",
        "  fraction of a white diffuser's radiance: "
        + ", ".join(f"{a:.3g} +- {b:.2g}" for a, b in zip(f, u, strict=True)),
        "  chi2/dof of the views "
        + ", ".join(f"{v:.2f}" for v in report["chi2_per_dof"])
        + "; spread between views "
        + ", ".join(f"{v:.2g}" for v in report["spread"]),
    ]
    if truth is not None:
        lines.append(
            f"  twin's truth {truth['true_fraction']:.3g}: error / std "
            + ", ".join(f"{v:+.2f}" for v in truth["error_over_std"])
        )
    lines.append(f"  written to {out} (calibrate combine --stray)")
    return lines


def combine_text(cal, out) -> list[str]:
    """The combined calibration (``combined_calibration``) and where each part came from."""
    lines = [f"robogonio calibrate combine: {out} from"]
    lines += [f"  {key:<16} {src}" for key, src in cal.sources.items()]
    if cal.stop_cam2sample is None:
        lines.append(
            "  (no poses.json: the camera poses come from the robot and the tool transform)"
        )
    if cal.bulbs_sample_mm is None:
        lines.append("  (no bulbs.json: the bulbs stay at their nominal positions)")
    if cal.stray_fraction is None:
        lines.append("  (no stray.json: the stray light keeps its stated level, uncorrected)")
    return lines


def _rgb(values) -> str:
    return " / ".join(f"{v:.3f}" for v in values)


def demo_text(s) -> str:
    """A demo's summary (``robogonio.io.summary.DemoSummary``, what
    ``robogonio.workflows.demo.run_demo`` returns) as a short terminal table, with what to
    notice.
    """
    plan = f"{s.step_deg:g} deg grid" if not s.captures else f"{s.captures} captures"
    lines = [f"robogonio demo: {s.material} (seed {s.seed}, {plan})"]
    w = max(len(r.step) for r in s.steps)
    lines.append(f"  {'step':{w}s} {'compute':>9s} {'robot (modeled)':>15s}  software")
    for r in s.steps:
        rob = f"{r.robot_s / 60:6.1f} min" if r.robot_s else ""
        sw = f"{r.software_s / r.robot_s:8.1%}" if r.robot_s and r.software_s is not None else ""
        lines.append(f"  {r.step:{w}s} {r.compute_s:7.1f} s {rob:>15s}  {sw}".rstrip())
    t = s.totals
    share = f"  {t['software_s'] / t['robot_s']:8.1%}" if t["robot_s"] else ""
    lines.append(f"  {'total':{w}s} {t['compute_s']:7.1f} s {t['robot_s'] / 60:11.1f} min{share}")
    e = s.errors
    he, after, cp, bu = e.handeye, e.handeye_after_photometric, e.camera_poses, e.bulbs
    lines.append("  against the twin's truth:")
    lines.append(
        f"    hand-eye {he.rotation_deg:.4f} deg / {he.translation_mm:.3f} mm; after the "
        f"photometric refinement {after.rotation_deg:.4f} deg / {after.translation_mm:.3f} mm"
    )
    if cp.images:
        lines.append(
            f"    camera poses (median of {cp.images}) {cp.angle_median_deg:.4f} deg / "
            f"{cp.position_median_mm:.3f} mm"
        )
    if bu.bulbs:
        lines.append(
            f"    bulbs ({bu.bulbs} triangulated) median {bu.position_median_mm:.2f} mm, "
            f"direction {bu.direction_median_deg:.3f} deg"
        )
    sm = e.samples
    lines.append(
        "    samples: median relative error "
        + " / ".join(f"{v:.2%}" for v in sm.rel_err_median)
        + " (R/G/B), 90 %: "
        + " / ".join(f"{v:.2%}" for v in sm.rel_err_p90)
        + ", masked "
        + " / ".join(f"{v:.1%}" for v in sm.masked_fraction)
    )
    cov = e.coverage
    if cov:
        lines.append(
            f"    uncertainty: truth within 2 u for {cov.fraction_all_channels:.1%} of the "
            "valid samples, median U (k = 2) " + " / ".join(f"{v:.2%}" for v in cov.median_expanded)
        )
    check = s.reduction.get("uncertainty", {}).get("check")
    if check:
        lines.append(f"    without the truth: {check['says']}")
    for f in e.fills.values():
        lines.append(f"    {f.label} fill: log-RMSE " + _rgb(f.log_rmse))
    sl = e.sample_level
    if sl is not None:
        for r, label in ((sl.this_plan, "this plan"), (sl.dense, "dense 7.5 deg scan")):
            lines.append(
                f"    at sample level ({r.captures} captures, {r.noise:.0%} noise), {label}: "
                + ", ".join(f"{f.label} {_rgb(f.log_rmse)}" for f in r.fills.values())
            )
        lines.append(
            f"    modeled material scan: this plan {s.plan.modeled_s / 60:.1f} min, dense "
            f"7.5 deg {sl.dense_modeled_s / 60:.1f} min"
        )
    says = notices(s)
    if says:
        lines.append("  to notice:")
        for t in says:
            lines += textwrap.wrap(t, 96, initial_indent="    - ", subsequent_indent="      ")
    return "\n".join(lines)
