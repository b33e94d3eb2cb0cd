"""Command line: one command per stage of the instrument.

robogonio demo                   the whole instrument on the simulated rig
robogonio init PATH              write a commented default rig.toml
robogonio plan                   plan and check a scan, write its files
robogonio acquire                a scan on the twin or the real cell (journaled, resumable)
robogonio cell                   check the real cell's devices (moves nothing)
robogonio session check|repair   a session's soundness; its journal rebuilt from the frames
robogonio calibrate STEP         intrinsics, handeye, refine, poses, lights, combine
robogonio reduce                 material and Spectralon sessions to a samples table
robogonio fill                   a MERL cube from a samples table (nearest or PCA)
robogonio prior build|select     the PCA prior, the best directions to measure

Each command calls the library, which checks its input, and prints it (``render.text``).
"""

from __future__ import annotations

import argparse
import functools
import json
import sys
import time
from pathlib import Path

from robogonio import __version__
from robogonio.exits import EXIT_BAD_INPUT, EXIT_DEVICE
from robogonio.io.atomic import check_output
from robogonio.render import text


def _say(lines) -> int:
    print("\n".join(lines))
    return 0


def _cmd_demo(args) -> int:
    from robogonio.demo import run_demo, summary_table

    t0 = time.perf_counter()
    kw = _pick(args, "material", "seed", "step_deg", "scale")
    s = run_demo(args.out, **kw, log=functools.partial(print, flush=True))
    return _say([summary_table(s), f"  wrote {args.out} in {time.perf_counter() - t0:.0f} s"])


def _cmd_init(args) -> int:
    from robogonio.config import write_default_config

    return _say([f"wrote {write_default_config(args.path, overwrite=args.force)}"])


def _cmd_plan(args) -> int:
    from robogonio.config import load_config
    from robogonio.io.plan import plan_summary, write_plan
    from robogonio.plan import plan_hemisphere

    t0 = time.perf_counter()
    progress = None if args.json else text.terminal_progress("centre search")
    cfg = load_config(args.config)
    plan, found = plan_hemisphere(cfg, args.step_deg, args.order, args.optimise_centre, progress)
    files = write_plan(plan, args.out)
    if not args.no_plot:
        from robogonio.render.plots import plot_trajectory

        files["trajectory"] = plot_trajectory(plan, Path(args.out) / "trajectory.png")
    paths = {k: str(v) for k, v in files.items()}
    s = plan_summary(
        plan, planning_s=round(time.perf_counter() - t0, 3), files=paths, centre_search=found
    )
    return _json(s) if args.json else _say(text.plan_text(s, plan.durations))


def _cmd_acquire(args) -> int:
    import robogonio.acquire as acq
    from robogonio.rig.sim.twin import TwinParams

    if args.rig == "twin" and (args.dry_run or args.offline):
        raise ValueError("--dry-run and --offline are for the real cell (--rig real)")
    where = _pick(args, "config", "plan_dir", "step_deg", "calibration_poses", "seed")
    plan = acq.scan_plan(args.kind, **where)
    if args.dry_run:
        r = acq.dry_run(plan, args.kind, args.out)
        return _json(r) if args.json else _say(text.dry_run_text(r, args.kind))
    kw = {"options": acq.AcquireOptions(resume=args.resume, progress=not args.json)}
    if args.rig == "real":  # a scan stopped by the rig is exit code 3 (robogonio.exits)
        summary = acq.acquire_real(plan, args.kind, args.out, offline=args.offline, **kw)
    else:
        twin = {"material": args.material, "seed": args.seed, "params": TwinParams(args.scale)}
        summary = acq.acquire_twin(plan, args.kind, args.out, **twin, **kw)
    return _json(summary) if args.json else _say(text.acquire_text(summary, args.kind))


def _cmd_cell(args) -> int:
    from robogonio.config import load_config
    from robogonio.io.plan import read_plan
    from robogonio.rig.check import check_cell
    from robogonio.rig.connect import real_cell

    plan = read_plan(args.plan) if args.plan is not None else None
    cfg = plan.config if plan is not None else load_config(args.config)
    with real_cell(cfg, camera=not args.no_camera) as devices:
        report = check_cell(cfg, *devices, plan=plan, exposure_s=args.exposure)
    _json(report.to_dict()) if args.json else _say(text.cell_text(report))
    return 0 if report.ok else EXIT_DEVICE


def _cmd_session(args) -> int:
    from robogonio.acquire.repair import check_session, repair_session

    report = (repair_session if args.action == "repair" else check_session)(args.session)
    _json(report.to_dict()) if args.json else _say(text.session_text(report, args.action))
    return 0 if report.ok else EXIT_BAD_INPUT


def _cmd_reduce(args) -> int:
    from robogonio.io.samples import write_samples
    from robogonio.reduce import reduce_sessions

    kw = _pick(args, "calibration", "roi_radius_mm", "snr_min", "corrected_reference", "partial")
    progress = None if args.json else text.terminal_progress("reduce")
    check_output(args.out, args.calibration)
    samples, report = reduce_sessions(args.session, args.reference, **kw, progress=progress)
    write_samples(args.out, samples)
    report["out"] = str(args.out)
    return _json(report) if args.json else _say(text.reduce_text(report))


def _cmd_fill(args) -> int:
    from robogonio.brdf import fill_cube
    from robogonio.io import read_samples, write_merl
    from robogonio.io.prior import open_prior

    check_output(args.out, args.samples)
    samples = read_samples(args.samples)
    pca = args.method == "pca"
    prior = open_prior(args.prior, args.cache, text.terminal_progress("prior")) if pca else None
    t0 = time.perf_counter()
    cube = fill_cube(samples, args.method, prior, k=args.k, eta=args.eta)
    seconds = time.perf_counter() - t0
    write_merl(args.out, cube)
    return _say(text.fill_text(len(samples), args.out, args.method, cube, seconds))


def _cmd_prior(args) -> int:
    from robogonio.brdf.pca import select_directions_table
    from robogonio.io.prior import open_prior

    prior = open_prior(args.prior, args.cache, text.terminal_progress("prior build"))
    if args.action == "build":
        return _say(text.prior_text(prior))
    rows, cond = select_directions_table(prior, args.n)
    table = {"directions": rows, "condition_number": cond.tolist()}
    return _json(table) if args.json else _say(text.prior_select_text(rows, cond))


def _cmd_calibrate_board(args) -> int:
    from robogonio import calibrate as cal
    from robogonio.targets import Board

    if getattr(args, "poses_json", None) is not None:
        he, out = cal.handeye_from_pose_file(args.poses_json, args.method, args.out)
        return _say(text.handeye_text(he, args.method, out))
    board = Board.from_spec(args.board, args.square_mm) if args.board else None
    if getattr(args, "images", None) is not None:
        progress = text.terminal_progress("images")
        intr, rec = cal.calibrate_images(args.images, board or Board(), args.out, progress)
        return _json(rec) if args.json else _say(text.images_text(intr, rec, args.out))
    if args.session is None:
        raise ValueError(f"calibrate {args.step} needs a checkerboard session (or --poses-json)")
    method = getattr(args, "method", "liang-mao")
    r = cal.calibrate_checkerboard_session(args.session, board, method)
    return _say(text.checkerboard_text(r, args.step, method, args.session / "calibration"))


def _cmd_calibrate_refine(args) -> int:
    from robogonio import score
    from robogonio.calibrate import refine_axis_session

    kw = _pick(args, "frames", "max_evaluations", "rig")
    r, out = refine_axis_session(args.session, args.distances, **kw)
    truth = score.if_twin(args.session, score.axis_errors, out)
    return _say(text.refine_text(r, out, truth, args.session / "calibration"))


def _cmd_calibrate_poses(args) -> int:
    from robogonio import score
    from robogonio.calibrate import annotation, calibrate_artifact_session

    ask = input if sys.stdin.isatty() else None
    uv = annotation(args.session, args.centres, args.from_truth, ask)
    kw = _pick(args, "calibration", "refine_intrinsics")
    fits, out = calibrate_artifact_session(args.session, uv, **kw)
    truth = score.if_twin(args.session, score.pose_errors_against_truth, fits)
    return _say(text.artifact_text(fits, out, truth, args.session / "calibration"))


def _cmd_calibrate_lights(args) -> int:
    from robogonio import score
    from robogonio.calibrate import calibrate_mirror_session

    fits, out = calibrate_mirror_session(args.session, args.calibration, args.poses, args.mirror_z)
    truth = score.if_twin(args.session, score.bulb_errors_per_bulb, fits)
    return _say(text.bulbs_text(fits, out, truth, args.session / "calibration"))


def _cmd_calibrate_combine(args) -> int:
    from robogonio.calibrate import combined_calibration
    from robogonio.io.calibration import write_calibration

    check_output(args.out, args.poses, args.bulbs)
    cal = combined_calibration(args.calibration, poses=args.poses, bulbs=args.bulbs)
    return _say(text.combine_text(cal, write_calibration(args.out, cal)))


def _json(obj) -> int:
    print(json.dumps(obj, indent=2))
    return 0


def _pick(args, *names) -> dict:
    """The parsed arguments of these names, as keywords for a library call."""
    return {n: getattr(args, n) for n in names}


def _add(sub, name: str, func, help: str, description: str | None = None):
    q = sub.add_parser(name, help=help, description=description or help)
    q.set_defaults(func=func)
    return q


_MATERIAL = "a shipped name (merl/..., rgl/..., lambertian, plastic), an .h5 fit or a MERL file"
#: Arguments several commands share, by name.
_SHARED = {
    "config": [("--config", {"type": Path, "help": "rig.toml (the default rig if omitted)"})],
    "json": [("--json", {"action": "store_true", "help": "print the result as JSON"})],
    "twin": [("--seed", {"type": int, "default": 0, "help": "seed of the simulated cell"}),
             ("--scale", {"type": float, "default": 0.125, "help": "image size / the sensor's"}),
             ("--material", {"default": "lambertian", "help": _MATERIAL})],
    "session": [("session", {"type": Path, "help": "the session folder"})],
    "calibration": [("--calibration", {"type": Path, "help": "folder of intrinsics.json etc."})],
    "cache": [("--cache", {"type": Path, "help": "prior cache folder"})],
    "board": [("--board", {"metavar": "COLSxROWS", "help": "inner corners (default 13x10)"}),
              ("--square-mm", {"type": float, "default": 11.0, "help": "square size, mm"})],
}  # fmt: skip


def _common(q, *names) -> None:
    for n in names:
        for flag, kw in _SHARED[n]:
            q.add_argument(flag, **kw)


def _parsers_scan(sub) -> None:
    from robogonio.plan.schedule import ORDERS
    from robogonio.targets import KINDS

    q = _add(sub, "demo", _cmd_demo, "the whole instrument on the simulated rig")
    _common(q, "twin")
    q.set_defaults(material="rgl/paper_blue_rgb")
    q.add_argument("--step-deg", type=float, default=15.0, help="grid step, deg (7.5: full)")
    q.add_argument("--out", type=Path, default=Path("demo"), help="output folder")
    q = _add(sub, "init", _cmd_init, "write a commented default rig.toml")
    q.add_argument("path", type=Path, help="file (or folder) to write")
    q.add_argument("--force", action="store_true", help="overwrite an existing file")
    q = _add(sub, "plan", _cmd_plan, "plan and check a scan; write its files and a plot")
    _common(q, "config", "json")
    q.add_argument("--out", type=Path, default=Path("plan"), help="output folder")
    q.add_argument("--step-deg", type=float, help="grid step in elevation and azimuth, deg")
    q.add_argument("--order", choices=ORDERS, help="capture order of schedule.csv and RAPID")
    q.add_argument("--optimise-centre", action="store_true", help="search the best centre first")
    q.add_argument("--no-plot", action="store_true", help="skip trajectory.png")
    real = "The real cell is the rig.toml's [hardware] (docs/hardware.md); --dry-run it first."
    q = _add(sub, "acquire", _cmd_acquire, "a scan on the twin or the real cell", real)
    _common(q, "config", "json", "twin")
    q.add_argument("--kind", required=True, choices=KINDS, help="what stands at the sample")
    q.add_argument("--out", type=Path, required=True, help="session folder")
    q.add_argument("--plan", dest="plan_dir", type=Path, help="plan folder (robogonio plan)")
    q.add_argument("--step-deg", type=float, help="grid step when planning here")
    q.add_argument("--resume", action="store_true", help="continue an interrupted session")
    q.add_argument("--rig", choices=("twin", "real"), default="twin", help="twin or real cell")
    q.add_argument("--dry-run", action="store_true", help="real: log every command, send none")
    q.add_argument("--offline", action="store_true", help="real: follow the RAPID handshake")
    poses = "checkerboard, artifact: N seeded poses, not the hemisphere"
    q.add_argument("--calibration-poses", type=int, metavar="N", help=poses)
    what = (
        "Reads the robot's position and state, checks the move to the plan's first stop, "
        "takes a dark frame and checks that every bulb brightens the image."
    )
    q = _add(sub, "cell", _cmd_cell, "check the real cell's devices (moves nothing)", what)
    _common(q, "config", "json")
    q.add_argument("--plan", type=Path, help="plan folder: check its first move")
    q.add_argument("--no-camera", action="store_true", help="robot and lights only")
    q.add_argument("--exposure", type=float, default=0.02, help="exposure of the checks, s")
    q = _add(sub, "session", _cmd_session, "check a session, or rebuild its journal (repair)")
    q.add_argument("action", choices=("check", "repair"))
    _common(q, "session", "json")


def _parsers_calibrate(sub) -> None:
    from robogonio.calib.handeye import SESSION_METHODS

    cal = sub.add_parser("calibrate", help="intrinsics, hand-eye, optical axis, poses, bulbs")
    steps = cal.add_subparsers(dest="step", required=True)
    q = _add(steps, "intrinsics", _cmd_calibrate_board, "Zhang: a checkerboard session, images")
    q.add_argument("session", type=Path, nargs="?", help="the checkerboard session")
    q.add_argument("--images", help="a folder or glob of a lab's own board images, instead")
    q.add_argument("--out", type=Path, help="--images: the result, .json or .yml (OpenCV)")
    _common(q, "board", "json")
    q = _add(steps, "handeye", _cmd_calibrate_board, "hand-eye: a checkerboard session, poses")
    q.add_argument("session", type=Path, nargs="?", help="the checkerboard session")
    _common(q, "board")
    methods = "reprojection: Liang and Mao refined on the corners"
    q.add_argument("--method", default="liang-mao", choices=SESSION_METHODS, help=methods)
    q.add_argument("--poses-json", type=Path, help='{"flange2base": [...], "target2cam": [...]}')
    q.add_argument("--out", type=Path, help="--poses-json: the result (default: beside it)")
    q = _add(steps, "refine", _cmd_calibrate_refine, "photometric refinement of the optical axis")
    _common(q, "session")
    q.add_argument("--distances", type=float, nargs="+", default=[400.0, 650.0], help="mm")
    q.add_argument("--frames", type=int, default=2, help="frames averaged per image")
    q.add_argument("--rig", choices=("twin", "real"), default="twin", help="twin or real cell")
    evaluations = {"dest": "max_evaluations", "type": int, "default": 24}
    q.add_argument("--evaluations", **evaluations, help="rig evaluations of the energy")
    q = _add(steps, "poses", _cmd_calibrate_poses, "camera poses from an artifact session")
    _common(q, "session", "calibration")
    q.add_argument("--centres", type=Path, help='{"centres_px": [[u, v], ...]}, first image')
    q.add_argument("--from-truth", action="store_true", help="sphere centres from the twin")
    q.add_argument("--refine-intrinsics", action="store_true", help="with the artifact views")
    q = _add(steps, "lights", _cmd_calibrate_lights, "bulb positions from a mirror session")
    _common(q, "session", "calibration")
    q.add_argument("--poses", type=Path, help="poses.json of an artifact session, same plan")
    q.add_argument("--mirror-z", type=float, default=0.0, help="mirror surface height, mm")
    q = _add(steps, "combine", _cmd_calibrate_combine, "one calibration JSON for the reduction")
    q.add_argument("--calibration", type=Path, required=True, help="checkerboard calibration/")
    q.add_argument("--poses", type=Path, help="poses.json of an artifact session")
    q.add_argument("--bulbs", type=Path, help="bulbs.json of a mirror session")
    q.add_argument("--out", type=Path, required=True, help="the JSON to write")


def _parsers_brdf(sub) -> None:
    from robogonio.brdf import FILL_METHODS

    q = _add(sub, "reduce", _cmd_reduce, "material and Spectralon sessions to a samples table")
    _common(q, "json")
    q.add_argument("session", type=Path, help="material session")
    q.add_argument("--reference", type=Path, required=True, help="Spectralon session")
    q.add_argument("--out", type=Path, default=Path("samples.csv"))
    q.add_argument("--calibration", type=Path, help="calibration JSON (calibrate combine)")
    q.add_argument("--corrected-reference", action="store_true", help="PTFE's BRDF, not 1/pi")
    q.add_argument("--roi-radius-mm", type=float, default=15.0)
    q.add_argument("--partial", action="store_true", help="reduce incomplete sessions too")
    q.add_argument("--snr-min", type=float, default=3.0, help="per-pixel SNR of the noise floor")
    q = _add(sub, "fill", _cmd_fill, "fill a MERL cube from a samples table")
    _common(q, "cache")
    q.add_argument("samples", type=Path)
    help = "; ".join(f"{k}: {v}" for k, v in FILL_METHODS.items())
    q.add_argument("--method", choices=FILL_METHODS, default="nearest", help=help)
    q.add_argument("--out", type=Path, default=Path("brdf.binary"))
    q.add_argument("--prior", type=Path, help="a prior folder, or a folder of MERL files")
    q.add_argument("--k", type=int, help="components used (default: all)")
    q.add_argument("--eta", type=float, default=40.0, help="ridge regularisation")
    q = _add(sub, "prior", _cmd_prior, "build the PCA prior, or select the best directions")
    _common(q, "cache", "json")
    q.add_argument("action", choices=("build", "select"))
    q.add_argument("--from", dest="prior", type=Path, help="a folder of MERL .binary files")
    q.add_argument("--n", type=int, default=20, help="directions to select")


def build_parser() -> argparse.ArgumentParser:
    """The parser of every command."""
    p = argparse.ArgumentParser(prog="robogonio", description="A robot-arm gonioreflectometer.")
    p.add_argument("--version", action="version", version=f"robogonio {__version__}")
    sub = p.add_subparsers(dest="command", required=True)
    _parsers_scan(sub)
    _parsers_calibrate(sub)
    _parsers_brdf(sub)
    return p


def main(argv=None) -> int:
    """Run a command line; its exit code (``robogonio.exits``)."""
    from robogonio.exits import exit_for
    from robogonio.rig.connect import sigterm_as_exit

    try:  # a usage error is exit code 2, returned like the others
        args = build_parser().parse_args(argv)
    except SystemExit as exc:
        return exc.code
    try:
        with sigterm_as_exit():
            return args.func(args)
    except BaseException as exc:  # every end of a command is an exit code and one line
        code, line = exit_for(exc, args.command)
        if line:
            print(line, file=sys.stderr)
        return code


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
