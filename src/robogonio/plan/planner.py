"""A measurement plan: stops, joints, schedule, checks and time estimate.

``make_plan`` is the only way a ``Plan`` comes about, and it refuses a plan
with an unreachable stop or a target or move inside a keep-out volume, so a
``Plan`` object is a checked plan: the acquisition and the RAPID export accept
nothing else.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
from dataclasses import dataclass

import numpy as np
from scipy.optimize import minimize

from robogonio.config import RigConfig
from robogonio.frames import invert_transform
from robogonio.plan.arms import kinematics_for
from robogonio.plan.kinematics import (
    Checks,
    IKSolution,
    Kinematics,
    UnreachableError,
    solve_stops,
    stop_margins,
)
from robogonio.plan.lights import light_positions
from robogonio.plan.safety import (
    SafetyError,
    check_moves,
    check_poses,
    zone_depths,
    zones_from_config,
)
from robogonio.plan.schedule import (
    ORDERS,
    Schedule,
    allowed_pairs,
    build_schedule,
    schedule_duration_s,
)
from robogonio.plan.trajectory import Stops, hemisphere_stops

__all__ = [
    "Plan",
    "check_visits",
    "collision_test",
    "make_plan",
    "optimise_centre",
    "plan_hemisphere",
    "visits_of",
]


@dataclass(frozen=True)
class Plan:
    """A checked measurement plan (build it with ``make_plan``).

    Attributes
    ----------
    config : RigConfig
        The rig the plan was made for (with any step override applied).
    stops : Stops
        Camera stops in path order, sample frame, roll 0.
    sample2base : ndarray, shape (4, 4)
    ik : IKSolution
        Chosen joints, rolls, camera and flange poses, margins.
    light_pos_sample : ndarray, shape (k, 3)
        Nominal bulb positions, sample frame, mm.
    keep : ndarray of bool, shape (n, k)
        Captured (stop, light) pairs.
    reason : ndarray of str, shape (n, k)
        Why a pair is left out ("" if kept).
    schedules : dict of str to Schedule
        One per order.
    durations : dict of str to dict
        Modeled duration of each order, broken down, s.
    checked : bool
        True: reachability, FK and safety checks passed.
    listed : bool
        True: the captured pairs were listed (a few-capture plan), not all those allowed.
    """

    config: RigConfig
    stops: Stops
    sample2base: np.ndarray
    ik: IKSolution
    light_pos_sample: np.ndarray
    keep: np.ndarray
    reason: np.ndarray
    schedules: dict[str, Schedule]
    durations: dict[str, dict[str, float]]
    kinematics: Kinematics
    checked: bool = False
    listed: bool = False

    @property
    def labels(self) -> list[str]:
        """A readable name per stop."""
        return _stop_labels(self.stops)

    @property
    def schedule(self) -> Schedule:
        """The schedule of the configured order."""
        return self.schedules[self.config.schedule.order]

    def summary(self) -> dict:
        """Figures a person or a machine reads first (the content of plan.json)."""
        ik = self.ik
        jm = np.degrees(self.kinematics.joint_margins(ik.joints).min(axis=0))
        worst = int(np.argmin(ik.margin))
        return {
            "stops": len(self.stops),
            "lights": len(self.light_pos_sample),
            "captures": int(self.keep.sum()),
            "pairs_left_out": {
                r: int(np.count_nonzero(self.reason == r))
                for r in sorted(set(self.reason.ravel()) - {""})
            },
            "centre_mm": list(self.config.hemisphere.centre_mm),
            "radius_mm": self.config.hemisphere.radius_mm,
            "step_deg": {
                "elevation": self.config.hemisphere.elevation_step_deg,
                "azimuth": self.config.hemisphere.azimuth_step_deg,
            },
            "order": self.config.schedule.order,
            "duration_s": {o: round(d["total_s"], 1) for o, d in self.durations.items()},
            "duration_breakdown_s": {
                o: {k: round(v, 1) for k, v in d.items()} for o, d in self.durations.items()
            },
            "robot": self.config.robot.model,
            # The singularity margin: |q5| for the OPW family, the least of the wrist's,
            # elbow's and shoulder's for a UR arm (the key keeps its older name).
            "worst_wrist_margin_deg": float(np.degrees(ik.wrist_margin.min())),
            "worst_joint_margin_deg": float(np.degrees(ik.limit_margin.min())),
            "worst_joint_margin_per_axis_deg": [round(float(v), 2) for v in jm],
            "worst_stop": self.labels[worst],
            "max_fk_error_mm": float(ik.fk_error_mm.max()),
            "checked": self.checked,
            "digest": self.digest(),
        }

    def digest(self) -> str:
        """SHA-256 of the targets and the rig (without how its devices are reached), so a
        session can tell its plan from another.
        """
        h = hashlib.sha256()
        h.update(json.dumps(self.config.measurement_dict(), sort_keys=True).encode())
        h.update(np.round(self.ik.joints, 9).tobytes())
        h.update(np.round(self.stops.cam2sample, 9).tobytes())
        if self.listed:
            h.update(np.packbits(self.keep).tobytes())
        return h.hexdigest()


def _refusal(bad, labels) -> str:
    lines = [v.describe(labels) for v in bad]
    shown = "\n  ".join(lines[:40]) + (
        f"\n  ... and {len(lines) - 40} more" if len(lines) > 40 else ""
    )
    return f"plan refused: {len(bad)} safety violation(s):\n  {shown}"


def collision_test(kin, cfg, zones=None):
    """``collides(joints (m, 6)) -> bool (m,)`` for the zones of a rig."""
    zones = zones_from_config(cfg) if zones is None else zones

    def collides(q):
        depth, _ = zone_depths(kin, q, cfg, zones)
        return (depth > 0).any(axis=(1, 2))

    return collides


def _stop_labels(stops) -> list[str]:
    el, az = np.degrees(stops.elevation), np.degrees(stops.azimuth)
    pairs = enumerate(zip(el, az, strict=True))
    return [f"stop {i} (el {e:.1f}, az {a:.1f} deg)" for i, (e, a) in pairs]


def _solve(kin, cfg: RigConfig, cam2base, labels, zones, usable=None):
    """The joints of every stop (``solve_stops``); a stop blocked only by a keep-out volume
    is refused naming what its best pose runs into.
    """
    r = cfg.robot
    speed = np.radians(r.axis_speed_deg_s) * r.speed_fraction
    accel = np.radians(r.axis_accel_deg_s2)
    roll = np.radians(r.roll_step_deg)
    try:
        zones_ = zones_from_config(cfg) if zones is None else zones

        def move_collides(a, b) -> bool:
            return bool(check_moves(kin, np.stack([a, b]), cfg, zones_))

        checks = Checks(collision_test(kin, cfg, zones), move_collides)
        return solve_stops(
            kin, cam2base, cfg.camera.cam2flange, roll, (speed, accel), labels, checks, usable
        )
    except UnreachableError as exc:
        if not exc.by_collision:
            raise
        # Name what each blocked stop runs into: check its best pose within the limits.
        _, q = stop_margins(kin, cam2base[exc.stops], cfg.camera.cam2flange, roll)
        bad = [
            dataclasses.replace(v, stop=int(exc.stops[v.stop]))
            for v in check_poses(kin, q, cfg, zones)
        ]
        raise SafetyError(_refusal(bad, labels), bad) from exc


def _check_safety(kin, cfg: RigConfig, joints, schedules, zones, labels) -> None:
    """Every stop, and every move of every order's schedule, clear of the keep-out volumes."""
    bad = check_poses(kin, joints, cfg, zones)
    seen = set()
    for sched in schedules.values():
        visits = sched.robot_visits()
        for v in check_moves(kin, joints[visits], cfg, zones):
            v = dataclasses.replace(v, stop=int(visits[v.stop]), to_stop=int(visits[v.to_stop]))
            key = (v.stop, v.to_stop, v.zone, v.part)
            if key not in seen:
                seen.add(key)
                bad.append(v)
    if bad:
        raise SafetyError(_refusal(bad, labels), bad)


def _listed(keep, reason, captures, labels):
    """The listed captures as the plan's pairs, each checked to be one the schedule allows."""
    captures = np.asarray(captures, bool)
    if captures.shape != keep.shape:
        raise ValueError(f"captures must be of shape {keep.shape}, got {captures.shape}")
    if np.any(captures & ~keep):
        s, li = np.argwhere(captures & ~keep)[0]
        raise ValueError(
            f"captures lists a pair the schedule leaves out: {reason[s, li]} at {labels[s]}, "
            f"bulb {li}"
        )
    return captures, np.where(~captures & keep, "not listed", reason)


#: The most stops a plan may have: each is solved for every roll and IK branch (tens of kB
#: of candidates), and a 0.1 deg grid asked for 6.5 GB before this limit.
MAX_STOPS = 10000


def make_plan(
    cfg: RigConfig,
    step_deg: float | None = None,
    stops: Stops | None = None,
    captures: np.ndarray | None = None,
    usable=None,
) -> Plan:
    """Plan a scan and check it.

    Parameters
    ----------
    cfg : RigConfig
    step_deg : float, optional
        Override of the grid step (elevation, azimuth and first ring), degrees.
    stops : Stops, optional
        Camera poses to plan instead of the hemisphere (for example
        ``calibration_stops``); checked in the same way.
    captures : ndarray of bool, shape (n_stops, n_lights), optional
        The pairs to capture (a few-capture plan, ``robogonio.plan.captures``); each must
        be one the schedule allows. Default: every allowed pair.
    usable : callable, optional
        ``usable(cam2sample (n, R, 4, 4)) -> bool (n, R)``: which rolls of each stop may
        be used (``robogonio.plan.calibration.calibration_plan``: those that see the whole
        board). Default: any roll.

    Raises
    ------
    UnreachableError
        Listing the stops with no IK solution inside the joint limits.
    SafetyError
        Listing targets and moves that enter a keep-out volume.
    """
    if step_deg is not None:
        cfg = cfg.replace(hemisphere=cfg.hemisphere.with_step(float(step_deg)))
    hemisphere = stops is None
    if hemisphere:
        stops = hemisphere_stops(cfg.hemisphere)
    _check_size(stops)
    s2b = cfg.hemisphere.sample2base
    kin = kinematics_for(cfg.robot)
    labels = _stop_labels(stops)
    zones = zones_from_config(cfg)
    in_base = None
    if usable is not None:
        base2sample = invert_transform(s2b)

        def in_base(cam2base):
            return usable(base2sample @ cam2base)

    ik = _solve(kin, cfg, s2b @ stops.cam2sample, labels, zones, in_base)
    lp = light_positions(cfg.lights)
    keep, reason, _ = allowed_pairs(cfg, stops.wo)
    if captures is not None:
        keep, reason = _listed(keep, reason, captures, labels)
    if hemisphere and not keep.any():
        raise ValueError(
            "the plan has no (stop, light) pair to capture: every pair is excluded by "
            "[schedule] exclusion_deg / min_light_elevation_deg or the bulbs' elevations"
        )
    # A listed plan is captured in its own order (its stops are ordered for it); a grid
    # plan offers both.
    orders = (cfg.schedule.order,) if captures is not None else ORDERS
    schedules = {o: build_schedule(keep, o) for o in orders}
    _check_safety(kin, cfg, ik.joints, schedules, zones, labels)
    durations = {o: schedule_duration_s(schedules[o], ik.joints, cfg) for o in orders}
    return Plan(
        config=cfg,
        stops=stops,
        sample2base=s2b,
        ik=ik,
        light_pos_sample=lp,
        keep=keep,
        reason=reason,
        schedules=schedules,
        durations=durations,
        kinematics=kin,
        checked=True,
        listed=captures is not None,
    )


def _check_size(stops) -> None:
    if len(stops) > MAX_STOPS:
        raise ValueError(
            f"a plan of {len(stops)} stops: at most {MAX_STOPS} are planned (a grid of 1.25 deg "
            "or coarser; the 7.5 deg grid has a few hundred), or planning alone takes gigabytes"
        )


def visits_of(stops) -> np.ndarray:
    """Stops (m,) in the order the robot visits them, consecutive repeats merged."""
    stops = np.asarray(stops, int)
    if len(stops) == 0:
        return stops
    return stops[np.concatenate([[True], stops[1:] != stops[:-1]])]


def check_visits(plan, visits) -> None:
    """Refuse (``SafetyError``) a visit order of ``plan``'s stops whose joint moves enter a
    keep-out volume. The orders of ``plan.schedules`` were checked when it was made; any
    other order (a calibration kind's, a subset) is checked here.
    """
    visits = np.asarray(visits, int)
    if len(visits) and (visits.min() < 0 or visits.max() >= len(plan.ik.joints)):
        raise ValueError(f"visits must be stops of the plan, in [0, {len(plan.ik.joints)})")
    for sched in plan.schedules.values():
        if np.array_equal(visits, sched.robot_visits()):
            return
    bad = [
        dataclasses.replace(v, stop=int(visits[v.stop]), to_stop=int(visits[v.to_stop]))
        for v in check_moves(plan.kinematics, plan.ik.joints[visits], plan.config)
    ]
    if bad:
        raise SafetyError(_refusal(bad, plan.labels), bad)


def plan_hemisphere(
    cfg: RigConfig, step_deg=None, order: str | None = None, search_centre=False, progress=None
) -> tuple[Plan, dict | None]:
    """The hemisphere scan of a rig, planned and checked, with the overrides a user gives:
    the grid step, the capture order, and (``search_centre``) the hemisphere centre with
    the best worst-case margins (``optimise_centre``, whose result is returned too).
    """
    if order is not None:
        cfg = cfg.replace(schedule=dataclasses.replace(cfg.schedule, order=order))
    if step_deg is not None:
        cfg = cfg.replace(hemisphere=cfg.hemisphere.with_step(step_deg))
    search = None
    if search_centre:
        from robogonio.arms import arm_model

        x, z = arm_model(cfg.robot.model).centre_search_mm
        search = optimise_centre(cfg, x_range_mm=x, z_range_mm=z, progress=progress)
        centre = tuple(search["centre_mm"])
        cfg = cfg.replace(hemisphere=dataclasses.replace(cfg.hemisphere, centre_mm=centre))
    return make_plan(cfg), search


class _CentreScore:
    """The worst per-stop margin (rad) of the hemisphere about a centre (x, y_mm, z):
    ``-inf`` where the configuration refuses the centre or a stop cannot be reached.
    """

    def __init__(self, cfg: RigConfig, y_mm: float):
        self.cfg, self.y_mm = cfg, y_mm
        self.kin = kinematics_for(cfg.robot)
        self.stops = hemisphere_stops(cfg.hemisphere)
        self.results = []  # (score, x, z) of every centre scored

    def config(self, x, z) -> RigConfig | None:
        try:
            centre = (x, self.y_mm, z)
            return self.cfg.replace(
                hemisphere=dataclasses.replace(self.cfg.hemisphere, centre_mm=centre)
            )
        except ValueError:
            return None

    def __call__(self, x, z) -> float:
        t = self.config(x, z)
        s = -np.inf
        if t is not None:
            cam2base = t.hemisphere.sample2base @ self.stops.cam2sample
            roll = np.radians(t.robot.roll_step_deg)
            collides = collision_test(self.kin, t)
            best, _ = stop_margins(self.kin, cam2base, t.camera.cam2flange, roll, collides=collides)
            s = float(best.min())
        self.results.append((s, float(x), float(z)))
        return s


def _simplex(score: _CentreScore, start, x_range_mm, z_range_mm, step_mm: float) -> None:
    """Refine from the best grid point; the figure is a minimum over stops, piecewise
    smooth, so a derivative-free simplex suits it.
    """

    def cost(v):
        sc = score(float(v[0]), float(v[1]))
        return -sc if np.isfinite(sc) else 1e3

    x, z = start
    simplex = [[x, z], [x + step_mm, z], [x, z + step_mm]]
    minimize(
        cost,
        [x, z],
        method="Nelder-Mead",
        bounds=[x_range_mm, z_range_mm],
        options={"xatol": 1.0, "fatol": 1e-4, "initial_simplex": simplex},
    )


def optimise_centre(
    cfg: RigConfig,
    x_range_mm=(400.0, 900.0),
    z_range_mm=(0.0, 400.0),
    y_mm: float = 0.0,
    grid_mm: float = 50.0,
    progress=None,
) -> dict:
    """Search the hemisphere centre that maximises the worst per-stop margin.

    The figure maximised is the smallest over all stops of
    ``min(|q5|, joint-limit margin)``; a centre where a stop's best pose
    collides counts as unreachable. A grid over x and z (y fixed: the cell is
    symmetric about the base's x-z plane) is followed by a Nelder-Mead search
    from the best grid point (to about 1 mm); the best centres are then planned in full
    (``make_plan``, moves included) until one passes every check. The range
    keeps the sample in front of the robot's base.

    Returns
    -------
    dict with ``centre_mm``, ``worst_margin_deg`` (of the full plan), and
    ``evaluated`` (centres scored).

    Raises
    ------
    ValueError
        If no centre in the range gives a plan that passes.
    """
    score = _CentreScore(cfg, y_mm)
    xs = np.arange(x_range_mm[0], x_range_mm[1] + 1e-9, grid_mm)
    zs = np.arange(z_range_mm[0], z_range_mm[1] + 1e-9, grid_mm)
    for i, x in enumerate(xs):
        for z in zs:
            score(float(x), float(z))
        if progress:
            progress(i + 1, len(xs))
    top = max(score.results)
    if np.isfinite(top[0]):
        _simplex(score, top[1:], x_range_mm, z_range_mm, grid_mm / 2)
    for s, x, z in sorted(score.results, reverse=True)[:20]:
        if not np.isfinite(s):
            break
        try:
            plan = make_plan(score.config(x, z))
        except ValueError:
            continue
        return {
            "centre_mm": [round(x, 1), y_mm, round(z, 1)],
            "worst_margin_deg": float(np.degrees(plan.ik.margin.min())),
            "evaluated": len(score.results),
        }
    raise ValueError("no centre in the searched range gives a plan that passes every check")
