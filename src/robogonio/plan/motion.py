"""Checked single moves, for procedures that choose their targets as they go.

The photometric refinement and other closed-loop calibrations pick flange
poses on the fly; each one is solved, checked against the joint limits and the
keep-out volumes, and the joint-space move to it is checked too, exactly as
for a planned stop, before the robot may go there.
"""

from __future__ import annotations

import numpy as np

from robogonio.plan.kinematics import Kinematics, UnreachableError, turn_variants
from robogonio.plan.safety import SafetyError, check_moves, zone_depths, zones_from_config

__all__ = ["checked_joints", "move_checked"]


def checked_joints(kin: Kinematics, cfg, flange2base, q_from) -> np.ndarray:
    """Joints (6,) reaching ``flange2base`` nearest to ``q_from``, safe at the target and along
    the move.

    Raises
    ------
    UnreachableError
        No solution within the joint limits.
    SafetyError
        Every solution, or the move to the nearest one, enters a keep-out volume.
    """
    q_from = np.asarray(q_from, float)
    cand = turn_variants(kin.branches(np.asarray(flange2base, float)[None]), kin.turn_joints)[0]
    ok = np.all(np.isfinite(cand), axis=1)
    cand = cand[ok]
    cand = cand[kin.limit_margin(cand) >= 0] if len(cand) else cand
    if not len(cand):
        raise UnreachableError("target cannot be reached within the joint limits", np.array([0]))
    zones = zones_from_config(cfg)
    depth, _ = zone_depths(kin, cand, cfg, zones)
    cand = cand[~(depth > 0).any(axis=(1, 2))]
    if not len(cand):
        raise SafetyError("every solution of the target enters a keep-out volume", [])
    q = cand[np.argmin(np.abs(cand - q_from).max(axis=1))]
    bad = check_moves(kin, np.stack([q_from, q]), cfg, zones)
    if bad:
        raise SafetyError(
            "the move to the target enters a keep-out volume: "
            + "; ".join(v.describe() for v in bad[:5]),
            bad,
        )
    return q


def move_checked(robot, kin: Kinematics, cfg, flange2base) -> np.ndarray:
    """Move ``robot`` (a rig Protocol robot) to ``flange2base`` through ``checked_joints`` from
    where it stands; a driver that only takes checked targets is told this one (``allow``).
    Returns the joints (6,).
    """
    q = checked_joints(kin, cfg, flange2base, robot.joints())
    allow = getattr(robot, "allow", None)
    if allow is not None:
        allow(q)
    robot.move_to_joints(q)
    return q
