"""A demo run's summary (``summary.json``) as typed records, written and read back.

``DemoSummary`` is what ``robogonio.workflows.demo.run_demo`` returns and what the report,
the terminal text and the notices read: the run (material, seed, plan), each step's
compute and modeled robot time (``Step``), the plan's figures (``PlanFigures``), what the
calibration says of itself (``CalibrationFigures``, with each triangulated bulb's distance
from nominal, ``BulbOffset``), the reduction's report and the errors against the twin's
truth (as ``robogonio.workflows.score`` gives them). Its JSON is the same layout as before
the records, ``totals`` computed from the steps.
"""

from __future__ import annotations

import dataclasses
import json
from dataclasses import dataclass, field
from pathlib import Path

from robogonio.io.atomic import write_json

__all__ = [
    "BulbOffset",
    "CalibrationFigures",
    "DemoSummary",
    "PlanFigures",
    "Step",
    "read_summary",
    "write_summary",
]


@dataclass(frozen=True)
class Step:
    """One step of a run: its name, its measured compute time and its modeled robot time."""

    step: str
    compute_s: float
    robot_s: float | None = None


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
    photometric_energy: tuple | None = None  # (before, after), DN
    pose_images_failed: int = 0
    bulbs_nominal_kept: tuple = ()
    bulbs_used: tuple | None = None  # the bulbs some capture lights
    bulbs_from_nominal: tuple = ()  # BulbOffset each

    @classmethod
    def from_dict(cls, d: dict) -> CalibrationFigures:
        """The figures of a summary's ``calibration`` table."""
        kw = {k: d[k] for k in ("intrinsics_rms_px", "pose_images_failed") if k in d}
        for k in ("photometric_energy", "bulbs_nominal_kept", "bulbs_used"):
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
    errors: dict = field(default_factory=dict)

    @property
    def totals(self) -> dict:
        """The steps' compute time and modeled robot time, s."""
        return {
            "compute_s": round(sum(s.compute_s for s in self.steps), 1),
            "robot_s": round(sum(s.robot_s or 0.0 for s in self.steps), 1),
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
            kw["errors"] = dict(d.get("errors", {}))
        except (TypeError, ValueError, AttributeError) as exc:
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
