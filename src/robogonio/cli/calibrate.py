"""``robogonio calibrate STEP``: one parser per calibration step, and what each prints."""

from __future__ import annotations

import sys
from pathlib import Path

from robogonio.cli._shared import add, common, pick, say, show_json
from robogonio.io.atomic import check_output
from robogonio.render import text

__all__ = ["parsers"]


def _board(args):
    """The board of ``--board``; else None for a session (its rig.toml's
    ``[calibration.board]``), or that section of ``--config`` (the default rig's) for images.
    """
    from robogonio.config import load_config
    from robogonio.targets import board_from_spec

    if args.board:
        square = args.square_mm if args.square_mm is not None else 11.0
        return board_from_spec(args.board, square, args.marker_mm, args.dictionary)
    if args.square_mm is not None or args.marker_mm is not None:
        raise ValueError("--square-mm and --marker-mm go with --board COLSxROWS")
    if args.images is None:
        return None
    return load_config(args.config).board.board


def _cmd_calibrate_intrinsics(args) -> int:
    from robogonio.workflows import calibration, lab_images

    if args.images is not None:
        progress = text.terminal_progress("images")
        if args.out is not None:
            check_output(args.out)
        intr, rec = lab_images.calibrate_images(args.images, _board(args), args.out, progress)
        return show_json(rec) if args.json else say(text.images_text(intr, rec, args.out))
    if args.session is None:
        raise ValueError("calibrate intrinsics needs a checkerboard session or --images")
    r = calibration.calibrate_checkerboard_session(args.session, _board(args))
    return say(text.checkerboard_text(r, "intrinsics", "", args.session / "calibration"))


def _warn(diagnosis) -> None:
    """One warning line on stderr for a result that was accepted with a poor fit."""
    if diagnosis:
        print(f"robogonio calibrate handeye: warning: {diagnosis}", file=sys.stderr)


def _cmd_calibrate_handeye(args) -> int:
    from robogonio.io.poses import read_robot_poses
    from robogonio.workflows import calibration, lab_images

    if args.poses_json is not None:
        he, out, diagnosis = lab_images.handeye_from_pose_file(
            args.poses_json, args.method, args.out, args.accept_poor_fit
        )
        _warn(diagnosis)
        return say(text.handeye_text(he, args.method, out))
    if args.out is not None:  # before the work, and never over what it reads
        check_output(args.out, args.robot_poses, args.intrinsics, args.poses_json)
    if args.images is not None:
        if args.robot_poses is None:
            raise ValueError("calibrate handeye --images needs --robot-poses FILE")
        poses = read_robot_poses(args.robot_poses, args.pose_format, args.units)
        keys = ("method", "robot_sigma_mm", "folds", "drop_outliers", "accept_poor_fit")
        o = lab_images.HandEyeOptions(**pick(args, *keys))
        board = _board(args)
        progress = text.terminal_progress("images")
        rec = lab_images.handeye_from_images(
            args.images, poses, board, args.intrinsics, args.out, o, progress
        )
        _warn(rec.get("diagnosis"))
        return show_json(rec) if args.json else say(text.handeye_images_text(rec, args.out))
    if args.session is None:
        raise ValueError("calibrate handeye needs a checkerboard session, --images or --poses")
    r = calibration.calibrate_checkerboard_session(args.session, _board(args), args.method)
    return say(text.checkerboard_text(r, "handeye", args.method, args.session / "calibration"))


def _cmd_calibrate_refine(args) -> int:
    from robogonio.workflows import score
    from robogonio.workflows.calibration import refine_axis_session

    kw = pick(args, "frames", "max_evaluations", "rig")
    progress = text.terminal_progress("rig evaluations (at most)")
    r, out = refine_axis_session(args.session, args.distances, **kw, progress=progress)
    truth = score.if_twin(args.session, score.axis_errors, out)
    return say(text.refine_text(r, out, truth, args.session / "calibration"))


def _cmd_calibrate_poses(args) -> int:
    from robogonio.workflows import score
    from robogonio.workflows.calibration import annotation, calibrate_artifact_session

    ask = input if sys.stdin.isatty() else None
    uv = annotation(args.session, args.centres, args.from_truth, ask)
    kw = pick(args, "calibration", "refine_intrinsics")
    fits, out = calibrate_artifact_session(args.session, uv, **kw)
    truth = score.if_twin(args.session, score.pose_errors_against_truth, fits)
    return say(text.artifact_text(fits, out, truth, args.session / "calibration"))


def _cmd_calibrate_lights(args) -> int:
    from robogonio.workflows import score
    from robogonio.workflows.calibration import calibrate_mirror_session

    fits, out = calibrate_mirror_session(args.session, args.calibration, args.poses, args.mirror_z)
    truth = score.if_twin(args.session, score.bulb_errors_per_bulb, fits)
    return say(text.bulbs_text(fits, out, truth, args.session / "calibration"))


def _cmd_calibrate_stray(args) -> int:
    from robogonio.workflows import score
    from robogonio.workflows.calibration import calibrate_trap_session

    fit, report, out = calibrate_trap_session(args.session, args.reference, args.calibration)
    truth = score.if_twin(args.session, score.stray_against_truth, fit)
    return show_json(report) if args.json else say(text.stray_text(report, out, truth))


def _cmd_calibrate_combine(args) -> int:
    from robogonio.io.calibration import write_calibration
    from robogonio.workflows.calibration import combined_calibration

    # Never over a file the combination reads (the calibration folder's JSON files).
    read = sorted(Path(args.calibration).glob("*.json")) if args.calibration.is_dir() else []
    check_output(args.out, args.poses, args.bulbs, args.stray, *read)
    cal = combined_calibration(args.calibration, poses=args.poses, bulbs=args.bulbs,
                               stray=args.stray)  # fmt: skip
    return say(text.combine_text(cal, write_calibration(args.out, cal)))


def parsers(sub) -> None:
    """Add ``calibrate`` and a parser per step to the command line's subparsers."""
    from robogonio.calib.handeye import HAND_EYE_METHODS
    from robogonio.io.poses import POSE_FORMATS

    cal = sub.add_parser("calibrate", help="intrinsics, hand-eye, optical axis, poses, bulbs")
    steps = cal.add_subparsers(dest="step", required=True)
    q = add(steps, "intrinsics", _cmd_calibrate_intrinsics, "Zhang: a session or images")
    q.add_argument("session", type=Path, nargs="?", help="the checkerboard session")
    out = "--images: the result, .json, .yaml (ROS camera_info) or .yml (OpenCV FileStorage)"
    q.add_argument("--out", type=Path, help=out)
    common(q, "images", "board", "config", "json")
    q = add(steps, "handeye", _cmd_calibrate_handeye, "hand-eye: a session, images, a pose file")
    q.add_argument("session", type=Path, nargs="?", help="the checkerboard session")
    common(q, "images", "board", "config", "json")
    methods = "; ".join(f"{k}: {m.doc}" for k, m in HAND_EYE_METHODS.items())
    q.add_argument("--method", default="liang-mao", choices=HAND_EYE_METHODS, help=methods)
    q.add_argument("--robot-poses", type=Path, help="--images: the flange poses, one per line")
    q.add_argument("--pose-format", default="matrix", choices=POSE_FORMATS, help="of the file")
    q.add_argument("--units", default="mm", choices=("mm", "m"), help="of the poses' translations")
    q.add_argument("--intrinsics", type=Path, help="--images: intrinsics (default: from them)")
    sigma = "reprojection: the robot's position uncertainty (default: chosen on held-out images)"
    q.add_argument("--robot-sigma-mm", type=float, help=sigma)
    q.add_argument("--folds", type=int, default=4, help="--images: of the cross-validation")
    drop = "--images: solve again without the poses flagged as outliers"
    q.add_argument("--drop-outliers", action="store_true", help=drop)
    poor = ("--images, --poses: poses that do not fit together as on a real cell are solved "
            "all the same, the diagnosis written in the result, a warning printed")  # fmt: skip
    q.add_argument("--accept-poor-fit", action="store_true", help=poor)
    poses = '{"flange2base": [4x4, ...], "target2cam": [4x4, ...]} in mm, no images'
    q.add_argument("--poses-json", "--poses", dest="poses_json", type=Path, help=poses)
    q.add_argument("--out", type=Path, help="the result (--poses: default beside it)")
    q = add(steps, "refine", _cmd_calibrate_refine, "photometric refinement of the optical axis")
    common(q, "session")
    q.add_argument("--distances", type=float, nargs="+", default=[400.0, 650.0], help="mm")
    q.add_argument("--frames", type=int, default=2, help="frames averaged per image")
    q.add_argument("--rig", choices=("twin", "real"), default="twin", help="twin or real cell")
    evaluations = {"dest": "max_evaluations", "type": int, "default": 24}
    q.add_argument("--evaluations", **evaluations, help="rig evaluations of the energy")
    q = add(steps, "poses", _cmd_calibrate_poses, "camera poses from an artifact session")
    common(q, "session", "calibration")
    q.add_argument("--centres", type=Path, help='{"centres_px": [[u, v], ...]}, first image')
    q.add_argument("--from-truth", action="store_true", help="sphere centres from the twin")
    q.add_argument("--refine-intrinsics", action="store_true", help="with the artifact views")
    q = add(steps, "lights", _cmd_calibrate_lights, "bulb positions from a mirror session")
    common(q, "session", "calibration")
    q.add_argument("--poses", type=Path, help="poses.json of an artifact session, same plan")
    q.add_argument("--mirror-z", type=float, default=0.0, help="mirror surface height, mm")
    q = add(steps, "stray", _cmd_calibrate_stray, "stray light from a light-trap session")
    q.add_argument("session", type=Path, help="the light_trap session")
    q.add_argument("--reference", type=Path, required=True, help="spectralon session, same plan")
    cal_help = "combined calibration JSON for the regions' geometry (default: the nominal rig)"
    q.add_argument("--calibration", type=Path, help=cal_help)
    common(q, "json")
    q = add(steps, "combine", _cmd_calibrate_combine, "one calibration JSON for the reduction")
    q.add_argument("--calibration", type=Path, required=True, help="checkerboard calibration/")
    q.add_argument("--poses", type=Path, help="poses.json of an artifact session")
    q.add_argument("--bulbs", type=Path, help="bulbs.json of a mirror session")
    q.add_argument("--stray", type=Path, help="stray.json of a light-trap session")
    q.add_argument("--out", type=Path, required=True, help="the JSON to write")
