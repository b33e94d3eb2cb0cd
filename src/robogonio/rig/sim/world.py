"""The twin's own world: the file of its error sources and how each one is drawn.

The twin is a world of its own: nothing here reads the reduction's uncertainty budget or
the rig's ``[uncertainty]`` section, so when the pipeline's stated uncertainty agrees with
the twin's true errors that is evidence, not an identity. ``robogonio acquire|demo --twin
FILE.toml`` runs a world whose errors differ from the stated ones in level and in shape;
``robogonio twin --write FILE.toml`` writes this file with every level documented (its
defaults are the twin's ``TwinParams``, whose groups are the file's tables; each level's
meaning is written once, on its field).

The file has one table per thing the twin perturbs (``TWIN_FILE``): ``[robot]``,
``[camera]``, ``[sensor]``, ``[bulbs]``, ``[targets]``, ``[references]``, ``[sample]``, and
``[shape]``, the distribution every drawn error follows:

- ``tails = "normal"``: Gaussian draws of the stated rms;
- ``"student-t"``: Student's t with ``dof`` degrees of freedom, scaled to the same rms
  (heavy tails: a few bulbs or surfaces far off);
- ``"uniform"``: a uniform law of the same rms (bounded, as a tolerance band is);
- ``"laplace"``: a double exponential of the same rms.
"""

from __future__ import annotations

import dataclasses
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

__all__ = [
    "DITHER_DN",
    "GROUPS",
    "TAILS",
    "TWIN_FILE",
    "TwinBulbs",
    "TwinCamera",
    "TwinParams",
    "TwinReferences",
    "TwinRobot",
    "TwinSample",
    "TwinSensor",
    "TwinShape",
    "TwinTargets",
    "draw",
    "load_twin_file",
    "twin_file_text",
]

TAILS = ("normal", "student-t", "uniform", "laplace")

#: Gaussian dither (DN rms) added to a twin pixel before it is rounded to whole DN: a pixel
#: that averages many sensor pixels is quieter than 1 DN, and rounding it without a dither
#: would bias the ROI means by up to half a DN.
DITHER_DN = 0.5


def _level(default, doc: str, *, source: bool = False, signed: bool = False):
    """A level of the twin's world: its default, what it means (the twin file's comment),
    whether it is an error source the reduction does not model (``source``), and whether it
    may be negative (``signed``).
    """
    return field(default=default, metadata={"doc": doc, "source": source, "signed": signed})


def _check(group) -> None:
    """Refuse a non-finite level, or a negative one that is not ``signed``."""
    for f in dataclasses.fields(group):
        v = getattr(group, f.name)
        if v is None or isinstance(v, str):
            continue
        arr = np.asarray(v, float)
        if not np.all(np.isfinite(arr)):
            raise ValueError(f"the twin's {f.name} must be finite, got {v!r}")
        if not f.metadata.get("signed") and np.any(arr < 0):
            raise ValueError(f"the twin's {f.name} must be >= 0, got {v!r}")


@dataclass(frozen=True)
class TwinRobot:
    """The arm: a perturbed kinematic model and its repeatability."""

    link_sigma_mm: float = _level(
        0.4, "rms error of each OPW link length (a perturbed kinematic model), mm"
    )
    offset_sigma_deg: float = _level(0.02, "rms error of each joint's zero offset, deg")
    repeat_sigma_mm: float = _level(
        50e-3 / 3, "repeatability: rms of the flange's scatter per visit, mm"
    )

    def __post_init__(self):
        _check(self)


@dataclass(frozen=True)
class TwinCamera:
    """The camera's mounting and optics against the nominal ones."""

    cam_offset_sigma_mm: float = _level(
        2.0, "true camera mounting against the nominal, rms per axis, mm"
    )
    cam_rotation_sigma_deg: float = _level(0.3, "its rotation, rms per axis, deg")
    focal_sigma: float = _level(0.01, "relative error of the nominal focal length")
    principal_sigma_px: float = _level(
        15.0, "principal point against the image centre, rms, full-size px"
    )
    distortion: tuple = _level(
        (-0.09, 0.06, 0.0004, -0.0003, 0.0),
        "true lens distortion (k1, k2, p1, p2, k3)",
        signed=True,
    )
    vignetting: float = _level(0.25, "relative fall-off of the image's corners")

    def __post_init__(self):
        _check(self)


@dataclass(frozen=True)
class TwinSensor:
    """The sensor's response, noise and drift."""

    full_well_e: float = _level(10500.0, "full well, electrons")
    read_noise_e: float = _level(3.0, "read noise, electrons rms")
    dark_current_e_s: float = _level(8.0, "dark current, electrons per second")
    black_level_dn: float = _level(64.0, "black level, DN")
    bits: int = _level(14, "bit depth of the output")
    electrons_per_unit: float = _level(3.0e5, "radiance to electrons per second at the pixel")
    nonlinearity: float = _level(
        2e-3, "largest departure of the response from linear (drawn in +-)", source=True
    )
    black_drift_dn: float = _level(0.1, "black level's drift between frames, DN rms", source=True)
    #: The conversion gain, DN per electron; None: the full well fills the bit depth (not in
    #: the twin file, which has no None).
    gain_dn_per_e: float | None = None

    def __post_init__(self):
        if not 8 <= int(self.bits) <= 16:
            raise ValueError(f"the twin's sensor has 8 to 16 bits, got {self.bits}")
        _check(self)


@dataclass(frozen=True)
class TwinBulbs:
    """The bulbs of the arch: where they are, how bright, how large, their flare."""

    bulb_sigma_mm: float = _level(1.5, "each bulb against the arch's drawing, rms per axis, mm")
    arch_shift_mm: float = _level(
        0.0, "the whole arch shifted (one vector for all bulbs), rms per axis, mm", source=True
    )
    bulb_intensity_range: tuple = _level(
        (0.75, 1.25), "each bulb's relative intensity, drawn uniform in [lo, hi]"
    )
    bulb_tint: tuple = _level((1.0, 0.78, 0.52), "the bulbs' colour (R, G, B)")
    intensity: float = _level(1.0e6, "a bulb's radiant intensity, scene units")
    bulb_radius_mm: float = _level(4.0, "radius of a lit bulb's emitting sphere, mm", source=True)
    stray_fraction: float = _level(
        3e-4,
        "veiling radiance over a white diffuser's at normal incidence (drawn in [0.5, 1.5] times)",
        source=True,
    )

    def __post_init__(self):
        _check(self)


@dataclass(frozen=True)
class TwinTargets:
    """The calibration targets against their nominal geometry, and the light trap."""

    sphere_sigma_mm: float = _level(
        0.01, "the artifact's sphere centres and radii against nominal, rms, mm", source=True
    )
    board_scale_sigma: float = _level(
        5e-4, "the printed board's relative scale error, rms", source=True
    )
    trap_reflectance: float = _level(
        1e-5,
        "the light trap's residual reflectance (a Lambertian seen in its aperture)",
        source=True,
    )

    def __post_init__(self):
        _check(self)


@dataclass(frozen=True)
class TwinReferences:
    """The Spectralon panel against the PTFE model the reduction divides by."""

    reference_rel_unc: float = _level(
        0.01,
        "the Spectralon panel's departure from the PTFE model, rms at normal incidence and "
        "view (a smooth seeded field)",
        source=True,
    )
    reference_grazing: float = _level(
        1.0, "its rise toward grazing: times 1 + g ((1 - cos_i)^2 + (1 - cos_o)^2)"
    )
    certificate_offset_rel: float = _level(
        0.0,
        "a per-twin scale error of the whole panel (fully correlated over every sample), rms",
        source=True,
    )

    def __post_init__(self):
        _check(self)


@dataclass(frozen=True)
class TwinSample:
    """Where the surfaces on the stand lie, and the sample's size."""

    sample_height_sigma_mm: float = _level(
        0.1, "each surface's height against the sample plane, rms, mm", source=True
    )
    sample_height_bias_mm: float = _level(
        0.0, "a height common to every surface (the stand's offset), mm", source=True, signed=True
    )
    sample_size_mm: float = _level(100.0, "side of the square sample, mm")

    def __post_init__(self):
        _check(self)


@dataclass(frozen=True)
class TwinShape:
    """The distribution every drawn error follows."""

    tails: str = _level("normal", f"distribution of every drawn error: one of {', '.join(TAILS)}")
    tail_dof: float = _level(3.0, "degrees of freedom of the student-t tails (above 2)")

    def __post_init__(self):
        if self.tails not in TAILS:
            raise ValueError(f"the twin's tails must be one of {TAILS}, got {self.tails!r}")
        if not (np.isfinite(self.tail_dof) and self.tail_dof > 2):
            raise ValueError(f"the twin's student-t tails need dof above 2, got {self.tail_dof}")


#: The twin file's tables, each one group of ``TwinParams`` (``render``: its own fields).
GROUPS = {
    "robot": TwinRobot,
    "camera": TwinCamera,
    "sensor": TwinSensor,
    "bulbs": TwinBulbs,
    "targets": TwinTargets,
    "references": TwinReferences,
    "sample": TwinSample,
    "shape": TwinShape,
}


@dataclass(frozen=True)
class TwinParams:
    """How far the simulated cell departs from the nominal rig, and its sensor: one group per
    thing it perturbs (``GROUPS``, the tables of the twin file), and how it renders.
    """

    scale: float = _level(0.125, "image size relative to the 3376 x 2704 sensor")
    supersample: int = _level(0, "sub-rays per pixel side; 0: 3 where edges matter, else 1")
    robot: TwinRobot = field(default_factory=TwinRobot)
    camera: TwinCamera = field(default_factory=TwinCamera)
    sensor: TwinSensor = field(default_factory=TwinSensor)
    bulbs: TwinBulbs = field(default_factory=TwinBulbs)
    targets: TwinTargets = field(default_factory=TwinTargets)
    references: TwinReferences = field(default_factory=TwinReferences)
    sample: TwinSample = field(default_factory=TwinSample)
    shape: TwinShape = field(default_factory=TwinShape)

    def __post_init__(self):
        if not (np.isfinite(self.scale) and 0.01 <= self.scale <= 1.0):
            raise ValueError(f"the twin's image scale must be in [0.01, 1], got {self.scale}")
        if int(self.supersample) != self.supersample or self.supersample < 0:
            raise ValueError(f"the twin's supersample must be 0 or more, got {self.supersample}")
        for name, cls in GROUPS.items():
            if not isinstance(getattr(self, name), cls):
                raise TypeError(f"TwinParams.{name} must be a {cls.__name__}")

    def varied(self, **tables) -> TwinParams:
        """These parameters with some levels changed: ``scale=`` or ``supersample=``, and per
        group a dict of its fields (``varied(camera={"vignetting": 0.0})``).
        """
        top = {}
        for name, value in tables.items():
            if name in GROUPS:
                top[name] = dataclasses.replace(getattr(self, name), **value)
            elif name in ("scale", "supersample"):
                top[name] = value
            else:
                raise ValueError(f"the twin has no group {name!r} (groups: {', '.join(GROUPS)})")
        return dataclasses.replace(self, **top)

    def error_sources(self) -> dict[str, tuple[str, ...]]:
        """Per group, the levels of the error sources the reduction does not model."""
        return {
            name: tuple(f.name for f in dataclasses.fields(cls) if f.metadata.get("source"))
            for name, cls in GROUPS.items()
            if any(f.metadata.get("source") for f in dataclasses.fields(cls))
        }

    def without_error_sources(self) -> TwinParams:
        """These parameters with every error source's level at zero (exact radiometry)."""
        return self.varied(
            **{g: dict.fromkeys(names, 0.0) for g, names in self.error_sources().items()}
        )

    def to_dict(self) -> dict:
        """The parameters as the session records them (``device.params``): nested by group."""
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, d: dict) -> TwinParams:
        """The parameters of a session's record: nested by group, or flat as sessions made
        before the groups recorded them (a key of no group is ignored).
        """
        top = {k: d[k] for k in ("scale", "supersample") if k in d}
        tables = {name: dict(d[name]) for name in GROUPS if isinstance(d.get(name), dict)}
        for name, group in GROUPS.items():
            for f in dataclasses.fields(group):
                if f.name in d and not isinstance(d[f.name], dict):
                    tables.setdefault(name, {})[f.name] = d[f.name]
        for name, table in tables.items():
            known = {f.name: f for f in dataclasses.fields(GROUPS[name])}
            tables[name] = {
                k: tuple(v) if isinstance(v, list) else v for k, v in table.items() if k in known
            }
        return cls(**top, **{n: GROUPS[n](**t) for n, t in tables.items()})

    def draw(self, rng, sigma, size=None):
        """Errors of rms ``sigma`` in this world's distribution (``shape``)."""
        return draw(rng, sigma, size, self.shape.tails, self.shape.tail_dof)

    @property
    def pixel_gain_dn_per_e(self) -> float:
        """The conversion gain of one sensor pixel, DN per electron."""
        s = self.sensor
        return (2**s.bits - 1) / s.full_well_e if s.gain_dn_per_e is None else s.gain_dn_per_e

    @property
    def binned(self) -> float:
        """How many sensor pixels one twin pixel averages: ``1 / scale**2``."""
        return 1.0 / self.scale**2

    def sensor_model(self):
        """The sensor these parameters describe, as the acquisition and reduction see it:
        a pixel that is the mean of ``binned`` sensor pixels, so its shot-noise variance per
        DN and its read noise fall by ``binned`` and its square root. The mean is rounded to
        whole DN after a dither of ``DITHER_DN`` (so that the ROI mean of a quiet image is
        not biased by the rounding); both count as read noise.
        """
        from robogonio.sensor import SensorModel

        gain = self.pixel_gain_dn_per_e
        read2 = (self.sensor.read_noise_e * gain) ** 2 / self.binned + DITHER_DN**2 + 1 / 12
        return SensorModel(
            bits=int(self.sensor.bits),
            black_level_dn=self.sensor.black_level_dn,
            gain_dn_per_e=gain / self.binned,
            read_noise_dn=float(np.sqrt(read2)),
        )


def _file_tables() -> dict[str, dict[str, str]]:
    """Each table of the twin file and its keys with what they mean (from the fields)."""

    def docs(cls):
        return {f.name: f.metadata["doc"] for f in dataclasses.fields(cls) if "doc" in f.metadata}

    tables = {name: docs(cls) for name, cls in GROUPS.items()}
    tables["render"] = {k: v for k, v in docs(TwinParams).items() if k in ("scale", "supersample")}
    return tables


#: The twin file's tables: each group's fields the file sets, with what they mean.
TWIN_FILE: dict[str, dict[str, str]] = _file_tables()


def draw(rng: np.random.Generator, sigma, size=None, tails: str = "normal", dof: float = 3.0):
    """Draws of rms ``sigma`` (zero mean) in the distribution ``tails``. ``"normal"`` draws
    exactly what ``rng.normal(0, sigma, size)`` does.
    """
    if tails == "normal":
        return rng.normal(0, sigma, size)
    if tails == "student-t":
        return sigma * rng.standard_t(dof, size) * np.sqrt((dof - 2) / dof)
    if tails == "uniform":
        return rng.uniform(-1, 1, size) * sigma * np.sqrt(3.0)
    if tails == "laplace":
        return rng.laplace(0, sigma / np.sqrt(2.0), size)
    raise ValueError(f"the twin's tails must be one of {TAILS}, got {tails!r}")


def _toml_value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, str):
        return f'"{v}"'
    if isinstance(v, tuple | list):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    return repr(float(v)) if isinstance(v, float) else str(v)


def twin_file_text(params=None) -> str:
    """The twin file of ``params`` (default: the twin's defaults), every level documented."""
    params = params or TwinParams()
    lines = [
        "# The digital twin's world: how far the simulated cell departs from the nominal rig.",
        "# Read by `robogonio acquire|demo --twin FILE.toml`; a table or key left out keeps",
        "# its default. Independent of the reduction's stated levels ([uncertainty]).",
    ]
    for section, keys in TWIN_FILE.items():
        lines += ["", f"[{section}]"]
        group = params if section == "render" else getattr(params, section)
        for key, doc in keys.items():
            lines.append(f"{key} = {_toml_value(getattr(group, key))}  # {doc}")
    return "\n".join(lines) + "\n"


def load_twin_file(path, **overrides) -> TwinParams:
    """The ``TwinParams`` of a twin file (``overrides`` win, e.g. a ``scale`` from the
    command line). Unknown tables and keys are refused with their place in the file.
    """
    path = Path(path)
    try:
        data = tomllib.loads(path.read_text())
    except FileNotFoundError:
        raise ValueError(f"twin file {path} does not exist") from None
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise ValueError(f"twin file {path} is not TOML: {exc}") from None
    tables = {}
    for section, table in data.items():
        if section not in TWIN_FILE:
            raise ValueError(
                f"twin file {path}: no table [{section}] (tables: {', '.join(TWIN_FILE)})"
            )
        if not isinstance(table, dict):
            raise ValueError(f"twin file {path}: {section} must be a table")
        for key in table:
            if key not in TWIN_FILE[section]:
                raise ValueError(
                    f"twin file {path}: [{section}] has no key {key!r} "
                    f"(keys: {', '.join(TWIN_FILE[section])})"
                )
        values = {k: tuple(v) if isinstance(v, list) else v for k, v in table.items()}
        if section == "render":
            tables.update(values)
        else:
            tables[section] = values
    tables.update(overrides)
    try:
        return TwinParams().varied(**tables)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"twin file {path}: {exc}") from None
