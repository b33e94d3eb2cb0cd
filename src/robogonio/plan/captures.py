"""Few-capture plans: the (camera pose, bulb) captures a PCA prior's fill needs most, in
the least robot time.

A capture is one camera stop and one bulb of the arch; its ROI gives one BRDF sample per
channel, in one cell of the MERL cube (a pair and its reciprocal share the cell). The
candidates are the camera stops of a fine grid over the configured hemisphere that the
robot reaches with a wrist and joint margin of at least ``MIN_MARGIN_DEG`` and without a
collision, each with every bulb the schedule allows there.

The choice (``design_captures``) is greedy and Bayesian: the fill solves a ridge problem
for the first ``k`` coefficients of the prior (``robogonio.brdf.pca.reconstruct``), whose
posterior covariance after the captures' rows ``A`` is ``(A^T A + eta I)^-1``. Each step
takes the capture that lowers the expected squared error over the cube's cells (``trace(P
Sigma P^T)``, P the prior's components) the most per second of robot time: a bulb at a stop
already chosen costs its switch and image; a new stop costs its move and settle as well.
The chosen stops are then visited in a short tour (nearest neighbour, then 2-opt, on the
modeled joint-move times), all their bulbs at each.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from robogonio.config import RigConfig
from robogonio.plan.kinematics import Kinematics, move_time_s, stop_margins
from robogonio.plan.lights import light_elevations, light_positions
from robogonio.plan.schedule import capture_pairs
from robogonio.plan.trajectory import Stops, hemisphere_stops

__all__ = [
    "CANDIDATE_STEP_DEG",
    "MIN_MARGIN_DEG",
    "CaptureDesign",
    "candidate_stops",
    "design_captures",
    "plan_captures",
    "short_tour",
    "toured_plan",
]

#: Grid step of the candidate camera stops, deg.
CANDIDATE_STEP_DEG = 2.5
#: Least wrist and joint margin of a candidate stop, deg (a stop near the wrist singularity
#: or a limit is reachable but slow and fragile to plan).
MIN_MARGIN_DEG = 5.0


@dataclass(frozen=True)
class CaptureDesign:
    """What ``design_captures`` chose.

    Attributes
    ----------
    stops : Stops
        The chosen camera stops (in the tour's order after ``plan_captures``).
    keep : ndarray of bool, shape (n_stops, n_lights)
        The bulbs captured at each stop.
    expected_rms : ndarray, shape (N,)
        The prior's expected RMS error of the mapped cube (about the log error) after each
        capture joined, in the order chosen.
    cost_s : ndarray, shape (N,)
        The modeled robot time each capture added when it was chosen, s.
    candidates : int
        Candidate captures considered.
    joints : ndarray, shape (n_stops, 6)
        Each stop's best joints (for the tour).
    """

    stops: Stops
    keep: np.ndarray
    expected_rms: np.ndarray
    cost_s: np.ndarray
    candidates: int
    joints: np.ndarray

    def reordered(self, order) -> CaptureDesign:
        """The design with its stops in ``order``."""
        import dataclasses

        order = np.asarray(order, int)
        stops = _subset(self.stops, order)
        return dataclasses.replace(
            self, stops=stops, keep=self.keep[order], joints=self.joints[order]
        )

    @property
    def captures(self) -> int:
        """Captures chosen."""
        return int(self.keep.sum())

    def to_dict(self) -> dict:
        """The design's figures for plan.json."""
        return {
            "captures": self.captures,
            "stops": len(self.stops),
            "candidates": self.candidates,
            "expected_rms_first_last": [float(self.expected_rms[0]), float(self.expected_rms[-1])],
        }


def candidate_stops(cfg: RigConfig, step_deg: float = CANDIDATE_STEP_DEG):
    """The stops of a ``step_deg`` grid over the hemisphere that the robot reaches with at
    least ``MIN_MARGIN_DEG`` of margin and without a collision; their best joints (n, 6).
    """
    from robogonio.plan.planner import _collision_test

    stops = hemisphere_stops(cfg.hemisphere.with_step(step_deg))
    kin = Kinematics(cfg.robot)
    cam2base = cfg.hemisphere.sample2base @ stops.cam2sample
    roll = np.radians(cfg.robot.roll_step_deg)
    margin, joints = stop_margins(
        kin, cam2base, cfg.camera.cam2flange, roll, collides=_collision_test(kin, cfg)
    )
    ok = np.flatnonzero(margin >= np.radians(MIN_MARGIN_DEG))
    if not len(ok):
        raise ValueError(
            f"no stop of the {step_deg} deg grid is reached with {MIN_MARGIN_DEG} deg of "
            "margin: check [hemisphere] and [robot]"
        )
    return _subset(stops, ok), joints[ok]


def _subset(stops: Stops, idx) -> Stops:
    idx = np.asarray(idx, int)
    return Stops(stops.elevation[idx], stops.azimuth[idx], stops.cam2sample[idx])


def _axis_limits(cfg: RigConfig):
    r = cfg.robot
    return np.radians(r.axis_speed_deg_s) * r.speed_fraction, np.radians(r.axis_accel_deg_s2)


def _stop_cost_s(cfg: RigConfig, joints, wo) -> float:
    """A new stop's modeled cost: its settle time and a typical move between stops 10 to 20
    deg apart on the hemisphere (the spacing of a few dozen stops).
    """
    speed, accel = _axis_limits(cfg)
    rng = np.random.default_rng(0)
    i, j = rng.integers(0, len(wo), (2, 4000))
    ang = np.degrees(np.arccos(np.clip(np.sum(wo[i] * wo[j], axis=1), -1, 1)))
    near = (ang > 10) & (ang < 20)
    if not near.any():
        return cfg.robot.settle_s + 2.0
    move = move_time_s(joints[i[near]], joints[j[near]], speed, accel)
    return cfg.robot.settle_s + float(np.median(move))


def _capture_cost_s(cfg: RigConfig) -> float:
    c = cfg.capture
    return c.light_switch_s + c.exposures_per_capture * (c.exposure_s + c.readout_s)


def _candidate_rows(prior, cfg: RigConfig, stops: Stops):
    """The allowed (stop, bulb) pairs of the candidates and the prior's row of each."""
    from robogonio.brdf.pca import prior_rows

    lp = light_positions(cfg.lights)
    wi = lp / np.linalg.norm(lp, axis=-1, keepdims=True)
    keep, _ = capture_pairs(
        stops.wo,
        wi,
        light_elevations(cfg.lights),
        np.radians(cfg.schedule.exclusion_deg),
        np.radians(cfg.schedule.min_light_elevation_deg),
    )
    s, b = np.nonzero(keep)
    rows = prior_rows(prior, wi[b], stops.wo[s])
    ok = rows >= 0
    return s[ok], b[ok], rows[ok]


def design_captures(
    prior, cfg: RigConfig, n: int, step_deg: float = CANDIDATE_STEP_DEG, progress=None
) -> CaptureDesign:
    """Choose ``n`` captures for the prior's fill (module docstring) and order them."""
    from robogonio.brdf.pca import ETA

    if not 1 <= int(n) <= 2000:
        raise ValueError(f"--captures must be between 1 and 2000, got {n}")
    n = int(n)
    stops, joints = candidate_stops(cfg, step_deg)
    s, b, rows = _candidate_rows(prior, cfg, stops)
    if len(s) < n:
        raise ValueError(f"only {len(s)} captures are possible on this rig, {n} asked")
    k = min(n, prior.k)
    P = np.asarray(prior.pcs[:k], float)  # (k, m)
    A = np.ascontiguousarray(P[:, rows].T)  # (candidates, k)
    M = P @ P.T
    Sigma = np.eye(k) / ETA
    stop_cost, capture_cost = _stop_cost_s(cfg, joints, stops.wo), _capture_cost_s(cfg)
    chosen, at_stop = [], np.zeros(len(stops), bool)
    used = np.zeros(len(s), bool)
    rms, cost = [], []
    m = P.shape[1]
    for t in range(n):
        U = A @ Sigma
        gain = np.einsum("ij,ij->i", U @ M, U) / (1.0 + np.einsum("ij,ij->i", U, A))
        c = capture_cost + np.where(at_stop[s], 0.0, stop_cost)
        score = np.where(used, -np.inf, gain / c)
        best = int(np.argmax(score))
        a = Sigma @ A[best]
        Sigma -= np.outer(a, a) / (1.0 + A[best] @ a)
        used[best], at_stop[s[best]] = True, True
        chosen.append(best)
        cost.append(float(c[best]))
        rms.append(float(np.sqrt(max(np.sum(Sigma * M), 0.0) / m)))  # trace(Sigma M) / m
        if progress:
            progress(t + 1, n)
    picked = np.unique(s[chosen])
    keep = np.zeros((len(picked), cfg.lights.count), bool)
    keep[np.searchsorted(picked, s[chosen]), b[chosen]] = True
    return CaptureDesign(
        stops=_subset(stops, picked),
        keep=keep,
        expected_rms=np.array(rms),
        cost_s=np.array(cost),
        candidates=len(s),
        joints=joints[picked],
    )


def short_tour(joints, cfg: RigConfig, forbidden=()) -> np.ndarray:
    """An order of the stops (their joints (n, 6)) with a short modeled move time: nearest
    neighbour from the best start, then 2-opt on the open path. ``forbidden``: pairs of
    stops ``(a, b)`` not to move between directly (a move that enters a keep-out volume).
    """
    speed, accel = _axis_limits(cfg)
    q = np.asarray(joints, float)
    n = len(q)
    D = np.array([move_time_s(q[i][None].repeat(n, 0), q, speed, accel) for i in range(n)])
    for a, b in forbidden:
        D[a, b] = D[b, a] = 1e6  # far longer than any tour: used only if nothing else is
    if n < 3:
        return np.arange(n)
    best = None
    for start in range(n):
        tour, left = [start], set(range(n)) - {start}
        while left:
            nxt = min(left, key=lambda j, i=tour[-1]: D[i, j])
            tour.append(nxt)
            left.remove(nxt)
        length = float(D[tour[:-1], tour[1:]].sum())
        if best is None or length < best[0]:
            best = (length, tour)
    tour = best[1]
    improved = True
    while improved:
        improved = False
        for i in range(1, n - 1):
            for j in range(i + 1, n):
                a, b = tour[i - 1], tour[i]
                c, d = tour[j], tour[j + 1] if j + 1 < n else None
                old = D[a, b] + (D[c, d] if d is not None else 0.0)
                new = D[a, c] + (D[b, d] if d is not None else 0.0)
                if new < old - 1e-9:
                    tour[i : j + 1] = tour[i : j + 1][::-1]
                    improved = True
    return np.array(tour, int)


def plan_captures(cfg: RigConfig, n: int, prior, progress=None):
    """A checked few-capture plan of ``n`` captures for ``prior`` (``design_captures``),
    captured stop by stop in a short tour; the plan and the design (in the tour's order).
    """
    import dataclasses

    cfg = cfg.replace(schedule=dataclasses.replace(cfg.schedule, order="per-stop"))
    design = design_captures(prior, cfg, n, progress=progress)
    return toured_plan(cfg, design)


#: Tours tried, each without the moves the previous one's check refused.
TOUR_TRIES = 10


def toured_plan(cfg: RigConfig, design: CaptureDesign):
    """``make_plan`` of the design's stops in a short tour; a move the safety check refuses
    is left out of the next tour, until one passes (``TOUR_TRIES``).
    """
    from robogonio.plan.planner import make_plan
    from robogonio.plan.safety import SafetyError

    forbidden: set = set()
    for _ in range(TOUR_TRIES):
        order = short_tour(design.joints, cfg, forbidden)
        d = design.reordered(order)
        try:
            return make_plan(cfg, stops=d.stops, captures=d.keep), d
        except SafetyError as exc:
            moves = {
                (int(order[v.stop]), int(order[v.to_stop]))
                for v in exc.violations
                if v.to_stop is not None
            }
            if not moves or moves <= forbidden:
                raise  # a stop itself, or a move no tour avoids
            forbidden |= moves
    raise SafetyError(
        f"no tour of the {len(design.stops)} stops found clear of the keep-out "
        f"volumes in {TOUR_TRIES} tries",
        [],
    )
