"""The twin's truth beside a simulated session, for scoring only.

``truth/truth.json`` (written when the session is created): the true camera-to-flange,
sample pose, bulb positions and the twin's other hidden parameters. ``truth/captures.jsonl``
(one line per capture, appended as it is taken): the true ``cam2base`` and
``flange2base`` of each capture. A session of the real cell has neither; the readers
return ``None`` there, and the calibration and reduction never read them.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from robogonio.io.atomic import write_json

__all__ = ["append_capture_truth", "read_capture_truth", "read_truth", "write_truth"]


def write_truth(root, truth: dict) -> Path:
    """Write a twin session's ``truth/truth.json``."""
    folder = Path(root) / "truth"
    folder.mkdir(parents=True, exist_ok=True)
    return write_json(folder / "truth.json", truth, indent=2)


def read_truth(root) -> dict | None:
    """A session's twin truth, or None for a session without one (the real cell)."""
    p = Path(root) / "truth" / "truth.json"
    if not p.exists():
        return None
    try:
        return json.loads(p.read_text())
    except (OSError, json.JSONDecodeError) as exc:
        raise ValueError(f"{p}: unreadable twin truth ({exc})") from exc


def append_capture_truth(root, record: dict) -> None:
    """Append one capture's true poses (``capture``, ``cam2base``, ``flange2base``)."""
    with open(Path(root) / "truth" / "captures.jsonl", "a") as f:
        f.write(json.dumps(record) + "\n")


def read_capture_truth(root) -> dict | None:
    """``{capture: {"cam2base": (4, 4), "flange2base": (4, 4)}}`` of a twin session (None
    without one).
    """
    p = Path(root) / "truth" / "captures.jsonl"
    if not p.exists():
        return None
    out = {}
    for d in map(json.loads, p.read_text().splitlines()):
        out[d["capture"]] = {k: np.array(d[k]) for k in ("cam2base", "flange2base") if k in d}
    return out
