"""Robot kinematics and inverse kinematics of the camera stops.

Every arm is a ``Kinematics`` (the protocol below), built from the rig by
``robogonio.plan.arms.kinematics_for``. ``OPWKinematics`` is the OPW family (the ABB IRB
1600): forward and inverse kinematics from ``py-opw-kinematics`` (analytic OPW solver, all
eight branches), singularity margin ``|q5|``. The UR family is
``robogonio.plan.ur_kinematics``.

For every stop this module picks the camera roll about its optical axis and the IK branch
that keep the joint-limit margin and the arm's singularity margin largest, checks the choice
with forward kinematics, and names the stops that cannot be reached.

Joint angles are radians inside the code, ``(..., 6)`` arrays.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Protocol

import numpy as np
from py_opw_kinematics import KinematicModel, Robot
from scipy.spatial.transform import RigidTransform

from robogonio.config import RobotConfig
from robogonio.frames import invert_transform, transform_from_rotation

__all__ = [
    "Checks",
    "IKSolution",
    "Kinematics",
    "OPWKinematics",
    "UnreachableError",
    "move_time_s",
    "roll_about_z",
    "solve_stops",
    "turn_variants",
]

#: Largest accepted FK(IK(pose)) position error, mm.
FK_CHECK_TOL_MM = 1e-6
#: A stop may give up this much margin (radians) for a shorter move from the previous stop,
#: never below the plan's worst margin.
MARGIN_SLACK = np.radians(5.0)


class UnreachableError(ValueError):
    """Some stops have no IK solution inside the joint limits."""

    def __init__(self, message: str, stops: np.ndarray, by_collision: bool = False):
        super().__init__(message)
        self.stops = stops
        #: True when every listed stop is within the joint limits but each of its
        #: solutions collides.
        self.by_collision = by_collision


def _wrap(q):
    """Angles wrapped to (-pi, pi]."""
    return np.pi - np.mod(np.pi - q, 2 * np.pi)


class Kinematics(Protocol):
    """What the planner, the safety check, the motion model and the twin need of an arm.

    Attributes: ``family`` (its solver family's name), ``model`` (the rig's model name),
    ``limits`` (6, 2) radians, ``n_branches`` (the IK solutions' slots), ``turn_joints``
    (joints whose whole-turn equivalents are separate candidates), ``length_keys`` (the
    parameters a length error perturbs), ``params`` (every kinematic parameter, mm and
    radians), ``wrist_mm`` (from the flange back to the wrist point checked by safety),
    ``link_lengths`` and ``link_kinds`` (the checked links' nominal lengths, mm, and
    ``"link"`` or ``"wrist"``: which radius of the rig they take), ``margin_slack`` (how
    much margin a stop may give up for a shorter move, radians), ``plan_branches`` (the
    IK slots a plan may use).
    """

    family: str
    model: str
    limits: np.ndarray
    n_branches: int
    turn_joints: tuple
    length_keys: tuple
    params: dict
    wrist_mm: float
    link_lengths: tuple
    link_kinds: tuple
    margin_slack: float
    plan_branches: tuple

    def forward(self, q) -> np.ndarray:
        """Flange poses (..., 4, 4) of joints (..., 6)."""

    def branches(self, flange2base) -> np.ndarray:
        """Every IK solution of poses (n, 4, 4) in its slot: (n, n_branches, 6), NaN rows."""

    def link_segments(self, q) -> np.ndarray:
        """The checked links (..., len(link_lengths), 2, 3), mm."""

    def singularity_margin(self, q) -> np.ndarray:
        """Distance to the arm's singularities, radians, (...)."""

    def limit_margin(self, q) -> np.ndarray:
        """Smallest distance of any joint to its limits, radians, (...)."""

    def joint_margins(self, q) -> np.ndarray:
        """Distance of each joint to its nearer limit, radians, (..., 6)."""

    def with_parameters(self, overrides: dict) -> Kinematics:
        """The same arm with other kinematic parameters (the twin's perturbed arm)."""


class OPWKinematics:
    """OPW kinematics of a robot configuration.

    Parameters
    ----------
    robot : RobotConfig
        Link parameters, joint offsets and limits.
    overrides : dict, optional
        Overrides of the OPW link parameters (``a1``, ``a2``, ``b``, ``c1`` .. ``c4``, mm)
        and of the joint ``offsets`` (radians), used by the twin for perturbed links.
    """

    family = "opw"
    n_branches = 8
    #: J4 and J6 of the IRB 1600 turn further than one revolution.
    turn_joints = (3, 5)
    #: The link parameters the twin perturbs by a length error (``b`` is kept).
    length_keys = ("a1", "a2", "c1", "c2", "c3", "c4")
    #: The checked links: the lower arm (J2 to J3) and the upper arm (J3 to the wrist).
    link_kinds = ("link", "link")
    margin_slack = MARGIN_SLACK
    plan_branches = tuple(range(8))

    def __init__(self, robot: RobotConfig, overrides: dict | None = None):
        self._robot_config = robot
        self.model = robot.model
        p = {
            "a1": robot.a1_mm,
            "a2": robot.a2_mm,
            "b": robot.b_mm,
            "c1": robot.c1_mm,
            "c2": robot.c2_mm,
            "c3": robot.c3_mm,
            "c4": robot.c4_mm,
            "offsets": tuple(np.radians(robot.offsets_deg)),
        }
        p.update(overrides or {})
        self.params = p
        self.limits = robot.joint_limits
        model = KinematicModel(
            a1=p["a1"],
            a2=p["a2"],
            b=p["b"],
            c1=p["c1"],
            c2=p["c2"],
            c3=p["c3"],
            c4=p["c4"],
            offsets=tuple(p["offsets"]),
            flip_axes=(False,) * 6,
        )
        self._robot = Robot(model, degrees=False)

    def with_parameters(self, overrides: dict) -> OPWKinematics:
        """The same arm with other link parameters or joint offsets."""
        return OPWKinematics(self._robot_config, overrides)

    @property
    def wrist_mm(self) -> float:
        """From the flange back to the wrist centre (``c4``), mm."""
        return float(self.params["c4"])

    @property
    def link_lengths(self) -> tuple:
        """Nominal lengths of the checked links (``c2``, ``c3``), mm."""
        return (self.params["c2"], self.params["c3"])

    def link_segments(self, q) -> np.ndarray:
        """The lower arm (J2 to J3 axis) and the upper arm (J4 origin to the wrist centre)
        as segments (..., 2, 2, 3), mm.
        """
        jp = self.joint_positions(q)
        return np.stack([jp[..., [1, 2], :], jp[..., [3, 4], :]], -3)

    def singularity_margin(self, q) -> np.ndarray:
        """``|q5|``: the distance to the wrist singularity, radians."""
        return np.abs(np.asarray(q, dtype=float)[..., 4])

    def forward(self, q) -> np.ndarray:
        """Flange poses ``flange2base`` (..., 4, 4) for joints (..., 6), radians."""
        q = np.asarray(q, dtype=float)
        if q.shape[-1] != 6:
            raise ValueError(f"joints must have shape (..., 6), got {q.shape}")
        flat = np.ascontiguousarray(q.reshape(-1, 6))
        T = self._robot.batch_forward(flat).as_matrix()
        return T.reshape((*q.shape[:-1], 4, 4))

    def joint_positions(self, q) -> np.ndarray:
        """Origins of J1..J5 and the flange, base frame, shape (..., 6, 3), mm.

        J2 and J3 are on their axes, J5 is the wrist centre.
        """
        q = np.asarray(q, dtype=float)
        flat = np.ascontiguousarray(q.reshape(-1, 6))
        P = self._robot.batch_joint_poses(flat).as_matrix().reshape(-1, 6, 4, 4)
        return P[..., :3, 3].reshape((*q.shape[:-1], 6, 3))

    def branches(self, flange2base) -> np.ndarray:
        """All eight IK branches of each pose, joints wrapped to (-pi, pi].

        Parameters
        ----------
        flange2base : ndarray, shape (n, 4, 4)

        Returns
        -------
        joints : ndarray, shape (n, 8, 6)
            NaN rows where a branch does not exist. Limits are not applied.
        """
        T = np.asarray(flange2base, dtype=float).reshape(-1, 4, 4)
        res = self._robot.reach(RigidTransform.from_matrix(T))
        return _wrap(res.joints)

    def limit_margin(self, q) -> np.ndarray:
        """Smallest distance of any joint to its limits, radians, shape (...).

        Negative outside the limits, NaN where ``q`` is NaN.
        """
        q = np.asarray(q, dtype=float)
        lo, hi = self.limits[:, 0], self.limits[:, 1]
        return np.minimum(q - lo, hi - q).min(axis=-1)

    def joint_margins(self, q) -> np.ndarray:
        """Distance of each joint to its nearer limit, radians, shape (..., 6)."""
        q = np.asarray(q, dtype=float)
        return np.minimum(q - self.limits[:, 0], self.limits[:, 1] - q)


def roll_about_z(angle) -> np.ndarray:
    """Rotations about the local z axis (a camera's optical axis), shape (..., 4, 4)."""
    a = np.asarray(angle, dtype=float)
    c, s = np.cos(a), np.sin(a)
    z, o = np.zeros_like(a), np.ones_like(a)
    R = np.stack([np.stack([c, -s, z], -1), np.stack([s, c, z], -1), np.stack([z, z, o], -1)], -2)
    return transform_from_rotation(R)


def move_time_s(q_from, q_to, speed, accel) -> np.ndarray:
    """Duration of synchronised joint moves with trapezoidal axis profiles.

    Parameters
    ----------
    q_from, q_to : ndarray, shape (..., 6)
        Start and end joints, radians.
    speed, accel : ndarray, shape (6,)
        Axis speed (rad/s) and acceleration (rad/s^2).

    Returns
    -------
    t : ndarray, shape (...)
        Time of the slowest axis, s.
    """
    d = np.abs(np.asarray(q_to, float) - np.asarray(q_from, float))
    v, a = np.asarray(speed, float), np.asarray(accel, float)
    t = np.where(d < v * v / a, 2.0 * np.sqrt(d / a), d / v + v / a)
    return t.max(axis=-1)


@dataclass(frozen=True)
class IKSolution:
    """Chosen joints of every stop.

    Attributes
    ----------
    joints : ndarray, shape (n, 6)
        Joint angles, radians.
    roll : ndarray, shape (n,)
        Camera roll about its optical axis applied to the stop, radians.
    branch : ndarray, shape (n,)
        IK branch slot of the solution (0 .. n_branches - 1).
    cam2base, flange2base : ndarray, shape (n, 4, 4)
        Camera and flange poses including the roll, mm.
    wrist_margin : ndarray, shape (n,)
        The arm's singularity margin (``|q5|`` for the OPW family), radians.
    limit_margin : ndarray, shape (n,)
        Smallest distance of any joint to its limit, radians.
    fk_error_mm : ndarray, shape (n,)
        Position error of forward kinematics of the chosen joints.
    """

    joints: np.ndarray
    roll: np.ndarray
    branch: np.ndarray
    cam2base: np.ndarray
    flange2base: np.ndarray
    wrist_margin: np.ndarray
    limit_margin: np.ndarray
    fk_error_mm: np.ndarray

    @property
    def margin(self) -> np.ndarray:
        """The per-stop figure that is maximised: ``min(singularity margin, limit margin)``,
        radians.
        """
        return np.minimum(self.wrist_margin, self.limit_margin)


def turn_variants(q, joints=(3, 5)):
    """Add the whole-turn equivalents ``q_j +- 2 pi`` of ``joints`` (default J4 and J6) of
    candidates (..., c, 6).

    J4 and J6 of the IRB 1600 (and most joints of a UR arm) turn further than one
    revolution, so a pose has several joint solutions that differ by whole turns; keeping
    them lets the path continue past +-180 deg instead of flipping the wrist. Variants
    outside the limits are kept (they score -inf).
    """
    shifts = np.array([-2 * np.pi, 0.0, 2 * np.pi])
    grids = np.meshgrid(*[shifts] * len(joints), indexing="ij")
    delta = np.zeros((3 ** len(joints), 6))
    for j, g in zip(joints, grids, strict=True):
        delta[:, j] = g.ravel()
    out = q[..., :, None, :] + delta  # (..., c, 3^k, 6)
    return out.reshape((*q.shape[:-2], -1, 6))


def _candidates(kin: Kinematics, cam2base, cam2flange, rolls):
    """Joints (n, R*8, 6), roll and branch slot of every roll and IK branch of every stop."""
    n = len(cam2base)
    flange2cam = invert_transform(cam2flange)
    flange_r = cam2base[:, None] @ roll_about_z(rolls)[None] @ flange2cam  # (n, R, 4, 4)
    b = kin.n_branches
    q = kin.branches(flange_r.reshape(-1, 4, 4))
    q[:, [k for k in range(b) if k not in kin.plan_branches]] = np.nan
    q = q.reshape(n, len(rolls) * b, 6)
    return q, np.repeat(rolls, b), np.tile(np.arange(b), len(rolls))


def candidate_scores(kin: Kinematics, q) -> np.ndarray:
    """``min(singularity margin, limit margin)`` of candidate joints, -inf where unusable."""
    lm = kin.limit_margin(q)
    s = np.minimum(kin.singularity_margin(q), lm)
    return np.where(np.isfinite(s) & (lm >= 0), s, -np.inf)


def _unreachable(bad, n: int, labels, reachable) -> UnreachableError:
    """The error that lists the stops ``bad`` of ``n`` as out of reach: those no solution
    reaches within the joint limits, then those whose every solution collides.
    """

    def named(idx):
        return ", ".join(labels[i] if labels is not None else f"stop {i}" for i in idx)

    limits, collide = bad[~reachable[bad]], bad[reachable[bad]]
    parts = []
    if len(limits):
        parts.append(f"{limits.size} of {n} stops cannot be reached within the joint limits: "
                     + named(limits))  # fmt: skip
    if len(collide):
        parts.append(f"{collide.size} {'more ' if len(limits) else f'of {n} '}stops cannot be "
                     "reached without a collision: " + named(collide))  # fmt: skip
    return UnreachableError("; ".join(parts), bad, by_collision=not len(limits))


def _usable_scores(kin: Kinematics, q, cam2base, rolls, usable=None) -> np.ndarray:
    """``candidate_scores`` of candidates (n, R*8, 6), -inf at the rolls ``usable`` refuses."""
    score = candidate_scores(kin, q)
    if usable is None:
        return score
    seen = usable(cam2base[:, None] @ roll_about_z(rolls)[None])  # (n, R)
    return np.where(np.repeat(seen, kin.n_branches, axis=1), score, -np.inf)


def _drop_colliding(score, q, collides):
    """Scores with -inf for usable candidates that collide at the stop."""
    ok = np.isfinite(score)
    hit = np.zeros_like(ok)
    hit[ok] = collides(q[ok])
    return np.where(hit, -np.inf, score)


def stop_margins(
    kin: Kinematics, cam2base, cam2flange, roll_step: float, collides=None
) -> tuple[np.ndarray, np.ndarray]:
    """Best achievable margin ``min(singularity margin, limit margin)`` of each stop and its
    joints.

    Returns
    -------
    margin : ndarray, shape (n,)
        Radians; -inf where no roll and branch reaches the stop within the
        limits (and, with ``collides``, without a collision at the stop).
    joints : ndarray, shape (n, 6)
        The joints of that best candidate, radians; NaN where there is none.
    """
    rolls = np.arange(0.0, 2 * np.pi - 1e-9, roll_step)
    q, _, _ = _candidates(kin, np.asarray(cam2base, float), cam2flange, rolls)
    score = candidate_scores(kin, q)
    if collides is not None:
        score = _drop_colliding(score, q, collides)
    k = score.argmax(axis=1)
    best = score[np.arange(len(q)), k]
    return best, np.where(np.isfinite(best)[:, None], q[np.arange(len(q)), k], np.nan)


def _path_choice(q, score, best, speed, accel, slack=MARGIN_SLACK, move_collides=None):
    """The candidate of each stop: within ``slack`` of its best margin (never below
    the plan's worst stop), the shortest move from the previous stop's choice; with
    ``move_collides(q_from, q_to) -> bool``, the shortest move that does not collide, from
    any usable candidate if every one within the slack does (the shortest of all when every
    move collides: the plan's check then names it).
    """
    n = len(q)
    threshold = np.maximum(best - slack, np.minimum(best, best.min()))
    choice = np.empty(n, dtype=int)
    prev = None
    for i in range(n):
        ok = np.flatnonzero(score[i] >= threshold[i] - 1e-12)
        if prev is None:
            k = ok[np.argmax(score[i, ok] - 1e-6 * np.abs(q[i, ok]).sum(axis=-1))]
        else:
            k = _shortest(prev, q[i], score[i], ok, speed, accel)[0]
            if move_collides is not None:
                # Every move within the slack collides: give up more margin (the plan
                # reports its worst).
                usable = np.flatnonzero(np.isfinite(score[i]))
                wider = _shortest(prev, q[i], score[i], np.setdiff1d(usable, ok), speed, accel)
                order = [*_shortest(prev, q[i], score[i], ok, speed, accel), *wider]
                k = next((c for c in order if not move_collides(prev, q[i, c])), k)
        choice[i] = k
        prev = q[i, k]
    return choice


def _shortest(prev, q, score, idx, speed, accel) -> np.ndarray:
    """The candidates ``idx`` of one stop, shortest move from ``prev`` first."""
    if not len(idx):
        return idx
    t = move_time_s(prev, q[idx], speed, accel)
    return idx[np.argsort(t - 1e-6 * score[idx], kind="stable")]


@dataclass(frozen=True)
class Checks:
    """The collision tests a path choice honours: ``stop(joints (m, 6)) -> bool (m,)`` at
    the stops, and ``move(q_from, q_to) -> bool`` of the joint move between two.
    """

    stop: Callable
    move: Callable | None = None


def _fk_check(kin: Kinematics, joints, flange2base) -> np.ndarray:
    """Forward kinematics of the chosen joints against the flange poses asked for: the
    position error per stop, mm (an error past ``FK_CHECK_TOL_MM`` is a bug, raised).
    """
    fk = kin.forward(joints)
    err = np.linalg.norm(fk[:, :3, 3] - flange2base[:, :3, 3], axis=-1)
    rot_err = np.abs(fk[:, :3, :3] - flange2base[:, :3, :3]).max(axis=(1, 2))
    if err.max() > FK_CHECK_TOL_MM or rot_err.max() > 1e-9:
        i = int(np.argmax(err))
        raise RuntimeError(f"forward kinematics check failed at stop {i}: {err[i]:.3g} mm")
    return err


def solve_stops(
    kin: Kinematics,
    cam2base,
    cam2flange,
    roll_step: float,
    axes,
    labels=None,
    collides=None,
    usable=None,
) -> IKSolution:
    """Choose roll and IK branch for every stop, in path order.

    Each stop first gets its best achievable margin ``min(singularity margin, limit margin)``
    over the rolls ``0, roll_step, ...``, the IK branches and the whole-turn equivalents of
    the arm's turning joints. Within the arm's ``margin_slack`` of that best (but never below
    the plan's worst stop) the candidate with the shortest move from the previous stop is
    taken, so the path does not flip wrist configurations without need.

    Parameters
    ----------
    kin : Kinematics
    cam2base : ndarray, shape (n, 4, 4)
        Camera poses at roll 0, mm.
    cam2flange : ndarray, shape (4, 4)
        Camera mounting, mm.
    roll_step : float
        Step of the roll search, radians.
    axes : (speed, accel), ndarrays of shape (6,)
        Axis speeds (rad/s) and accelerations (rad/s^2) for the move-time tie-break.
    labels : sequence of str, optional
        A name per stop for the error message.
    collides : callable or Checks, optional
        ``collides(joints (m, 6)) -> bool (m,)``: candidates for which it is True are not
        used (a collision at the stop). A ``Checks`` adds the moves' test (``_path_choice``).
    usable : callable, optional
        ``usable(cam2base (n, R, 4, 4)) -> bool (n, R)``: the camera poses at each roll
        that may be used (a calibration view that must see its whole board); the others
        are not.

    Raises
    ------
    UnreachableError
        Listing every stop with no solution inside the joint limits.
    """
    cam2base = np.asarray(cam2base, float)
    n = len(cam2base)
    checks = collides if isinstance(collides, Checks) else Checks(collides)
    collides = checks.stop
    rolls = np.arange(0.0, 2 * np.pi - 1e-9, roll_step)
    q0, roll0, branch0 = _candidates(kin, cam2base, cam2flange, rolls)
    s0 = _usable_scores(kin, q0, cam2base, rolls, usable)
    reachable = np.isfinite(s0.max(axis=1))
    if collides is not None:
        # Whole-turn equivalents of J4 and J6 are the same physical pose: test each pose once.
        s0 = _drop_colliding(s0, q0, collides)
    q = turn_variants(q0, kin.turn_joints)
    k = 3 ** len(kin.turn_joints)
    roll_of, branch_of = np.repeat(roll0, k), np.repeat(branch0, k)
    score = np.where(np.repeat(np.isfinite(s0), k, axis=1), candidate_scores(kin, q), -np.inf)
    best = score.max(axis=1)
    bad = np.flatnonzero(~np.isfinite(best))
    if bad.size:
        raise _unreachable(bad, n, labels, reachable)
    slack = getattr(kin, "margin_slack", MARGIN_SLACK)
    choice = _path_choice(q, score, best, *axes, slack, checks.move)
    joints = q[np.arange(n), choice]
    roll = roll_of[choice]
    cam2base_r = cam2base @ roll_about_z(roll)
    flange2base = cam2base_r @ invert_transform(cam2flange)
    err = _fk_check(kin, joints, flange2base)
    return IKSolution(
        joints=joints,
        roll=roll,
        branch=branch_of[choice],
        cam2base=cam2base_r,
        flange2base=flange2base,
        wrist_margin=kin.singularity_margin(joints),
        limit_margin=kin.limit_margin(joints),
        fk_error_mm=err,
    )
