"""A demo run's summary (``summary.json``) as typed records, written and read back.

``DemoSummary`` is what ``robogonio.workflows.demo.run_demo`` returns and what the report,
the terminal text and the notices read: the run (material, seed, plan), each step's
compute and modeled robot time (``Step``), the plan's figures (``PlanFigures``), what the
calibration says of itself (``CalibrationFigures``, with each triangulated bulb's distance
from nominal, ``BulbOffset``), the reduction's report and the errors against the twin's
truth (``TruthErrors``: the hand-eye's and the optical axis's, the camera poses', the
bulbs', the samples', the uncertainty's coverage, each fill's and, for a few-capture plan,
the fills' at sample level beside a dense scan's). Its JSON is the same layout as before
the records, ``totals`` computed from the steps.
"""

from __future__ import annotations

import dataclasses
import json
from dataclasses import dataclass, field
from pathlib import Path

from robogonio.io.atomic import write_json

__all__ = [
    "AxisError",
    "BulbErrors",
    "BulbOffset",
    "CalibrationFigures",
    "Coverage",
    "DemoSummary",
    "FillError",
    "PlanFigures",
    "PlanLevel",
    "PoseError",
    "PoseErrors",
    "SampleErrors",
    "SampleLevel",
    "Step",
    "TruthErrors",
    "read_summary",
    "write_summary",
]


def _record(cls, d):
    """``cls`` from a JSON object: its fields (lists as tuples), other keys refused."""
    if d is None:
        return None
    if not isinstance(d, dict):
        raise ValueError(f"{cls.__name__}: an object, not {type(d).__name__}")
    names = {f.name for f in dataclasses.fields(cls)}
    extra = sorted(set(d) - names)
    if extra:
        raise ValueError(f"{cls.__name__}: unknown {', '.join(extra)}")
    return cls(**{k: tuple(v) if isinstance(v, list) else v for k, v in d.items()})


@dataclass(frozen=True)
class PoseError:
    """A transform's error against the truth: its rotation, deg, and translation, mm."""

    rotation_deg: float
    translation_mm: float


@dataclass(frozen=True)
class AxisError:
    """The optical axis's error: its direction, deg, and its lateral offset at the sample, mm."""

    deg: float
    mm: float


@dataclass(frozen=True)
class PoseErrors:
    """The camera poses from the artifact against the truth, over its ``images``: angle,
    position and the ray through the sample centre, median and 90th percentile.
    """

    images: int = 0
    angle_median_deg: float | None = None
    angle_p90_deg: float | None = None
    position_median_mm: float | None = None
    position_p90_mm: float | None = None
    ray_median_deg: float | None = None
    ray_p90_deg: float | None = None


@dataclass(frozen=True)
class BulbErrors:
    """The triangulated bulbs against the truth (``bulbs`` of them; ``nominal_kept``: those
    left nominal): position and direction, median and largest.
    """

    bulbs: int = 0
    nominal_kept: tuple = ()
    position_median_mm: float | None = None
    position_max_mm: float | None = None
    direction_median_deg: float | None = None
    direction_max_deg: float | None = None


@dataclass(frozen=True)
class SampleErrors:
    """The samples against the truth at their reported directions, per channel."""

    samples: int = 0
    masked_fraction: tuple = ()
    rel_err_median: tuple = ()
    rel_err_p90: tuple = ()


@dataclass(frozen=True)
class Coverage:
    """How often the truth lies within ``k`` stated uncertainties of the valid samples: per
    channel (``fraction``), over all (``fraction_all_channels``), per region (``regions``:
    name -> samples and fraction); what the count leaves out (``left_out``).
    """

    k: float = 2.0
    valid: int = 0
    left_out: dict = field(default_factory=dict)
    fraction: tuple = ()
    fraction_all_channels: float | None = None
    median_expanded: tuple = ()
    median_rel_err: tuple = ()
    median_abs_z: float | None = None
    regions: dict = field(default_factory=dict)


@dataclass(frozen=True)
class FillError:
    """A filled cube against the true one: log-RMSE and median relative error per channel,
    over ``cells`` (none at sample level).
    """

    label: str
    log_rmse: tuple
    rel_err_median: tuple | None = None
    cells: int | None = None


def _fills(d) -> dict:
    return {name: _record(FillError, f) for name, f in (d or {}).items()}


@dataclass(frozen=True)
class PlanLevel:
    """The fills of a plan's directions at sample level: its captures, the noise drawn."""

    captures: int
    noise: float
    fills: dict  # name -> FillError

    @classmethod
    def from_dict(cls, d) -> PlanLevel:
        """The record of its JSON object."""
        return cls(int(d["captures"]), float(d["noise"]), _fills(d["fills"]))


@dataclass(frozen=True)
class SampleLevel:
    """A few-capture plan's fills beside a dense 7.5 deg scan's, at sample level, and the
    dense scan's modeled robot time, s.
    """

    this_plan: PlanLevel
    dense: PlanLevel
    dense_modeled_s: float

    def to_dict(self) -> dict:
        """Its JSON layout (the dense scan under ``dense_7.5deg``)."""
        return {"this_plan": dataclasses.asdict(self.this_plan),
                "dense_7.5deg": dataclasses.asdict(self.dense),
                "dense_7.5deg_modeled_s": self.dense_modeled_s}  # fmt: skip

    @classmethod
    def from_dict(cls, d) -> SampleLevel:
        """The record of its JSON object."""
        return cls(PlanLevel.from_dict(d["this_plan"]), PlanLevel.from_dict(d["dense_7.5deg"]),
                   float(d["dense_7.5deg_modeled_s"]))  # fmt: skip


@dataclass(frozen=True)
class TruthErrors:
    """Each result of a run against the twin's truth (``robogonio.workflows.score``)."""

    handeye: PoseError | None = None
    handeye_after_photometric: PoseError | None = None
    optical_axis_after_photometric: AxisError | None = None
    camera_poses: PoseErrors = field(default_factory=PoseErrors)
    bulbs: BulbErrors = field(default_factory=BulbErrors)
    samples: SampleErrors | None = None
    coverage: Coverage | None = None
    fills: dict = field(default_factory=dict)  # name -> FillError
    sample_level: SampleLevel | None = None

    def to_dict(self) -> dict:
        """The JSON layout of ``summary.json``'s errors (parts not scored left out)."""
        d = {f.name: getattr(self, f.name) for f in dataclasses.fields(self)}
        out = {k: dataclasses.asdict(v) for k, v in d.items()
               if dataclasses.is_dataclass(v) and k != "sample_level"}  # fmt: skip
        out["fills"] = {n: dataclasses.asdict(f) for n, f in self.fills.items()}
        if self.sample_level is not None:
            out["sample_level"] = self.sample_level.to_dict()
        return out

    @classmethod
    def from_dict(cls, d) -> TruthErrors:
        """The records of a summary's errors; a part left out is not scored."""
        d = d or {}
        kinds = {"handeye": PoseError, "handeye_after_photometric": PoseError,
                 "optical_axis_after_photometric": AxisError, "camera_poses": PoseErrors,
                 "bulbs": BulbErrors, "samples": SampleErrors, "coverage": Coverage}  # fmt: skip
        kw = {k: _record(c, d[k]) for k, c in kinds.items() if k in d}
        kw["fills"] = _fills(d.get("fills"))
        if d.get("sample_level") is not None:
            kw["sample_level"] = SampleLevel.from_dict(d["sample_level"])
        extra = sorted(set(d) - set(kinds) - {"fills", "sample_level"})
        if extra:
            raise ValueError(f"errors: unknown {', '.join(extra)}")
        return cls(**kw)


@dataclass(frozen=True)
class Step:
    """One step of a run: its name, its measured compute time and its modeled robot time,
    and of that the software's own share (trial exposures, retakes, computation and writing
    between captures, waits: ``robogonio.acquire.modeled_robot_time``), s.
    """

    step: str
    compute_s: float
    robot_s: float | None = None
    software_s: float | None = None


@dataclass(frozen=True)
class PlanFigures:
    """The material plan: its stops, its captures and its modeled robot time, s."""

    stops: int
    captures: int
    modeled_s: float


@dataclass(frozen=True)
class BulbOffset:
    """A triangulated bulb's distance from its nominal position and its standard uncertainty."""

    bulb: int
    offset_mm: float
    std_mm: float


@dataclass(frozen=True)
class CalibrationFigures:
    """What the calibration says of itself, without the truth."""

    intrinsics_rms_px: float | None = None
    intrinsics_std_px: tuple | None = None  # fx, fy, cx, cy: the stated std
    photometric_energy: tuple | None = None  # (before, after), DN
    pose_images_failed: int = 0
    bulbs_nominal_kept: tuple = ()
    bulbs_used: tuple | None = None  # the bulbs some capture lights
    bulbs_from_nominal: tuple = ()  # BulbOffset each

    @classmethod
    def from_dict(cls, d: dict) -> CalibrationFigures:
        """The figures of a summary's ``calibration`` table."""
        kw = {k: d[k] for k in ("intrinsics_rms_px", "pose_images_failed") if k in d}
        for k in ("intrinsics_std_px", "photometric_energy", "bulbs_nominal_kept", "bulbs_used"):
            if d.get(k) is not None:
                kw[k] = tuple(d[k])
        kw["bulbs_from_nominal"] = tuple(BulbOffset(**b) for b in d.get("bulbs_from_nominal", []))
        return cls(**kw)


@dataclass(frozen=True)
class DemoSummary:
    """A demo run's figures (module docstring)."""

    material: str = ""
    seed: int = 0
    step_deg: float = 0.0
    captures: int | None = None  # a few-capture plan's captures; None for a grid
    image_size: tuple = (0, 0)
    steps: tuple = ()  # Step each
    plan: PlanFigures | None = None
    calibration: CalibrationFigures = field(default_factory=CalibrationFigures)
    reduction: dict = field(default_factory=dict)
    errors: TruthErrors = field(default_factory=TruthErrors)

    @property
    def totals(self) -> dict:
        """The steps' compute time, modeled robot time and its software share, s."""
        return {
            "compute_s": round(sum(s.compute_s for s in self.steps), 1),
            "robot_s": round(sum(s.robot_s or 0.0 for s in self.steps), 1),
            "software_s": round(sum(s.software_s or 0.0 for s in self.steps), 1),
        }

    def plan_words(self) -> str:
        """What the run's plan is: a grid, or a few-capture plan."""
        p = self.plan
        if p is None:
            return f"a {self.step_deg:g} deg hemisphere grid"
        if self.captures:
            return (f"a few-capture plan of {p.captures} captures at {p.stops} stops, "
                    "chosen for the PCA fill")  # fmt: skip
        grid = f"a {self.step_deg:g} deg hemisphere grid of {p.stops} stops"
        return f"{grid}, {p.captures} captures per scan"

    def to_dict(self) -> dict:
        """The JSON layout of ``summary.json`` (lists, not tuples: as it reads back)."""
        d = dataclasses.asdict(self)
        d["errors"] = self.errors.to_dict()
        d["totals"] = self.totals
        return json.loads(json.dumps(d))

    @classmethod
    def from_dict(cls, d: dict, where: str = "summary") -> DemoSummary:
        """The records of a summary's JSON; a part left out keeps its default (a summary
        without errors says nothing of them), a part of the wrong type is refused.
        """
        if not isinstance(d, dict):
            raise ValueError(f"{where}: a summary is a JSON object, not {type(d).__name__}")
        try:
            kw = {k: d[k] for k in ("material", "seed", "step_deg", "captures") if k in d}
            if "image_size" in d:
                kw["image_size"] = tuple(d["image_size"])
            kw["steps"] = tuple(Step(**s) for s in d.get("steps", []))
            if d.get("plan") is not None:
                kw["plan"] = PlanFigures(**d["plan"])
            kw["calibration"] = CalibrationFigures.from_dict(d.get("calibration", {}))
            kw["reduction"] = dict(d.get("reduction", {}))
            kw["errors"] = TruthErrors.from_dict(d.get("errors", {}))
        except (TypeError, ValueError, AttributeError, KeyError) as exc:
            raise ValueError(f"{where}: not a demo's summary ({exc})") from None
        return cls(**kw)


def write_summary(path, summary: DemoSummary) -> Path:
    """Write ``summary.json`` (atomically)."""
    return write_json(path, summary.to_dict(), indent=2)


def read_summary(path) -> DemoSummary:
    """Read ``summary.json`` into its records."""
    path = Path(path)
    try:
        data = json.loads(path.read_text())
    except ValueError as exc:
        raise ValueError(f"{path}: not JSON ({exc})") from None
    return DemoSummary.from_dict(data, str(path))
