"""Command line: one command per stage of the instrument.

robogonio demo                   the whole instrument on the simulated rig
robogonio init PATH              write a commented default rig.toml
robogonio plan                   plan and check a scan, write its files
robogonio acquire                a scan on the twin or the real cell (journaled, resumable)
robogonio twin --write F.toml    the twin's world: its error sources, documented
robogonio cell                   check the real cell's devices (moves nothing)
robogonio rig freedrive          the arm free to be moved by hand (a UR), for the sample
robogonio session check|repair   a session's soundness; its journal rebuilt from the frames
robogonio calibrate STEP         intrinsics, handeye, refine, poses, lights, combine
robogonio reduce                 material and Spectralon sessions to a samples table
robogonio fill                   a cube from a samples table (nearest or PCA), as MERL
robogonio export BRDF --out F    a BRDF in a renderer's format (RGL .bsdf, HDF5, MERL)
robogonio fit BRDF               analytic models fitted; glTF, MaterialX, Mitsuba, Blender
robogonio prior build|select     the PCA prior, the best directions to measure
robogonio materials              the shipped materials the twin can be given
robogonio view                   figures and a report of any MERL cube or samples table
robogonio render BRDF            the BRDF in Mitsuba 3 beside the project's renderer, PSNR

Each command calls the library, which checks its input, and prints it (``render.text``).
"""

from __future__ import annotations

import argparse
import functools
import os
import sys
import time
from pathlib import Path

from robogonio import __version__
from robogonio.cli._shared import (
    HelpWithDefaults,
    add,
    common,
    pick,
    rig_of,
    say,
    show_json,
    twin_params,
)
from robogonio.cli.calibrate import parsers as calibrate_parsers
from robogonio.cli.fill import export_parser, fit_parser
from robogonio.cli.fill import parsers as fill_parsers
from robogonio.cli.rig import rig_parser
from robogonio.cli.view import parsers as view_parsers
from robogonio.cli.view import render_parser
from robogonio.exits import EXIT_BAD_INPUT, EXIT_DEVICE
from robogonio.io.atomic import check_not_in_session, check_output, write_together
from robogonio.render import text
from robogonio.targets import ROI_RADIUS_MM


def _cmd_demo(args) -> int:
    from robogonio.brdf import FILL_METHODS
    from robogonio.io.writers import CUBE_WRITERS
    from robogonio.workflows.demo import DemoScans, run_demo

    t0 = time.perf_counter()
    kw = pick(args, "material", "seed")
    scans = DemoScans(**pick(args, "step_deg", "captures", "robot", "reference_step_deg"))
    log = functools.partial(print, flush=True)
    s = run_demo(args.out, **kw, scans=scans, params=twin_params(args), log=log)
    out = args.out
    cubes = ", ".join(f"brdf_{n}{w.suffix}" for n, m in FILL_METHODS.items() if m.in_demo
                      for w in CUBE_WRITERS.values() if w.in_demo)  # fmt: skip
    return say(
        [
            text.demo_text(s),
            f"  the report: {out / 'report.html'} (open it in a browser)",
            f"  beside it in {out}/: summary.json, samples.csv, budget.csv (each sample's "
            f"uncertainty terms), {cubes}, calibration.json, figures/, and the "
            "sessions in sessions/",
            f"  done in {time.perf_counter() - t0:.0f} s",
        ]
    )


def _cmd_init(args) -> int:
    from robogonio.config import write_default_config

    check_not_in_session(args.path)
    path = write_default_config(args.path, overwrite=args.force, config=rig_of(args))
    return say([f"wrote {path}"])


def _cmd_plan(args) -> int:
    from robogonio.io.plan import plan_summary, write_plan
    from robogonio.plan import plan_hemisphere

    t0 = time.perf_counter()
    check_not_in_session(args.out)  # a session's plan is the one it was taken along
    progress = None if args.json else text.terminal_progress("centre search")
    cfg = rig_of(args)
    design = None
    if args.captures is not None:
        from robogonio.io.prior import open_prior
        from robogonio.plan.captures import plan_captures

        if args.step_deg is not None or args.order is not None or args.optimise_centre:
            raise ValueError(
                "--captures chooses its own stops and order: no --step-deg, "
                "--order or --optimise-centre with it"
            )
        prior = open_prior(
            args.prior, args.cache, None if args.json else text.terminal_progress("prior")
        )
        chosen = None if args.json else text.terminal_progress("captures chosen")
        plan, design = plan_captures(cfg, args.captures, prior, args.highlight_minutes, chosen)
        found = None
    else:
        if args.prior is not None or args.highlight_minutes:
            raise ValueError("--prior and --highlight-minutes go with --captures N")
        plan, found = plan_hemisphere(
            cfg, args.step_deg, args.order, args.optimise_centre, progress
        )
    extra = {"design": design.to_dict()} if design is not None else None
    files = write_plan(plan, args.out, extra)
    if not args.no_plot:
        from robogonio.render.plots import plot_trajectory

        files["trajectory"] = plot_trajectory(plan, Path(args.out) / "trajectory.png")
    paths = {k: str(v) for k, v in files.items()}
    s = plan_summary(
        plan,
        planning_s=round(time.perf_counter() - t0, 3),
        files=paths,
        centre_search=found,
        **(extra or {}),
    )
    return show_json(s) if args.json else say(text.plan_text(s, plan.durations))


def _cmd_acquire(args) -> int:
    import robogonio.acquire as acq

    if args.rig == "twin" and (args.dry_run or args.offline):
        raise ValueError("--dry-run and --offline are for the real cell (--rig real)")
    where = pick(args, "config", "plan_dir", "step_deg", "calibration_poses", "seed")
    plan = acq.scan_plan(args.kind, **where)
    if args.dry_run:
        r = acq.dry_run(plan, args.kind, args.out)
        return show_json(r) if args.json else say(text.dry_run_text(r, args.kind))
    kw = {"options": acq.AcquireOptions(resume=args.resume, progress=not args.json)}
    if args.rig == "real":  # a scan stopped by the rig is exit code 3 (robogonio.exits)
        summary = acq.acquire_real(plan, args.kind, args.out, offline=args.offline, **kw)
    else:
        twin = {"material": args.material, "seed": args.seed, "params": twin_params(args)}
        summary = acq.acquire_twin(plan, args.kind, args.out, **twin, **kw)
    return show_json(summary) if args.json else say(text.acquire_text(summary, args.kind))


def _cmd_twin(args) -> int:
    from robogonio.io.atomic import atomic_write
    from robogonio.rig.sim.world import load_twin_file, twin_file_text

    if args.check is not None:
        params = load_twin_file(args.check)
        return say([f"{args.check}: a sound twin file", twin_file_text(params).rstrip()])
    check_output(args.write)
    with atomic_write(args.write, "w") as f:
        f.write(twin_file_text())
    return say([f"wrote {args.write} (the twin's defaults; edit it, then --twin {args.write})"])


def _cmd_cell(args) -> int:
    from robogonio.config import load_config
    from robogonio.io.plan import read_plan
    from robogonio.rig.check import check_cell
    from robogonio.rig.connect import real_cell

    plan = read_plan(args.plan) if args.plan is not None else None
    cfg = plan.config if plan is not None else load_config(args.config)
    with real_cell(cfg, camera=not args.no_camera) as devices:
        report = check_cell(cfg, *devices, plan=plan, exposure_s=args.exposure)
    show_json(report.to_dict()) if args.json else say(text.cell_text(report))
    return 0 if report.ok else EXIT_DEVICE


def _cmd_session(args) -> int:
    from robogonio.acquire.repair import check_session, repair_session

    report = (repair_session if args.action == "repair" else check_session)(args.session)
    show_json(report.to_dict()) if args.json else say(text.session_text(report, args.action))
    return 0 if report.ok else EXIT_BAD_INPUT


def _cmd_reduce(args) -> int:
    from robogonio.io.samples import write_budget, write_samples
    from robogonio.workflows.reduce import day_reference, reduce_sessions

    kw = pick(args, "calibration", "roi_radius_mm", "snr_min", "corrected_reference", "partial")
    progress = None if args.json else text.terminal_progress("reduce")
    budget_out = Path(args.out).with_name(Path(args.out).stem + "_budget.csv")
    inputs = (args.calibration, args.session, args.reference, args.reference_of_day)
    for out in (args.out, budget_out):  # both before the work: neither over an input
        check_output(out, *inputs, folder_exists=True)
    if (args.reference is None) == (args.reference_of_day is None):
        raise ValueError("reduce needs --reference SESSION (same plan) or --reference-of-day")
    if args.reference_poses is not None and args.reference_of_day is None:
        raise ValueError("--reference-poses goes with --reference-of-day")
    reference = args.reference or day_reference(args.reference_of_day, args.reference_poses)
    samples, report = reduce_sessions(args.session, reference, **kw, progress=progress)
    # The pair together or not at all (a full disk must not leave a new table beside an
    # old budget).
    write_together(
        {
            args.out: lambda p: write_samples(p, samples),
            budget_out: lambda p: write_budget(p, samples),
        }
    )
    report["out"], report["budget_out"] = str(args.out), str(budget_out)
    return show_json(report) if args.json else say(text.reduce_text(report))


def _cmd_prior(args) -> int:
    from robogonio.brdf.pca import select_directions_table
    from robogonio.io.prior import open_prior

    prior = open_prior(args.prior, args.cache, text.terminal_progress("prior build"))
    if args.action == "build":
        return say(text.prior_text(prior))
    rows, cond = select_directions_table(prior, args.n)
    table = {"directions": rows, "condition_number": cond.tolist()}
    return show_json(table) if args.json else say(text.prior_select_text(rows, cond))


def _cmd_materials(args) -> int:
    from robogonio.io.materials import available_materials

    names = available_materials()
    return show_json(names) if args.json else say(text.materials_text(names))


def _parsers_scan(sub) -> None:
    from robogonio.plan.schedule import ORDERS
    from robogonio.targets import KIND_SPECS, KINDS

    q = add(sub, "demo", _cmd_demo, "the whole instrument on the simulated rig")
    common(q, "twin", "robot")
    q.add_argument("--step-deg", type=float, default=15.0, help="grid step, deg (7.5: full)")
    few = "a few-capture plan of N captures instead of the grid (robogonio plan --captures)"
    q.add_argument("--captures", type=int, metavar="N", help=few)
    day = (
        "the Spectralon scan on a coarser grid of D deg, interpolated at the material's "
        "captures as the day's reference (reduce --reference-of-day)"
    )
    q.add_argument("--reference-step-deg", type=float, metavar="D", help=day)
    q.add_argument("--out", type=Path, default=Path("demo"), help="output folder")
    what = (
        "The twin's world: how far the simulated cell departs from the nominal rig, and in "
        "what distribution. Independent of the reduction's stated levels ([uncertainty])."
    )
    q = add(sub, "twin", _cmd_twin, "write or check the twin's file of error sources", what)
    g = q.add_mutually_exclusive_group(required=True)
    g.add_argument("--write", type=Path, metavar="FILE.toml", help="write the defaults there")
    g.add_argument("--check", type=Path, metavar="FILE.toml", help="read a twin file, print it")
    q = add(sub, "init", _cmd_init, "write a commented default rig.toml")
    q.add_argument("path", type=Path, help="file (or folder) to write")
    q.add_argument("--force", action="store_true", help="overwrite an existing file")
    common(q, "robot")
    q = add(sub, "plan", _cmd_plan, "plan and check a scan; write its files and a plot")
    common(q, "config", "json", "robot")
    q.add_argument("--out", type=Path, default=Path("plan"), help="output folder")
    q.add_argument("--step-deg", type=float, help="grid step in elevation and azimuth, deg")
    q.add_argument("--order", choices=ORDERS, help="capture order of schedule.csv and RAPID")
    q.add_argument("--optimise-centre", action="store_true", help="search the best centre first")
    q.add_argument("--no-plot", action="store_true", help="skip trajectory.png")
    few = "a few-capture plan: N (stop, bulb) captures chosen for the PCA fill, in a short tour"
    q.add_argument("--captures", type=int, metavar="N", help=few)
    q.add_argument("--prior", type=Path, help="--captures: a prior folder or MERL files")
    hl = "--captures: then captures for the highlight, within M minutes of robot time"
    q.add_argument("--highlight-minutes", type=float, default=0.0, metavar="M", help=hl)
    common(q, "cache")
    real = "The real cell is the rig.toml's [hardware] (docs/hardware.md); --dry-run it first."
    q = add(sub, "acquire", _cmd_acquire, "a scan on the twin or the real cell", real)
    common(q, "config", "json", "twin")
    kinds = "; ".join(f"{k}: {spec.doc}" for k, spec in KIND_SPECS.items())
    q.add_argument(
        "--kind", required=True, choices=KINDS, help=f"what stands at the sample ({kinds})"
    )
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
    q = add(sub, "cell", _cmd_cell, "check the real cell's devices (moves nothing)", what)
    common(q, "config", "json")
    q.add_argument("--plan", type=Path, help="plan folder: check its first move")
    q.add_argument("--no-camera", action="store_true", help="robot and lights only")
    q.add_argument("--exposure", type=float, default=0.02, help="exposure of the checks, s")
    rig_parser(sub)
    q = add(sub, "session", _cmd_session, "check a session, or rebuild its journal (repair)")
    q.add_argument("action", choices=("check", "repair"))
    common(q, "session", "json")


def _parsers_brdf(sub) -> None:
    q = add(sub, "reduce", _cmd_reduce, "material and Spectralon sessions to a samples table")
    common(q, "json")
    q.add_argument("session", type=Path, help="material session")
    q.add_argument("--reference", type=Path, help="Spectralon session of the same plan")
    day = "Spectralon session of another plan (the day's), interpolated at each capture"
    q.add_argument("--reference-of-day", type=Path, help=day)
    q.add_argument("--reference-poses", type=Path,
                   help="poses.json of an artifact scan on the day reference's plan")  # fmt: skip
    q.add_argument("--out", type=Path, default=Path("samples.csv"), help="the samples table")
    q.add_argument("--calibration", type=Path, help="calibration JSON (calibrate combine)")
    ref = q.add_mutually_exclusive_group()
    ref.add_argument(
        "--lambertian-reference",
        dest="corrected_reference",
        action="store_false",
        help="divide by 1/pi (an ideal diffuser), not the Spectralon's measured BRDF",
    )
    ref.add_argument(
        "--corrected-reference",
        dest="corrected_reference",
        action="store_true",
        help="the Spectralon's measured (PTFE) BRDF: the default",
    )
    q.set_defaults(corrected_reference=True)
    q.add_argument(
        "--roi-radius-mm", type=float, default=ROI_RADIUS_MM, help="the sample's region, mm"
    )
    q.add_argument("--partial", action="store_true", help="reduce incomplete sessions too")
    q.add_argument("--snr-min", type=float, default=3.0, help="per-pixel SNR of the noise floor")
    fill_parsers(sub)
    export_parser(sub)
    fit_parser(sub)
    q = add(sub, "materials", _cmd_materials, "list the shipped materials (--material NAME)")
    common(q, "json")
    q = sub.add_parser(
        "prior", help="build the PCA prior, or select the best directions to measure"
    )
    actions = q.add_subparsers(dest="action", required=True)
    merl = "a folder of MERL .binary files (default: the shipped materials' fits)"
    q = add(actions, "build", _cmd_prior, "build the PCA prior (kept in the cache)")
    common(q, "cache", "json")
    q.add_argument("--from", dest="prior", type=Path, help=merl)
    q = add(actions, "select", _cmd_prior, "the directions that best determine the prior")
    common(q, "cache", "json")
    q.add_argument("--from", dest="prior", type=Path, help=merl)
    q.add_argument("--n", type=int, default=20, help="directions to select")


def build_parser() -> argparse.ArgumentParser:
    """The parser of every command."""
    p = argparse.ArgumentParser(
        prog="robogonio",
        description="A robot-arm gonioreflectometer.",
        formatter_class=HelpWithDefaults,
    )
    p.add_argument("--version", action="version", version=f"robogonio {__version__}")
    p.add_argument("--quiet", action="store_true", help="no progress bars (robogonio --quiet CMD)")
    sub = p.add_subparsers(dest="command", required=True)
    _parsers_scan(sub)
    calibrate_parsers(sub)
    _parsers_brdf(sub)
    view_parsers(sub)
    render_parser(sub)
    return p


def main(argv=None) -> int:
    """Run a command line; its exit code (``robogonio.exits``)."""
    from robogonio.exits import exit_for
    from robogonio.rig.connect import sigterm_as_exit

    try:  # a usage error is exit code 2, returned like the others
        args = build_parser().parse_args(argv)
    except SystemExit as exc:
        return exc.code
    if args.quiet:
        from robogonio.progress import QUIET_ENV

        os.environ[QUIET_ENV] = "1"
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
