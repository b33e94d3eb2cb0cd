"""The mirror scan: which bulb to capture from which stop, designed for the bulbs' positions.

Every (stop, bulb) pair whose reflection the camera sees in the mirror is a candidate
(``mirror_views``). A mirror view gives a ray to the bulb: it fixes the bulb across the ray
(two directions) and nothing along it; the range comes from views far apart. The design
(``design_mirror_views``) picks views greedily, each time the one that lowers the bulbs'
summed posterior variance (the prior of ``[lights] position_sigma_mm`` and the rays seen so
far) the most per second of robot time it adds (a move and settling for a stop not yet
visited, a bulb switch, an exposure and a readout), until the budget is spent. Each bulb
with two candidate views gets at least two. Deterministic: a plan gives one mirror schedule.
"""

from __future__ import annotations

import numpy as np

from robogonio.plan.schedule import Schedule, schedule_duration_s
from robogonio.targets import Mirror

__all__ = [
    "MIRROR_BUDGET_S",
    "MIRROR_HALF_MM",
    "RAY_ANGLE_SIGMA_DEG",
    "RAY_OFFSET_SIGMA_MM",
    "design_mirror_views",
    "mirror_views",
]

#: Half the side of the calibration mirror (a 300 mm front-surface mirror on the sample plane).
MIRROR_HALF_MM = Mirror().half_mm

#: The mirror scan's budget of modeled robot time, s: its moves, settling, bulb switching,
#: exposures and readouts (trial exposures come on top: the design leaves them 30 s).
MIRROR_BUDGET_S = 210.0

#: How well a view's ray is known, for the design: the camera pose's orientation and
#: position (an artifact-calibrated stop) and the bulb's image (a fraction of a pixel).
RAY_ANGLE_SIGMA_DEG = 0.05
RAY_OFFSET_SIGMA_MM = 0.25


def mirror_views(plan, mirror_half_mm: float = MIRROR_HALF_MM, margin: float = 0.1):
    """Stops and bulbs (m,) where a bulb's reflection in the mirror is in view: the reflection
    point lies on the mirror (10 mm inside its edge) and the bulb's mirror image projects
    inside the nominal image (``margin`` of the width and height inside the border). Ordered
    by stop, so the robot visits each stop once.
    """
    cfg = plan.config
    C = plan.stops.cam2sample
    c = C[:, :3, 3]
    virtual = plan.light_pos_sample * np.array([1.0, 1.0, -1.0])
    t = c[:, None, 2] / (c[:, None, 2] - virtual[None, :, 2])
    p = c[:, None, :] + t[..., None] * (virtual[None] - c[:, None, :])
    on_mirror = np.all(np.abs(p[..., :2]) <= mirror_half_mm - 10.0, axis=-1)
    d = np.einsum("sji,skj->ski", C[:, :3, :3], virtual[None] - c[:, None, :])
    K = cfg.camera.K
    with np.errstate(divide="ignore", invalid="ignore"):
        u = K[0, 0] * d[..., 0] / d[..., 2] + K[0, 2]
        v = K[1, 1] * d[..., 1] / d[..., 2] + K[1, 2]
    w, h = cfg.camera.width_px, cfg.camera.height_px
    in_view = (
        (d[..., 2] > 0)
        & (np.abs(u - (w - 1) / 2) < (0.5 - margin) * w)
        & (np.abs(v - (h - 1) / 2) < (0.5 - margin) * h)
    )
    s, k = np.nonzero(on_mirror & in_view)
    order = np.lexsort((k, s))
    return s[order], k[order]


def _ray_information(plan, stops, bulbs) -> np.ndarray:
    """Each view's information (m, 3, 3) on its bulb's position, 1/mm^2: the ray from the
    mirror to the bulb known across it to the pose's angle times the path, and its offset.
    """
    c = plan.stops.cam2sample[stops, :3, 3]
    b = plan.light_pos_sample[bulbs]
    virtual = b * np.array([1.0, 1.0, -1.0])
    t = c[:, 2] / (c[:, 2] - virtual[:, 2])
    p = c + t[:, None] * (virtual - c)  # the reflection point on the mirror
    u = b - p
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    path = np.linalg.norm(virtual - c, axis=1)
    sigma = np.radians(RAY_ANGLE_SIGMA_DEG) * path + RAY_OFFSET_SIGMA_MM
    across = np.eye(3)[None] - u[:, :, None] * u[:, None, :]
    return across / (sigma**2)[:, None, None]


def _capture_s(cfg) -> float:
    c = cfg.capture
    return c.light_switch_s + c.exposures_per_capture * (c.exposure_s + c.readout_s)


def _greedy(info, bulbs, stops, prior_info, stop_s, capture_s, budget_s, forced):
    """Indices of the views chosen, in the order chosen: ``forced`` first, then by variance
    lowered per second.
    """
    acc = prior_info.copy()
    chosen, seen_stops, spent = [], set(), 0.0

    def take(i):
        nonlocal spent
        spent += capture_s + (stop_s if stops[i] not in seen_stops else 0.0)
        seen_stops.add(int(stops[i]))
        acc[bulbs[i]] += info[i]
        chosen.append(i)

    for i in forced:
        take(i)
    left = np.setdiff1d(np.arange(len(bulbs)), chosen)
    while len(left):
        cov = np.linalg.inv(acc)  # (n_b, 3, 3)
        now = np.trace(cov, axis1=1, axis2=2)
        after = np.trace(np.linalg.inv(acc[bulbs[left]] + info[left]), axis1=1, axis2=2)
        gain = now[bulbs[left]] - after
        cost = capture_s + np.array([0.0 if s in seen_stops else stop_s for s in stops[left]])
        j = int(np.argmax(gain / cost))
        if spent + cost[j] > budget_s or gain[j] <= 0:
            break
        take(int(left[j]))
        left = np.delete(left, j)
    return np.array(chosen, int)


def _two_per_bulb(info, bulbs) -> list:
    """For each bulb with two candidate views or more, the pair whose rays cross at the
    widest angle (most of the range); a bulb with one view, that view.
    """
    forced = []
    for k in np.unique(bulbs):
        idx = np.flatnonzero(bulbs == k)
        if len(idx) == 1:
            forced.append(int(idx[0]))
            continue
        # The ray's direction is the null vector of its information matrix.
        dirs = np.array([np.linalg.eigh(info[i])[1][:, 0] for i in idx])
        cos = np.abs(dirs @ dirs.T)
        a, b = np.unravel_index(np.argmin(cos), cos.shape)
        forced += [int(idx[a]), int(idx[b])]
    return forced


def design_mirror_views(plan, budget_s: float = MIRROR_BUDGET_S):
    """Stops and bulbs (m,) of the mirror scan, chosen among ``mirror_views`` for the bulbs'
    positions within ``budget_s`` of modeled robot time (see the module's text). Ordered by
    stop. A plan whose candidates all fit the budget keeps them all.
    """
    cfg = plan.config
    stops, bulbs = mirror_views(plan)
    if not len(stops):
        return stops, bulbs
    full = schedule_duration_s(Schedule("per-stop", stops, bulbs), plan.ik.joints, cfg)
    if full["total_s"] <= budget_s:
        return stops, bulbs
    n_stops = len(np.unique(stops))
    stop_s = (full["moves_s"] + full["settle_s"]) / n_stops  # a stop's move and settling
    info = _ray_information(plan, stops, bulbs)
    sigma = float(cfg.lights.position_sigma_mm)
    prior_info = np.broadcast_to(np.eye(3) / sigma**2, (cfg.lights.count, 3, 3))
    forced = _two_per_bulb(info, bulbs)
    chosen = _greedy(info, bulbs, stops, prior_info, stop_s, _capture_s(cfg), budget_s, forced)
    # The greedy's cost per stop is an average: drop its last choices (never the pairs)
    # until the schedule's own modeled time fits.
    n_forced = len(forced)
    while len(chosen) > n_forced:
        s, k = _by_stop(stops[chosen], bulbs[chosen])
        if (
            schedule_duration_s(Schedule("per-stop", s, k), plan.ik.joints, cfg)["total_s"]
            <= budget_s
        ):
            break
        chosen = chosen[:-1]
    return _by_stop(stops[chosen], bulbs[chosen])


def _by_stop(stops, bulbs):
    """Views ordered by stop, then bulb: the robot visits each stop once."""
    order = np.lexsort((bulbs, stops))
    return stops[order], bulbs[order]
