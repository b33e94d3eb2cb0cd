"""What every arm's driver must do before and after a move, in one place: ``SafeRobot``.

A driver is a thin ``ArmAdapter`` (the maker's protocol: send a joint move and wait for it,
stop, read the joints and the flange pose) beneath a ``SafeRobot``, which is the
``Robot`` Protocol the acquisition drives and owns:

- the allowed targets: only joints it was given (the stops of a checked plan, or targets
  that ``robogonio.plan.motion.checked_joints`` checked, through ``allow``) may be
  commanded; anything else is refused before a byte is sent;
- the check of each move: the joint move from where the arm stands to the target is
  checked against the keep-out volumes before it is sent (``SafetyError``: jog first);
- the verification of where the arm ended: the reported joints and flange pose against
  the target (``[hardware] joint_tol_deg``, ``pose_tol_mm``); a mismatch is a
  ``HardwareFault``;
- a dry run: every command checked and logged, none sent.

After a verified move the arm stands still until the next one, so ``joints`` and
``flange_pose`` return the values read then. The adapter's own errors (``DeviceTimeout``
for an arm that does not answer or arrive, ``HardwareFault`` for a refusal, a protective
stop or a lost connection) end the scan as a stopped scan, the journal intact.
"""

from __future__ import annotations

import logging
from typing import Protocol

import numpy as np

from robogonio.rig.protocols import HardwareFault

__all__ = ["ArmAdapter", "SafeRobot"]

log = logging.getLogger(__name__)


class ArmAdapter(Protocol):
    """An arm's own protocol, with no checks of its own (``SafeRobot`` makes them)."""

    def describe(self, q) -> str:
        """The command that moves to joints ``q`` (6,), rad, as a line of text."""

    def move(self, q) -> None:
        """Send the joint move to ``q`` and return once the arm stands there (or raise
        ``DeviceTimeout`` / ``HardwareFault``, the arm stopped).
        """

    def read_joints(self) -> np.ndarray:
        """The joints the controller reports (6,), rad."""

    def read_flange_pose(self) -> np.ndarray:
        """The ``flange2base`` the controller reports (4, 4), mm."""

    def close(self) -> None:
        """End the connection."""


class SafeRobot:
    """The ``Robot`` Protocol over an ``ArmAdapter`` (see the module docstring).

    Parameters
    ----------
    cfg : RigConfig
        The rig: the arm's kinematics for the checks, ``[hardware]``'s tolerances.
    adapter : ArmAdapter, or None with ``dry_run``
    allowed : ndarray (n, 6), optional
        Joints that may be commanded (a checked plan's ``plan.ik.joints``); more via ``allow``.
    dry_run : bool
        Check and log every command, send none.
    """

    def __init__(self, cfg, adapter, allowed=None, dry_run: bool = False):
        from robogonio.plan.arms import kinematics_for

        hw = cfg.hardware
        self.cfg, self.kin, self.adapter = cfg, kinematics_for(cfg.robot), adapter
        self._allowed = np.zeros((0, 6)) if allowed is None else np.array(allowed, float)
        self.dry_run = bool(dry_run)
        self.joint_tol_deg, self.pose_tol_mm = float(hw.joint_tol_deg), float(hw.pose_tol_mm)
        self.sent: list[str] = []
        self._q = None
        self._stopped = None  # (joints, flange2base) read at the last verification

    @property
    def allowed(self) -> np.ndarray:
        """The checked targets (m, 6), rad, that may be commanded (a copy)."""
        return self._allowed.copy()

    def allow(self, joints) -> None:
        """Add checked targets (m, 6) that may be commanded."""
        self._allowed = np.vstack([self._allowed, np.atleast_2d(np.asarray(joints, float))])

    # Protocol -----------------------------------------------------------------------

    def move_to_joints(self, joints) -> None:
        """Move to checked joints (rad) and return once the arm stands there, verified."""
        q = np.asarray(joints, float)
        if q.shape != (6,):
            raise ValueError(f"joints must have shape (6,), got {q.shape}")
        if not len(self._allowed) or np.min(np.abs(self._allowed - q).max(axis=1)) > 1e-9:
            raise ValueError(
                "refusing a target that is not a checked one (plan stops or checked_joints): "
                f"{np.degrees(q).round(3).tolist()} deg"
            )
        self._check_move(q)
        text = self.adapter.describe(q) if self.adapter is not None else _joint_text(q)
        self.sent.append(text)
        if self.dry_run:
            log.info("robot (dry run): %s", text)
            self._q = q
            return
        self._stopped = None  # from here on the arm may move
        self.adapter.move(q)
        self._verify(q)
        self._q = q

    def close(self) -> None:
        """End the connection."""
        if self.adapter is not None and not self.dry_run:
            self.adapter.close()

    def joints(self) -> np.ndarray:
        """The reported joints: read, or after a verified move the values read then."""
        if self.dry_run:
            return np.zeros(6) if self._q is None else self._q.copy()
        if self._stopped is not None:
            return self._stopped[0].copy()
        return self.adapter.read_joints()

    def flange_pose(self) -> np.ndarray:
        """The reported ``flange2base`` (read, or the one read at the last verification)."""
        if self.dry_run:
            return self.kin.forward(self.joints())
        if self._stopped is not None:
            return self._stopped[1].copy()
        return self.adapter.read_flange_pose()

    # internals ----------------------------------------------------------------------

    def _check_move(self, q):
        """Refuse a joint move from where the arm stands to ``q`` that enters a keep-out
        volume: the first move of a scan, of a resumed one, or after a jog was never part
        of a checked order.
        """
        from robogonio.plan.safety import SafetyError, check_moves

        if self.dry_run and self._q is None:
            log.info("robot (dry run): first move not checked (the start position is unknown)")
            return
        here = self.joints()
        bad = check_moves(self.kin, np.stack([here, q]), self.cfg)
        if bad:
            lines = "; ".join(v.describe(["the reported position", "the target"]) for v in bad[:5])
            raise SafetyError(
                f"refusing the move from {np.degrees(here).round(2).tolist()} deg: {lines}. "
                "Jog the robot to a clear position first",
                bad,
            )

    def _verify(self, q):
        got, pose = self.adapter.read_joints(), self.adapter.read_flange_pose()
        dq = float(np.degrees(np.max(np.abs(got - q))))
        if dq > self.joint_tol_deg:
            raise HardwareFault(
                f"robot reports joints {dq:.4f} deg from the target (tolerance "
                f"{self.joint_tol_deg} deg)"
            )
        dp = float(np.linalg.norm(pose[:3, 3] - self.kin.forward(q)[:3, 3]))
        if dp > self.pose_tol_mm:
            raise HardwareFault(
                f"robot reports a flange position {dp:.3f} mm from the target's (tolerance "
                f"{self.pose_tol_mm} mm): check the controller's tool and base frames"
            )
        self._stopped = (got, pose)


def _joint_text(q) -> str:
    return f"move to [{', '.join(f'{v:.4f}' for v in np.degrees(q))}] deg"
