"""A Universal Robots arm (e-Series, PolyScope 5) behind the ``Robot`` Protocol, over RTDE.

Motion and reads go through ``ur-rtde`` (``RTDEControlInterface``,
``RTDEReceiveInterface``); the interfaces are injected in tests, which replay recorded
command and response exchanges. ``URRobot`` is a ``robogonio.rig.safe_robot.SafeRobot``
(allowed targets, the check of each move before it is sent, the verification after it);
beneath it, each move:

- is asked of the controller first: ``isJointsWithinSafetyLimits`` and
  ``isPoseWithinSafetyLimits`` of the target's TCP pose (a refusal is a ``HardwareFault``
  naming the target, nothing moves);
- is a ``moveJ`` to the planned joints (asynchronous) at the rig's joint speed and
  acceleration, polled until it ends (``getAsyncOperationProgress``) within
  ``[hardware] robot_timeout_s`` (else ``stopJ`` and a ``DeviceTimeout``);
- ends as a stopped scan, the journal intact, on a protective or emergency stop
  (``HardwareFault``) and on a lost connection (``DeviceTimeout``); ``stopJ`` is sent
  whenever the controller can still hear it.

The TCP is the camera (``[camera] cam2flange_mm``) and the payload the rig's
(``[hardware] ur_payload_kg``, ``ur_payload_cog_mm``), set when the driver connects; the
flange pose reported is the TCP pose times the camera's inverse mounting. ``freedrive``
lets the arm be moved by hand (placing the sample), until the context ends.
"""

from __future__ import annotations

import contextlib
import logging
import time

import numpy as np
from scipy.spatial.transform import Rotation

from robogonio.frames import invert_transform
from robogonio.rig.protocols import DeviceTimeout, HardwareFault
from robogonio.rig.safe_robot import SafeRobot

__all__ = ["URRobot", "open_rtde"]

log = logging.getLogger(__name__)


def open_rtde(host: str):
    """``(control, receive)`` interfaces of the controller at ``host`` (``ur-rtde``)."""
    try:
        import rtde_control
        import rtde_receive
    except ImportError:
        raise ValueError(
            "a Universal Robots arm is driven through ur-rtde: pip install ur-rtde (or the "
            "project's extra: pip install -e '.[hardware]')"
        ) from None
    try:
        return rtde_control.RTDEControlInterface(host), rtde_receive.RTDEReceiveInterface(host)
    except RuntimeError as exc:
        raise DeviceTimeout(f"no RTDE connection to the UR controller at {host}: {exc}") from exc


def _pose_from_ur(p) -> np.ndarray:
    """A transform (4, 4), mm, of URScript's pose ``[x, y, z, rx, ry, rz]`` (m, rad)."""
    T = np.eye(4)
    T[:3, :3] = Rotation.from_rotvec(np.asarray(p[3:6], float)).as_matrix()
    T[:3, 3] = np.asarray(p[:3], float) * 1000.0
    return T


def _rtde(what: str, fn):
    """Call the controller; a dropped connection is a ``DeviceTimeout``."""
    try:
        return fn()
    except RuntimeError as exc:
        raise DeviceTimeout(f"the UR controller did not answer ({what}): {exc}") from exc


class _RTDEArm:
    """The UR controller's side of a move (``robogonio.rig.safe_robot.ArmAdapter``)."""

    def __init__(self, cfg, control, receive, poll_s: float, timeout_s: float):
        from robogonio.plan.urscript import ur_pose

        self.cfg, self.control, self.receive = cfg, control, receive
        self.poll_s, self.timeout_s = poll_s, timeout_s
        r = cfg.robot
        self.speed = float(np.radians(min(r.axis_speed_deg_s)) * r.speed_fraction)
        self.accel = float(np.radians(min(r.axis_accel_deg_s2)))
        self.cam2flange = cfg.camera.cam2flange
        self._ur_pose = ur_pose
        hw = cfg.hardware
        tcp = ur_pose(self.cam2flange)
        cog = (np.asarray(hw.ur_payload_cog_mm, float) / 1000.0).tolist()
        if not _rtde("setting the TCP", lambda: control.setTcp(tcp)):
            raise HardwareFault("the UR controller refused the camera as its TCP")
        if not _rtde("setting the payload", lambda: control.setPayload(hw.ur_payload_kg, cog)):
            raise HardwareFault("the UR controller refused the payload")

    def describe(self, q) -> str:
        deg = ", ".join(f"{v:.4f}" for v in np.degrees(q))
        return f"moveJ [{deg}] deg v {self.speed:.3f} rad/s a {self.accel:.3f} rad/s^2"

    def _stopped(self) -> str | None:
        """Why the arm is stopped by its safety system, or None."""
        if _rtde("reading the safety state", self.receive.isEmergencyStopped):
            return "an emergency stop"
        if _rtde("reading the safety state", self.receive.isProtectiveStopped):
            return "a protective stop"
        return None

    def _stop(self) -> None:
        try:
            self.control.stopJ(2.0)
        except RuntimeError as exc:  # the connection is gone: the controller stops on its own
            log.error("robot: could not send stopJ: %s", exc)

    def _ask(self, q) -> None:
        """The controller's own safety limits, asked before the move is sent."""
        from robogonio.plan.arms import kinematics_for

        qs = [float(v) for v in q]
        if not _rtde("checking the joints", lambda: self.control.isJointsWithinSafetyLimits(qs)):
            raise HardwareFault(
                f"the UR controller's safety limits refuse the joints {self.describe(q)}"
            )
        tcp = self._ur_pose(kinematics_for(self.cfg.robot).forward(q) @ self.cam2flange)
        if not _rtde("checking the pose", lambda: self.control.isPoseWithinSafetyLimits(tcp)):
            raise HardwareFault(
                f"the UR controller's safety limits refuse the camera pose of {self.describe(q)}"
            )

    def move(self, q) -> None:
        why = self._stopped()
        if why:
            raise HardwareFault(f"the arm is held by {why}: clear it on the pendant, then resume")
        self._ask(q)
        qs = [float(v) for v in q]
        if not _rtde("sending moveJ", lambda: self.control.moveJ(qs, self.speed, self.accel, True)):
            raise HardwareFault(f"the UR controller refused {self.describe(q)}")
        t_end = time.monotonic() + self.timeout_s
        try:
            while _rtde("reading the move's progress", self.control.getAsyncOperationProgress) >= 0:
                why = self._stopped()
                if why:
                    raise HardwareFault(f"{why} during {self.describe(q)}: clear it on the "
                                        "pendant, then resume")  # fmt: skip
                if time.monotonic() > t_end:
                    raise DeviceTimeout(f"robot not in position after {self.timeout_s} s "
                                        f"({self.describe(q)})")  # fmt: skip
                time.sleep(self.poll_s)
        except BaseException:
            self._stop()  # a stop, a timeout, a lost controller or Ctrl-C: not alone
            raise
        why = self._stopped()
        if why:
            raise HardwareFault(f"{why} ended {self.describe(q)}: clear it, then resume")

    def read_joints(self) -> np.ndarray:
        return np.asarray(_rtde("reading the joints", self.receive.getActualQ), float)

    def read_flange_pose(self) -> np.ndarray:
        tcp = _pose_from_ur(_rtde("reading the TCP pose", self.receive.getActualTCPPose))
        return tcp @ invert_transform(self.cam2flange)

    def close(self) -> None:
        for iface in (self.control, self.receive):
            with contextlib.suppress(RuntimeError):
                iface.disconnect()


class URRobot(SafeRobot):
    """A UR arm over RTDE (see the module docstring).

    Parameters
    ----------
    cfg : RigConfig
        The rig (a UR ``[robot] model``) and its ``[hardware]``: the controller's address
        ``ur_host``, the move timeout, the tolerances of the check after a move, the payload.
    allowed : ndarray (n, 6), optional
        Joints that may be commanded (a checked plan's ``plan.ik.joints``); more via ``allow``.
    control, receive : optional
        ``RTDEControlInterface`` and ``RTDEReceiveInterface`` objects (tests); by default
        connected to ``[hardware] ur_host``.
    dry_run : bool
        Check and log every command, send none.
    poll_s : float
        Interval of the progress polls while a move runs.
    """

    def __init__(self, cfg, allowed=None, control=None, receive=None, dry_run: bool = False,
                 poll_s: float = 0.02):  # fmt: skip
        from robogonio.arms import arm_model

        if arm_model(cfg.robot.model).family != "ur":
            raise ValueError(f"the ur-rtde driver drives a UR arm, not the {cfg.robot.model}")
        arm = None
        if not dry_run:
            if control is None or receive is None:
                control, receive = open_rtde(cfg.hardware.ur_host)
            arm = _RTDEArm(cfg, control, receive, poll_s, float(cfg.hardware.robot_timeout_s))
        super().__init__(cfg, arm, allowed=allowed, dry_run=dry_run)

    @contextlib.contextmanager
    def freedrive(self):
        """The arm free to be moved by hand until the block ends (then held again)."""
        if self.dry_run:
            yield
            return
        control = self.adapter.control
        if not _rtde("entering freedrive", control.freedriveMode):
            raise HardwareFault("the UR controller refused freedrive (is the arm in remote mode?)")
        self._stopped = None  # it will be moved
        try:
            yield
        finally:
            _rtde("leaving freedrive", control.endFreedriveMode)
