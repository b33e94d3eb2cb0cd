"""Calibration files: each step's own file, and the combined one the reduction applies.

Each calibration step writes one JSON into a session's ``calibration/`` folder
(``docs/formats.md``): ``intrinsics.json`` (also OpenCV's YAML), ``handeye.json``,
``photometric.json``, ``poses.json``, ``bulbs.json`` and ``stray.json`` (a light-trap
session's stray light). The readers here check what they
read and name the file and the field when it is wrong.

``CellCalibration`` is the combined record that ``robogonio reduce --calibration`` takes:
every field optional (the rig's nominal value is used for what is missing), each checked
for its shape, units and sense when read.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from robogonio.calib.intrinsics import CameraIntrinsics
from robogonio.frames import check_pose_cov, check_transform
from robogonio.io.atomic import atomic_write, write_json

__all__ = [
    "CellCalibration",
    "StopPoses",
    "read_bulb_stds",
    "read_bulbs",
    "read_calibration",
    "read_cam2flange",
    "read_intrinsics",
    "read_json",
    "read_nominal_bulbs",
    "read_pose_pairs",
    "read_stop_poses",
    "read_stray",
    "write_calibration",
    "write_intrinsics",
]

#: Distortion vector lengths OpenCV accepts.
DISTORTION_LENGTHS = (4, 5, 8, 12, 14)
#: A camera-to-flange translation shorter than this, in mm, is read as given in metres.
CAM2FLANGE_MIN_MM = 5.0


def read_json(path, what: str) -> dict:
    """A JSON object from a file, or a ``ValueError`` that names the file and ``what`` it
    should have been.
    """
    path = Path(path)
    try:
        d = json.loads(path.read_text())
    except FileNotFoundError as exc:
        raise ValueError(f"{path}: no such file ({what})") from exc
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise ValueError(f"{path}: not a readable {what} ({exc})") from exc
    if not isinstance(d, dict):
        raise ValueError(f"{path}: a {what} is a JSON object, this is a {type(d).__name__}")
    return d


def check_camera_matrix(K, name: str = "K") -> np.ndarray:
    """A 3 x 3 camera matrix with positive focal lengths and the last row (0, 0, 1)."""
    try:
        K = np.array(K, dtype=float).reshape(3, 3)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name} must be a 3 x 3 camera matrix ({exc})") from exc
    if not np.all(np.isfinite(K)):
        raise ValueError(f"{name} holds non-finite values")
    if K[0, 0] <= 0 or K[1, 1] <= 0:
        raise ValueError(f"{name}: focal lengths must be positive, got fx {K[0, 0]}, fy {K[1, 1]}")
    if not np.allclose(K[2], [0, 0, 1]):
        raise ValueError(f"{name}: the last row must be (0, 0, 1), got {K[2].tolist()}")
    return K


def check_distortion(d, name: str = "distortion") -> np.ndarray:
    """Distortion coefficients in OpenCV's order, of a length OpenCV accepts."""
    d = np.array(d, dtype=float).ravel()
    if len(d) not in DISTORTION_LENGTHS or not np.all(np.isfinite(d)):
        raise ValueError(
            f"{name}: {len(d)} coefficients; OpenCV takes {DISTORTION_LENGTHS} "
            "(k1, k2, p1, p2[, k3, ...]), finite"
        )
    return d


def check_cam2flange(X, name: str = "cam2flange") -> np.ndarray:
    """A camera-to-flange transform in mm (one whose offset is below
    ``CAM2FLANGE_MIN_MM`` was almost certainly written in metres).
    """
    X = check_transform(X, name)
    t = float(np.linalg.norm(X[:3, 3]))
    if t < CAM2FLANGE_MIN_MM:
        raise ValueError(
            f"{name}: the camera is {t:.4g} mm from the flange; translations are in mm "
            "(was it written in metres?)"
        )
    return X


def _check_bulbs(b, name: str) -> np.ndarray:
    b = np.array(b, dtype=float)
    if b.ndim != 2 or b.shape[1] != 3 or not np.all(np.isfinite(b)):
        raise ValueError(f"{name} must be (n, 3) finite, got {b.shape}")
    return b


def _check_bulb_stds(v, name: str) -> np.ndarray:
    """Per bulb a standard uncertainty, mm: finite and >= 0."""
    a = np.array(v, dtype=float)
    if a.ndim != 1 or not np.all(np.isfinite(a)) or np.any(a < 0):
        raise ValueError(f"{name} must be one finite standard uncertainty >= 0 per bulb, mm")
    return a


def _check_bulb_indices(v, name: str) -> tuple:
    """Bulb indices: a list of distinct whole numbers from 0."""
    if not isinstance(v, (list, tuple)) or not all(
        isinstance(i, int) and not isinstance(i, bool) and i >= 0 for i in v
    ):
        raise ValueError(f"{name} must be a list of bulb indices (whole numbers from 0), got {v!r}")
    if len(set(v)) != len(v):
        raise ValueError(f"{name} names a bulb twice: {v!r}")
    return tuple(sorted(v))


def _check_stop_poses(poses, name: str) -> dict:
    if not isinstance(poses, dict):
        raise ValueError(f"{name} must map stops to 4x4 poses")
    out = {}
    for k, v in poses.items():
        try:
            stop = int(k)
        except ValueError:
            raise ValueError(f"{name}: {k!r} is not a stop number") from None
        out[stop] = check_transform(v, f"{name}[{k}]")
    return out


def _check_stop_covs(covs, name: str) -> dict:
    if not isinstance(covs, dict):
        raise ValueError(f"{name} must map stops to 6 x 6 covariances")
    out = {}
    for k, v in covs.items():
        try:
            stop = int(k)
        except ValueError:
            raise ValueError(f"{name}: {k!r} is not a stop number") from None
        out[stop] = check_pose_cov(v, f"{name}[{k}]")
    return out


@dataclass(frozen=True)
class CellCalibration:
    """The calibration the reduction applies, in mm; ``None`` keeps the rig's nominal value.

    Attributes
    ----------
    K : ndarray, shape (3, 3), optional
        Camera matrix for the sessions' image size, px.
    image_size : tuple (w, h), optional
        The images ``K`` belongs to, px: the reduction refuses frames of another size.
    distortion : ndarray, optional
        OpenCV's order.
    cam2flange, sample2base : ndarray, shape (4, 4), optional
    bulbs_sample_mm : ndarray, shape (n, 3), optional
        Bulb positions in the sample frame.
    nominal_bulbs : tuple of int, optional
        The bulbs of ``bulbs_sample_mm`` that the mirror calibration did not triangulate
        (their positions are the arch's drawing): their samples keep the drawing's tolerance
        in the uncertainty budget.
    bulb_std_mm : ndarray, shape (n,), optional
        Per bulb of ``bulbs_sample_mm``, its position's standard uncertainty per axis across
        its direction from the sample centre, mm, as the mirror fit states it (its
        tangential std over sqrt 2): the budget takes it where it exceeds the stated level
        (a bulb fixed by one view).
    stop_cam2sample : dict of int to ndarray (4, 4), optional
        The camera pose measured with the artifact, per stop of the plan whose digest is
        ``stop_plan_digest``.
    stop_pose_cov : dict of int to ndarray (6, 6), optional
        Those poses' covariances from the artifact's fits, in the sample frame
        (``robogonio.frames.POSE_COV_ORDER``), for the stops that have one.
    stray_fraction, stray_std : ndarray, shape (C,), optional
        The cell's stray light per channel as a light-trap session measured it, a fraction
        of a white diffuser's radiance at normal incidence, and its standard uncertainty
        (``robogonio.brdf.stray``); the reduction removes it from the ratio.
    sources : dict
        Where each field came from.
    """

    K: np.ndarray | None = None
    image_size: tuple | None = None
    distortion: np.ndarray | None = None
    cam2flange: np.ndarray | None = None
    sample2base: np.ndarray | None = None
    bulbs_sample_mm: np.ndarray | None = None
    nominal_bulbs: tuple | None = None
    bulb_std_mm: np.ndarray | None = None
    stop_cam2sample: dict | None = None
    stop_plan_digest: str | None = None
    stop_pose_cov: dict | None = None
    stray_fraction: np.ndarray | None = None
    stray_std: np.ndarray | None = None
    sources: dict = field(default_factory=dict)

    #: JSON keys besides the fields that a calibration file may carry and the reduction
    #: ignores (bookkeeping of the tools that wrote it).
    BOOKKEEPING = ("method", "residuals", "notes")

    def to_dict(self) -> dict:
        """The record as JSON-ready values (the fields set, and ``sources``)."""
        out: dict = {}
        arrays = ("K", "distortion", "cam2flange", "sample2base", "bulbs_sample_mm",
                  "bulb_std_mm", "stray_fraction", "stray_std")  # fmt: skip
        for key in arrays:
            v = getattr(self, key)
            if v is not None:
                out[key] = np.asarray(v).tolist()
        if self.image_size is not None:
            out["image_size"] = [int(v) for v in self.image_size]
        if self.nominal_bulbs is not None:
            out["nominal_bulbs"] = [int(v) for v in self.nominal_bulbs]
        if self.stop_cam2sample is not None:
            out["stop_cam2sample"] = {
                str(k): np.asarray(v).tolist() for k, v in sorted(self.stop_cam2sample.items())
            }
            out["stop_cam2sample_plan_digest"] = self.stop_plan_digest
        if self.stop_pose_cov is not None:
            out["stop_pose_cov"] = {
                str(k): np.asarray(v).tolist() for k, v in sorted(self.stop_pose_cov.items())
            }
        out["sources"] = dict(self.sources)
        return out

    @classmethod
    def from_dict(cls, d, where: str = "calibration") -> CellCalibration:
        """Check and type a calibration record; errors name ``where`` and the field."""
        if not isinstance(d, dict):
            raise ValueError(f"{where}: a calibration is a JSON object, not {type(d).__name__}")
        known = {f for f in cls.__dataclass_fields__ if f != "stop_plan_digest"}
        extra = set(d) - known - {"stop_cam2sample_plan_digest", *cls.BOOKKEEPING}
        if extra:
            raise ValueError(f"{where}: unknown key(s) {sorted(extra)}; allowed {sorted(known)}")
        checks = {
            "K": check_camera_matrix,
            "distortion": check_distortion,
            "cam2flange": check_cam2flange,
            "sample2base": check_transform,
            "bulbs_sample_mm": _check_bulbs,
            "stop_cam2sample": _check_stop_poses,
            "stop_pose_cov": _check_stop_covs,
            "image_size": _check_image_size,
            "nominal_bulbs": _check_bulb_indices,
            "bulb_std_mm": _check_bulb_stds,
            "stray_fraction": _check_stray_fraction,
            "stray_std": _check_stray_std,
        }
        kw: dict = {}
        for key, check in checks.items():
            if d.get(key) is None:
                continue
            try:
                kw[key] = check(d[key], f"{where}: {key}")
            except (TypeError, ValueError, OverflowError) as exc:
                msg = str(exc) if str(exc).startswith(where) else f"{where}: {key}: {exc}"
                raise ValueError(msg) from None
        sources = d.get("sources") or {}
        if not isinstance(sources, dict):
            raise ValueError(f"{where}: sources must map fields to where they came from")
        digest = d.get("stop_cam2sample_plan_digest")
        if digest is not None and not isinstance(digest, str):
            raise ValueError(f"{where}: stop_cam2sample_plan_digest must be a digest string")
        kw["sources"] = {str(k): str(v) for k, v in sources.items()}
        bulbs, nominal = kw.get("bulbs_sample_mm"), kw.get("nominal_bulbs")
        if nominal and (bulbs is None or max(nominal) >= len(bulbs)):
            raise ValueError(
                f"{where}: nominal_bulbs {list(nominal)} names bulbs that bulbs_sample_mm "
                f"({0 if bulbs is None else len(bulbs)} bulbs) does not hold"
            )
        stds = kw.get("bulb_std_mm")
        if stds is not None and (bulbs is None or len(stds) != len(bulbs)):
            raise ValueError(
                f"{where}: bulb_std_mm has {len(stds)} bulbs, bulbs_sample_mm "
                f"{0 if bulbs is None else len(bulbs)}"
            )
        if "stop_cam2sample" in kw:
            kw["stop_plan_digest"] = digest
        _check_stray_pair(kw, where)
        stray = set(kw.get("stop_pose_cov") or ()) - set(kw.get("stop_cam2sample") or ())
        if stray:
            raise ValueError(
                f"{where}: stop_pose_cov has stops {sorted(stray)} that stop_cam2sample lacks"
            )
        return cls(**kw)


def _check_stray_fraction(v, where: str) -> np.ndarray:
    """A stray-light fraction per channel: finite, and far below a white diffuser's."""
    a = np.asarray(v, float)
    if a.ndim != 1 or not len(a) or not np.all(np.isfinite(a)) or np.any(np.abs(a) >= 0.1):
        raise ValueError(
            f"{where} must be one fraction per channel, each of magnitude below 0.1 (stray "
            f"light is a small share of a white diffuser's radiance), got {v!r}"
        )
    return a


def _check_stray_std(v, where: str) -> np.ndarray:
    """The stray-light fraction's standard uncertainty per channel: finite, >= 0."""
    a = _check_stray_fraction(v, where)
    if np.any(a < 0):
        raise ValueError(f"{where} must be standard uncertainties (>= 0), got {v!r}")
    return a


def _check_stray_pair(kw: dict, where: str) -> None:
    """The stray light's fraction and its uncertainty together, one of each per channel."""
    f, u = kw.get("stray_fraction"), kw.get("stray_std")
    if (f is None) != (u is None) or (f is not None and len(f) != len(u)):
        raise ValueError(
            f"{where}: stray_fraction and stray_std go together, one of each per channel"
        )


def read_stray(path) -> tuple[np.ndarray, np.ndarray]:
    """``stray_fraction`` and ``stray_std`` (each (C,)) of a light-trap session's
    ``stray.json``.
    """
    d = read_json(path, "stray-light file of the light-trap calibration")
    kw = {}
    for key, check in (("stray_fraction", _check_stray_fraction), ("stray_std", _check_stray_std)):
        try:
            kw[key] = check(d.get(key), f"{path}: {key}")
        except (TypeError, ValueError) as exc:
            msg = str(exc) if str(path) in str(exc) else f"{path}: {key}: {exc}"
            raise ValueError(msg) from None
    _check_stray_pair(kw, str(path))
    return kw["stray_fraction"], kw["stray_std"]


def _check_image_size(v, where: str) -> tuple:
    """An image size ``[w, h]``: two positive whole numbers of pixels."""
    a = np.asarray(v, float)
    if a.shape != (2,) or not np.all(np.isfinite(a)) or np.any(a < 1) or np.any(a != np.round(a)):
        raise ValueError(f"{where} must be [width, height] in whole pixels, got {v!r}")
    return (int(a[0]), int(a[1]))


def write_calibration(path, cal: CellCalibration) -> Path:
    """Write the combined calibration JSON (atomically)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    return write_json(path, cal.to_dict(), indent=1)


def read_calibration(path) -> CellCalibration:
    """A combined calibration JSON, checked (``CellCalibration.from_dict``)."""
    return CellCalibration.from_dict(read_json(path, "calibration JSON"), str(path))


#: The camera's name in a ROS ``camera_info`` file this package writes.
ROS_CAMERA_NAME = "robogonio"


def _ros_matrix(a) -> dict:
    a = np.atleast_2d(np.asarray(a, float))
    return {"rows": a.shape[0], "cols": a.shape[1], "data": [float(v) for v in a.ravel()]}


def ros_camera_info(intr: CameraIntrinsics) -> dict:
    """The intrinsics as a ROS ``camera_info`` mapping (camera_calibration_parsers' YAML):
    ``plumb_bob`` for five distortion coefficients (``rational_polynomial`` for eight), no
    rectification, the projection ``[K | 0]`` of a single unrectified camera.
    """
    d = np.asarray(intr.distortion, float).ravel()
    model = {5: "plumb_bob", 8: "rational_polynomial"}.get(len(d))
    if model is None:
        raise ValueError(
            f"a ROS camera_info file takes 5 or 8 distortion coefficients, not {len(d)}"
        )
    K = np.asarray(intr.K, float)
    return {
        "image_width": int(intr.image_size[0]),
        "image_height": int(intr.image_size[1]),
        "camera_name": ROS_CAMERA_NAME,
        "camera_matrix": _ros_matrix(K),
        "distortion_model": model,
        "distortion_coefficients": _ros_matrix(d.reshape(1, -1)),
        "rectification_matrix": _ros_matrix(np.eye(3)),
        "projection_matrix": _ros_matrix(np.column_stack([K, np.zeros(3)])),
    }


def write_intrinsics(path, intr: CameraIntrinsics) -> Path:
    """Intrinsics as JSON (``.json``), a ROS ``camera_info`` file (``.yaml``,
    ``ros_camera_info``) or OpenCV's FileStorage YAML (``.yml``).
    """
    path = Path(path)
    if path.suffix == ".yaml":
        import yaml

        with atomic_write(path, "w") as f:
            yaml.safe_dump(ros_camera_info(intr), f, sort_keys=False, default_flow_style=None)
        return path
    if path.suffix == ".yml":
        import cv2

        fs = cv2.FileStorage(path.name, cv2.FILE_STORAGE_WRITE | cv2.FILE_STORAGE_MEMORY)
        fs.write("image_width", int(intr.image_size[0]))
        fs.write("image_height", int(intr.image_size[1]))
        fs.write("camera_matrix", intr.K)
        fs.write("distortion_coefficients", intr.distortion.reshape(1, -1))
        fs.write("avg_reprojection_error", float(intr.rms_px))
        with atomic_write(path, "w") as f:
            f.write(fs.releaseAndGetString())
        return path
    return write_json(path, intr.to_dict(), indent=2)


def _read_ros_camera_info(path: Path, text: str) -> CameraIntrinsics:
    """Intrinsics of a ROS ``camera_info`` YAML file."""
    import yaml

    try:
        d = yaml.safe_load(text)
        K = np.array(d["camera_matrix"]["data"], float).reshape(3, 3)
        dist = np.array(d["distortion_coefficients"]["data"], float).ravel()
        size = (int(d["image_width"]), int(d["image_height"]))
    except (yaml.YAMLError, KeyError, TypeError, ValueError) as exc:
        raise ValueError(
            f"{path}: not a ROS camera_info file (camera_matrix, distortion_coefficients, "
            f"image_width, image_height): {exc}"
        ) from exc
    return CameraIntrinsics(K=K, distortion=dist, image_size=size)


def _read_opencv_yaml(path: Path) -> CameraIntrinsics:
    """Intrinsics of OpenCV's FileStorage YAML."""
    import cv2

    fs = cv2.FileStorage(str(path), cv2.FILE_STORAGE_READ)
    if not fs.isOpened():
        raise ValueError(f"cannot read {path}")
    K = fs.getNode("camera_matrix").mat()
    dist = fs.getNode("distortion_coefficients").mat()
    size = (int(fs.getNode("image_width").real()), int(fs.getNode("image_height").real()))
    rms = fs.getNode("avg_reprojection_error").real()
    fs.release()
    if K is None or dist is None:
        raise ValueError(f"{path}: no camera_matrix or distortion_coefficients")
    return CameraIntrinsics(K=K, distortion=dist.ravel(), image_size=size, rms_px=rms)


def read_intrinsics(path) -> CameraIntrinsics:
    """Intrinsics from JSON, a ROS ``camera_info`` YAML or OpenCV's FileStorage YAML (either
    suffix, told apart by OpenCV's ``!!opencv-matrix`` tags), checked (positive focal lengths,
    a distortion vector OpenCV takes).
    """
    path = Path(path)
    if path.suffix in (".yaml", ".yml"):
        if not path.is_file():
            raise ValueError(f"{path}: no such file (intrinsics)")
        text = path.read_text(errors="replace")
        if "!!opencv-matrix" in text:
            intr = _read_opencv_yaml(path)
        else:
            intr = _read_ros_camera_info(path, text)
    else:
        d = read_json(path, "intrinsics JSON")
        try:
            intr = CameraIntrinsics.from_dict(d)
        except ValueError as exc:
            raise ValueError(f"{path}: {exc}") from exc
    check_camera_matrix(intr.K, f"{path}: camera_matrix")
    check_distortion(intr.distortion, f"{path}: distortion_coefficients")
    return intr


def read_cam2flange(path) -> np.ndarray:
    """``cam2flange`` (4, 4), mm, of a hand-eye or photometric calibration file."""
    d = read_json(path, "hand-eye or photometric calibration")
    if "cam2flange" not in d:
        raise ValueError(f"{path}: no cam2flange")
    return check_cam2flange(d["cam2flange"], f"{path}: cam2flange")


@dataclass(frozen=True)
class StopPoses:
    """The good camera poses of an artifact calibration (``poses.json``).

    Attributes
    ----------
    cam2sample : dict of int to ndarray (4, 4)
        Camera pose per stop of the plan.
    plan_digest : str or None
        The plan the stops belong to.
    K : ndarray (3, 3) or None
        The camera matrix when the artifact views refined it.
    median_std_deg : float
        Median orientation uncertainty of the poses.
    cov : dict of int to ndarray (6, 6)
        The poses' covariances in the sample frame (``robogonio.frames.POSE_COV_ORDER``),
        for the stops whose fit gave one (files written before they were kept have none).
    """

    cam2sample: dict
    plan_digest: str | None
    K: np.ndarray | None
    median_std_deg: float
    cov: dict = field(default_factory=dict)


def read_stop_poses(path) -> StopPoses:
    """The good camera poses of an artifact calibration's ``poses.json``, by stop."""
    path = Path(path)
    d = read_json(path, "poses file of the sphere artifact calibration")
    if d.get("method") != "sphere-artifact":
        raise ValueError(f"{path} is not a poses file of the sphere artifact calibration")
    try:
        poses = {
            int(p["stop"]): check_transform(p["cam2sample"], f"{path}: pose of stop {p['stop']}")
            for p in d["poses"]
            if p.get("ok")
        }
        covs = {
            int(p["stop"]): check_pose_cov(p["cov_sample"], f"{path}: stop {p['stop']} cov")
            for p in d["poses"]
            if p.get("ok") and p.get("cov_sample") is not None
        }
    except (KeyError, TypeError) as exc:
        raise ValueError(f"{path}: a pose without stop or cam2sample ({exc})") from exc
    K = None
    if d.get("K") is not None and d.get("refined_intrinsics"):
        K = check_camera_matrix(d["K"], f"{path}: K")
    digest = d.get("plan_digest")
    info = path.parent.parent / "session.json"  # files written before the digest was kept
    if digest is None and info.exists():
        digest = read_json(info, "session description").get("plan_digest")
    return StopPoses(poses, digest, K, float(d.get("median_std_deg") or 0.0), covs)


def read_pose_pairs(path) -> tuple[np.ndarray, np.ndarray]:
    """``flange2base`` and ``target2cam`` (n, 4, 4), mm, of a pose file
    ``{"flange2base": [4x4, ...], "target2cam": [4x4, ...]}`` (a hand-eye data set).
    """
    d = read_json(path, 'pose file {"flange2base": [4x4, ...], "target2cam": [4x4, ...]}')
    try:
        F, T = np.array(d["flange2base"], float), np.array(d["target2cam"], float)
    except (KeyError, TypeError, ValueError) as exc:
        raise ValueError(
            f"{path}: need {{'flange2base': [4x4, ...], 'target2cam': [4x4, ...]}} in mm ({exc})"
        ) from exc
    if F.shape != T.shape or F.ndim != 3:
        raise ValueError(f"{path}: flange2base {F.shape} and target2cam {T.shape} do not pair")
    return check_transform(F, f"{path}: flange2base"), check_transform(T, f"{path}: target2cam")


def read_nominal_bulbs(path) -> tuple:
    """The bulbs a mirror calibration's ``bulbs.json`` kept at their nominal positions."""
    d = read_json(path, "bulbs file of the mirror calibration")
    return _check_bulb_indices(d.get("nominal_bulbs", []), f"{path}: nominal_bulbs")


def read_bulb_stds(path) -> np.ndarray | None:
    """Per bulb of a mirror calibration's ``bulbs.json`` the standard uncertainty of its
    position per axis across its direction from the sample centre, mm (its fit's
    ``tangential_std_mm`` over sqrt 2); None for a file without them.
    """
    d = read_json(path, "bulbs file of the mirror calibration")
    fits = d.get("bulbs") or []
    n = len(d.get("bulbs_sample_mm", []))
    if len(fits) != n or any("tangential_std_mm" not in b for b in fits):
        return None
    return _check_bulb_stds([b["tangential_std_mm"] / np.sqrt(2) for b in fits],
                            f"{path}: tangential_std_mm")  # fmt: skip


def read_bulbs(path) -> np.ndarray:
    """``bulbs_sample_mm`` (n, 3) of a mirror calibration's ``bulbs.json``."""
    d = read_json(path, "bulbs file of the mirror calibration")
    try:
        return _check_bulbs(d.get("bulbs_sample_mm", []), f"{path}: bulbs_sample_mm")
    except (TypeError, ValueError) as exc:
        msg = str(exc) if str(path) in str(exc) else f"{path}: bulbs_sample_mm: {exc}"
        raise ValueError(msg) from None
