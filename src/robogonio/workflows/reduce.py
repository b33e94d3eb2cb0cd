"""The reduction stage: a material session and a Spectralon session to BRDF samples.

Pairs the captures of both sessions by (stop, light), measures each region of
interest (the disk of ``roi_radius_mm`` about the sample centre, projected
with the camera pose), and applies ``robogonio.brdf.reduction``. The camera
model (camera-to-flange, intrinsics, distortion), the sample frame and the
bulb positions come from a calibration JSON when given, else from the nominal
rig the sessions were acquired with.

A reference for the day (``DayReference``): the Spectralon scanned once, with another plan
(the dense one), serves every few-capture material scan of the day. Per bulb and channel
the reference's rate over the reference's BRDF (the PTFE model, or 1/pi) is what the bulb
and the camera give whatever the view; it is interpolated over the reference's views of
that bulb (``DayFit``) at each material capture's. Its leave-one-out error is reported and
enters the samples' uncertainty.
"""

from __future__ import annotations

import dataclasses
import functools
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from robogonio.acquire import session_channels, session_sensor
from robogonio.acquire.session import (
    Session,
    SessionDamaged,
    VerifiedFrame,
    open_image,
)
from robogonio.brdf.budget import (
    BudgetInputs,
    UncertaintyLevels,
    budget,
    budget_summary,
    mean_uncertainty,
)
from robogonio.brdf.consistency import consistency
from robogonio.brdf.linearity import fit_linearity
from robogonio.brdf.reduction import (
    SurfaceBasis,
    directions,
    log_ratio_slope,
    ratio,
    roi_signal,
)
from robogonio.brdf.samples import Samples
from robogonio.brdf.stray import MIN_TRAP_CAPTURES, StrayFit, fit_stray
from robogonio.camera import CameraModel, plane_points, roi_window
from robogonio.config import load_config
from robogonio.frames import invert_transform, rotation_angle_between
from robogonio.io.calibration import CellCalibration, read_calibration
from robogonio.plan.lights import light_positions
from robogonio.targets import ROI_RADIUS_MM, Kind

__all__ = [
    "DayFit",
    "DayReference",
    "Geometry",
    "as_calibration",
    "budget_levels",
    "day_reference",
    "geometry_from",
    "measure_stray",
    "reduce_sessions",
    "stray_of",
]


@dataclass(frozen=True)
class DayReference:
    """A Spectralon session of another plan, interpolated at the material's captures.

    ``poses``: the reference plan's camera poses by stop (cam2sample 4 x 4, mm), measured
    with the artifact on that plan (``read_stop_poses(...).cam2sample``); None: the robot's.
    Measured poses put each reference capture's region where the material's is, at the
    sample's centre: under the robot's poses a region lies a few millimetres off, where the
    bulb's irradiance differs by about half a per cent (``benchmarks/bench_day_scatter.py``).
    """

    root: Path
    poses: dict | None = None


def day_reference(root, poses_json=None) -> DayReference:
    """The Spectralon session ``root`` as the day's reference, with the camera poses of an
    artifact session on its plan (``poses_json``, a ``calibrate poses`` result; None: the
    robot's), refused when they were measured on another plan than the reference's.
    """
    if poses_json is None:
        return DayReference(Path(root))
    from robogonio.acquire.session import journal_info
    from robogonio.io.calibration import read_stop_poses

    poses = read_stop_poses(poses_json)
    plan = (journal_info(root) or {}).get("plan_digest")
    if poses.plan_digest is not None and plan is not None and poses.plan_digest != plan:
        raise ValueError(
            f"{poses_json} holds the camera poses of another plan than {root}'s (take the "
            "artifact session with the day reference's plan)"
        )
    return DayReference(Path(root), poses=poses.cam2sample)


class DayFit:
    """Per bulb, a reference's normalised rate (rate over the reference's BRDF, per channel)
    over the view direction (projected on the sample plane): a quadratic fitted to the
    reference's views of that bulb, with its residuals interpolated linearly among them
    (``_interpolator``); with each bulb's leave-one-out relative error.

    ``rows``: ``(light, wo (3,), normalised rate (3,), valid (3,)[, level (3,)[, brackets]])``
    of every reference capture; ``level`` (the frame's signal as a fraction of the range)
    gives each bulb's median level, which the budget's level-driven terms take for the
    reference; ``brackets`` (``RoiSignal.brackets``) are kept for the response's fit.
    """

    def __init__(self, rows, n_lights: int):
        self.interp = [None] * n_lights
        self.loo = np.full((n_lights, 3), np.nan)
        self.level = np.full((n_lights, 3), np.nan)
        light = np.array([r[0] for r in rows], int)
        wo = np.array([r[1] for r in rows], float)
        y = np.array([r[2] for r in rows], float)
        ok = np.array([r[3] for r in rows], bool).all(axis=1) & np.all(np.isfinite(y), 1)
        lev = np.array([r[4] if len(r) > 4 else np.full(3, np.nan) for r in rows], float)
        self.brackets = [r[5] for r in rows if len(r) > 5]
        for b in range(n_lights):
            m = (light == b) & ok & np.all(y > 0, axis=1)
            if m.any():
                xy, v = wo[m, :2], y[m]
                self.interp[b] = _interpolator(xy, v)
                self.loo[b] = _leave_one_out(xy, v)
                if np.isfinite(lev[m]).any():
                    self.level[b] = np.nanmedian(lev[m], axis=0)

    def at(self, light: int, wo) -> tuple[np.ndarray, np.ndarray]:
        """The normalised rate (3,) at a view direction and its relative error (3,)."""
        f = self.interp[int(light)]
        if f is None:
            return np.full(3, np.nan), np.full(3, np.nan)
        return f(np.asarray(wo, float)[None, :2])[0], self.loo[int(light)]

    def summary(self, root) -> dict:
        """What the report says of the fit: the session and the leave-one-out errors."""
        loo = self.loo[np.isfinite(self.loo)]
        return {
            "session": str(root),
            "fit": "per bulb: a quadratic in the view, its residuals interpolated linearly",
            "leave_one_out_rel_rms_median": float(np.median(loo)) if len(loo) else None,
            "leave_one_out_rel_rms_max": float(np.max(loo)) if len(loo) else None,
            "per_bulb": [
                [None if not np.isfinite(v) else round(float(v), 5) for v in row]
                for row in self.loo
            ],
        }


def _interpolator(xy, v):
    """``f(points (m, 2)) -> (m, 3)``: a quadratic in the point fitted to the views (smooth,
    and what holds outside them), plus its residuals interpolated linearly over the views'
    triangulation (so that it passes through them inside).
    """
    from scipy.interpolate import LinearNDInterpolator

    def terms(p):
        x, y = p[:, 0], p[:, 1]
        return np.column_stack([np.ones_like(x), x, y, x * x, y * y, x * y])

    A = terms(xy)
    if len(xy) < 2 * A.shape[1]:
        med = np.median(v, axis=0)
        return lambda p: np.broadcast_to(med, (len(p), 3)).copy()
    coef, *_ = np.linalg.lstsq(A, v, rcond=None)
    lin = LinearNDInterpolator(xy, v - A @ coef, fill_value=0.0)
    return lambda p: terms(p) @ coef + lin(p)


def _leave_one_out(xy, v) -> np.ndarray:
    """RMS relative error (3,) of each view predicted from the others."""
    if len(xy) < 2:
        return np.full(3, np.nan)
    err = []
    for i in range(len(xy)):
        keep = np.arange(len(xy)) != i
        err.append(_interpolator(xy[keep], v[keep])(xy[i : i + 1])[0] / v[i] - 1)
    return np.sqrt(np.mean(np.square(err), axis=0))


@dataclass(frozen=True)
class Geometry:
    """What the reduction needs to know about the cell, in mm."""

    camera: CameraModel
    sample2base: np.ndarray
    bulbs_sample: np.ndarray
    source: str
    stop_cam2sample: dict | None = None  # measured camera pose per stop (sphere artifact)

    def cam2sample(self, stop: int, flange2base) -> np.ndarray:
        """The camera pose of a capture in the sample frame: measured for its stop when
        known, else from the reported flange pose and camera-to-flange.
        """
        if self.stop_cam2sample and int(stop) in self.stop_cam2sample:
            return np.asarray(self.stop_cam2sample[int(stop)], float)
        return invert_transform(self.sample2base) @ self.camera.cam2base(flange2base)


def as_calibration(calibration) -> CellCalibration | None:
    """A ``CellCalibration`` from one, a calibration record (dict) or a JSON file's path."""
    if calibration is None or isinstance(calibration, CellCalibration):
        return calibration
    if isinstance(calibration, str | Path):
        return read_calibration(calibration)
    return CellCalibration.from_dict(calibration)


def geometry_from(cfg, image_shape, calibration=None) -> Geometry:
    """Nominal geometry of a rig for images of ``image_shape``, overridden by a calibration
    (``as_calibration``: every field it holds replaces the nominal one).
    """
    h, w = image_shape
    cal = as_calibration(calibration)
    camera = CameraModel.nominal(cfg.camera, (h, w))
    g = {"sample2base": cfg.hemisphere.sample2base, "bulbs_sample": light_positions(cfg.lights)}
    if cal is None:
        return Geometry(camera=camera, source="nominal", **g)
    _check_camera_fits(cal, w, h)
    held = {k: getattr(cal, k) for k in ("K", "distortion", "cam2flange")}
    camera = dataclasses.replace(camera, **{k: v for k, v in held.items() if v is not None})
    if cal.sample2base is not None:
        g["sample2base"] = cal.sample2base
    if cal.bulbs_sample_mm is not None:
        if cal.bulbs_sample_mm.shape != g["bulbs_sample"].shape:
            raise ValueError(
                f"calibration: bulbs_sample_mm has shape {cal.bulbs_sample_mm.shape}, the rig "
                f"has {len(g['bulbs_sample'])} bulbs"
            )
        g["bulbs_sample"] = cal.bulbs_sample_mm
    geometric = ("K", "distortion", "cam2flange", "sample2base", "bulbs_sample_mm")
    measured = any(getattr(cal, k) is not None for k in geometric) or bool(cal.stop_cam2sample)
    source = "calibration" if measured else "nominal"  # a record of the stray light only
    return Geometry(camera=camera, source=source, stop_cam2sample=cal.stop_cam2sample, **g)


def _check_camera_fits(cal, w: int, h: int) -> None:
    """Refuse a calibration's camera matrix made for images of another size than the
    sessions' frames (another camera, binning or region): by the size it records, else by
    a principal point far from the frames' centre.
    """
    if cal.K is None:
        return
    size = cal.image_size
    if size is not None and tuple(size) != (w, h):
        raise ValueError(
            f"calibration: its camera matrix is for {size[0]} x {size[1]} px images, the "
            f"sessions' frames are {w} x {h} px (intrinsics of another camera or binning?)"
        )
    cx, cy = float(cal.K[0, 2]), float(cal.K[1, 2])
    if abs(cx - w / 2) > w / 4 or abs(cy - h / 2) > h / 4:
        raise ValueError(
            f"calibration: its principal point ({cx:.0f}, {cy:.0f}) px lies far from the "
            f"centre of the sessions' {w} x {h} px frames (intrinsics of other images?)"
        )


def _check_region(roi_radius_mm: float, snr_min: float) -> None:
    """Refuse a region that is not a positive radius, or a noise floor below 0."""
    if not (np.isfinite(roi_radius_mm) and roi_radius_mm > 0):
        raise ValueError(
            f"the region's radius must be a positive number of mm, not {roi_radius_mm}"
        )
    if not (np.isfinite(snr_min) and snr_min >= 0):
        raise ValueError(f"the noise floor's SNR must be a number >= 0, not {snr_min}")


def _check_channels(sides, frame_shape, material) -> None:
    """Refuse a material and a reference of different channels, channels without
    wavelengths other than R, G, B (the reference's PTFE model is given by wavelength), and
    frames whose planes are not the channels the session names.
    """
    mat, ref = sides[0].channels, sides[1].channels
    planes = frame_shape[2] if len(frame_shape) == 3 else 1
    if planes != len(mat):
        raise ValueError(
            f"{material}: its frames hold {planes} planes where session.json names "
            f"{len(mat)} channels ({', '.join(mat.names)}): it does not describe these frames"
        )
    if mat != ref:
        raise ValueError(
            f"the material session holds the channels {', '.join(mat.names)} and the "
            f"reference {', '.join(ref.names)}: a reference of the same camera and filters"
        )
    _ptfe(mat)


class _Side:
    """One session of the reduction: its sensor, and its frames and dark frames read through
    windows (the dark frames verified once and kept, each decoded where the windows need it).
    """

    def __init__(self, root: Path, session: Session):
        self.root = root
        self.sensor = session_sensor(session.info)
        self.channels = session_channels(session.info)
        self.darks = session.dark_files()
        self._open = {}
        for rel, sha in session.darks().values():
            if not (root / rel).is_file():
                raise SessionDamaged(f"{root / rel} is missing: `robogonio session check {root}`")
            self._open[root / rel] = self._verified(root / rel, sha)

    def _verified(self, path: Path, sha: str) -> VerifiedFrame:
        try:
            return VerifiedFrame(path, sha)
        except SessionDamaged as exc:
            raise SessionDamaged(
                f"{exc}: resume the session to take it again (`robogonio session check "
                f"{self.root}` lists every damaged frame)"
            ) from None

    def frames(self, rec, window, shape, need=None) -> list:
        """The window of each frame of a capture, each verified against its checksum from
        the same read of its file (a frame changed since it was taken gives no sample at
        all, rather than a wrong one) and refused unless it is ``shape`` (h, w) pixels;
        ``need``: the window's pixels used (``VerifiedFrame.window``).
        """
        pairs = zip(rec.images, rec.checksums, strict=True)
        frames = [self._verified(self.root / rel, sha) for rel, sha in pairs]
        return [_of_shape(f, shape, self.root).window(window, need) for f in frames]

    def dark_window(self, rec, exposure_s: float, window, shape, need=None) -> np.ndarray:
        frame = self._open[self.darks.path(rec, exposure_s)]
        return _of_shape(frame, shape, self.root).window(window, need)


def _of_shape(frame: VerifiedFrame, shape, root: Path) -> VerifiedFrame:
    """``frame``, refused unless it is ``shape`` (h, w) pixels, as the session's frames are."""
    if tuple(frame.shape[:2]) != tuple(shape[:2]):
        raise SessionDamaged(
            f"{frame.path} is a frame of {frame.shape[0]} x {frame.shape[1]} pixels, the "
            f"session's are {shape[0]} x {shape[1]}: not a frame of this session's camera "
            f"(`robogonio session check {root}`)"
        )
    return frame


def _pairs(mat: Session, ref: Session):
    """The (material, reference) captures of the same (stop, light), and the material
    captures without a reference capture.
    """
    refs = {(c.stop, c.light): c for c in ref.captures()}
    out, unpaired = [], []
    for c in mat.captures():
        r = refs.get((c.stop, c.light))
        if r is None:
            unpaired.append(int(c.capture))
        else:
            out.append((c, r))
    return out, unpaired


#: How far a measured camera pose may lie from where the robot put the camera (the robot's
#: accuracy and the hand-eye's are a millimetre and a few hundredths of a degree).
POSE_AGREEMENT_MM, POSE_AGREEMENT_DEG = 10.0, 2.0


def _device(info: dict) -> dict:
    """What the two sessions of a reduction must share of their device: everything but the
    material and how the robot was driven.
    """
    return {k: v for k, v in (info.get("device") or {}).items() if k not in ("material", "mode")}


def _check_complete(root: Path, session: Session, partial: bool) -> None:
    done, total = len(session.verified_captures(check_sha=False)), session.info.get("captures")
    if total is not None and done < total and not partial:
        raise ValueError(
            f"{root} is incomplete: {done} of {total} captures; resume it (acquire --resume) "
            "or reduce what there is with --partial"
        )


def _check_pair(mi: dict, ri: dict, calibration, same_plan: bool = True) -> None:
    """Refuse sessions that cannot be reduced together, or a calibration of another plan
    (``same_plan`` False: a reference for the day, of any plan of the same rig).
    """
    if mi.get("kind") != Kind.MATERIAL or ri.get("kind") != Kind.SPECTRALON:
        raise ValueError(
            f"reduce needs a material session and a spectralon session, got "
            f"{mi.get('kind')!r} and {ri.get('kind')!r}"
        )
    if same_plan and mi.get("plan_digest") != ri.get("plan_digest"):
        raise ValueError(
            "the two sessions were acquired with different plans (a Spectralon scan of "
            "another plan serves as the reference for the day: reduce --reference-of-day)"
        )
    if same_plan and mi.get("rig_digest") != ri.get("rig_digest"):
        raise ValueError("the two sessions were acquired on different rigs (rig.toml differs)")
    dm, dr = _device(mi), _device(ri)
    if dm != dr:
        diff = sorted(k for k in set(dm) | set(dr) if dm.get(k) != dr.get(k))
        raise ValueError(
            f"the reference was taken with another device ({', '.join(diff)} differ): a "
            "ratio of two cameras or two twins is not a BRDF"
        )
    poses_plan = calibration.stop_plan_digest if calibration is not None else None
    if poses_plan not in (None, mi.get("plan_digest")):
        raise ValueError(
            "the calibration's camera poses are by stop of another plan: take the artifact "
            "session with the material's plan (acquire --plan)"
        )


#: What a reference for the day must share with the material's rig: the camera, the bulbs,
#: the robot and where the sample stands (the grid and the schedule may differ).
SAME_CELL = ("camera", "lights", "robot")


def _same_cell(cfg, cfg_ref) -> None:
    """Refuse a reference for the day taken on another cell (``SAME_CELL``, the centre)."""
    a, b = cfg.measurement_dict(), cfg_ref.measurement_dict()
    diff = [f"{sec}.{k}" for sec in SAME_CELL for k in a[sec] if a[sec][k] != b[sec].get(k)]
    if a["hemisphere"]["centre_mm"] != b["hemisphere"]["centre_mm"]:
        diff.append("hemisphere.centre_mm")
    if diff:
        raise ValueError(
            "the reference for the day was taken on another cell: "
            + ", ".join(diff)
            + " differ (the grid and the schedule may, these may not)"
        )


@dataclass(frozen=True)
class _Region:
    """How a capture's region of interest is measured: the image size, the geometry, the
    disk's radius and the noise floor.
    """

    shape: tuple
    geo: Geometry
    radius_mm: float
    snr_min: float

    #: ``where``'s results by camera pose (not copied by ``dataclasses.replace``: another
    #: geometry's region starts empty).
    cache: dict = dataclasses.field(default_factory=dict, init=False, compare=False, repr=False)

    def signal(self, side: _Side, rec):
        """The merged signal of one capture of ``side`` inside its region of interest."""
        window, mask, basis = self.where(rec)
        # Only the tiles the region's disk crosses are decoded.
        frames = side.frames(rec, window, self.shape, mask)
        darks = [side.dark_window(rec, e, window, self.shape, mask) for e in rec.exposures_s]
        # Black level is in both frame and dark: the dark subtraction removes it.
        return roi_signal(frames, darks, rec.exposures_s, mask, side.sensor, self.snr_min, basis)

    def where(self, rec):
        """The region's window, mask and ``SurfaceBasis`` for a capture's camera pose: computed
        once per pose (a stop's bulbs share it).
        """
        pose = np.asarray(rec.flange2base, float)
        key = (int(rec.stop), pose.tobytes())
        got = self.cache.get(key)
        if got is None:
            g = self.geo
            cam2sample = g.cam2sample(rec.stop, pose)
            window, mask = roi_window(g.camera, self.shape, cam2sample, self.radius_mm)
            v, u = np.nonzero(mask)
            uv = np.column_stack([u + window[1].start, v + window[0].start]).astype(float)
            got = (window, mask, SurfaceBasis(plane_points(g.camera, cam2sample, uv)))
            self.cache[key] = got
        return got


#: More than this share of the measured stops away from the robot's poses (and more than
#: ``POSE_DISAGREEING_MAX`` stops): poses of another plan or sample frame, refused. Fewer are
#: single fits gone wrong: those stops take the robot's pose.
POSE_DISAGREEING_SHARE, POSE_DISAGREEING_MAX = 0.2, 3


def _check_stop_poses(geo: Geometry, pairs) -> dict:
    """The measured camera poses that are not where the robot put the camera: ``{stop:
    (mm, deg)}`` of a few (an artifact view whose fit went wrong, though it looked sound:
    a poorly conditioned view of three spheres), refused when they are many (poses of
    another plan, of another sample frame).
    """
    if not geo.stop_cam2sample:
        return {}
    base2sample = invert_transform(geo.sample2base)
    off, seen = {}, set()
    for cm, _ in pairs:
        measured = geo.stop_cam2sample.get(int(cm.stop))
        if measured is None or int(cm.stop) in seen:
            continue
        seen.add(int(cm.stop))
        robot = base2sample @ geo.camera.cam2base(cm.flange2base)
        mm = float(np.linalg.norm(measured[:3, 3] - robot[:3, 3]))
        deg = float(np.degrees(rotation_angle_between(measured, robot)))
        if mm > POSE_AGREEMENT_MM or deg > POSE_AGREEMENT_DEG:
            off[int(cm.stop)] = (round(mm, 1), round(deg, 2))
    if len(off) > max(POSE_DISAGREEING_MAX, POSE_DISAGREEING_SHARE * len(seen)):
        stop, (mm, deg) = next(iter(off.items()))
        raise ValueError(
            f"the calibration's camera poses of {len(off)} of {len(seen)} stops are far from "
            f"where the robot put the camera (stop {stop}: {mm:.0f} mm and {deg:.1f} deg): "
            "poses of another plan or sample frame? (take the artifact session with the "
            "material's plan)"
        )
    return off


def _checked_geometry(cfg, shape, calibration, pairs):
    """The geometry of the calibration (``geometry_from``), the calibration, and the stops
    whose measured pose disagreed with the robot's (``_check_stop_poses``): those stops take
    the robot's pose, and their samples the nominal pose's uncertainty.
    """
    geo = geometry_from(cfg, shape, calibration)
    off = _check_stop_poses(geo, pairs)
    if off:
        keep = {k: v for k, v in calibration.stop_cam2sample.items() if k not in off}
        covs = {k: v for k, v in (calibration.stop_pose_cov or {}).items() if k not in off}
        calibration = dataclasses.replace(calibration, stop_cam2sample=keep,
                                          stop_pose_cov=covs or None)  # fmt: skip
        geo = geometry_from(cfg, shape, calibration)
    return geo, calibration, off


def _one_blas_thread(fn):
    """``fn`` run with one BLAS thread: the reduction's products are small (a region, a
    neighbourhood of samples), and BLAS threads of their own only spin against the
    reduction's threads (on 2 cores: 3.9 s of CPU for 2.3 s of wall, against 2.3 s for 1.5 s).
    """

    @functools.wraps(fn)
    def run(*args, **kwargs):
        from threadpoolctl import threadpool_limits

        with threadpool_limits(1, "blas"):
            return fn(*args, **kwargs)

    return run


@_one_blas_thread
def reduce_sessions(
    material,
    reference,
    calibration=None,
    roi_radius_mm: float = ROI_RADIUS_MM,
    snr_min: float = 3.0,
    corrected_reference: bool = True,
    progress=None,
    partial: bool = False,
):
    """Samples from a material session and a Spectralon session of the same plan.

    ``calibration``: a ``CellCalibration``, a record or its JSON file (``as_calibration``);
    the nominal geometry without it. Its light trap's stray light (``measure_stray``) leaves.

    Each session's frames are read through the window of their region of interest only,
    after their checksum is verified, and judged by the session's own sensor (bit depth,
    black level, noise). Refused: sessions of different plans, rigs or devices, an
    incomplete session unless ``partial``, measured camera poses far from the robot's at
    many stops (at a few, the robot's are taken), a region or noise floor not positive.

    Returns
    -------
    samples : Samples
    report : dict
        Counts of pairs, of valid samples per channel, of masked ones, the geometry source.
    """
    day = isinstance(reference, DayReference)
    day_poses = reference.poses if day else None
    material, reference = Path(material), Path(reference.root if day else reference)
    _check_region(roi_radius_mm, snr_min)
    calibration = as_calibration(calibration)
    with Session.open(material) as mat, Session.open(reference) as ref:
        _check_pair(mat.info, ref.info, calibration, same_plan=not day)
        _check_complete(material, mat, partial)
        _check_complete(reference, ref, partial)
        cfg = load_config(material / "plan" / "rig.toml")
        if day:
            _same_cell(cfg, load_config(reference / "plan" / "rig.toml"))
        pairs, missing = ([(c, None) for c in mat.captures()], []) if day else _pairs(mat, ref)
        if not pairs:
            raise ValueError("no (stop, light) pair is in both sessions")
        frame = open_image(material / pairs[0][0].images[0]).shape
        shape = frame[:2]
        geo, calibration, off = _checked_geometry(cfg, shape, calibration, pairs)
        region = _Region(shape, geo, roi_radius_mm, snr_min)
        sides = [_Side(material, mat), _Side(reference, ref)]
        _check_channels(sides, frame, material)
        ref_brdf = _ptfe(sides[0].channels) if corrected_reference else None
        n_lights = cfg.lights.count
        fit = _day_fit(sides[1], ref, region, ref_brdf, n_lights, day_poses) if day else None
        rows = _samples(pairs, lambda cm, cr: _sample(region, sides, cm, cr, ref_brdf, fit),
                        progress)  # fmt: skip
    wi, wo, f, ok, unc, cap, st, li = (np.array(v) for v in zip(*(r[0] for r in rows), strict=True))
    samples = Samples(wi=wi, wo=wo, values=f, valid=ok, rel_unc=unc, capture=cap, stop=st, light=li,
                      channels=sides[0].channels)  # fmt: skip
    if not ok.any():
        raise ValueError(
            f"every sample of {material} is under the noise floor or clipped (SNR < {snr_min}): "
            "no BRDF value to deliver; check the exposure, the bulbs and the reference"
        )
    levels = budget_levels(cfg.uncertainty, calibration, roi_radius_mm)
    sigma_b = bulb_sigmas(cfg.uncertainty, calibration, cfg.lights.count)
    linearity = fit_linearity([b for r in rows for b in r[1][6:]] + (fit.brackets if fit else []))
    samples = _with_budget(samples, [r[1][:6] for r in rows], sides[0].sensor, ref_brdf, levels,
                           sigma_b[li], calibration, linearity)  # fmt: skip
    report = _report(samples, pairs, missing, geo, corrected_reference, roi_radius_mm, linearity)
    report["stray_light"] = _stray_report(calibration, levels)
    report["stops_with_the_robots_pose"] = {str(k): v for k, v in off.items()}
    report["uncertainty"] = budget_summary(wi, wo, samples.budget, levels)
    report["uncertainty"]["nominal_bulbs"] = _nominal_bulbs(samples, calibration)
    groups = {"stop": st, "bulb": li, "capture": cap, "configuration": cap}
    report["uncertainty"]["mean_value"] = mean_uncertainty(samples.budget, groups)
    report["uncertainty"]["check"] = consistency(samples)
    if fit is not None:
        report["reference_of_another_plan"] = fit.summary(reference)
        report["reference_of_another_plan"]["camera_poses"] = (
            "measured on its plan" if day_poses else "the robot's"
        )
    return samples, report


def _check_trap(ti: dict, ri: dict, calibration) -> None:
    """Refuse a light-trap session and a reference that cannot be reduced together."""
    if ti.get("kind") != Kind.LIGHT_TRAP or ri.get("kind") != Kind.SPECTRALON:
        raise ValueError(
            f"the stray light is measured from a light_trap session against a spectralon "
            f"session, got {ti.get('kind')!r} and {ri.get('kind')!r}"
        )
    if ti.get("plan_digest") != ri.get("plan_digest"):
        raise ValueError(
            "the light trap and the reference were acquired with different plans: take the "
            "trap with the reference's plan (its captures pair with the reference's)"
        )
    if ti.get("rig_digest") != ri.get("rig_digest") or _device(ti) != _device(ri):
        raise ValueError("the light trap and the reference were taken on different rigs")
    digest = calibration.stop_plan_digest if calibration is not None else None
    if digest not in (None, ti.get("plan_digest")):
        raise ValueError("the calibration's camera poses are of another plan than the trap's")


@_one_blas_thread
def measure_stray(trap, reference, calibration=None, roi_radius_mm=ROI_RADIUS_MM, snr_min=3.0):
    """The cell's stray light from a light-trap session and the Spectralon session of the
    same plan (``robogonio.brdf.stray``): each trap capture reduced against the reference
    capture of the same (stop, bulb), as a material's would be, and ``fit_stray`` over them,
    the trap's stated residual reflectance (``[uncertainty] trap_reflectance``) in its std.

    Returns
    -------
    fit : StrayFit
    report : dict
        The fit, the trap captures used and left out, and each capture's fraction.
    """
    trap, reference = Path(trap), Path(reference)
    _check_region(roi_radius_mm, snr_min)
    calibration = as_calibration(calibration)
    with Session.open(trap) as tra, Session.open(reference) as ref:
        _check_trap(tra.info, ref.info, calibration)
        _check_complete(trap, tra, False)
        cfg = load_config(trap / "plan" / "rig.toml")
        pairs, unpaired = _pairs(tra, ref)
        if not pairs:
            raise ValueError(f"no capture of {trap} has a reference capture of its (stop, light)")
        frame = open_image(trap / pairs[0][0].images[0]).shape
        geo, calibration, _ = _checked_geometry(cfg, frame[:2], calibration, pairs)
        region = _Region(frame[:2], geo, roi_radius_mm, snr_min)
        sides = [_Side(trap, tra), _Side(reference, ref)]
        _check_channels(sides, frame, trap)
        ref_brdf = _ptfe(sides[0].channels)
        rows = []
        for ct, cr in pairs:
            wi, wo = _directions(geo, ct)
            f, unc, _ = ratio(region.signal(sides[0], ct), region.signal(sides[1], cr), wi, wo,
                              ref_brdf)  # fmt: skip
            rows.append((f, unc, wi[2], ct.stop, ct.light))
    f, unc, ci, stop, light = (np.array(v) for v in zip(*rows, strict=True))
    fit = fit_stray(f, unc, ci, cfg.uncertainty.trap_reflectance)
    if fit is None:
        raise ValueError(
            f"{trap}: fewer than {MIN_TRAP_CAPTURES} trap captures above the noise floor in "
            "some channel: expose the trap longer ([capture] or the exposure's limit) or take "
            "more of its views"
        )
    phi = np.pi * ci[:, None] * f
    report = {"trap": str(trap), "reference": str(reference), **fit.to_dict(),
              "trap_reflectance": cfg.uncertainty.trap_reflectance, "unpaired": unpaired,
              "per_capture": [{"stop": int(a), "light": int(b), "fraction": [
                  None if not np.isfinite(v) else float(f"{v:.4g}") for v in p]}
                  for a, b, p in zip(stop, light, phi, strict=True)]}  # fmt: skip
    return fit, report


def _directions(geo: Geometry, rec):
    """A capture's light and view directions (each (3,)) at the sample centre."""
    cam = geo.cam2sample(rec.stop, rec.flange2base)[:3, 3]
    return directions(cam, geo.bulbs_sample[rec.light])


def _model(ref_brdf, wi, wo, channels: int) -> np.ndarray:
    """The reference's BRDF (..., channels) at direction pairs ((3,) or (n, 3)): the PTFE
    model, or 1/pi.
    """
    wi, wo = np.asarray(wi, float), np.asarray(wo, float)
    if ref_brdf is None:
        return np.full((*wi.shape[:-1], channels), 1 / np.pi)
    if wi.ndim == 1:
        return np.asarray(ref_brdf(wi[None], wo[None]))[0]
    return np.asarray(ref_brdf(wi, wo))


def _with_budget(
    samples, extras, sensor, ref_brdf, levels, bulb_sigma, calibration=None, linearity=None
) -> Samples:
    """``samples`` with their uncertainty budget: ``rel_unc`` its combined uncertainty, and
    the values without the biases it determines (``Budget.corrections``);
    ``bulb_sigma`` (n,): each sample's bulb position uncertainty per axis, mm;
    ``calibration``: each stop's camera pose covariance (``pose_covs``) and the cell's
    stray light (``stray_of``), where it has them; ``linearity``: the response's fitted
    departure from linear (``fit_linearity``), or None.
    """
    cam, bulb, lm, lr, g, H = (np.array(v) for v in zip(*extras, strict=True))
    s = samples
    c = len(s.channels)
    f_ref, ptfe = _model(ref_brdf, s.wi, s.wo, c), _model(_ptfe(s.channels), s.wi, s.wo, c)
    inputs = BudgetInputs(s.wi, s.wo, cam, bulb, s.values, s.valid, s.rel_unc, lm, lr,
                          sensor.full_range_dn, f_ref, ptfe, g, H, bulb_sigma,
                          pose_covs(calibration, s.stop), linearity,
                          stray_of(calibration, c))  # fmt: skip
    b = budget(inputs, levels)
    # The biases the data determine (the region's curvature, the response's departure from
    # linear, the light trap's stray light) leave the value; the budget keeps what is left.
    shift = sum(np.nan_to_num(v) for v in b.corrections.values())
    return dataclasses.replace(s, values=s.values * np.exp(-shift), rel_unc=b.combined, budget=b)


def _ptfe(channels):
    """The reference's PTFE model in ``channels`` (R, G, B, or bands at their wavelengths)."""
    from robogonio.brdf.models import spectralon

    if channels.is_rgb:
        return spectralon()
    if channels.wavelengths_nm is None:
        raise ValueError(
            f"the channels {', '.join(channels.names)} name no wavelength: the reference's "
            "PTFE model needs one per channel"
        )
    return spectralon(channels.wavelengths_nm)


def budget_levels(u, calibration, roi_radius_mm: float) -> UncertaintyLevels:
    """The budget's levels from ``[uncertainty]`` (``u``): the calibrated positions'
    uncertainties where the calibration measured the camera poses or the bulbs, else the
    nominal rig's tolerances.
    """
    cal = as_calibration(calibration)
    poses = cal is not None and bool(cal.stop_cam2sample)
    bulbs = cal is not None and cal.bulbs_sample_mm is not None
    return UncertaintyLevels.stated(u, poses, bulbs, roi_radius_mm)


def stray_of(calibration, channels: int) -> StrayFit | None:
    """The cell's stray light as the calibration's light-trap measurement gives it, or None;
    refused when it has another number of channels than the sessions.
    """
    if calibration is None or calibration.stray_fraction is None:
        return None
    fit = StrayFit(calibration.stray_fraction, calibration.stray_std)
    if len(fit.fraction) != channels:
        raise ValueError(
            f"the calibration's stray light has {len(fit.fraction)} channels, the sessions "
            f"{channels}: a light trap taken with another camera or filters"
        )
    return fit


def _stray_report(calibration, levels) -> dict:
    """What the report says of the stray light: measured (and removed), or the stated level."""
    if calibration is None or calibration.stray_fraction is None:
        return {"source": "stated level", "stray_fraction": levels.stray_fraction}
    fit = StrayFit(calibration.stray_fraction, calibration.stray_std)
    return {"source": calibration.sources.get("stray_fraction", "calibration"),
            **fit.to_dict()}  # fmt: skip


def pose_covs(calibration, stops) -> np.ndarray | None:
    """Each sample's camera pose covariance (n, 6, 6) from the calibration's artifact fits,
    by its stop (``stops``, n), NaN for a stop without one; None when the calibration holds
    none (the budget then takes the stated levels for every stop).
    """
    cal = as_calibration(calibration)
    if cal is None or not cal.stop_pose_cov or not cal.stop_cam2sample:
        return None
    out = np.full((len(stops), 6, 6), np.nan)
    for stop, cov in cal.stop_pose_cov.items():
        out[np.asarray(stops) == stop] = cov
    return out


def bulb_sigmas(u, calibration, n_lights: int) -> np.ndarray:
    """Each bulb's position uncertainty per axis (n_lights,), mm, from ``[uncertainty]``
    (``u``): a bulb the mirror calibration triangulated has ``bulb_position_mm``, or its
    fit's own uncertainty across its direction where that is larger
    (``CellCalibration.bulb_std_mm``: a bulb one view fixes); one it kept at the arch's
    drawing (``CellCalibration.nominal_bulbs``), or every bulb without a mirror
    calibration, ``bulb_position_nominal_mm``.
    """
    cal = as_calibration(calibration)
    if cal is None or cal.bulbs_sample_mm is None:
        return np.full(n_lights, float(u.bulb_position_nominal_mm))
    out = np.full(n_lights, float(u.bulb_position_mm))
    if cal.bulb_std_mm is not None:
        own = np.asarray(cal.bulb_std_mm, float)[:n_lights]
        out[: len(own)] = np.maximum(out[: len(own)], own)
    out[[b for b in cal.nominal_bulbs or () if b < n_lights]] = u.bulb_position_nominal_mm
    return out


def _nominal_bulbs(samples: Samples, calibration) -> dict | None:
    """What the bulbs kept at their nominal positions cost the samples they light: how many
    samples, and the median bulb-position term of theirs and of the other bulbs' samples
    (per channel); None when no such bulb lights a sample.
    """
    cal = as_calibration(calibration)
    kept = [b for b in (cal.nominal_bulbs or ()) if np.any(samples.light == b)] if cal else []
    if not kept:
        return None
    term, ok = samples.budget.terms["bulb_direction"], samples.valid
    mine = np.isin(samples.light, kept)[:, None]

    def med(m):
        return [None if not np.any(m[:, c]) else round(float(np.median(term[m[:, c], c])), 6)
                for c in range(term.shape[1])]  # fmt: skip

    return {
        "bulbs": kept,
        "samples": int(np.sum(mine[:, 0] & ok.any(axis=1))),
        "bulb_term_median": med(ok & mine),
        "others_bulb_term_median": med(ok & ~mine),
    }


#: Pairs reduced at once: reading, hashing and decoding a frame release the interpreter's
#: lock, so threads keep the cores and the disk busy together; two a core, so that one
#: waits for the disk while the other computes (2 cores, scale 0.25, a cold cache: 1.95 s
#: on 2 threads, 1.5 s on 4).
REDUCE_THREADS = max(2, min(8, 2 * (os.cpu_count() or 1)))


def _samples(pairs, one, progress=None) -> list:
    """``one(cm, cr)`` of every pair, in order, on ``REDUCE_THREADS`` threads."""
    from concurrent.futures import ThreadPoolExecutor

    rows = []
    with ThreadPoolExecutor(REDUCE_THREADS) as pool:
        for n, row in enumerate(pool.map(lambda p: one(*p), pairs)):
            rows.append(row)
            if progress:
                progress(n + 1, len(pairs))
    return rows


def _sample(region, sides, cm, cr, ref_brdf, fit):
    """One sample's row: directions, value, validity, noise, where it came from, and what
    its uncertainty budget needs (camera and bulb positions, both signals' levels).
    ``cr`` None: the reference comes from ``fit`` (a reference of another plan).
    """
    from robogonio.brdf.reduction import RoiSignal

    geo = region.geo
    cam = geo.cam2sample(cm.stop, cm.flange2base)[:3, 3]
    bulb = geo.bulbs_sample[cm.light]
    wi, wo = directions(cam, bulb)
    sig_m = region.signal(sides[0], cm)
    if fit is None:
        sig_r = region.signal(sides[1], cr)
    else:
        norm, err = fit.at(cm.light, wo)
        ok = np.isfinite(norm) & (norm > 0)
        rate = norm * _model(ref_brdf, wi, wo, len(norm))
        shape = _modelled_shape(ref_brdf, cam, bulb, region.radius_mm, len(norm))
        sig_r = RoiSignal(rate=rate, rel_unc=err, snr=np.full(len(rate), np.inf), valid=ok,
                          level=fit.level[int(cm.light)], shape=shape)  # fmt: skip
    f, unc, ok = ratio(sig_m, sig_r, wi, wo, ref_brdf)
    extra = (cam, bulb, sig_m.level, sig_r.level, *log_ratio_slope(sig_m.shape, sig_r.shape),
             sig_m.brackets, sig_r.brackets)  # fmt: skip
    return (wi, wo, f, ok, unc, cm.capture, cm.stop, cm.light), extra


def _day_fit(side, ref: Session, region, ref_brdf, n_lights: int, poses=None) -> DayFit:
    """The ``DayFit`` of a reference session of another plan: its camera poses ``poses``
    (measured on its plan, by stop), else from the robot (the calibration's poses by stop
    are the material plan's); each capture's rate over the reference's BRDF.
    """
    import dataclasses

    geo = dataclasses.replace(region.geo, stop_cam2sample=dict(poses) if poses else None)
    off = _check_stop_poses(geo, [(rec, None) for rec in ref.captures()])
    if off:  # a few fits gone wrong: those stops take the robot's pose
        geo = dataclasses.replace(geo, stop_cam2sample={
            k: v for k, v in geo.stop_cam2sample.items() if k not in off})  # fmt: skip
    own = dataclasses.replace(region, geo=geo)
    rows = []
    for rec in ref.captures():
        sig = own.signal(side, rec)
        wi, wo = _directions(geo, rec)
        norm = sig.rate / _model(ref_brdf, wi, wo, len(sig.rate))
        rows.append((rec.light, wo, norm, sig.valid, sig.level, sig.brackets))
    return DayFit(rows, n_lights)


#: Points of the region at which a reference of another plan is modelled (``_modelled_shape``):
#: the centre and two rings, in fractions of the region's radius.
_SHAPE_RINGS = ((0.5, 6), (1.0, 12))


def _modelled_shape(ref_brdf, cam, bulb, radius_mm: float, channels: int) -> np.ndarray:
    """``surface_fit`` (C, 6) of the reference's radiance over the region, as the geometry
    and the reference's model give it (``f_r(wi, wo) cos(theta_i) / r^2`` at each point):
    what a reference image of this capture would have shown of the irradiance's slope, which
    the ratio cancels, for a reference of another plan that has no image here.
    """
    from robogonio.brdf.reduction import surface_fit

    pts = [np.zeros(2)]
    for frac, n in _SHAPE_RINGS:
        a = 2 * np.pi * np.arange(n) / n
        pts += list(frac * radius_mm * np.column_stack([np.cos(a), np.sin(a)]))
    xy = np.array(pts)
    x = np.column_stack([xy, np.zeros(len(xy))])
    to_b, to_c = bulb - x, cam - x
    d2 = np.sum(to_b * to_b, axis=1)
    wi = to_b / np.sqrt(d2)[:, None]
    wo = to_c / np.linalg.norm(to_c, axis=1, keepdims=True)
    radiance = _model(ref_brdf, wi, wo, channels) * (wi[:, 2] / d2)[:, None]
    return surface_fit(radiance, xy)


def _report(samples, pairs, missing, geo, corrected_reference, roi_radius_mm, linearity) -> dict:
    """The reduction's report; ``linearity``: the response's fit (``fit_linearity``) or None."""
    ok, unc = samples.valid, samples.rel_unc
    return {
        "pairs": len(pairs),
        "channels": [samples.channels.label(c) for c in range(len(samples.channels))],
        "unpaired_material_captures": missing,
        "valid_per_channel": ok.sum(axis=0).tolist(),
        "masked_fraction_per_channel": (1 - ok.mean(axis=0)).round(4).tolist(),
        "median_rel_unc": [
            round(float(np.median(u[np.isfinite(u)])), 5) if np.isfinite(u).any() else None
            for u in unc.T
        ],
        "geometry": geo.source,
        "measured_stop_poses": sum(
            1 for cm, _ in pairs if geo.stop_cam2sample and cm.stop in geo.stop_cam2sample
        ),
        "corrected_reference": corrected_reference,
        "roi_radius_mm": roi_radius_mm,
        "linearity": None if linearity is None else linearity.to_dict(),
    }
