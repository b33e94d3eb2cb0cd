"""Robot kinematics and inverse kinematics of the camera stops.

Forward and inverse kinematics come from ``py-opw-kinematics`` (analytic OPW
solver, all eight branches). For every stop this module picks the camera roll
about its optical axis and the IK branch that keep the joint-limit margin and
the wrist-singularity margin ``|q5|`` largest, checks the choice with forward
kinematics, and names the stops that cannot be reached.

Joint angles are radians inside the code, ``(..., 6)`` arrays.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from py_opw_kinematics import KinematicModel, Robot
from scipy.spatial.transform import RigidTransform

from robogonio.config import RobotConfig
from robogonio.frames import invert_transform, transform_from_rotation

__all__ = [
    "IKSolution",
    "Kinematics",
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


class Kinematics:
    """OPW kinematics of a robot configuration.

    Parameters
    ----------
    robot : RobotConfig
        Link parameters, joint offsets and limits.
    overrides : dict, optional
        Overrides of the OPW link parameters (``a1``, ``a2``, ``b``, ``c1`` .. ``c4``, mm)
        and of the joint ``offsets`` (radians), used by the twin for perturbed links.
    """

    def __init__(self, robot: RobotConfig, overrides: dict | None = None):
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
        OPW branch slot (0..7) of the solution.
    cam2base, flange2base : ndarray, shape (n, 4, 4)
        Camera and flange poses including the roll, mm.
    wrist_margin : ndarray, shape (n,)
        ``|q5|``, radians: distance to the wrist singularity.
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
        """The per-stop figure that is maximised: ``min(|q5|, limit margin)``, radians."""
        return np.minimum(self.wrist_margin, self.limit_margin)


def turn_variants(q):
    """Add the equivalents ``q4 +- 2 pi`` and ``q6 +- 2 pi`` of candidates (..., c, 6).

    J4 and J6 of the IRB 1600 turn further than one revolution, so a pose has
    several joint solutions that differ by whole turns; keeping them lets the
    path continue past +-180 deg instead of flipping the wrist. Variants outside
    the limits are kept (they score -inf).
    """
    shifts = np.array([-2 * np.pi, 0.0, 2 * np.pi])
    d4, d6 = np.meshgrid(shifts, shifts, indexing="ij")
    delta = np.zeros((9, 6))
    delta[:, 3], delta[:, 5] = d4.ravel(), d6.ravel()
    out = q[..., :, None, :] + delta  # (..., c, 9, 6)
    return out.reshape((*q.shape[:-2], -1, 6))


def _candidates(kin: Kinematics, cam2base, cam2flange, rolls):
    """Joints (n, R*8, 6), roll and branch slot of every roll and IK branch of every stop."""
    n = len(cam2base)
    flange2cam = invert_transform(cam2flange)
    flange_r = cam2base[:, None] @ roll_about_z(rolls)[None] @ flange2cam  # (n, R, 4, 4)
    q = kin.branches(flange_r.reshape(-1, 4, 4)).reshape(n, len(rolls) * 8, 6)
    return q, np.repeat(rolls, 8), np.tile(np.arange(8), len(rolls))


def candidate_scores(kin: Kinematics, q) -> np.ndarray:
    """``min(|q5|, limit margin)`` of candidate joints, -inf where unusable."""
    lm = kin.limit_margin(q)
    s = np.minimum(np.abs(q[..., 4]), lm)
    return np.where(np.isfinite(s) & (lm >= 0), s, -np.inf)


def _unreachable(bad, n: int, labels, by_collision: bool) -> UnreachableError:
    """The error that lists the stops ``bad`` of ``n`` as out of reach."""
    names = [labels[i] if labels is not None else f"stop {i}" for i in bad]
    why = "without a collision" if by_collision else "within the joint limits"
    return UnreachableError(
        f"{bad.size} of {n} stops cannot be reached {why}: " + ", ".join(names),
        bad,
        by_collision=by_collision,
    )


def _usable_scores(kin: Kinematics, q, cam2base, rolls, usable=None) -> np.ndarray:
    """``candidate_scores`` of candidates (n, R*8, 6), -inf at the rolls ``usable`` refuses."""
    score = candidate_scores(kin, q)
    if usable is None:
        return score
    seen = usable(cam2base[:, None] @ roll_about_z(rolls)[None])  # (n, R)
    return np.where(np.repeat(seen, 8, axis=1), score, -np.inf)


def _drop_colliding(score, q, collides):
    """Scores with -inf for usable candidates that collide at the stop."""
    ok = np.isfinite(score)
    hit = np.zeros_like(ok)
    hit[ok] = collides(q[ok])
    return np.where(hit, -np.inf, score)


def stop_margins(
    kin: Kinematics, cam2base, cam2flange, roll_step: float, collides=None
) -> tuple[np.ndarray, np.ndarray]:
    """Best achievable margin ``min(|q5|, limit margin)`` of each stop and its joints.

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


def _path_choice(q, score, best, speed, accel) -> np.ndarray:
    """The candidate of each stop: within ``MARGIN_SLACK`` of its best margin (never below
    the plan's worst stop), the shortest move from the previous stop's choice.
    """
    n = len(q)
    threshold = np.maximum(best - MARGIN_SLACK, np.minimum(best, best.min()))
    choice = np.empty(n, dtype=int)
    prev = None
    for i in range(n):
        ok = np.flatnonzero(score[i] >= threshold[i] - 1e-12)
        if prev is None:
            k = ok[np.argmax(score[i, ok] - 1e-6 * np.abs(q[i, ok]).sum(axis=-1))]
        else:
            t = move_time_s(prev, q[i, ok], speed, accel)
            k = ok[np.argmin(t - 1e-6 * score[i, ok])]
        choice[i] = k
        prev = q[i, k]
    return choice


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

    Each stop first gets its best achievable margin ``min(|q5|, limit margin)``
    over the rolls ``0, roll_step, ...``, the eight branches and the whole-turn
    equivalents of J4 and J6. Within
    ``MARGIN_SLACK`` of that best (but never below the plan's worst stop) the
    candidate with the shortest move from the previous stop is taken, so the
    path does not flip wrist configurations without need.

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
    collides : callable, optional
        ``collides(joints (m, 6)) -> bool (m,)``: candidates for which it is
        True are not used (a collision at the stop itself).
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
    rolls = np.arange(0.0, 2 * np.pi - 1e-9, roll_step)
    q0, roll0, branch0 = _candidates(kin, cam2base, cam2flange, rolls)
    s0 = _usable_scores(kin, q0, cam2base, rolls, usable)
    reachable = np.isfinite(s0.max(axis=1))
    if collides is not None:
        # Whole-turn equivalents of J4 and J6 are the same physical pose: test each pose once.
        s0 = _drop_colliding(s0, q0, collides)
    q = turn_variants(q0)
    roll_of, branch_of = np.repeat(roll0, 9), np.repeat(branch0, 9)
    score = np.where(np.repeat(np.isfinite(s0), 9, axis=1), candidate_scores(kin, q), -np.inf)
    best = score.max(axis=1)
    bad = np.flatnonzero(~np.isfinite(best))
    if bad.size:
        raise _unreachable(bad, n, labels, by_collision=bool(reachable[bad].all()))
    choice = _path_choice(q, score, best, *axes)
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
        wrist_margin=np.abs(joints[:, 4]),
        limit_margin=kin.limit_margin(joints),
        fk_error_mm=err,
    )
