"""Calibration from acquired sessions, step by step: intrinsics and hand-eye from a
checkerboard session, camera poses from the sphere artifact, bulbs through the mirror, the
photometric refinement of the optical axis, and the one record the reduction reads.

Every detection stays tied to the capture (and so the robot pose) it came from; captures
where the target is not found are listed and left out. Results are written as JSON into
the session's ``calibration/`` folder.
"""

from __future__ import annotations

import dataclasses
import os
from pathlib import Path

import numpy as np

from robogonio.acquire import session_sensor
from robogonio.acquire.roll import RollRig, board_exposure
from robogonio.acquire.session import Session, VerifiedFrame, read_verified_image
from robogonio.calib.handeye import hand_eye, hand_eye_method, refine_reprojection
from robogonio.calib.intrinsics import (
    Board,
    CameraIntrinsics,
    board_poses,
    calibrate_intrinsics,
    check_plausible,
    detect_corners,
    why_not_found,
)
from robogonio.camera import CameraModel
from robogonio.config import load_config
from robogonio.frames import (
    invert_transform,
    transform_points,
)
from robogonio.io.atomic import write_json
from robogonio.io.calibration import (
    CellCalibration,
    read_bulb_stds,
    read_bulbs,
    read_cam2flange,
    read_intrinsics,
    read_json,
    read_nominal_bulbs,
    read_stop_poses,
    read_stray,
    write_intrinsics,
)
from robogonio.io.truth import read_capture_truth, read_truth
from robogonio.targets import Kind

__all__ = [
    "annotation",
    "calibrate_artifact_session",
    "calibrate_checkerboard_session",
    "calibrate_mirror_session",
    "camera_calibration",
    "combined_calibration",
    "keep_previous",
    "linear_image",
    "read_annotation",
    "refine_axis_session",
    "twin_annotation",
    "typed_annotation",
]


def calibrate_checkerboard_session(
    root, board: Board | None = None, method: str = "liang-mao"
) -> dict:
    """Intrinsics and camera-to-flange from a checkerboard session; written to calibration/.

    ``board``: the target (default: the ``[calibration.board]`` of the session's rig.toml).
    """
    root = Path(root)
    with Session.open(root) as s:
        if s.info.get("kind") != Kind.CHECKERBOARD:
            raise ValueError(f"{root} is a {s.info.get('kind')!r} session, not a checkerboard one")
        recs, info = s.captures(), s.info
    if not recs:
        raise ValueError(f"{root} holds no captures")
    cfg = load_config(root / "plan" / "rig.toml")
    board = board or cfg.board.board
    how = hand_eye_method(method, board)
    h, w = VerifiedFrame(root / recs[0].images[0], recs[0].checksums[0]).shape[:2]
    K0 = cfg.camera.K_for((h, w))
    target2base = cfg.hemisphere.sample2base  # the board lies where the sample does
    corners, why = [], {}
    for rec in recs:
        img = read_verified_image(root / rec.images[0], rec.checksums[0])
        cam2base = rec.flange2base @ cfg.camera.cam2flange
        p_cam = transform_points(invert_transform(cam2base) @ target2base, board.points)
        pred = (
            CameraModel(K0, cfg.camera.distortion, np.eye(4)).project(p_cam)
            if np.all(p_cam[:, 2] > 0) and board.full_view
            else None
        )
        corners.append(detect_corners(img, board, predicted=pred))
        if corners[-1] is None:
            why[rec.capture] = why_not_found(img, board, session_sensor(info).black_level_dn)
    intr = calibrate_intrinsics(corners, (w, h), board, K0=K0)
    check_plausible(intr, K0)
    used = list(intr.used)
    T = board_poses([corners[i] for i in used], intr, board)
    F = np.array([recs[i].flange2base for i in used])
    he = hand_eye(F, T, how.base)
    out = {
        "intrinsics": intr.to_dict(),
        "handeye": he.to_dict(),
        "captures_used": [recs[i].capture for i in used],
        "captures_rejected": [recs[i].capture for i in intr.rejected],
        "why_rejected": {str(c): w for c, w in why.items()},
    }
    result = {"intrinsics": intr, "handeye": he, "report": out}
    if how.start is not None:
        board_in_base = F @ he.cam2flange @ T
        W0 = board_in_base[0].copy()
        W0[:3, 3] = board_in_base[:, :3, 3].mean(axis=0)
        fit = refine_reprojection(
            F, [corners[i] for i in used], board.points, intr.K, intr.distortion, he.cam2flange, W0
        )
        X, W, rms = fit.cam2flange, fit.target2base, fit.rms_px
        deg, mm = fit.correction_sizes()
        out["handeye"] = {
            "cam2flange": X.tolist(),
            "method": how.name,
            "started_from": he.to_dict(),
            "target2base": W.tolist(),
            "residuals": {"reprojection_rms_px": rms.tolist()},
            "robot_corrections": {
                "captures": [recs[i].capture for i in used],
                "deg": deg.tolist(),
                "mm": mm.tolist(),
                "flange": fit.robot_corrections.tolist(),
            },
        }
        result.update(cam2flange=X, target2base=W, reprojection_rms_px=rms)
    else:
        result.update(cam2flange=he.cam2flange)
    cal = root / "calibration"
    cal.mkdir(exist_ok=True)
    # A new camera calibration replaces the refined axis too: both go aside, kept.
    result["previous"] = keep_previous(cal, ("intrinsics.json", "handeye.json", "photometric.json"))
    write_intrinsics(cal / "intrinsics.json", intr)
    write_json(cal / "handeye.json", out["handeye"], indent=2)
    return result


def keep_previous(folder: Path, names) -> Path | None:
    """Move the files ``names`` that exist in ``folder`` into a new
    ``folder/previous-YYYYmmdd-HHMMSS`` (never over another) before they are replaced;
    return that folder, or None when there was nothing to keep.
    """
    import time

    found = [folder / n for n in names if (folder / n).exists()]
    if not found:
        return None
    stamp = time.strftime("%Y%m%d-%H%M%S")
    dest = folder / f"previous-{stamp}"
    k = 1
    while dest.exists():
        dest, k = folder / f"previous-{stamp}-{k}", k + 1
    dest.mkdir()
    for p in found:
        os.replace(p, dest / p.name)
    return dest


def camera_calibration(folder, cfg, image_shape):
    """Intrinsics and camera-to-flange from a calibration folder, with where each came from.

    ``folder/intrinsics.json`` (else the nominal camera for ``image_shape``); camera-to-flange
    from ``photometric.json`` (the refined axis), else ``handeye.json``, else nominal.
    """
    h, w = image_shape
    folder = Path(folder) if folder is not None else None
    src = {}
    if folder is not None and (folder / "intrinsics.json").exists():
        intr = read_intrinsics(folder / "intrinsics.json")
        if tuple(intr.image_size) != (w, h):
            raise ValueError(
                f"{folder / 'intrinsics.json'} is for {intr.image_size[0]} x "
                f"{intr.image_size[1]} px images, these are {w} x {h}"
            )
        src["intrinsics"] = str(folder / "intrinsics.json")
    else:
        K0 = cfg.camera.K_for((h, w))
        intr = CameraIntrinsics(K=K0, distortion=np.array(cfg.camera.distortion), image_size=(w, h))
        src["intrinsics"] = "nominal"
    X, src["cam2flange"] = cfg.camera.cam2flange, "nominal"
    for name in ("photometric.json", "handeye.json"):
        if folder is not None and (folder / name).exists():
            X = read_cam2flange(folder / name)
            src["cam2flange"] = str(folder / name)
            break
    return intr, X, src


@dataclasses.dataclass(frozen=True)
class _TargetSession:
    """A calibration target's session as its calibration reads it: the captures, the dark
    frames, the sensor, the rig and the camera calibration to start from.
    """

    recs: list
    darks: object
    sensor: object
    plan_digest: str | None
    cfg: object
    intr: CameraIntrinsics
    cam2flange: np.ndarray
    sources: dict

    @classmethod
    def open(cls, root: Path, kind: str, calibration=None) -> _TargetSession:
        with Session.open(root) as s:
            if s.info.get("kind") != kind:
                article = "an" if kind[0] in "aeiou" else "a"
                raise ValueError(
                    f"{root} is a {s.info.get('kind')!r} session, not {article} {kind} one"
                )
            recs, darks = s.captures(), s.dark_files()
            sensor, digest = session_sensor(s.info), s.info.get("plan_digest")
        if not recs:
            raise ValueError(f"{root} holds no captures")
        cfg = load_config(root / "plan" / "rig.toml")
        shape = VerifiedFrame(root / recs[0].images[0], recs[0].checksums[0]).shape[:2]
        intr, X, sources = camera_calibration(
            calibration if calibration is not None else root / "calibration", cfg, shape
        )
        return cls(recs, darks, sensor, digest, cfg, intr, X, sources)


def linear_image(root, rec, darks, intr, sensor, mask_saturated: bool = True):
    """A capture's first exposure as a grey linear image: dark removed (``darks``: the
    session's ``DarkFiles``), undistorted, and NaN
    where any channel is clipped by the ``sensor`` (and next to it) unless
    ``mask_saturated`` is False (a bulb's saturated core still has the right centroid).
    """
    import cv2

    img = read_verified_image(Path(root) / rec.images[0], rec.checksums[0]).astype(np.float32)
    dark = darks.image(rec, rec.exposures_s[0]).astype(np.float32)
    clipped = img >= sensor.clip_dn
    sat = np.any(clipped, axis=2) if img.ndim == 3 else clipped
    g = img - dark
    g = g.mean(axis=2) if g.ndim == 3 else g
    if mask_saturated:
        g[cv2.dilate(sat.astype(np.uint8), np.ones((3, 3), np.uint8)) > 0] = np.nan
    return cv2.undistort(g, intr.K, intr.distortion)


def twin_annotation(root, artifact=None) -> np.ndarray:
    """Image positions (n, 2) of the sphere centres in a twin session's first capture, from
    its truth (what an operator would click).
    """
    from robogonio.calib.artifact import Artifact

    truth, captures = read_truth(root), read_capture_truth(root)
    if truth is None or not captures:
        raise ValueError(f"{root} has no twin truth; annotate the sphere centres instead")
    artifact = artifact or Artifact.default()
    first = captures[min(captures)]
    cam2sample = invert_transform(np.array(truth["sample2base"])) @ first["cam2base"]
    p = transform_points(invert_transform(cam2sample), artifact.centres)
    K = np.array(truth["K"])
    # Undistorted image coordinates: the fit works on undistorted images.
    return (p[:, :2] / p[:, 2:]) * [K[0, 0], K[1, 1]] + K[:2, 2]


def read_annotation(path) -> np.ndarray:
    """Sphere centres (n, 2) px from ``{"centres_px": [[u, v], ...]}`` (undistorted first image)."""
    d = read_json(path, "annotation file with 'centres_px'")
    try:
        uv = np.asarray(d["centres_px"], float)
    except (KeyError, TypeError, ValueError) as exc:
        raise ValueError(f"{path}: not an annotation file with 'centres_px' ({exc})") from exc
    if uv.ndim != 2 or uv.shape[1] != 2:
        raise ValueError(f"{path}: centres_px must be a list of [u, v], got shape {uv.shape}")
    if not np.all(np.isfinite(uv)):
        bad = int(np.argwhere(~np.isfinite(uv))[0, 0])
        raise ValueError(f"{path}: centre {bad} of centres_px is not a number: {uv[bad].tolist()}")
    return uv


def annotation(root, centres=None, from_truth: bool = False, ask=None) -> np.ndarray:
    """The sphere centres in an artifact session's first image: from a ``centres`` file
    (``read_annotation``), from the twin's truth (``twin_annotation``), or typed by the
    operator (``typed_annotation`` with ``ask``, the terminal's ``input``).
    """
    if centres is not None:
        return read_annotation(centres)
    if from_truth:
        return twin_annotation(root)
    if ask is None:
        raise ValueError(
            "calibrate poses needs the sphere centres in the first image: --centres FILE "
            '({"centres_px": [[u, v], ...]} in the order of the artifact\'s spheres), '
            "--from-truth on the simulated rig, or run it in a terminal to type them"
        )
    return typed_annotation(root, ask)


def typed_annotation(root, ask=input, say=print) -> np.ndarray:
    """Sphere centres (n, 2) px typed by the operator for the first artifact image: ``say``
    shows where to look, ``ask(prompt)`` returns what was typed (``"u v"``) per sphere.
    """
    from robogonio.targets import ARTIFACT_SPHERES

    say(f"  look at {Path(root) / 'previews'} (first capture) and type each sphere's centre:")
    pts = []
    for j, centre in enumerate(ARTIFACT_SPHERES):
        typed = ask(f"  sphere {j} (centre {centre[:3].tolist()} mm): u v = ")
        try:
            u, v = (float(t) for t in typed.replace(",", " ").split())
        except ValueError as exc:
            raise ValueError(f"expected two numbers 'u v', got {typed!r}") from exc
        pts.append((u, v))
    return np.array(pts)


def calibrate_artifact_session(
    root, centres_px, calibration=None, artifact=None, progress=None, refine_intrinsics=False
):
    """Camera poses of every capture of an artifact session; written to calibration/poses.json.

    ``centres_px``: annotated sphere centres in the first capture's undistorted image.
    ``calibration``: folder with intrinsics.json and handeye.json / photometric.json
    (default: the session's own calibration folder; nominal values where absent).
    ``refine_intrinsics``: refine the focal lengths and principal point with all the views
    (``refine_intrinsics`` of the artifact module); the refined camera is written beside.
    """
    from robogonio.calib import artifact as art_mod
    from robogonio.calib.artifact import Artifact, track_poses

    root = Path(root)
    artifact = artifact or Artifact.default()
    t = _TargetSession.open(root, "artifact", calibration)
    recs, darks, sensor, intr, X, sources = (
        t.recs,
        t.darks,
        t.sensor,
        t.intr,
        t.cam2flange,
        t.sources,
    )
    F = np.array([r.flange2base for r in recs])
    fits = track_poses(
        lambda i: linear_image(root, recs[i], darks, intr, sensor),
        F,
        X,
        intr.K,
        centres_px,
        artifact,
        captures=[r.capture for r in recs],
        progress=progress,
    )
    K_used = intr.K
    cal = root / "calibration"
    cal.mkdir(exist_ok=True)
    refined = None
    if refine_intrinsics:
        K_used, fits, rms = art_mod.refine_intrinsics(fits, intr.K, artifact)
        refined = {"K": K_used.tolist(), "misfit_px": rms}
        sources["intrinsics"] += " (refined with the artifact views)"
        write_intrinsics(cal / "intrinsics_artifact.json", dataclasses.replace(intr, K=K_used))
    u = t.cfg.uncertainty
    fits = art_mod.set_aside_uncertain(fits, u.camera_angle_nominal_deg,
                                       u.camera_position_nominal_mm)  # fmt: skip
    good = [f for f in fits if f.ok]
    out = {
        "method": "sphere-artifact",
        "plan_digest": t.plan_digest,
        "sources": sources,
        "K": K_used.tolist(),
        "refined_intrinsics": refined,
        "captures": len(fits),
        "failed": [{"capture": f.capture, "reason": f.reason} for f in fits if not f.ok],
        "median_rms_px": float(np.median([f.rms_px for f in good])) if good else None,
        "median_std_deg": float(np.median([f.std_deg for f in good])) if good else None,
        "median_std_mm": float(np.median([f.std_mm for f in good])) if good else None,
        "poses": [{**f.to_dict(), "stop": int(r.stop)} for f, r in zip(fits, recs, strict=True)],
    }
    write_json(cal / "poses.json", out, indent=1)
    return fits, out


#: Orientation uncertainty of camera poses from the robot and the hand-eye result, deg: the
#: robot's own and the mounting's (a mirror calibration without the artifact's poses).
ROBOT_POSE_SIGMA_DEG = 0.05


#: How far the mirror's surface may lie from the sample plane, mm (a mirror on the stage).
MIRROR_Z_MAX_MM = 100.0


def calibrate_mirror_session(root, calibration=None, poses=None, mirror_z_mm: float = 0.0):
    """Bulb positions from a mirror session; written to calibration/bulbs.json.

    Camera poses come from ``poses`` (an artifact calibration's poses.json of the same plan,
    by stop) where it has them, else from the robot pose and camera-to-flange (the robot's
    accuracy then limits the result). ``calibration``: folder with intrinsics.json and
    handeye.json / photometric.json (default: the session's calibration folder).
    """
    from robogonio.calib.bulbs import detect_bulb, mirror_rays, triangulate_bulbs
    from robogonio.plan.lights import light_positions

    if not np.isfinite(mirror_z_mm) or abs(mirror_z_mm) > MIRROR_Z_MAX_MM:
        raise ValueError(
            f"mirror surface height {mirror_z_mm:g} mm: the mirror lies on the sample stage, "
            f"within {MIRROR_Z_MAX_MM:g} mm of the sample plane"
        )
    root = Path(root)
    t = _TargetSession.open(root, "mirror", calibration)
    recs, darks, digest, sensor, cfg, intr, X, sources = (
        t.recs,
        t.darks,
        t.plan_digest,
        t.sensor,
        t.cfg,
        t.intr,
        t.cam2flange,
        t.sources,
    )
    by_stop, pose_sigma_deg = {}, ROBOT_POSE_SIGMA_DEG
    if poses is not None:
        measured = read_stop_poses(poses)
        if measured.plan_digest not in (None, digest):
            raise ValueError(f"{poses} belongs to a session of another plan")
        # A ray through the image's middle errs by the view's pointing, which the artifact's
        # fit leaves (the budget's own level), not by the pose's whole orientation error:
        # most of that is a roll, or a tilt the centre's move and the intrinsics offset.
        by_stop, pose_sigma_deg = measured.cam2sample, cfg.uncertainty.camera_view_deg
        sources["poses"] = str(poses)
    base2sample = invert_transform(cfg.hemisphere.sample2base)
    nominal = light_positions(cfg.lights)
    obs, from_robot = [], 0
    for rec in recs:
        if rec.stop in by_stop:
            c2s = by_stop[rec.stop]
        else:
            c2s = base2sample @ rec.flange2base @ X
            from_robot += 1
        virtual = nominal[rec.light] * np.array([1.0, 1.0, -1.0]) + [0, 0, 2 * mirror_z_mm]
        p = transform_points(invert_transform(c2s), virtual)
        uv = None
        if p[2] > 0:
            pred = (p[:2] / p[2]) * [intr.K[0, 0], intr.K[1, 1]] + intr.K[:2, 2]
            uv = detect_bulb(linear_image(root, rec, darks, intr, sensor, False), pred)
        if uv is None:
            obs.append((rec.light, rec.capture, None, None))
            continue
        o, d = mirror_rays(c2s[None], uv[None], intr.K)
        obs.append((rec.light, rec.capture, o[0], d[0]))
    fits = triangulate_bulbs(
        obs, cfg.lights.count, mirror_z_mm, nominal, cfg.lights.position_sigma_mm, pose_sigma_deg,
        single_view=poses is not None and from_robot == 0,
    )  # fmt: skip
    positions = np.array([f.position for f in fits])
    out = {
        "method": "mirror",
        "sources": {**sources, "poses_from_robot": from_robot},
        "pose_sigma_deg": pose_sigma_deg,
        "mirror_z_mm": mirror_z_mm,
        "bulbs_sample_mm": positions.tolist(),
        "prior_sigma_mm": cfg.lights.position_sigma_mm,
        "nominal_bulbs": [f.bulb for f in fits if f.status == "nominal"],
        "arch_constrained_bulbs": [f.bulb for f in fits if f.status == "arch-constrained"],
        "bulbs": [f.to_dict() for f in fits],
    }
    cal = root / "calibration"
    cal.mkdir(exist_ok=True)
    write_json(cal / "bulbs.json", out, indent=1)
    return fits, out


def _check_refinement(root, rig, distances_mm, frames, max_evaluations):
    """The roll distances (default: the arm's, ``robogonio.arms.ArmModel.roll_distances_mm``)
    of a photometric refinement that can run; refuse one that cannot: an unknown rig, no
    frame, no evaluation, no roll.
    """
    if distances_mm is None:
        from robogonio.arms import arm_model

        rig_toml = load_config(Path(root) / "plan" / "rig.toml")
        distances_mm = arm_model(rig_toml.robot.model).roll_distances_mm
    if rig not in ("twin", "real"):
        raise ValueError(f"rig must be 'twin' or 'real', got {rig!r}")
    if int(frames) != frames or frames < 1:
        raise ValueError(f"frames averaged per image must be 1 or more, got {frames}")
    if int(max_evaluations) != max_evaluations or max_evaluations < 1:
        raise ValueError(f"rig evaluations of the energy must be 1 or more, got {max_evaluations}")
    if len(distances_mm) < 1 or min(distances_mm) <= 0:
        raise ValueError(f"roll distances must be positive, mm, got {list(distances_mm)}")
    return distances_mm


def refine_axis_session(root, distances_mm=None, frames: int = 2, max_evaluations: int = 24,
                        exposure_s: float | None = None, devices=None, rig: str = "twin",
                        progress=None):  # fmt: skip
    """Photometric refinement of the optical axis on the rig a checkerboard session was taken
    on, from that session's intrinsics and hand-eye result; written to
    calibration/photometric.json with the difference images (fig6_difference.png).

    ``distances_mm``: the roll pairs' distances from the board (default: the arm's).
    The board must still lie where it was (on the sample plane, centred). ``rig="real"``
    drives the cell of the session's rig.toml (``robogonio.rig.connect.real_cell``, closed
    afterwards); ``devices``: ``(robot, camera, lights)`` already open; by default the
    simulated rig is rebuilt from a twin session (``robogonio.workflows.score.axis_errors``
    compares the result with its truth).
    """
    from robogonio.acquire import twin_from_session
    from robogonio.calib.photometric import AxisStages, refine_optical_axis
    from robogonio.plan.calibration import roll_views
    from robogonio.render.plots import plot_difference_images

    distances_mm = _check_refinement(root, rig, distances_mm, frames, max_evaluations)
    if rig == "real" and devices is None:
        from robogonio.rig.connect import real_cell

        # Targets come from checked_joints one by one (the driver is told each one).
        with real_cell(load_config(Path(root) / "plan" / "rig.toml")) as cell:
            return refine_axis_session(
                root,
                distances_mm,
                frames,
                max_evaluations,
                exposure_s,
                devices=cell,
                progress=progress,
            )
    root = Path(root)
    cal = root / "calibration"
    recs, cfg = _refinable(root)
    shape = VerifiedFrame(root / recs[0].images[0], recs[0].checksums[0]).shape[:2]
    intr = read_intrinsics(cal / "intrinsics.json")
    if tuple(intr.image_size) != (shape[1], shape[0]):
        raise ValueError("intrinsics.json is for another image size than this session's")
    X0 = read_cam2flange(cal / "handeye.json")
    if devices is None:
        twin = twin_from_session(root, "checkerboard")
        twin.robot.move_to_joints(recs[-1].joints)  # the rig is where the session left it
        robot, camera, lights = twin.robot, twin.camera, twin.lights
    else:
        robot, camera, lights = devices
    s2b = cfg.hemisphere.sample2base
    C = roll_views(cfg, distances_mm)
    rig = RollRig(
        (robot, camera, lights),
        cfg,
        intr,
        s2b @ C,
        bulb=cfg.lights.top_bulb,
        exposure_s=exposure_s or board_exposure(robot, camera, lights, cfg, s2b @ C[-1], X0),
        frames=frames,
    )
    half = int(min(shape) // 4)
    stages = AxisStages(max_evaluations=max_evaluations)
    rig.progress, rig.budget = progress, stages.budget
    u, views = cfg.uncertainty, [invert_transform(c) for c in C]
    robot = (u.robot_relative_deg, u.robot_relative_mm)
    r = refine_optical_axis(rig, X0, intr.K, views, half, cfg.board.board, stages, robot)
    if progress:
        progress(rig.budget, rig.budget)  # the energy stage may stop before its budget
    out = {**r.to_dict(), "distances_mm": list(map(float, distances_mm)), "moves": rig.moves}
    out["robot_s"] = round(rig.robot_s(), 1)  # modeled: moves, settling, frames
    out["started_from"] = str(cal / "handeye.json")
    out["cam2flange_before"] = X0.tolist()
    write_json(cal / "photometric.json", out, indent=1)
    plot_difference_images(r, intr.K, half, cal / "fig6_difference.png")
    return r, out


def _refinable(root: Path):
    """The captures and rig of a checkerboard session the photometric refinement can start
    from (calibrated, with a whole checkerboard); a clear error otherwise.
    """
    cal = root / "calibration"
    with Session.open(root) as s:
        if s.info.get("kind") != Kind.CHECKERBOARD:
            raise ValueError(f"{root} is a {s.info.get('kind')!r} session, not a checkerboard one")
        recs = s.captures()
    if not (cal / "intrinsics.json").exists() or not (cal / "handeye.json").exists():
        raise ValueError(
            f"{cal} needs intrinsics.json and handeye.json: run robogonio calibrate handeye first"
        )
    cfg = load_config(root / "plan" / "rig.toml")
    if not cfg.board.board.full_view:
        raise ValueError(
            "the photometric refinement needs the whole checkerboard in view: "
            "[calibration.board] kind = 'checkerboard'"
        )
    return recs, cfg


def calibrate_trap_session(root, reference, calibration=None) -> tuple:
    """The cell's stray light from a light-trap session ``root`` and the Spectralon session
    ``reference`` of its plan (``robogonio.workflows.reduce.measure_stray``; ``calibration``:
    a combined calibration for the regions' geometry, or None for the nominal rig's);
    written to calibration/stray.json, with each capture's fraction against the fit in
    calibration/stray.png. Returns the fit, its report and the file.
    """
    from robogonio.render.plots import plot_stray
    from robogonio.workflows.reduce import measure_stray

    root = Path(root)
    fit, report = measure_stray(root, reference, calibration)
    (root / "calibration").mkdir(exist_ok=True)
    out = write_json(root / "calibration" / "stray.json", report, indent=1)
    plot_stray(report, root / "calibration" / "stray.png")
    return fit, report, out


def combined_calibration(folder, poses=None, bulbs=None, stray=None) -> CellCalibration:
    """The calibration the reduction applies, gathered from each step's file.

    ``folder``: intrinsics.json and photometric.json or handeye.json (the tool transform);
    ``poses``: an artifact calibration's poses.json (camera pose per stop); ``bulbs``: a
    mirror calibration's bulbs.json; ``stray``: a light-trap calibration's stray.json.
    Write it with ``robogonio.io.calibration.write_calibration``.
    """
    folder = Path(folder)
    if not (folder / "intrinsics.json").exists():
        raise ValueError(f"{folder} holds no intrinsics.json")
    for given in (poses, bulbs, stray):
        if given is not None and not Path(given).is_file():
            raise ValueError(f"{given} does not exist")
    intr = read_intrinsics(folder / "intrinsics.json")
    kw: dict = {"K": intr.K, "distortion": intr.distortion, "image_size": intr.image_size}
    sources = {"intrinsics": str(folder / "intrinsics.json")}
    for name in ("photometric.json", "handeye.json"):
        if (folder / name).exists():
            kw["cam2flange"] = read_cam2flange(folder / name)
            sources["cam2flange"] = str(folder / name)
            break
    else:
        raise ValueError(f"{folder} holds neither photometric.json nor handeye.json")
    if poses is not None:
        measured = read_stop_poses(poses)
        if measured.K is not None:
            kw["K"] = measured.K
        kw["stop_cam2sample"], kw["stop_plan_digest"] = measured.cam2sample, measured.plan_digest
        kw["stop_pose_cov"] = measured.cov or None
        sources["stop_cam2sample"] = str(poses)
    if bulbs is not None:
        kw["bulbs_sample_mm"] = read_bulbs(bulbs)
        kw["nominal_bulbs"] = read_nominal_bulbs(bulbs)
        kw["bulb_std_mm"] = read_bulb_stds(bulbs)
        sources["bulbs_sample_mm"] = str(bulbs)
    if stray is not None:
        kw["stray_fraction"], kw["stray_std"] = read_stray(stray)
        sources["stray_fraction"] = str(stray)
    return CellCalibration(sources=sources, **kw)
