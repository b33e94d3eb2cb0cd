"""Capture schedule and time model.

A capture is one (stop, light) pair. Pairs are left out where the camera would
shadow the sample or stand in front of the bulb (view and light directions
closer than ``schedule.exclusion_deg``) and for bulbs at or below
``schedule.min_light_elevation_deg`` (no direct light on the surface).

Two orders:

- ``per-light`` (the paper's): one bulb at a time, the robot sweeping the whole
  path for each, forward and back on alternate bulbs;
- ``per-stop``: the robot visits every stop once, on the serpentine path, and
  all bulbs are captured there; a stop starts with the bulb the stop before ended with,
  still lit (with every bulb kept, up the arch at one stop and down at the next).

The time model sums synchronised joint moves (trapezoidal axis profiles at
``speed_fraction`` of the axis speeds), the settle time after each move, the
light switching, and exposure plus readout per image.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from robogonio.config import RigConfig
from robogonio.plan.kinematics import move_time_s

__all__ = [
    "ORDERS",
    "Schedule",
    "allowed_pairs",
    "build_schedule",
    "capture_pairs",
    "readout_overlap_s",
    "schedule_duration_s",
    "switched_ahead",
]

ORDERS = ("per-stop", "per-light")


def capture_pairs(wo, wi, light_elevation, exclusion: float, min_elevation: float):
    """Which (stop, light) pairs are captured.

    Parameters
    ----------
    wo : ndarray, shape (n, 3)
        Unit vectors from the sample centre toward the camera stops.
    wi : ndarray, shape (k, 3)
        Unit vectors from the sample centre toward the bulbs.
    light_elevation : ndarray, shape (k,)
        Bulb elevations, radians.
    exclusion : float
        Smallest accepted angle between view and light directions, radians.
    min_elevation : float
        Bulbs at or below this elevation are left out, radians.

    Returns
    -------
    keep : ndarray of bool, shape (n, k)
    reason : ndarray of str, shape (n, k)
        ``""`` for kept pairs, else why the pair is left out.
    """
    cosang = np.clip(np.asarray(wo) @ np.asarray(wi).T, -1.0, 1.0)
    shadow = np.arccos(cosang) < exclusion
    low = np.broadcast_to(np.asarray(light_elevation) <= min_elevation + 1e-12, shadow.shape)
    reason = np.where(low, "light below the sample plane", np.where(shadow, "camera shadow", ""))
    return ~(shadow | low), reason


def allowed_pairs(cfg: RigConfig, wo):
    """``capture_pairs`` of camera directions ``wo`` (n, 3) with a rig's bulbs and schedule:
    ``keep``, ``reason`` (n, k) and the bulbs' unit directions ``wi`` (k, 3).
    """
    from robogonio.plan.lights import light_elevations, light_positions

    lp = light_positions(cfg.lights)
    wi = lp / np.linalg.norm(lp, axis=-1, keepdims=True)
    keep, reason = capture_pairs(
        wo,
        wi,
        light_elevations(cfg.lights),
        np.radians(cfg.schedule.exclusion_deg),
        np.radians(cfg.schedule.min_light_elevation_deg),
    )
    return keep, reason, wi


@dataclass(frozen=True)
class Schedule:
    """An ordered list of captures.

    Attributes
    ----------
    order : str
        ``"per-stop"`` or ``"per-light"``.
    stop, light : ndarray of int, shape (m,)
        The capture sequence.
    """

    order: str
    stop: np.ndarray
    light: np.ndarray

    def __len__(self) -> int:
        return len(self.stop)

    def robot_visits(self) -> np.ndarray:
        """Stops in the order the robot visits them (consecutive repeats merged)."""
        if len(self.stop) == 0:
            return self.stop
        change = np.concatenate([[True], self.stop[1:] != self.stop[:-1]])
        return self.stop[change]


def build_schedule(keep, order: str) -> Schedule:
    """Order the kept pairs ``keep`` (n_stops, n_lights) as ``order``."""
    if order not in ORDERS:
        raise ValueError(f"schedule order must be one of {ORDERS}, got {order!r}")
    keep = np.asarray(keep, bool)
    k = keep.shape[1]
    stops, lights = [], []
    if order == "per-stop":
        for s, ls in _stop_orders(keep):
            stops += [s] * len(ls)
            lights += ls
    else:
        sweep = 0
        for light in range(k):
            ss = np.flatnonzero(keep[:, light])
            if not len(ss):
                continue
            ss = ss if sweep % 2 == 0 else ss[::-1]
            sweep += 1
            stops += ss.tolist()
            lights += [light] * len(ss)
    return Schedule(order, np.array(stops, int), np.array(lights, int))


def _stop_orders(keep) -> list[tuple[int, list[int]]]:
    """Each visited stop with its bulbs in the order of the fewest bulb switches.

    A bulb still lit from the stop before need not be switched again, so each stop
    chooses its first and last bulb (a dynamic programme over the last bulb of each stop);
    between them its bulbs run in order. Ties go to the longest sweep along the arch: with
    every bulb kept, stops go up the arch and down in turn.
    """
    visited = [s for s in range(len(keep)) if keep[s].any()]
    table, prev = [], {None: (0, 0)}
    for s in visited:
        bulbs = np.flatnonzero(keep[s]).tolist()
        cur = {}
        for last in bulbs:
            for lit, (switches, sweep) in prev.items():
                if lit in bulbs and (lit != last or len(bulbs) == 1):
                    first, add = lit, len(bulbs) - 1  # still lit
                else:
                    others = [b for b in bulbs if b != last] or [last]
                    first, add = max(others, key=lambda b, e=last: abs(b - e)), len(bulbs)
                score = (switches + add, sweep - abs(last - first))
                if last not in cur or score < cur[last][0]:
                    cur[last] = (score, lit, first)
        table.append(cur)
        prev = {b: v[0] for b, v in cur.items()}
    out = []
    last = min(prev, key=prev.get) if table else None
    for s, cur in zip(visited[::-1], table[::-1], strict=True):
        _, lit, first = cur[last]
        bulbs = np.flatnonzero(keep[s]).tolist()
        middle = [b for b in bulbs if b not in (first, last)]
        middle = middle if first < last else middle[::-1]
        out.append((s, [first, *middle] + ([last] if last != first else [])))
        last = lit
    return out[::-1]


def path_duration_s(joints, cfg: RigConfig, frames_per_stop: int = 0, exposure_s=None) -> dict:
    """Modeled duration, s, of visiting joint targets (n, 6) in order: the moves between
    them (synchronised trapezoidal axis profiles at the arm's speeds, ``move_time_s``),
    settling at each, and ``frames_per_stop`` frames of ``exposure_s`` (default the
    ``[capture]`` exposure) and a readout at each. The one time model of the robot's work:
    the schedules and every procedure that drives the arm (the axis refinement) use it.

    Returns a dict with ``moves_s``, ``settle_s``, ``images_s`` and ``total_s``.
    """
    r, c = cfg.robot, cfg.capture
    q = np.asarray(joints, float).reshape(-1, 6)
    speed = np.radians(r.axis_speed_deg_s) * r.speed_fraction
    accel = np.radians(r.axis_accel_deg_s2)
    moves = float(move_time_s(q[:-1], q[1:], speed, accel).sum()) if len(q) > 1 else 0.0
    settle = r.settle_s * len(q)
    exposure = c.exposure_s if exposure_s is None else float(exposure_s)
    images = len(q) * int(frames_per_stop) * (exposure + c.readout_s)
    return {
        "moves_s": moves,
        "settle_s": settle,
        "images_s": images,
        "total_s": moves + settle + images,
    }


def schedule_duration_s(schedule: Schedule, joints, cfg: RigConfig) -> dict[str, float]:
    """Modeled duration of a schedule, broken down, in seconds.

    Parameters
    ----------
    schedule : Schedule
    joints : ndarray, shape (n_stops, 6)
        The planned joints of each stop, radians.
    cfg : RigConfig

    Returns
    -------
    dict with ``moves_s``, ``settle_s``, ``lights_s``, ``images_s`` and ``total_s``.
    """
    c = cfg.capture
    path = path_duration_s(np.asarray(joints)[schedule.robot_visits()], cfg)
    moves, settle = path["moves_s"], path["settle_s"]
    n_switch = (
        1 + int(np.count_nonzero(schedule.light[1:] != schedule.light[:-1])) if len(schedule) else 0
    )
    lights = c.light_switch_s * n_switch
    images = len(schedule) * c.exposures_per_capture * (c.exposure_s + c.readout_s)
    frames = np.full(len(schedule), c.exposures_per_capture)
    overlap = readout_overlap_s(schedule, frames, c)
    total = moves + settle + lights + images + overlap
    return {
        "moves_s": moves,
        "settle_s": settle,
        "lights_s": lights,
        "images_s": images,
        "overlap_s": overlap,
        "total_s": total,
    }


def switched_ahead(schedule: Schedule) -> np.ndarray:
    """Captures (bool, per capture) whose next capture is at the same stop with another
    bulb: the acquisition switches that bulb on while their first frame reads out
    (``[capture] switch_during_readout``).
    """
    out = np.zeros(len(schedule), bool)
    if len(schedule) > 1:
        out[:-1] = (schedule.stop[1:] == schedule.stop[:-1]) & (
            schedule.light[1:] != schedule.light[:-1]
        )
    return out


def readout_overlap_s(schedule: Schedule, frames, capture_cfg) -> float:
    """The time switching the next bulb during a readout changes, s (negative: saved).

    ``frames``: per capture, the frames it took (kept and trial; 0 for one not taken). A
    capture switched ahead (``switched_ahead``) whose first frame is its only one hides
    ``min(readout, switch)`` of the next capture's switch. One that takes more frames lost
    its bet: the first frame's readout is ``max(readout, switch)``, and its own bulb is
    switched on again, ``switch`` more. Zero when ``switch_during_readout`` is off.
    """
    c = capture_cfg
    if not c.switch_during_readout:
        return 0.0
    ahead = switched_ahead(schedule)
    frames = np.asarray(frames)
    r, sw = c.readout_s, c.light_switch_s
    won = int(np.count_nonzero(ahead & (frames == 1)))  # 0: not taken
    lost = int(np.count_nonzero(ahead & (frames > 1)))
    return float(-won * min(r, sw) + lost * (max(r, sw) - r + sw))
