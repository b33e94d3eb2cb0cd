"""Few-capture plans: the (camera pose, bulb) captures a PCA prior's fill needs most, in
the least robot time.

A capture is one camera stop and one bulb of the arch; its ROI gives one BRDF sample per
channel, in one cell of the MERL cube (a pair and its reciprocal share the cell). The
candidates are the camera stops of a fine grid over the configured hemisphere that the
robot reaches with a wrist and joint margin of at least ``MIN_MARGIN_DEG`` and without a
collision, each with every bulb the schedule allows there.

The choice (``design_captures``) is greedy and Bayesian: the fill solves a ridge problem
for the first ``k`` coefficients of the prior (``robogonio.brdf.pca.reconstruct``), whose
posterior covariance after the captures' rows ``A`` is ``s^2 (A^T A + eta I)^-1``. The
prior's basis is its components scaled by their singular values, so the ``N`` training
columns (three channels of each material) have coefficients of mean square ``1 / N``; the
ridge's prior ``N(0, s^2 / eta)`` is that at ``s^2 = eta / N``, the noise it implies. Each step
takes the capture that lowers the expected squared error over the cube's cells (``trace(P
Sigma P^T)``, P the prior's components) the most per second of robot time: a bulb at a stop
already chosen costs its switch and image; a new stop costs its move and settle as well.
The chosen stops are then visited in a short tour (nearest neighbour, then 2-opt, on the
modeled joint-move times), all their bulbs at each; a move the plan's safety check refuses
is left out of the next tour (``toured_plan``).

A highlight pass (``highlight_pass``) continues the same design with only the highlight's
cells counting (``theta_h`` under ``HIGHLIGHT_DEG``), within a budget of robot time.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np

from robogonio.config import RigConfig
from robogonio.errors import ParameterError
from robogonio.plan.arms import kinematics_for
from robogonio.plan.kinematics import move_time_s, stop_margins
from robogonio.plan.schedule import allowed_pairs
from robogonio.plan.trajectory import Stops, hemisphere_stops

__all__ = [
    "CANDIDATE_STEP_DEG",
    "HIGHLIGHT_DEG",
    "MIN_MARGIN_DEG",
    "CaptureDesign",
    "GreedyDesign",
    "candidate_rows",
    "candidate_stops",
    "design_captures",
    "highlight_cells",
    "highlight_pass",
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
        capture joined, in the order chosen (a highlight pass's captures: of the highlight).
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
    A rig's grid is worked out once per process (the reach and collision tests of every
    stop take seconds) and handed out as copies.
    """
    stops, joints = _candidate_stops(cfg, float(step_deg))
    return _subset(stops, np.arange(len(stops))), joints.copy()


@functools.lru_cache(maxsize=4)
def _candidate_stops(cfg: RigConfig, step_deg: float):
    from robogonio.plan.planner import collision_test

    stops = hemisphere_stops(cfg.hemisphere.with_step(step_deg))
    kin = kinematics_for(cfg.robot)
    cam2base = cfg.hemisphere.sample2base @ stops.cam2sample
    roll = np.radians(cfg.robot.roll_step_deg)
    margin, joints = stop_margins(
        kin, cam2base, cfg.camera.cam2flange, roll, collides=collision_test(kin, cfg)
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


def candidate_rows(prior, cfg: RigConfig, stops: Stops):
    """The allowed (stop, bulb) pairs of the candidates and the prior's row of each."""
    from robogonio.brdf.pca import prior_rows

    keep, _, wi = allowed_pairs(cfg, stops.wo)
    s, b = np.nonzero(keep)
    rows = prior_rows(prior, wi[b], stops.wo[s])
    ok = rows >= 0
    return s[ok], b[ok], rows[ok]


class GreedyDesign:
    """The greedy design's state: the candidates' rows of the prior, the posterior
    covariance of the coefficients, the objective's matrix, what is chosen and the cost.
    """

    def __init__(self, prior, cfg: RigConfig, k: int, step_deg: float, cells=None):
        from robogonio.brdf.pca import ETA

        self.stops, self.joints = candidate_stops(cfg, step_deg)
        self.s, self.b, self.rows = candidate_rows(prior, cfg, self.stops)
        P = np.asarray(prior.pcs[:k], float)  # (k, m)
        self.A = np.ascontiguousarray(P[:, self.rows].T)  # (candidates, k)
        Q = P if cells is None else P[:, cells]  # the cells whose error counts
        self.M, self.m = Q @ Q.T, Q.shape[1]
        self.Sigma = np.eye(k) / ETA
        self.noise2 = ETA / (3 * max(1, len(prior.names)))  # s^2: the training columns' scale
        self.stop_cost = _stop_cost_s(cfg, self.joints, self.stops.wo)
        self.capture_cost = _capture_cost_s(cfg)
        self.used = np.zeros(len(self.s), bool)
        self.at_stop = np.zeros(len(self.stops), bool)

    def expected_rms(self) -> float:
        """sqrt(s^2 trace(Sigma M) / m): the expected RMS error of the mapped cells counted
        (``s^2 = eta / N``, module docstring).
        """
        return float(np.sqrt(self.noise2 * max(np.sum(self.Sigma * self.M), 0.0) / self.m))

    def take(self, j: int) -> None:
        """Candidate ``j`` joins the captures: the posterior's rank-one update."""
        a = self.Sigma @ self.A[j]
        self.Sigma -= np.outer(a, a) / (1.0 + self.A[j] @ a)
        self.used[j], self.at_stop[self.s[j]] = True, True

    def step(self) -> tuple[int, float]:
        """The candidate that lowers the expected error most per second, and its cost."""
        U = self.A @ self.Sigma
        gain = np.einsum("ij,ij->i", U @ self.M, U) / (1.0 + np.einsum("ij,ij->i", U, self.A))
        c = self.capture_cost + np.where(self.at_stop[self.s], 0.0, self.stop_cost)
        best = int(np.argmax(np.where(self.used, -np.inf, gain / c)))
        return best, float(c[best])

    def design(self, chosen, rms, cost, n_lights: int) -> CaptureDesign:
        """The ``CaptureDesign`` of the candidates ``chosen``, with their costs and errors."""
        picked = np.unique(self.s[chosen])
        keep = np.zeros((len(picked), n_lights), bool)
        keep[np.searchsorted(picked, self.s[chosen]), self.b[chosen]] = True
        return CaptureDesign(
            stops=_subset(self.stops, picked),
            keep=keep,
            expected_rms=np.array(rms),
            cost_s=np.array(cost),
            candidates=len(self.s),
            joints=self.joints[picked],
        )


def design_captures(
    prior, cfg: RigConfig, n: int, step_deg: float = CANDIDATE_STEP_DEG, progress=None
) -> CaptureDesign:
    """Choose ``n`` captures for the prior's fill (module docstring) and order them."""
    if not 1 <= int(n) <= 2000:
        raise ParameterError(f"the number of captures must be 1 to 2000, got {n}", "captures")
    n = int(n)
    g = GreedyDesign(prior, cfg, min(n, prior.k), step_deg)
    if len(g.s) < n:
        raise ValueError(f"only {len(g.s)} captures are possible on this rig, {n} asked")
    chosen, rms, cost = [], [], []
    for t in range(n):
        best, c = g.step()
        g.take(best)
        chosen.append(best)
        cost.append(c)
        rms.append(g.expected_rms())
        if progress:
            progress(t + 1, n)
    return g.design(chosen, rms, cost, cfg.lights.count)


#: The highlight: the cells within this half-angle of the mirror direction (theta_h).
HIGHLIGHT_DEG = 10.0


def highlight_cells(prior, deg: float = HIGHLIGHT_DEG) -> np.ndarray:
    """The prior's rows (indices) of the cells with ``theta_h`` under ``deg``."""
    from robogonio.brdf.merl import MERL_SHAPE

    i = np.unravel_index(prior.flat, MERL_SHAPE)[0]
    theta_h = ((i + 0.5) / MERL_SHAPE[0]) ** 2 * 90.0  # MERL's square-root bins, deg
    return np.flatnonzero(theta_h < deg)


def highlight_pass(
    prior, cfg: RigConfig, n: int, minutes: float, step_deg: float = CANDIDATE_STEP_DEG
) -> CaptureDesign:
    """``n`` captures chosen for the whole cube (``design_captures``), then more where the
    reconstruction of the highlight (``highlight_cells``) is least certain under the
    prior, until ``minutes`` of modeled robot time are spent (Dupuy and Jakob's point:
    sample where the BRDF concentrates its energy).
    """
    if not (np.isfinite(minutes) and minutes >= 0):
        raise ParameterError(
            f"the highlight's robot time must be a number of minutes >= 0, got {minutes}",
            "highlight_minutes",
        )
    k = min(prior.k, 2 * int(n))
    g = GreedyDesign(prior, cfg, k, step_deg)
    chosen, rms, cost = [], [], []
    for _ in range(int(n)):
        best, c = g.step()
        g.take(best)
        chosen.append(best)
        cost.append(c)
        rms.append(g.expected_rms())
    whole = (g.M, g.m)
    P = np.asarray(prior.pcs[:k], float)[:, highlight_cells(prior)]
    g.M, g.m = P @ P.T, P.shape[1]  # from here on only the highlight's error counts
    budget = 60.0 * float(minutes)
    while not g.used.all():
        best, c = g.step()
        if c > budget:
            break
        budget -= c
        g.take(best)
        chosen.append(best)
        cost.append(c)
        rms.append(g.expected_rms())
    g.M, g.m = whole
    return g.design(chosen, rms, cost, cfg.lights.count)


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


def plan_captures(cfg: RigConfig, n: int, prior, highlight_minutes: float = 0.0, progress=None):
    """A checked few-capture plan of ``n`` captures for ``prior`` (``design_captures``;
    with ``highlight_minutes``, ``highlight_pass``), captured stop by stop in a short tour;
    the plan and the design (in the tour's order). ``progress(done, n)`` after each capture
    chosen.
    """
    import dataclasses

    cfg = cfg.replace(schedule=dataclasses.replace(cfg.schedule, order="per-stop"))
    if highlight_minutes:
        design = highlight_pass(prior, cfg, n, highlight_minutes)
    else:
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
