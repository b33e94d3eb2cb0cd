"""Typed, validated rig configuration.

A rig is described by one TOML file (``rig.toml``) with one table per section
below. Every key has a default taken from the instrument, a unit in its name
where a number could be misread, and an allowed range; a bad value raises a
``ConfigError`` that names the key, what it got and what is allowed.

``robogonio init PATH`` writes the defaults as a commented file, generated from
the same field descriptions that validate it, so the two cannot drift apart.
Degrees appear only here, at the boundary (``_deg`` keys); the code works in
radians through the properties of each section.
"""

from __future__ import annotations

import dataclasses
import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, ClassVar

import numpy as np

from robogonio.errors import ParameterError, naming
from robogonio.targets import ARUCO_DICTIONARY

__all__ = [
    "CameraConfig",
    "CaptureConfig",
    "ConfigError",
    "HardwareConfig",
    "HemisphereConfig",
    "LightsConfig",
    "RigConfig",
    "RobotConfig",
    "SafetyConfig",
    "ScheduleConfig",
    "default_config",
    "load_config",
    "render_toml",
    "write_default_config",
]


class ConfigError(ParameterError):
    """A configuration value is missing, of the wrong type or out of range."""


def _f(default, doc: str, lo=None, hi=None, *, shape=None, choices=None, lo_open=False):
    """A config field with its description and allowed range (inclusive unless lo_open)."""
    meta = {"doc": doc, "lo": lo, "hi": hi, "shape": shape, "choices": choices, "lo_open": lo_open}
    if isinstance(default, list | tuple):
        value = tuple(tuple(v) if isinstance(v, list | tuple) else v for v in default)
        return field(default=value, metadata=meta)
    return field(default=default, metadata=meta)


def _range_text(m) -> str:
    if m["choices"]:
        return "one of " + ", ".join(repr(c) for c in m["choices"])
    lo, hi = m["lo"], m["hi"]
    if lo is not None and hi is not None:
        return f"{'(' if m['lo_open'] else '['}{lo}, {hi}]"
    if lo is not None:
        return f"{'>' if m['lo_open'] else '>='} {lo}"
    if hi is not None:
        return f"<= {hi}"
    return "any"


class _Section:
    """Shared validation of one config section (a frozen dataclass)."""

    _name: ClassVar[str] = ""
    _doc: ClassVar[str] = ""

    def __post_init__(self):
        for f in dataclasses.fields(self):
            object.__setattr__(self, f.name, self._check_field(f, getattr(self, f.name)))
        self._check()

    def _key(self, name: str) -> str:
        return f"{self._name}.{name}"

    def _fail(self, name: str, got, allowed: str):
        raise ConfigError(f"{self._key(name)}: got {got!r}, allowed {allowed}")

    def _check_field(self, f, value):
        m = f.metadata
        default = f.default
        if m["choices"]:
            if value not in m["choices"]:
                self._fail(f.name, value, _range_text(m))
            return value
        if isinstance(default, bool):
            if not isinstance(value, bool):
                self._fail(f.name, value, "true or false")
            return value
        if isinstance(default, int | float):
            return self._check_number(f.name, value, m, integer=isinstance(default, int))
        if isinstance(default, str):
            if not isinstance(value, str):
                self._fail(f.name, value, "a string")
            return value
        if isinstance(default, tuple):
            arr = np.asarray(value, dtype=object)
            if m["shape"] is not None and arr.shape != tuple(m["shape"]):
                self._fail(f.name, value, f"an array of shape {tuple(m['shape'])}")
            flat = [self._check_number(f.name, v, m, integer=False) for v in arr.ravel()]
            out = np.asarray(flat, dtype=float).reshape(arr.shape)
            return tuple(tuple(r) for r in out.tolist()) if out.ndim == 2 else tuple(out.tolist())
        return value

    def _check_number(self, name, value, m, integer: bool):
        if isinstance(value, bool) or not isinstance(value, int | float):
            self._fail(name, value, "an integer" if integer else "a number")
        if integer and not float(value).is_integer():
            self._fail(name, value, "an integer")
        if not math.isfinite(value):
            self._fail(name, value, "a finite number")
        lo, hi = m["lo"], m["hi"]
        if lo is not None and (value < lo or (m["lo_open"] and value <= lo)):
            self._fail(name, value, _range_text(m))
        if hi is not None and value > hi:
            self._fail(name, value, _range_text(m))
        return int(value) if integer else float(value)

    def _check(self):
        """Cross-field checks of a section; overridden where needed."""


def _divides(span: float, step: float) -> bool:
    n = span / step
    return abs(n - round(n)) < 1e-9


@dataclass(frozen=True)
class HemisphereConfig(_Section):
    """The ``[hemisphere]`` section: the camera stops around the sample."""

    _name: ClassVar[str] = "hemisphere"
    _doc: ClassVar[str] = (
        "Camera stops on a hemisphere around the sample (paper sec. 4.1). The centre is the\n"
        "sample surface centre in the robot base frame; chosen by `robogonio plan\n"
        "--optimise-centre` for the best worst-case joint and wrist margins."
    )
    centre_mm: tuple = _f(
        [400.0, 0.0, 322.0], "hemisphere centre in the base frame, mm", -3000.0, 3000.0, shape=(3,)
    )
    radius_mm: float = _f(350.0, "camera distance from the centre, mm", 0.0, 1500.0, lo_open=True)
    elevation_step_deg: float = _f(
        7.5, "elevation step between rings, deg", 0.0, 90.0, lo_open=True
    )
    azimuth_step_deg: float = _f(7.5, "azimuth step within a ring, deg", 0.0, 180.0, lo_open=True)
    first_elevation_deg: float = _f(
        7.5, "elevation of the lowest ring, deg", 0.0, 90.0, lo_open=True
    )
    azimuth_min_deg: float = _f(-90.0, "first azimuth; 0 is the base +x axis, deg", -360.0, 360.0)
    azimuth_max_deg: float = _f(
        90.0, "last azimuth (the half beyond the centre by default), deg", -360.0, 360.0
    )
    zenith: bool = _f(True, "add one stop at the zenith")

    def _check(self):
        span = self.azimuth_max_deg - self.azimuth_min_deg
        if not 0 < span <= 360:
            self._fail(
                "azimuth_max_deg",
                self.azimuth_max_deg,
                f"(azimuth_min_deg, azimuth_min_deg + 360] = ({self.azimuth_min_deg}, "
                f"{self.azimuth_min_deg + 360}]",
            )
        if not _divides(span, self.azimuth_step_deg):
            self._fail(
                "azimuth_step_deg",
                self.azimuth_step_deg,
                f"a step that divides the azimuth range of {span} deg",
            )
        el_span = 90.0 - self.first_elevation_deg
        if el_span > 0 and not _divides(el_span, self.elevation_step_deg):
            self._fail(
                "elevation_step_deg",
                self.elevation_step_deg,
                f"a step that divides the elevation range {self.first_elevation_deg}..90 deg",
            )

    @property
    def centre(self) -> np.ndarray:
        """Hemisphere centre in the base frame, shape (3,), mm."""
        return np.array(self.centre_mm)

    @property
    def sample2base(self) -> np.ndarray:
        """The sample frame in the base frame (4, 4): origin at the centre, axes parallel to
        the base's.
        """
        T = np.eye(4)
        T[:3, 3] = self.centre
        return T

    def with_step(self, step_deg: float) -> HemisphereConfig:
        """The same hemisphere on a grid of ``step_deg`` in elevation and azimuth.

        The lowest ring becomes the smallest multiple of the step at or above the
        configured one, so a finer grid never adds stops closer to the sample
        plane than the rig was set up for.
        """
        if not 0 < step_deg <= 90:
            raise ConfigError(f"the grid step must be in (0, 90] deg, got {step_deg!r}", "step_deg")
        first = step_deg * math.ceil(self.first_elevation_deg / step_deg - 1e-9)
        if first >= 90.0 - 1e-9 and not self.zenith:
            raise ConfigError(
                f"a grid step of {step_deg!r} deg leaves no ring between "
                f"{self.first_elevation_deg} and 90 deg",
                "step_deg",
            )
        return dataclasses.replace(
            self,
            elevation_step_deg=step_deg,
            azimuth_step_deg=step_deg,
            first_elevation_deg=min(first, 90.0),
        )


@dataclass(frozen=True)
class LightsConfig(_Section):
    """The ``[lights]`` section: the arch of bulbs."""

    _name: ClassVar[str] = "lights"
    _doc: ClassVar[str] = (
        "Point lights on a fixed quarter arc in the vertical plane through the hemisphere\n"
        "centre parallel to the base y axis (sample-frame azimuth 90 deg)."
    )
    count: int = _f(13, "number of bulbs", 1, 64)
    radius_mm: float = _f(
        1000.0, "arc radius about the hemisphere centre, mm", 0.0, 5000.0, lo_open=True
    )
    spacing_deg: float = _f(7.5, "angle between neighbouring bulbs, deg", 0.0, 90.0, lo_open=True)
    first_elevation_deg: float = _f(
        0.0, "elevation of bulb 0 above the sample plane, deg", 0.0, 90.0
    )
    azimuth_deg: float = _f(
        90.0, "azimuth of the arc's plane in the sample frame, deg", -180.0, 180.0
    )
    position_sigma_mm: float = _f(
        1.5,
        "placement tolerance of a bulb on the arc, 1 sigma per axis, mm (the mirror "
        "calibration's prior)",
        0.0,
        100.0,
        lo_open=True,
    )

    @property
    def top_bulb(self) -> int:
        """The arch's highest bulb (the zenith bulb when the arc reaches 90 deg): the last."""
        return self.count - 1

    def _check(self):
        last = self.first_elevation_deg + (self.count - 1) * self.spacing_deg
        if last > 90.0 + 1e-9:
            self._fail(
                "count",
                self.count,
                f"at most {int(1 + (90 - self.first_elevation_deg) // self.spacing_deg)} "
                f"bulbs so that the arc ends at or below the zenith (last at {last} deg)",
            )


@dataclass(frozen=True)
class CameraConfig(_Section):
    """The ``[camera]`` section: the nominal camera and its mounting."""

    _name: ClassVar[str] = "camera"
    _doc: ClassVar[str] = (
        "Nominal camera: a Grasshopper3 9.1 MP behind a fixed lens, and its mounting on the\n"
        "flange. Calibration replaces the nominal intrinsics and camera-to-flange transform."
    )
    width_px: int = _f(3376, "image width, px", 1, 100000)
    height_px: int = _f(2704, "image height, px", 1, 100000)
    pixel_size_um: float = _f(3.69, "pixel pitch, um", 0.0, 100.0, lo_open=True)
    focal_length_mm: float = _f(25.0, "lens focal length, mm", 0.0, 1000.0, lo_open=True)
    distortion: tuple = _f(
        [0.0, 0.0, 0.0, 0.0, 0.0], "OpenCV k1, k2, p1, p2, k3", -10.0, 10.0, shape=(5,)
    )
    cam2flange_mm: tuple = _f(
        [0.0, 0.0, 120.0], "optical centre in the flange frame, mm", -1000.0, 1000.0, shape=(3,)
    )
    cam2flange_rotation_deg: tuple = _f(
        [0.0, 0.0, 0.0],
        "camera axes in the flange frame, extrinsic xyz Euler angles, deg",
        -360.0,
        360.0,
        shape=(3,),
    )
    housing_radius_mm: float = _f(
        40.0, "radius of the camera body and lens, mm", 0.0, 500.0, lo_open=True
    )
    lens_front_mm: float = _f(40.0, "lens front ahead of the optical centre, mm", 0.0, 500.0)

    @property
    def fx_px(self) -> float:
        """Nominal focal length in pixels."""
        return self.focal_length_mm / (self.pixel_size_um * 1e-3)

    @property
    def K(self) -> np.ndarray:
        """Nominal 3x3 intrinsic matrix (principal point at the image centre), px."""
        f = self.fx_px
        return np.array(
            [[f, 0, (self.width_px - 1) / 2], [0, f, (self.height_px - 1) / 2], [0, 0, 1.0]]
        )

    def K_for(self, image_shape) -> np.ndarray:
        """The nominal intrinsic matrix (3, 3) for images of ``image_shape`` (h, w, ...) px:
        ``K`` scaled from the full sensor (binned or downscaled images).
        """
        h, w = image_shape[:2]
        return self.K * np.array([[w / self.width_px], [h / self.height_px], [1.0]])

    @property
    def cam2flange(self) -> np.ndarray:
        """Nominal camera-to-flange transform, shape (4, 4), mm."""
        from scipy.spatial.transform import Rotation

        from robogonio.frames import transform_from_rotation

        R = Rotation.from_euler("xyz", self.cam2flange_rotation_deg, degrees=True)
        return transform_from_rotation(R, self.cam2flange_mm)


@dataclass(frozen=True)
class RobotConfig(_Section):
    """The ``[robot]`` section: kinematics, limits, speeds."""

    _name: ClassVar[str] = "robot"
    _doc: ClassVar[str] = (
        "The arm: its model (robogonio.arms: IRB 1600-10/1.45, ur3e, ur5e, ur10e,\n"
        "ur16e), joint limits and axis speeds; a key left out takes the model's value from\n"
        "the maker's data. The OPW keys (a1_mm .. offsets_deg) are the IRB 1600's kinematics\n"
        "(a UR arm's are the maker's DH parameters). J2's upper limit is +150 deg (data\n"
        "sheet) or +120 deg (URDF); set what your controller is configured with."
    )
    model: str = _f("IRB 1600-10/1.45", "robot model (robogonio.arms.ARM_MODELS)")
    a1_mm: float = _f(150.0, "OPW a1, mm", -5000.0, 5000.0)
    a2_mm: float = _f(0.0, "OPW a2, mm", -5000.0, 5000.0)
    b_mm: float = _f(0.0, "OPW b, mm", -5000.0, 5000.0)
    c1_mm: float = _f(486.5, "OPW c1, mm", 0.0, 5000.0)
    c2_mm: float = _f(700.0, "OPW c2, mm", 0.0, 5000.0, lo_open=True)
    c3_mm: float = _f(600.0, "OPW c3, mm", 0.0, 5000.0, lo_open=True)
    c4_mm: float = _f(65.0, "OPW c4, mm", 0.0, 5000.0)
    offsets_deg: tuple = _f(
        [0.0, 0.0, -90.0, 0.0, 0.0, 0.0], "OPW joint offsets, deg", -360.0, 360.0, shape=(6,)
    )
    joint_limits_deg: tuple = _f(
        [
            [-180.0, 180.0],
            [-90.0, 150.0],
            [-245.0, 65.0],
            [-200.0, 200.0],
            [-115.0, 115.0],
            [-400.0, 400.0],
        ],
        "lower and upper limit of J1..J6, deg",
        -720.0,
        720.0,
        shape=(6, 2),
    )
    axis_speed_deg_s: tuple = _f(
        [180.0, 180.0, 185.0, 385.0, 400.0, 460.0],
        "maximum speed of J1..J6, deg/s",
        0.0,
        2000.0,
        shape=(6,),
        lo_open=True,
    )
    axis_accel_deg_s2: tuple = _f(
        [300.0, 300.0, 300.0, 800.0, 800.0, 1000.0],
        "acceleration of J1..J6 used by the time model, deg/s^2",
        0.0,
        20000.0,
        shape=(6,),
        lo_open=True,
    )
    speed_fraction: float = _f(
        0.5, "fraction of the axis speeds used while scanning", 0.0, 1.0, lo_open=True
    )
    settle_s: float = _f(0.5, "wait after each move before a capture, s", 0.0, 60.0)
    roll_step_deg: float = _f(
        30.0, "step of the camera roll search about its optical axis, deg", 0.0, 360.0, lo_open=True
    )
    flange_radius_mm: float = _f(
        45.0, "radius of the flange and wrist checked by safety, mm", 0.0, 500.0, lo_open=True
    )
    link_radius_mm: float = _f(
        80.0, "radius of the lower and upper arm checked by safety, mm", 0.0, 500.0, lo_open=True
    )

    def _check(self):
        for j, (lo, hi) in enumerate(self.joint_limits_deg):
            if lo >= hi:
                self._fail(
                    "joint_limits_deg",
                    self.joint_limits_deg,
                    f"lower < upper for every joint (J{j + 1} has {lo} >= {hi})",
                )
        if not _divides(360.0, self.roll_step_deg):
            self._fail("roll_step_deg", self.roll_step_deg, "a step that divides 360 deg")
        from robogonio.arms import ARM_MODELS, arm_model

        try:
            arm_model(self.model)
        except ValueError:
            self._fail("model", self.model, f"one of {sorted(ARM_MODELS)}")

    @property
    def joint_limits(self) -> np.ndarray:
        """Joint limits, shape (6, 2), radians."""
        return np.radians(np.array(self.joint_limits_deg))

    @property
    def reach_mm(self) -> float:
        """Largest distance from the shoulder to the flange centre, mm: from the OPW keys
        (J2 axis to the flange), or the maker's stated reach.
        """
        from robogonio.arms import arm_model

        arm = arm_model(self.model)
        if arm.reach_mm is not None:
            return float(arm.reach_mm)
        return self.c2_mm + math.hypot(self.c3_mm, self.a2_mm) + self.c4_mm

    @property
    def shoulder_mm(self) -> tuple:
        """The shoulder's place (radial out from J1 toward the work, height), mm."""
        from robogonio.arms import arm_model

        return arm_model(self.model).shoulder_mm(self)


@dataclass(frozen=True)
class CaptureConfig(_Section):
    """The ``[capture]`` section: exposure and read-out."""

    _name: ClassVar[str] = "capture"
    _doc: ClassVar[str] = "Per-capture times used by the time model."
    exposure_s: float = _f(0.05, "typical exposure time, s", 0.0, 60.0, lo_open=True)
    exposures_per_capture: int = _f(1, "bracketed exposures per capture", 1, 16)
    readout_s: float = _f(0.12, "frame readout and transfer, s", 0.0, 60.0)
    light_switch_s: float = _f(0.3, "switching a bulb and letting it stabilise, s", 0.0, 60.0)
    switch_during_readout: bool = _f(
        True,
        "switch the next bulb while a frame reads out (a triggered global-shutter camera: the "
        "exposure has ended)",
    )


@dataclass(frozen=True)
class ScheduleConfig(_Section):
    """The ``[schedule]`` section: which (stop, light) pairs, in what order."""

    _name: ClassVar[str] = "schedule"
    _doc: ClassVar[str] = (
        "Which (stop, light) pairs are captured and in what order. 'per-light' is the\n"
        "paper's order (one light at a time, the robot sweeping the path); 'per-stop' takes\n"
        "every light at each stop on a serpentine path."
    )
    order: str = _f("per-stop", "capture order", choices=("per-stop", "per-light"))
    exclusion_deg: float = _f(
        6.5,
        "pairs with view and light directions closer than this are "
        "left out (camera housing shadows the sample), deg",
        0.0,
        90.0,
    )
    min_light_elevation_deg: float = _f(
        0.0,
        "lights at or below this elevation give no "
        "direct light on the sample and are left out, deg",
        -90.0,
        90.0,
    )


@dataclass(frozen=True)
class SafetyConfig(_Section):
    """The ``[safety]`` section: keep-out volumes and the workspace."""

    _name: ClassVar[str] = "safety"
    _doc: ClassVar[str] = (
        "Keep-out volumes checked for the camera body, the flange and the arm at every stop\n"
        "and along every move. The light arch (a tube around the arc) and the sample stand\n"
        "(a cylinder under the sample plane) are derived from the sections above; boxes are\n"
        "given in the base frame, mm."
    )
    arch_clearance_mm: float = _f(
        75.0,
        "radius of the keep-out tube around the light arc (rail, bulbs and a margin), mm",
        0.0,
        2000.0,
    )
    sample_plane_clearance_mm: float = _f(
        0.0,
        "nothing checked may come closer to the sample plane from above than this, mm",
        -1000.0,
        1000.0,
    )
    sample_plane_radius_mm: float = _f(
        400.0,
        "radius about the centre of the keep-out cylinder "
        "under the sample plane (stand and table top), mm",
        0.0,
        5000.0,
    )
    workspace_min_mm: tuple = _f(
        [-1500.0, -1500.0, -300.0], "keep-in box, lower corner, mm", -10000.0, 10000.0, shape=(3,)
    )
    workspace_max_mm: tuple = _f(
        [1600.0, 1600.0, 2200.0], "keep-in box, upper corner, mm", -10000.0, 10000.0, shape=(3,)
    )
    box_names: tuple = field(
        default=("table",),
        metadata={
            "doc": "names of the keep-out boxes",
            "lo": None,
            "hi": None,
            "shape": None,
            "choices": None,
            "lo_open": False,
        },
    )
    box_min_mm: tuple = _f(
        [[300.0, -800.0, -1000.0]], "lower corners of the keep-out boxes, mm", -10000.0, 10000.0
    )
    box_max_mm: tuple = _f(
        [[1400.0, 800.0, 0.0]], "upper corners of the keep-out boxes, mm", -10000.0, 10000.0
    )
    path_step_deg: float = _f(
        1.0, "largest joint step between checked points of a move, deg", 0.0, 45.0, lo_open=True
    )

    def _check_field(self, f, value):
        if f.name == "box_names":
            if not isinstance(value, list | tuple) or not all(isinstance(v, str) for v in value):
                self._fail(f.name, value, "a list of strings")
            return tuple(value)
        if f.name in ("box_min_mm", "box_max_mm"):
            arr = np.asarray(value, dtype=object)
            if arr.size and (arr.ndim != 2 or arr.shape[1] != 3):
                self._fail(f.name, value, "a list of [x, y, z] corners")
            flat = [self._check_number(f.name, v, f.metadata, integer=False) for v in arr.ravel()]
            return tuple(tuple(r) for r in np.asarray(flat, float).reshape(-1, 3).tolist())
        return super()._check_field(f, value)

    def _check(self):
        if not (len(self.box_names) == len(self.box_min_mm) == len(self.box_max_mm)):
            self._fail(
                "box_names", self.box_names, "as many names as box_min_mm and box_max_mm corners"
            )
        for name, lo, hi in zip(self.box_names, self.box_min_mm, self.box_max_mm, strict=True):
            if not all(a < b for a, b in zip(lo, hi, strict=True)):
                self._fail("box_max_mm", hi, f"above box_min_mm {lo} on every axis (box {name!r})")
        if not all(
            a < b for a, b in zip(self.workspace_min_mm, self.workspace_max_mm, strict=True)
        ):
            self._fail(
                "workspace_max_mm",
                self.workspace_max_mm,
                f"above workspace_min_mm {self.workspace_min_mm} on every axis",
            )


@dataclass(frozen=True)
class HardwareConfig(_Section):
    """The ``[hardware]`` section: how the real cell's devices are reached."""

    _name: ClassVar[str] = "hardware"
    _doc: ClassVar[str] = (
        "The real cell's devices (docs/hardware.md). Credentials never go here: the robot's\n"
        "come from ROBOGONIO_RWS_USER / ROBOGONIO_RWS_PASSWORD or ROBOGONIO_RWS_CREDENTIALS."
    )
    robot: str = _f(
        "abb-rws",
        "the robot's driver (robogonio.rig.connect.ROBOT_DRIVERS): "
        "abb-rws (ABB, Robot Web Services) or ur-rtde (Universal Robots, RTDE)",
    )
    robot_url: str = _f("http://192.168.125.1:80", "controller's Robot Web Services address")
    robot_timeout_s: float = _f(120.0, "longest wait for a move, s", 1.0, 3600.0)
    joint_tol_deg: float = _f(
        0.01, "largest reported-joint deviation after a move, deg", 0.0, 1.0, lo_open=True
    )
    pose_tol_mm: float = _f(
        0.5, "largest reported-flange deviation after a move, mm", 0.0, 10.0, lo_open=True
    )
    max_tcp_mm_s: float = _f(250.0, "TCP speed cap of the motion programs, mm/s", 1.0, 2000.0)
    in_position_signal: str = _f("doInPosition", "offline mode: controller output at a stop")
    capture_done_signal: str = _f("diCaptureDone", "offline mode: input set after capturing")
    ur_host: str = _f("192.168.1.10", "a Universal Robots controller's address (RTDE)")
    ur_in_position_do: int = _f(0, "a UR's standard digital output set at a stop", 0, 7)
    ur_capture_done_di: int = _f(0, "a UR's standard digital input set after capturing", 0, 7)
    ur_payload_kg: float = _f(1.2, "a UR's payload: the camera and its mount, kg", 0.0, 50.0)
    ur_payload_cog_mm: tuple = _f(
        (0.0, 0.0, 60.0),
        "a UR's payload's centre of gravity in the flange frame, mm",
        -1000.0,
        1000.0,
        shape=(3,),
    )
    lights_port: str = _f("/dev/ttyACM0", "relay board's serial port or pyserial URL")
    lights_channels: tuple = _f(
        (), "relay channel of bulb 0, 1, ...; empty: bulb i on relay i", 0, 31
    )
    camera_cti: str = _f("", "GenTL producer (.cti) of the camera; empty: not set")
    camera_serial: str = _f("", "serial number of the camera; empty: the first found")
    camera_bits: int = _f(14, "significant bits of the camera's samples", 8, 16)
    camera_black_level_dn: float = _f(64.0, "camera black level, DN", 0.0, 65535.0)
    camera_gain_dn_per_e: float = _f(
        1.56, "camera conversion gain at the bits used, DN per electron (data sheet)", 0.0, 100.0
    )
    camera_read_noise_dn: float = _f(4.7, "camera read noise, DN rms (data sheet)", 0.0, 1000.0)
    camera_filter_wheel_nm: tuple = _f(
        (),
        "a monochrome camera behind a filter wheel: each filter's centre wavelength, nm, in "
        "the wheel's order (a frame holds one plane per filter); empty: a colour camera (R, G, B)",
        200.0,
        2500.0,
    )

    @property
    def channels(self):
        """What each plane of the camera's frames measures (``robogonio.channels``)."""
        from robogonio.channels import RGB, filter_wheel

        nm = self.camera_filter_wheel_nm
        return filter_wheel(nm) if nm else RGB

    def _check(self):
        if self.camera_black_level_dn >= 2**self.camera_bits - 1:
            self._fail(
                "camera_black_level_dn",
                self.camera_black_level_dn,
                f"below the {self.camera_bits}-bit range ({2**self.camera_bits - 1} DN)",
            )
        ch = self.lights_channels
        if any(not float(c).is_integer() for c in ch) or len(set(ch)) != len(ch):
            self._fail("lights_channels", list(ch), "distinct integer relay channels")
        nm = self.camera_filter_wheel_nm
        if len(nm) == 1 or len(set(nm)) != len(nm):
            self._fail("camera_filter_wheel_nm", list(nm), "two or more distinct wavelengths")


@dataclass(frozen=True)
class BoardConfig(_Section):
    """The ``[calibration.board]`` section: the calibration target the checkerboard steps see."""

    _name: ClassVar[str] = "calibration.board"
    _doc: ClassVar[str] = (
        "The board of the checkerboard session and of calibrate intrinsics / handeye when no\n"
        "--board is given. checkerboard: cols x rows inner corners (as OpenCV counts them);\n"
        "charuco: cols x rows squares with ArUco markers of marker_mm from dictionary.\n"
        "Not part of the rig's digest: sessions taken before this section existed resume."
    )
    kind: str = _f("checkerboard", "board kind", choices=("checkerboard", "charuco"))
    cols: int = _f(13, "inner corners (checkerboard) or squares (charuco) along x", 3, 200)
    rows: int = _f(10, "inner corners (checkerboard) or squares (charuco) along y", 3, 200)
    square_mm: float = _f(11.0, "square size, mm", 0.0, 1000.0, lo_open=True)
    marker_mm: float = _f(8.0, "charuco: marker size, mm", 0.0, 1000.0, lo_open=True)
    dictionary: str = _f(ARUCO_DICTIONARY, "charuco: the ArUco dictionary")

    def _check(self):
        if self.kind == "charuco" and self.marker_mm >= self.square_mm:
            self._fail("marker_mm", self.marker_mm, f"below square_mm {self.square_mm}")

    @property
    def board(self):
        """The target: a ``robogonio.targets.Board`` or ``CharucoBoard``."""
        from robogonio.targets import Board, CharucoBoard

        if self.kind == "checkerboard":
            return Board(self.cols, self.rows, self.square_mm)
        try:
            b = (self.cols, self.rows, self.square_mm, self.marker_mm, self.dictionary)
            return CharucoBoard(*b)
        except ValueError as exc:
            raise ConfigError(f"[calibration.board]: {exc}") from exc


@dataclass(frozen=True)
class UncertaintyConfig(_Section):
    """The ``[uncertainty]`` section: the stated levels of the reduction's uncertainty budget."""

    _name: ClassVar[str] = "uncertainty"
    _doc: ClassVar[str] = (
        "Standard uncertainties (k = 1) the reduction's budget assumes for what the images do\n"
        "not measure: the reference panel's calibration certificate, the positions of the\n"
        "camera and the bulbs (calibrated, or the nominal rig's tolerance when a sample is\n"
        "reduced without that calibration), the surfaces' heights, the bulbs' size, stray\n"
        "light (or the light trap's residual reflectance, where a trap measured it), the\n"
        "sensor's non-linearity and black-level drift. Not part of the rig's digest."
    )
    reference_rel_unc: float = _f(
        0.01, "reference panel's calibration at normal incidence, relative", 0.0, 1.0
    )
    reference_grazing: float = _f(
        1.0, "its rise: times 1 + g ((1 - cos_i)^2 + (1 - cos_o)^2)", 0.0, 100.0
    )
    camera_position_mm: float = _f(
        0.2, "camera centre, calibrated with the artifact, per axis, mm", 0.0, 100.0
    )
    camera_angle_deg: float = _f(
        0.1, "camera pointing, calibrated with the artifact, per axis, deg", 0.0, 10.0
    )
    camera_view_deg: float = _f(
        0.02,
        "camera pointing, per view of the artifact, that its fit's residuals do not show (the "
        "outlines' shading), per axis, deg",
        0.0,
        10.0,
    )
    camera_angle_nominal_deg: float = _f(
        0.35, "camera pointing from the nominal rig (mounting and robot), per axis, deg", 0.0, 10.0
    )
    camera_position_nominal_mm: float = _f(
        2.5, "camera centre from the nominal rig (robot and mounting), per axis, mm", 0.0, 100.0
    )
    bulb_position_mm: float = _f(
        0.3, "bulb, calibrated through the mirror, per axis, mm", 0.0, 100.0
    )
    bulb_position_nominal_mm: float = _f(
        1.5, "bulb from the arch's drawing, per axis, mm", 0.0, 100.0
    )
    robot_relative_deg: float = _f(
        0.01, "robot: the flange's rotation error between two poses a roll apart, deg", 0.0, 10.0
    )
    robot_relative_mm: float = _f(
        0.05, "robot: the flange's position error between two poses a roll apart, mm", 0.0, 100.0
    )
    sample_height_mm: float = _f(0.1, "each surface's height against the stand, mm", 0.0, 100.0)
    bulb_radius_mm: float = _f(4.0, "radius of a bulb's emitting sphere, mm", 0.0, 100.0)
    stray_fraction: float = _f(
        3e-4,
        "stray light (bulb flare) over a white diffuser's radiance at normal incidence",
        0.0,
        1.0,
    )
    trap_reflectance: float = _f(
        3e-5,
        "the light trap's residual reflectance, which its stray-light measurement holds too",
        0.0,
        0.01,
    )
    nonlinearity: float = _f(2e-3, "largest departure of the response from linear", 0.0, 1.0)
    black_level_dn: float = _f(
        0.1, "black level's drift between a frame and its dark, DN", 0.0, 1e4
    )


#: The sections by attribute of ``RigConfig``; each class's ``_name`` is its TOML table.
_SECTIONS = {
    "hemisphere": HemisphereConfig,
    "lights": LightsConfig,
    "camera": CameraConfig,
    "robot": RobotConfig,
    "capture": CaptureConfig,
    "schedule": ScheduleConfig,
    "safety": SafetyConfig,
    "hardware": HardwareConfig,
    "board": BoardConfig,
    "uncertainty": UncertaintyConfig,
}
#: Sections the measurement does not depend on (left out of the rig's and plan's digests).
_NOT_MEASURED = ("hardware", "board", "uncertainty")


def _table(data: dict, path: str):
    """The table at a dotted TOML path of a parsed document ({} when absent)."""
    for part in path.split("."):
        data = data.get(part, {}) if isinstance(data, dict) else data
    return data


@dataclass(frozen=True)
class RigConfig:
    """The whole rig: one frozen section per TOML table."""

    hemisphere: HemisphereConfig = field(default_factory=HemisphereConfig)
    lights: LightsConfig = field(default_factory=LightsConfig)
    camera: CameraConfig = field(default_factory=CameraConfig)
    robot: RobotConfig = field(default_factory=RobotConfig)
    capture: CaptureConfig = field(default_factory=CaptureConfig)
    schedule: ScheduleConfig = field(default_factory=ScheduleConfig)
    safety: SafetyConfig = field(default_factory=SafetyConfig)
    hardware: HardwareConfig = field(default_factory=HardwareConfig)
    board: BoardConfig = field(default_factory=BoardConfig)
    uncertainty: UncertaintyConfig = field(default_factory=UncertaintyConfig)

    def __post_init__(self):
        self._check_centre_reach()

    def _check_centre_reach(self):
        """Necessary condition: the flange at the far side of the hemisphere within reach."""
        r = self.robot
        centre = self.hemisphere.centre
        # The shoulder (the IRB 1600's J2 axis: a1 out from J1 toward the centre, c1 above
        # the base).
        radial, height = r.shoulder_mm
        d = math.hypot(math.hypot(centre[0], centre[1]) - radial, centre[2] - height)
        far = d + self.hemisphere.radius_mm + float(np.linalg.norm(self.camera.cam2flange_mm))
        if far > r.reach_mm:
            raise ConfigError(
                f"hemisphere.centre_mm: got {list(self.hemisphere.centre_mm)}, allowed a centre "
                f"whose hemisphere lies within the robot's reach: the flange at the far side "
                f"would be {far:.0f} mm from the shoulder, the arm reaches {r.reach_mm:.0f} mm"
            )

    def measurement_dict(self) -> dict[str, dict[str, Any]]:
        """``to_dict`` without ``[hardware]`` and ``[calibration.board]``: what the
        measurement depends on. How the devices are reached (address, port, producer path,
        timeouts) may change between a plan and its scans, or within a resumed scan, without
        changing either; the board is read by the calibration, not by the scan.
        """
        d = self.to_dict()
        for name in _NOT_MEASURED:
            d.pop(_SECTIONS[name]._name.split(".")[0])
        return d

    def to_dict(self) -> dict[str, dict[str, Any]]:
        """Plain nested dict (lists, floats), the TOML structure."""
        out: dict = {}
        for name, cls in _SECTIONS.items():
            sec = getattr(self, name)
            *parents, leaf = cls._name.split(".")
            table = out
            for part in parents:
                table = table.setdefault(part, {})
            table[leaf] = {f.name: _plain(getattr(sec, f.name)) for f in dataclasses.fields(sec)}
        return out

    def replace(self, **sections) -> RigConfig:
        """A copy with whole sections replaced."""
        return dataclasses.replace(self, **sections)


def _plain(v):
    if isinstance(v, tuple):
        return [_plain(x) for x in v]
    return v


def default_config() -> RigConfig:
    """The instrument's default rig."""
    return RigConfig()


def config_from_dict(data: dict) -> RigConfig:
    """Build and validate a rig from a nested dict (the parsed TOML)."""
    if not isinstance(data, dict):
        raise ConfigError(f"rig configuration must be a table, got {type(data).__name__}")
    tables = [cls._name for cls in _SECTIONS.values()]
    unknown = set(data) - {t.split(".")[0] for t in tables}
    nested = data.get("calibration", {})
    if isinstance(nested, dict):
        unknown |= {f"calibration.{k}" for k in set(nested) - {"board"}}
    if unknown:
        raise ConfigError(f"unknown section(s) {sorted(unknown)}; allowed {tables}")
    sections = {}
    for name, cls in _SECTIONS.items():
        values = _table(data, cls._name)
        if not isinstance(values, dict):
            raise ConfigError(f"[{cls._name}] must be a table, got {values!r}")
        known = {f.name for f in dataclasses.fields(cls)}
        extra = set(values) - known
        if extra:
            raise ConfigError(
                f"unknown key(s) {sorted(f'{cls._name}.{k}' for k in extra)}; "
                f"allowed {sorted(known)}"
            )
        if cls is RobotConfig and "model" in values:
            # A key left out takes the arm's value from the maker's data.
            from robogonio.arms import arm_defaults

            values = {**arm_defaults(values["model"]), **values}
        sections[name] = cls(**values)
    return RigConfig(**sections)


def load_config(path: str | Path | None = None) -> RigConfig:
    """Read a rig from TOML; the defaults when ``path`` is None.

    Raises
    ------
    ConfigError
        On a missing file, a TOML syntax error or a bad value (naming the key).
    """
    if path is None:
        return default_config()
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as exc:
        raise ConfigError(f"cannot read rig configuration {path}: {exc.strerror}") from exc
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{path}: {exc}") from exc
    return config_from_dict(data)


def _toml_value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(v, float):
        return repr(v)
    if isinstance(v, int):
        return str(v)
    if isinstance(v, list | tuple):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    raise TypeError(f"cannot write {v!r} as TOML")


def render_toml(config: RigConfig | None = None) -> str:
    """The rig as a commented TOML document."""
    config = config or default_config()
    lines = [
        "# robogonio rig configuration.",
        "# Lengths in mm, angles in degrees (keys ending in _deg), times in seconds.",
        "# Every key is optional; a missing key takes the default shown here.",
        "",
    ]
    for name, cls in _SECTIONS.items():
        sec = getattr(config, name)
        lines += ["# " + line for line in cls._doc.splitlines()]
        lines.append(f"[{cls._name}]")
        for f in dataclasses.fields(sec):
            m = f.metadata
            lines.append(f"# {m['doc']}; allowed {_range_text(m)}")
            lines.append(f"{f.name} = {_toml_value(_plain(getattr(sec, f.name)))}")
        lines.append("")
    return "\n".join(lines)


def write_default_config(path: str | Path, overwrite: bool = False,
                         config: RigConfig | None = None) -> Path:  # fmt: skip
    """Write the commented default ``rig.toml`` (or ``config``'s); refuse to overwrite
    unless asked.
    """
    path = Path(path)
    if path.is_dir():
        path = path / "rig.toml"
    if path.exists() and not overwrite:
        raise naming(FileExistsError(f"{path} exists; it may be replaced"), option="overwrite")
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(render_toml(config), encoding="utf-8")
    return path
