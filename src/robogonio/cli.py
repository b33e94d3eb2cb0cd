"""Command line: one command per stage of the instrument.

robogonio demo                   the whole instrument on the simulated rig
robogonio init PATH              write a commented default rig.toml
robogonio plan                   plan and check a scan, write its files
robogonio acquire                a scan on the twin or the real cell (journaled, resumable)
robogonio cell                   check the real cell's devices (moves nothing)
robogonio calibrate STEP         intrinsics, handeye, refine, poses, lights, combine
robogonio reduce                 material and Spectralon sessions to a samples table
robogonio fill                   a MERL cube from a samples table (nearest or PCA)
robogonio prior build|select     the PCA prior, the best directions to measure
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
import time
from pathlib import Path

import numpy as np

from robogonio import __version__
from robogonio.io.atomic import write_json
from robogonio.io.plan import read_plan
from robogonio.targets import KINDS

EXIT_BAD_INPUT = 2
EXIT_SCAN_STOPPED = 3
EXIT_DEVICE = 4


def _progress(label: str):
    """A one-line progress report on stderr (only on a terminal)."""
    t0 = time.monotonic()

    def report(done: int, total: int):
        if not sys.stderr.isatty():
            return
        el = time.monotonic() - t0
        eta = el / done * (total - done) if done else 0.0
        sys.stderr.write(f"\r{label}: {done}/{total}  {el:5.0f} s elapsed, ETA {eta:4.0f} s ")
        if done >= total:
            sys.stderr.write("\n")
        sys.stderr.flush()

    return report


def format_duration(s: float) -> str:
    h, rem = divmod(round(s), 3600)
    m, sec = divmod(rem, 60)
    return f"{h} h {m:02d} min" if h else f"{m} min {sec:02d} s"


def cmd_demo(args) -> int:
    from robogonio.demo import run_demo, summary_table

    t0 = time.perf_counter()
    s = run_demo(
        args.out,
        material=args.material,
        seed=args.seed,
        step_deg=args.step_deg,
        scale=args.scale,
        log=lambda m: print(m, flush=True),
    )
    print(summary_table(s))
    print(
        f"  wrote {args.out}/summary.json, samples.csv, brdf_nearest.binary, brdf_pca.binary "
        f"and the sessions in {time.perf_counter() - t0:.0f} s"
    )
    return 0


def cmd_init(args) -> int:
    from robogonio.config import write_default_config

    path = write_default_config(args.path, overwrite=args.force)
    print(f"wrote {path}")
    return 0


def cmd_plan(args) -> int:
    from robogonio.config import load_config
    from robogonio.io.plan import plan_summary, write_plan
    from robogonio.plan import make_plan, optimise_centre

    cfg = load_config(args.config)
    if args.order:
        cfg = cfg.replace(schedule=dataclasses.replace(cfg.schedule, order=args.order))
    if args.step_deg is not None:
        cfg = cfg.replace(hemisphere=cfg.hemisphere.with_step(args.step_deg))
    search = None
    if args.optimise_centre:
        search = optimise_centre(cfg, progress=None if args.json else _progress("centre search"))
        cfg = cfg.replace(
            hemisphere=dataclasses.replace(cfg.hemisphere, centre_mm=tuple(search["centre_mm"]))
        )
    t0 = time.perf_counter()
    plan = make_plan(cfg)
    files = write_plan(plan, args.out)
    if not args.no_plot:
        from robogonio.render.plots import plot_trajectory

        files["trajectory"] = plot_trajectory(plan, Path(args.out) / "trajectory.png")
    elapsed = time.perf_counter() - t0
    summary = plan_summary(plan)
    summary["planning_s"] = round(elapsed, 3)
    summary["files"] = {k: str(v) for k, v in files.items()}
    if search:
        summary["centre_search"] = search
    if args.json:
        print(json.dumps(summary, indent=2))
        return 0
    s = summary
    jm = ", ".join(f"J{i + 1} {v:.1f}" for i, v in enumerate(s["worst_joint_margin_per_axis_deg"]))
    left = ", ".join(f"{n} {r}" for r, n in s["pairs_left_out"].items()) or "none"
    print(
        f"robogonio plan: {s['stops']} stops, {s['lights']} lights, {s['captures']} captures "
        f"(left out: {left})"
    )
    print(
        f"  centre {s['centre_mm']} mm, radius {s['radius_mm']} mm, steps "
        f"{s['step_deg']['elevation']} / {s['step_deg']['azimuth']} deg (elevation / azimuth)"
    )
    print(
        f"  reachable: every stop; worst wrist margin |q5| {s['worst_wrist_margin_deg']:.1f} deg,"
        f" worst joint-limit margin {s['worst_joint_margin_deg']:.1f} deg at {s['worst_stop']}"
    )
    print(f"  worst margin per joint: {jm} deg")
    print(
        f"  safety: every stop and move clear of the keep-out volumes; FK check "
        f"{s['max_fk_error_mm']:.1e} mm"
    )
    for order, d in plan.durations.items():
        mark = "*" if order == s["order"] else " "
        print(
            f"  {mark} {order:9s} {format_duration(d['total_s']):>13s}  (moves "
            f"{d['moves_s']:.0f} s, settle {d['settle_s']:.0f} s, lights {d['lights_s']:.0f} s,"
            f" images {d['images_s']:.0f} s)"
        )
    if search:
        print(
            f"  centre search: best {search['centre_mm']} mm, worst margin "
            f"{search['worst_margin_deg']:.1f} deg over {search['evaluated']} centres"
        )
    print(
        f"  planned in {elapsed:.2f} s; files in {Path(args.out)}: "
        + ", ".join(p.name for p in files.values())
    )
    return 0


def cmd_acquire(args) -> int:
    from robogonio.acquire import AcquisitionError, acquire_twin
    from robogonio.config import load_config
    from robogonio.plan import make_plan
    from robogonio.rig.sim.twin import TwinParams

    if args.calibration_poses:
        from robogonio.plan.calibration import calibration_stops

        if args.kind not in ("checkerboard", "artifact"):
            raise ValueError("--calibration-poses is for checkerboard and artifact captures")
        cfg = load_config(args.config)
        plan = make_plan(cfg, stops=calibration_stops(cfg, args.calibration_poses, seed=args.seed))
    elif args.plan is not None:
        plan = read_plan(args.plan)
    else:
        plan = make_plan(load_config(args.config), step_deg=args.step_deg)
    if args.rig == "twin" and (args.dry_run or args.offline):
        raise ValueError("--dry-run and --offline are for the real cell (--rig real)")
    if args.dry_run:
        from robogonio.acquire import dry_run

        out = args.out / "dry_run.txt" if args.out.suffix != ".txt" else args.out
        r = dry_run(plan, args.kind, out)
        if args.json:
            print(json.dumps(r, indent=2))
        else:
            print(
                f"robogonio acquire --dry-run: {r['captures']} {args.kind} captures, "
                f"{r['moves']} robot moves, {r['light_commands']} light commands, all checked "
                f"and none sent; the commands are in {r['commands_file']}"
            )
        return 0
    try:
        if args.rig == "real":
            from robogonio.acquire import acquire_real

            summary = acquire_real(
                plan,
                args.kind,
                args.out,
                offline=args.offline,
                resume=args.resume,
                progress=not args.json,
            )
        else:
            summary = acquire_twin(
                plan,
                args.kind,
                args.out,
                material=args.material,
                seed=args.seed,
                params=TwinParams(scale=args.scale),
                resume=args.resume,
                progress=not args.json,
            )
    except AcquisitionError as exc:
        print(f"robogonio acquire: scan stopped: {exc}", file=sys.stderr)
        return EXIT_SCAN_STOPPED
    if args.json:
        print(json.dumps(summary, indent=2))
    else:
        print(
            f"robogonio acquire: {summary['captures']} {args.kind} captures in "
            f"{summary['session']} ({summary['acquired']} taken now, "
            f"{summary['already_done']} already done, {summary['seconds']:.1f} s)"
        )
    return 0


def cmd_cell(args) -> int:
    from robogonio.acquire import close_devices
    from robogonio.config import load_config
    from robogonio.rig.check import check_cell
    from robogonio.rig.connect import connect_real

    plan = read_plan(args.plan) if args.plan is not None else None
    cfg = plan.config if plan is not None else load_config(args.config)
    devices = connect_real(cfg, camera=not args.no_camera)
    try:
        report = check_cell(cfg, *devices, plan=plan, exposure_s=args.exposure)
    finally:
        close_devices(devices)
    if args.json:
        print(json.dumps(report.to_dict(), indent=2))
    else:
        print("robogonio cell: " + ("ready" if report.ok else "not ready"))
        print("\n".join("  " + line for line in report.lines()))
    return 0 if report.ok else EXIT_DEVICE


def cmd_reduce(args) -> int:
    from robogonio.io.samples import write_samples
    from robogonio.reduce import load_calibration, reduce_sessions

    calib = load_calibration(args.calibration) if args.calibration else None
    samples, report = reduce_sessions(
        args.session,
        args.reference,
        calibration=calib,
        roi_radius_mm=args.roi_radius_mm,
        snr_min=args.snr_min,
        corrected_reference=args.corrected_reference,
        progress=None if args.json else _progress("reduce"),
    )
    write_samples(args.out, samples)
    report["out"] = str(args.out)
    if args.json:
        print(json.dumps(report, indent=2))
    else:
        masked = ", ".join(
            f"{c} {100 * v:.1f} %"
            for c, v in zip("RGB", report["masked_fraction_per_channel"], strict=True)
        )
        print(
            f"robogonio reduce: {report['pairs']} samples to {args.out} ({report['geometry']} "
            f"geometry, {'measured' if args.corrected_reference else 'Lambertian'} reference); "
            f"masked by the noise floor: {masked}"
        )
    return 0


def _prior(args):
    """The PCA prior: a saved prior folder or a MERL directory given by --prior, else the
    shipped MERL fits (built once, then cached)."""
    from robogonio.io.prior import open_prior

    return open_prior(args.prior, cache=args.cache, progress=_progress("prior build"))


def cmd_fill(args) -> int:
    from robogonio.brdf.checks import directional_albedo
    from robogonio.io.merl import write_merl
    from robogonio.io.samples import read_samples

    samples = read_samples(args.samples)
    if args.method == "nearest":
        from robogonio.brdf.nearest import fill_nearest

        t0 = time.perf_counter()
        cube = fill_nearest(samples)
    else:
        from robogonio.brdf.pca import reconstruct

        prior = _prior(args)
        t0 = time.perf_counter()
        cube = reconstruct(prior, samples, k=args.k, eta=args.eta)
    elapsed = time.perf_counter() - t0
    write_merl(args.out, cube)
    filled = int(np.isfinite(cube).all(axis=-1).sum())
    theta = np.radians(np.arange(0, 90, 5.0))
    albedo = directional_albedo(cube, theta)
    over = theta[(albedo > 1).any(axis=1)]
    print(
        f"robogonio fill: {len(samples)} samples -> {args.out} ({args.method}, {filled} of "
        f"{cube[..., 0].size} cells filled, the rest below the horizon; {elapsed:.2f} s)"
    )
    print(
        f"  directional albedo max {albedo.max():.3f}"
        + (
            f"; above 1 at incidence {', '.join(f'{np.degrees(t):.0f}' for t in over)} deg"
            if len(over)
            else "; energy conserving at every incidence checked"
        )
    )
    return 0


def cmd_prior(args) -> int:
    prior = _prior(args)
    if args.action == "build":
        print(
            f"robogonio prior: {prior.k} components from {len(prior.names)} materials over "
            f"{len(prior.flat)} cells (cached)"
        )
        return 0
    from robogonio.brdf.pca import select_directions
    from robogonio.frames import spherical_from_cartesian

    wi, wo, cond = select_directions(prior, args.n)
    _, ti, pi_ = spherical_from_cartesian(wi)
    _, to, po = spherical_from_cartesian(wo)
    rows = [
        {
            "theta_i_deg": round(float(np.degrees(a)), 3),
            "phi_i_deg": round(float(np.degrees(b)), 3),
            "theta_o_deg": round(float(np.degrees(c)), 3),
            "phi_o_deg": round(float(np.degrees(d)), 3),
        }
        for a, b, c, d in zip(ti, pi_, to, po, strict=True)
    ]
    if args.json:
        print(json.dumps({"directions": rows, "condition_number": cond.tolist()}, indent=2))
    else:
        print(
            f"robogonio prior select: the best {args.n} directions (condition number "
            f"{cond[-1]:.1f})"
        )
        for n, r in enumerate(rows):
            print(
                f"  {n:3d}  light theta {r['theta_i_deg']:6.2f} phi {r['phi_i_deg']:7.2f}   "
                f"camera theta {r['theta_o_deg']:6.2f} phi {r['phi_o_deg']:7.2f}  deg"
            )
    return 0


def cmd_calibrate(args) -> int:
    step = {
        "intrinsics": _calibrate_board,
        "handeye": _calibrate_board,
        "refine": _calibrate_refine,
        "poses": _calibrate_poses,
        "lights": _calibrate_lights,
        "combine": _calibrate_combine,
    }[args.step]
    return step(args)


def _calibrate_combine(args) -> int:
    from robogonio.calibrate import combined_calibration

    if args.calibration is None or args.out is None:
        raise ValueError(
            "calibrate combine needs --calibration (the checkerboard session's calibration "
            "folder) and --out (the JSON for robogonio reduce --calibration)"
        )
    if not (args.calibration / "intrinsics.json").exists():
        raise ValueError(f"{args.calibration} holds no intrinsics.json")
    for given in (args.poses, args.bulbs):
        if given is not None and not given.is_file():
            raise ValueError(f"{given} does not exist")
    rec = combined_calibration(args.calibration, poses=args.poses, bulbs=args.bulbs)
    if "cam2flange" not in rec:
        raise ValueError(f"{args.calibration} holds neither photometric.json nor handeye.json")
    args.out.parent.mkdir(parents=True, exist_ok=True)
    write_json(args.out, rec, indent=1)
    print(f"robogonio calibrate combine: {args.out} from")
    for key, src in rec["sources"].items():
        print(f"  {key:<16} {src}")
    if args.poses is None:
        print("  (no poses.json: the camera poses come from the robot and the tool transform)")
    if args.bulbs is None:
        print("  (no bulbs.json: the bulbs stay at their nominal positions)")
    return 0


def _calibrate_board(args) -> int:
    from robogonio.calibrate import calibrate_checkerboard_session
    from robogonio.frames import rotation_angle_between

    if args.poses_json is not None:
        return _handeye_from_json(args)
    if args.session is None:
        raise ValueError(f"calibrate {args.step} needs a checkerboard session")
    method = args.method if args.step == "handeye" else "liang-mao"
    r = calibrate_checkerboard_session(args.session, method=method)
    intr = r["intrinsics"]
    K = intr.K
    print(
        f"robogonio calibrate: board found in {len(intr.used)} of "
        f"{len(intr.used) + len(intr.rejected)} captures"
        + (f" (not found: {list(intr.rejected)})" if intr.rejected else "")
    )
    print(
        f"  intrinsics: fx {K[0, 0]:.2f} fy {K[1, 1]:.2f} cx {K[0, 2]:.2f} cy {K[1, 2]:.2f} px, "
        f"distortion {np.round(intr.distortion, 4).tolist()}, RMS {intr.rms_px:.3f} px"
    )
    if args.step == "handeye":
        X = r["cam2flange"]
        he = r["handeye"]
        print(
            f"  cam2flange ({method}): t = {np.round(X[:3, 3], 3).tolist()} mm, "
            f"{np.degrees(rotation_angle_between(np.eye(4), X)):.3f} deg from the flange axes"
        )
        if "reprojection_rms_px" in r:
            print(
                f"  reprojection RMS per image: median {np.median(r['reprojection_rms_px']):.3f}"
                f" px, max {r['reprojection_rms_px'].max():.3f} px"
            )
        else:
            print(
                f"  residuals per pose: rotation max {he.rotation_residual_deg.max():.3f} deg, "
                f"translation max {he.translation_residual_mm.max():.3f} mm"
            )
    print(f"  written to {args.session / 'calibration'}")
    return 0


def _handeye_from_json(args) -> int:
    from robogonio.calib.handeye import hand_eye

    if args.step != "handeye" or args.method == "reprojection":
        raise ValueError("--poses-json is for calibrate handeye with a pose-based method")
    try:
        d = json.loads(Path(args.poses_json).read_text())
        F, T = np.array(d["flange2base"], float), np.array(d["target2cam"], float)
    except (OSError, KeyError, TypeError, ValueError) as exc:
        raise ValueError(
            f"{args.poses_json}: need {{'flange2base': [4x4, ...], 'target2cam': [4x4, ...]}} "
            f"in mm ({exc})"
        ) from exc
    he = hand_eye(F, T, args.method)
    out = args.out or Path(args.poses_json).with_name("handeye.json")
    write_json(out, he.to_dict(), indent=2)
    X = he.cam2flange
    print(
        f"robogonio calibrate handeye ({args.method}, {len(F)} poses): t = "
        f"{np.round(X[:3, 3], 3).tolist()} mm; residuals per pose: rotation max "
        f"{he.rotation_residual_deg.max():.3f} deg, translation max "
        f"{he.translation_residual_mm.max():.3f} mm\n  written to {out}"
    )
    return 0


def _need_session(args):
    if args.session is None:
        raise ValueError(f"calibrate {args.step} needs a session")
    return args.session


def _calibrate_refine(args) -> int:
    from robogonio.calibrate import refine_axis_session

    root = _need_session(args)
    devices = None
    if args.rig == "real":
        from robogonio.config import load_config
        from robogonio.rig.connect import connect_real

        # Targets come from checked_joints one by one (the driver is told each one).
        devices = connect_real(load_config(root / "plan" / "rig.toml"))
    try:
        r, out = refine_axis_session(
            root,
            args.distances,
            frames=args.frames,
            max_evaluations=args.evaluations,
            devices=devices,
        )
    finally:
        if devices is not None:
            from robogonio.acquire import close_devices

            close_devices(devices)
    print(
        f"robogonio calibrate refine: E {r.energy_before:.1f} -> {r.energy_after:.1f} DN in "
        f"{r.evaluations} rig evaluations ({out['moves']} moves); model misfit "
        f"{r.shift_residual_px:.3f} px, tilt std {r.tilt_std_deg[0]:.4f} / "
        f"{r.tilt_std_deg[1]:.4f} deg, offset std {r.offset_std_mm[0]:.3f} / "
        f"{r.offset_std_mm[1]:.3f} mm"
    )
    if "truth" in out:
        b, a = out["truth"]["axis_error_before"], out["truth"]["axis_error_after"]
        print(
            f"  against the twin's truth: optical axis {b['deg']:.4f} -> {a['deg']:.4f} deg, "
            f"lateral offset {b['mm']:.3f} -> {a['mm']:.3f} mm"
        )
    print(f"  written to {root / 'calibration' / 'photometric.json'} and fig6_difference.png")
    return 0


def _annotation(args, root):
    from robogonio.calibrate import read_annotation, twin_annotation

    if args.centres is not None:
        return read_annotation(args.centres)
    if args.from_truth:
        return twin_annotation(root)
    if not sys.stdin.isatty():
        raise ValueError(
            "calibrate poses needs the sphere centres in the first image: --centres FILE "
            '({"centres_px": [[u, v], ...]} in the order of the artifact\'s spheres), '
            "--from-truth on the simulated rig, or run it in a terminal to type them"
        )
    from robogonio.calib.artifact import Artifact

    n = len(Artifact.default().centres)
    print(f"  look at {root / 'previews'} (first capture) and type the centre of each sphere:")
    pts = []
    for j in range(n):
        text = input(f"  sphere {j} (centre {Artifact.default().centres[j].tolist()} mm): u v = ")
        try:
            u, v = (float(t) for t in text.replace(",", " ").split())
        except ValueError as exc:
            raise ValueError(f"expected two numbers 'u v', got {text!r}") from exc
        pts.append((u, v))
    return np.array(pts)


def _calibrate_poses(args) -> int:
    from robogonio.calibrate import calibrate_artifact_session
    from robogonio.score import pose_errors_against_truth

    root = _need_session(args)
    uv = _annotation(args, root)
    fits, out = calibrate_artifact_session(
        root, uv, calibration=args.calibration, refine_intrinsics=args.refine_intrinsics
    )
    if out["refined_intrinsics"]:
        K1 = np.array(out["K"])
        print(
            f"  intrinsics refined with the artifact views: fx {K1[0, 0]:.2f} fy {K1[1, 1]:.2f}"
            f" cx {K1[0, 2]:.2f} cy {K1[1, 2]:.2f} px"
        )
    good = [f for f in fits if f.ok]
    print(
        f"robogonio calibrate poses: {len(good)} of {len(fits)} images fitted, median misfit "
        f"{out['median_rms_px']:.3f} px, median std {out['median_std_deg']:.4f} deg / "
        f"{out['median_std_mm']:.3f} mm (camera from {out['sources']['intrinsics']})"
    )
    for f in out["failed"]:
        print(f"  capture {f['capture']}: not used: {f['reason']}")
    if (root / "truth" / "truth.json").exists():
        e = pose_errors_against_truth(root, fits)
        print(
            f"  against the twin's truth: median {np.median(e['angle_deg']):.4f} deg, "
            f"{np.median(e['position_mm']):.3f} mm (90 %: {np.percentile(e['angle_deg'], 90):.4f}"
            f" deg, {np.percentile(e['position_mm'], 90):.3f} mm)"
        )
    print(f"  written to {root / 'calibration' / 'poses.json'}")
    return 0


def _calibrate_lights(args) -> int:
    from robogonio.calibrate import calibrate_mirror_session

    root = _need_session(args)
    fits, out = calibrate_mirror_session(
        root, calibration=args.calibration, poses=args.poses, mirror_z_mm=args.mirror_z
    )
    done = [f for f in fits if f.status != "nominal"]
    arch = [f.bulb for f in fits if f.status == "arch-constrained"]
    print(
        f"robogonio calibrate lights: {len(done)} of {len(fits)} bulbs measured "
        f"(camera poses from {out['sources'].get('poses', 'the robot')})"
        + (
            f"; the distance of bulb(s) {arch} comes from the arch's radius within "
            f"{out['prior_sigma_mm']} mm ([lights] position_sigma_mm): the mirror's rays fix "
            "their direction, not their distance"
            if arch
            else ""
        )
    )
    truth = root / "truth" / "truth.json"
    tb = np.array(json.loads(truth.read_text())["bulbs_sample_mm"]) if truth.exists() else None
    for f in fits:
        if f.status == "nominal":
            print(f"  bulb {f.bulb:2d}: nominal kept: {f.reason}")
            continue
        line = (
            f"  bulb {f.bulb:2d}: {np.round(f.position, 2).tolist()} mm, {len(f.views)} views "
            f"over {f.spread_deg:.1f} deg, rms {f.rms_mm:.3f} mm, std {f.std_mm:.2f} mm "
            f"(direction {f.direction_std_deg:.3f} deg)"
            + (f", {len(f.outlier_views)} outlier view(s) left out" if f.outlier_views else "")
        )
        if tb is not None:
            a, b = f.position / np.linalg.norm(f.position), tb[f.bulb] / np.linalg.norm(tb[f.bulb])
            line += (
                f"; truth: {np.linalg.norm(f.position - tb[f.bulb]):.2f} mm, direction "
                f"{np.degrees(np.arccos(np.clip(a @ b, -1, 1))):.3f} deg"
            )
        print(line)
    print(f"  written to {root / 'calibration' / 'bulbs.json'}")
    return 0


def _twin_arguments(q, material: str) -> None:
    """The simulated cell's material, seed and image scale."""
    q.add_argument(
        "--material",
        default=material,
        help="sample material: a shipped name (merl/..., rgl/..., lambertian, plastic, "
        "conductor), a neural-fit .h5 file or a MERL .binary file",
    )
    q.add_argument("--seed", type=int, default=0, help="seed of the simulated cell")
    q.add_argument(
        "--scale",
        type=float,
        default=0.125,
        help="rendered image size relative to the 3376 x 2704 sensor",
    )


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="robogonio", description="A robot-arm gonioreflectometer.")
    p.add_argument("--version", action="version", version=f"robogonio {__version__}")
    sub = p.add_subparsers(dest="command", required=True)

    q = sub.add_parser(
        "demo",
        help="the whole instrument on the simulated rig: calibrate, scan, reduce, fill, score",
    )
    _twin_arguments(q, "rgl/paper_blue_rgb")
    q.add_argument(
        "--step-deg", type=float, default=15.0, help="hemisphere grid, deg (7.5: full density)"
    )
    q.add_argument("--out", type=Path, default=Path("demo"), help="output folder")
    q.set_defaults(func=cmd_demo)

    q = sub.add_parser("init", help="write a commented default rig.toml")
    q.add_argument("path", type=Path, help="file (or folder) to write")
    q.add_argument("--force", action="store_true", help="overwrite an existing file")
    q.set_defaults(func=cmd_init)

    q = sub.add_parser("plan", help="plan and check a scan; write targets, schedule, RAPID, plot")
    q.add_argument("--config", type=Path, default=None, help="rig.toml (default rig if omitted)")
    q.add_argument("--out", type=Path, default=Path("plan"), help="output folder (./plan)")
    q.add_argument(
        "--step-deg",
        type=float,
        default=None,
        help="grid step in elevation and azimuth, deg (coarse scans)",
    )
    q.add_argument(
        "--order",
        choices=("per-stop", "per-light"),
        default=None,
        help="capture order written to schedule.csv and the RAPID module",
    )
    q.add_argument(
        "--optimise-centre",
        action="store_true",
        help="search the hemisphere centre with the best worst-case margins first",
    )
    q.add_argument("--no-plot", action="store_true", help="skip trajectory.png")
    q.add_argument("--json", action="store_true", help="print the summary as JSON")
    q.set_defaults(func=cmd_plan)

    q = sub.add_parser(
        "acquire",
        help="run a scan on the simulated rig or the real cell (journaled, resumable)",
        description="The real cell is described by the [hardware] section of the rig.toml "
        "(docs/hardware.md); run it with --dry-run first.",
    )
    q.add_argument("--config", type=Path, default=None, help="rig.toml (default rig if omitted)")
    q.add_argument(
        "--rig",
        choices=("twin", "real"),
        default="twin",
        help="the simulated rig (default) or the cell of the config's [hardware] section",
    )
    q.add_argument(
        "--dry-run",
        action="store_true",
        help="real: check and log every robot and light command, send none, capture nothing",
    )
    q.add_argument(
        "--offline",
        action="store_true",
        help="real: the controller runs the session's plan/scan_<kind>.mod; follow its handshake",
    )
    q.add_argument(
        "--kind",
        required=True,
        choices=KINDS,
        help="what stands in the sample's place",
    )
    q.add_argument("--out", type=Path, required=True, help="session folder")
    q.add_argument("--plan", type=Path, default=None, help="plan folder from robogonio plan")
    q.add_argument("--step-deg", type=float, default=None, help="grid step when planning here")
    q.add_argument("--resume", action="store_true", help="continue an interrupted session")
    _twin_arguments(q, "lambertian")
    q.add_argument(
        "--calibration-poses",
        type=int,
        default=None,
        metavar="N",
        help="checkerboard/artifact: N seeded calibration poses (varied distance and "
        "board placement) instead of the hemisphere",
    )
    q.add_argument("--json", action="store_true", help="print the summary as JSON")
    q.set_defaults(func=cmd_acquire)

    q = sub.add_parser(
        "cell",
        help="check the real cell's devices before a scan (moves nothing)",
        description="Reads the robot's position and controller state, checks the move to the "
        "plan's first stop, takes a dark frame and checks that every bulb brightens the image.",
    )
    q.add_argument("--config", type=Path, default=None, help="rig.toml with its [hardware]")
    q.add_argument("--plan", type=Path, default=None, help="plan folder: check its first move")
    q.add_argument("--no-camera", action="store_true", help="robot and lights only")
    q.add_argument("--exposure", type=float, default=0.02, help="exposure of the checks, s")
    q.add_argument("--json", action="store_true", help="print the report as JSON")
    q.set_defaults(func=cmd_cell)

    q = sub.add_parser(
        "calibrate",
        help="calibrate the instrument: intrinsics, hand-eye, optical axis, poses, bulbs",
        description=(
            "intrinsics|handeye: from a checkerboard session (or --poses-json for hand-eye); "
            "refine: photometric optical axis on the rig of a checkerboard session; poses: "
            "camera poses from an artifact session; lights: bulbs from a mirror session. "
            "Each writes JSON into the session's calibration folder. combine: one JSON of "
            "them all for robogonio reduce --calibration."
        ),
    )
    q.add_argument(
        "step", choices=("intrinsics", "handeye", "refine", "poses", "lights", "combine")
    )
    q.add_argument("session", type=Path, nargs="?", help="the session to calibrate from")
    q.add_argument(
        "--method",
        default="liang-mao",
        choices=("liang-mao", "tsai", "park", "horaud", "andreff", "daniilidis", "reprojection"),
        help="hand-eye method; reprojection refines Liang and Mao on the corners",
    )
    q.add_argument(
        "--poses-json",
        type=Path,
        help='handeye: {"flange2base": [4x4, ...], "target2cam": [4x4, ...]} in mm',
    )
    q.add_argument(
        "--out", type=Path, help="handeye --poses-json: result file; combine: the reduce JSON"
    )
    q.add_argument(
        "--distances",
        type=float,
        nargs="+",
        default=[400.0, 650.0],
        help="refine: board distances of the roll pairs, mm",
    )
    q.add_argument("--frames", type=int, default=2, help="refine: frames averaged per image")
    q.add_argument(
        "--rig",
        choices=("twin", "real"),
        default="twin",
        help="refine: drive the simulated rig of a twin session or the real cell",
    )
    q.add_argument(
        "--evaluations",
        type=int,
        default=24,
        help="refine: rig evaluations allowed to the energy (BFGS) stage",
    )
    q.add_argument("--centres", type=Path, help='poses: {"centres_px": [[u, v], ...]}')
    q.add_argument(
        "--from-truth", action="store_true", help="poses: sphere centres from the twin's truth"
    )
    q.add_argument(
        "--refine-intrinsics",
        action="store_true",
        help="poses: refine focal lengths and principal point with the artifact views",
    )
    q.add_argument(
        "--calibration",
        type=Path,
        help="poses/lights: folder with intrinsics.json and handeye.json "
        "(default: the session's calibration folder)",
    )
    q.add_argument("--poses", type=Path, help="lights, combine: poses.json of an artifact session")
    q.add_argument("--bulbs", type=Path, help="combine: bulbs.json of a mirror session")
    q.add_argument(
        "--mirror-z", type=float, default=0.0, help="lights: mirror surface above the sample, mm"
    )
    q.set_defaults(func=cmd_calibrate)

    q = sub.add_parser("reduce", help="material and Spectralon sessions to a samples table")
    q.add_argument("session", type=Path, help="material session")
    q.add_argument("--reference", type=Path, required=True, help="Spectralon session")
    q.add_argument("--out", type=Path, default=Path("samples.csv"))
    q.add_argument(
        "--calibration",
        type=Path,
        default=None,
        help="calibration JSON (cam2flange, K, distortion, sample2base, bulbs)",
    )
    q.add_argument(
        "--corrected-reference",
        action="store_true",
        help="use the Spectralon's measured BRDF (PTFE) instead of 1/pi",
    )
    q.add_argument("--roi-radius-mm", type=float, default=15.0)
    q.add_argument(
        "--snr-min",
        type=float,
        default=3.0,
        help="per-pixel signal-to-noise below which a channel is masked",
    )
    q.add_argument("--json", action="store_true")
    q.set_defaults(func=cmd_reduce)

    q = sub.add_parser("fill", help="fill a MERL cube from a samples table")
    q.add_argument("samples", type=Path)
    q.add_argument(
        "--method",
        choices=("nearest", "pca"),
        default="nearest",
        help="nearest: unbiased 1-NN in the 6-D space of light and view vectors; "
        "pca: the PCA prior (Nielsen et al. 2015)",
    )
    q.add_argument("--out", type=Path, default=Path("brdf.binary"))
    q.add_argument(
        "--prior",
        type=Path,
        default=None,
        help="a saved prior folder, or a folder of MERL .binary files to train on "
        "(default: the shipped MERL fits)",
    )
    q.add_argument("--cache", type=Path, default=None, help="prior cache folder")
    q.add_argument("--k", type=int, default=None, help="components used (default: all)")
    q.add_argument("--eta", type=float, default=40.0, help="ridge regularisation")
    q.set_defaults(func=cmd_fill)

    q = sub.add_parser("prior", help="build the PCA prior, or select the best sample directions")
    q.add_argument("action", choices=("build", "select"))
    q.add_argument(
        "--from",
        dest="prior",
        type=Path,
        default=None,
        help="a folder of MERL .binary files (default: the shipped MERL fits)",
    )
    q.add_argument("--cache", type=Path, default=None, help="prior cache folder")
    q.add_argument("--n", type=int, default=20, help="directions to select")
    q.add_argument("--json", action="store_true")
    q.set_defaults(func=cmd_prior)
    return p


def _terminate(signum, frame):
    """SIGTERM (a closed session, a batch system's kill) as an exit that runs the cleanup:
    lights off, a moving robot stopped, the journal closed."""
    raise SystemExit(128 + signum)


def main(argv=None) -> int:
    import signal
    import threading

    from robogonio.rig.protocols import HardwareFault

    args = build_parser().parse_args(argv)
    previous = None
    if threading.current_thread() is threading.main_thread():
        previous = signal.signal(signal.SIGTERM, _terminate)
    try:
        return args.func(args)
    except (ValueError, FileExistsError, FileNotFoundError, ImportError) as exc:
        print(f"robogonio {args.command}: error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except HardwareFault as exc:  # a device of the cell cannot be reached or misbehaves
        print(f"robogonio {args.command}: device error: {exc}", file=sys.stderr)
        return EXIT_DEVICE
    finally:
        if previous is not None:
            signal.signal(signal.SIGTERM, previous)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
