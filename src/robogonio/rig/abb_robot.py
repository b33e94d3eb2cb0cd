"""An ABB IRC5 (RobotWare 6) behind the ``Robot`` Protocol.

Motion goes through ``abb-motion-program-exec`` (a motion program of one
``MoveAbsJ`` per move, fine zone, sent over Robot Web Services); joint and
pose reads through ``abb-robot-client``'s RWS client. Quaternions are
scalar-first at this boundary only.

Safety: ``ABBRobot`` is a ``robogonio.rig.safe_robot.SafeRobot`` (the allowed targets,
the check of each move before it is sent, the verification after it); beneath it:

- the joint speed is the configured fraction of the slowest axis speed, and
  the TCP speed is capped at ``max_tcp_mm_s``;
- every move is waited for (``timeout_s``); a timeout, a lost controller or
  Ctrl-C stops the program. Then the reported joints and flange pose are
  checked against the target (``joint_tol_deg``, ``pose_tol_mm``): a mismatch
  is a ``HardwareFault``;
- every HTTP request times out (``request_timeout_s``); no answer is a
  ``DeviceTimeout``, an HTTP or controller error a ``HardwareFault``;
- ``dry_run`` logs every command and sends none.

After a verified move the robot stands at a fine point until the next
program, so ``joints`` and ``flange_pose`` return the values read then.

Credentials come from the environment (``ROBOGONIO_RWS_USER``,
``ROBOGONIO_RWS_PASSWORD``) or from a JSON file named by
``ROBOGONIO_RWS_CREDENTIALS`` that lies outside any git work tree; never from
the rig configuration.
"""

from __future__ import annotations

import json
import logging
import os
import time
from pathlib import Path

import numpy as np

from robogonio.frames import transform_from_pq
from robogonio.rig.protocols import DeviceTimeout, HardwareFault
from robogonio.rig.safe_robot import SafeRobot

__all__ = ["ABBRobot", "HandshakeRobot", "open_rws", "rws_call", "rws_credentials"]

log = logging.getLogger(__name__)


def rws_credentials(env=None) -> tuple[str, str]:
    """(user, password) for Robot Web Services from the environment or a file outside git."""
    env = os.environ if env is None else env
    if env.get("ROBOGONIO_RWS_USER") and env.get("ROBOGONIO_RWS_PASSWORD"):
        return env["ROBOGONIO_RWS_USER"], env["ROBOGONIO_RWS_PASSWORD"]
    path = env.get("ROBOGONIO_RWS_CREDENTIALS")
    if not path:
        raise ValueError(
            "no RWS credentials: set ROBOGONIO_RWS_USER and ROBOGONIO_RWS_PASSWORD, or "
            "ROBOGONIO_RWS_CREDENTIALS to a JSON file {'username': ..., 'password': ...} "
            "kept outside the repository"
        )
    p = Path(path).resolve()
    for parent in (p, *p.parents):
        if (parent / ".git").exists():
            raise ValueError(
                f"{p} lies inside the git work tree {parent}: keep credentials outside it"
            )
    d = json.loads(p.read_text())
    return d["username"], d["password"]


def _timeout_adapter(timeout_s: float):
    """A ``requests`` transport adapter with a default timeout: the RWS client sets none, and a
    controller that stops answering must not hang the scan.
    """
    from requests.adapters import HTTPAdapter

    class TimeoutAdapter(HTTPAdapter):
        def send(self, request, **kw):
            if kw.get("timeout") is None:
                kw["timeout"] = timeout_s
            return super().send(request, **kw)

    return TimeoutAdapter()


def open_rws(base_url: str, request_timeout_s: float = 10.0, credentials=None):
    """An ``abb_robot_client.rws.RWS`` client whose every HTTP request times out after
    ``request_timeout_s``; credentials from ``rws_credentials()`` unless given.
    """
    from abb_robot_client.rws import RWS

    user, password = credentials or rws_credentials()
    rws = RWS(base_url.rstrip("/"), user, password)
    for prefix in ("http://", "https://"):
        rws._session.mount(prefix, _timeout_adapter(request_timeout_s))
    return rws


def rws_call(what: str, fn):
    """``fn()``, with the RWS client's failures as the Protocol's faults: no answer in time is
    a ``DeviceTimeout``, an HTTP or controller error a ``HardwareFault`` (both retried by the
    acquisition).
    """
    try:
        import requests

        transport = (requests.Timeout, requests.ConnectionError)
    except ImportError:  # pragma: no cover - requests comes with abb-robot-client
        transport = ()
    try:
        return fn()
    except (DeviceTimeout, HardwareFault):
        raise
    except transport as exc:
        raise DeviceTimeout(f"robot controller: {what}: no answer ({exc})") from exc
    except Exception as exc:
        raise HardwareFault(f"robot controller: {what}: {exc}") from exc


def read_joints(rws) -> np.ndarray:
    """The joints the controller reports, (6,), radians."""
    t = rws_call("reading the joints", rws.get_jointtarget)
    return np.radians(np.asarray(t.robax, float))


def read_flange_pose(rws) -> np.ndarray:
    """``flange2base`` as the controller reports it (tool0 in wobj0), (4, 4), mm."""
    t = rws_call(
        "reading the flange pose",
        lambda: rws.get_robtarget(tool="tool0", wobj="wobj0", coordinate="Base"),
    )
    w, x, y, z = (float(v) for v in t.rot)  # RAPID: scalar first
    return transform_from_pq(np.asarray(t.trans, float), [x, y, z, w])


class _RWSArm:
    """The IRC5's side of a move (``robogonio.rig.safe_robot.ArmAdapter``): a motion program
    of one ``MoveAbsJ`` over RWS, polled until it ends (stopped on a timeout, a lost
    controller or Ctrl-C), and the RWS reads.
    """

    def __init__(self, cfg, client, rws, poll_s: float, timeout_s: float):
        self.cfg, self.client, self.rws = cfg, client, rws
        self.poll_s, self.timeout_s = poll_s, timeout_s
        self.max_tcp_mm_s = float(cfg.hardware.max_tcp_mm_s)

    @property
    def speed(self) -> tuple[float, float]:
        r = self.cfg.robot
        deg_s = float(np.min(r.axis_speed_deg_s)) * r.speed_fraction
        # TCP speed: the joint speed at a 1 m lever, capped; orientation speed in deg/s.
        return min(self.max_tcp_mm_s, np.radians(deg_s) * 1000.0), deg_s

    def describe(self, q) -> str:
        tcp, _ = self.speed
        return f"MoveAbsJ [{', '.join(f'{v:.4f}' for v in np.degrees(q))}] v_tcp {tcp:.0f} fine"

    def move(self, q) -> None:
        from abb_motion_program_exec import MotionProgram, fine, jointtarget, speeddata

        tcp, ori = self.speed
        program = MotionProgram()
        program.MoveAbsJ(jointtarget(np.degrees(q), [9e9] * 6), speeddata(tcp, ori, 5000, 5000),
                         fine)  # fmt: skip
        rws_call(
            "controller refused the motion program",
            lambda: self.client.execute_motion_program(program, wait=False),
        )
        t_end = time.monotonic() + self.timeout_s
        try:
            while rws_call("reading the execution state", self.client.is_motion_program_running):
                if time.monotonic() > t_end:
                    raise DeviceTimeout(
                        f"robot not in position after {self.timeout_s} s ({self.describe(q)})"
                    )
                time.sleep(self.poll_s)
        except BaseException:
            # A timeout, a lost controller or Ctrl-C: the robot must not go on alone.
            try:
                rws_call("stopping the motion program", self.client.stop_motion_program)
            except HardwareFault as exc:
                log.error("robot: could not stop the motion program: %s", exc)
            raise

    def read_joints(self) -> np.ndarray:
        return read_joints(self.rws)

    def read_flange_pose(self) -> np.ndarray:
        return read_flange_pose(self.rws)

    def close(self) -> None:
        """End the RWS session (the controller keeps only a few)."""
        close = getattr(self.rws, "close", None)
        if close is not None:
            close()


class ABBRobot(SafeRobot):
    """The robot over RWS: ``SafeRobot`` (allowed targets, the move's check, the
    verification) over the IRC5's motion programs.

    Parameters
    ----------
    cfg : RigConfig
        The rig (kinematics for the pose check, axis speeds, speed fraction) and its
        ``[hardware]``: the controller's address, the move timeout, the joint and pose
        tolerances of the check after a move, the TCP speed cap.
    allowed : ndarray (n, 6), optional
        Joints that may be commanded (a checked plan's ``plan.ik.joints``); more via ``allow``.
    client, rws : optional
        ``MotionProgramExecClient`` and ``abb_robot_client.rws.RWS`` objects (tests); by
        default made from ``[hardware] robot_url`` and ``rws_credentials()``.
    dry_run : bool
        Check and log every command, send none.
    poll_s : float
        Interval of the execution-state polls while a move runs.
    timeout_s : float, optional
        Longest wait for a move, s, instead of ``[hardware] robot_timeout_s``.
    """

    def __init__(
        self,
        cfg,
        allowed=None,
        client=None,
        rws=None,
        dry_run: bool = False,
        poll_s: float = 0.05,
        timeout_s: float | None = None,
    ):
        hw = cfg.hardware
        timeout_s = float(hw.robot_timeout_s if timeout_s is None else timeout_s)
        if not dry_run and (client is None or rws is None):
            from abb_motion_program_exec import MotionProgramExecClient

            rws = rws or open_rws(hw.robot_url)
            # One HTTP session for motion and reads: the controller allows few sessions.
            client = client or MotionProgramExecClient(abb_client=rws)
        self.client, self.rws = client, rws
        arm = _RWSArm(cfg, client, rws, poll_s, timeout_s)
        super().__init__(cfg, arm, allowed=allowed, dry_run=dry_run)
        self.timeout_s, self.max_tcp_mm_s = timeout_s, arm.max_tcp_mm_s

    @property
    def speed(self) -> tuple[float, float]:
        """The speed every move is sent with: TCP mm/s (the joint speed at a 1 m lever,
        capped at ``[hardware] max_tcp_mm_s``) and orientation deg/s.
        """
        return self.adapter.speed


class HandshakeRobot:
    """The offline alternative: the controller runs the plan's ``scan.mod`` itself and this
    side only follows it, through two digital signals.

    At each stop the RAPID module sets ``in_position`` (a controller output) and waits for
    ``capture_done`` (a controller input, set from here). ``move_to_joints(q)`` releases the
    previous stop, waits for the next ``in_position`` (``timeout_s``) and checks that the
    robot stands at ``q``, the stop the acquisition expects. ``finish()`` releases the last
    stop.

    ``visits`` (m, 6) are the joints of the module's visits in order. With them, a resumed
    acquisition follows a module started from its first visit (or from ``nFirstVisit``): the
    stops already captured are released as the module reaches them. A robot standing
    anywhere else, or at a visit after the expected one, is a module and a plan that
    disagree: a ``HardwareFault``. ``joint_tol_deg`` only tells the stops apart (they lie
    degrees apart): the module's ``MoveJ`` reaches each robtarget through the controller's own
    kinematic model, which may differ from the plan's by a few hundredths of a degree.
    """

    def __init__(
        self,
        cfg,
        rws,
        in_position: str = "doInPosition",
        capture_done: str = "diCaptureDone",
        timeout_s: float = 600.0,
        joint_tol_deg: float = 0.5,
        poll_s: float = 0.05,
        visits=None,
    ):
        from robogonio.plan.arms import kinematics_for

        self.cfg, self.kin, self.rws = cfg, kinematics_for(cfg.robot), rws
        self.in_position, self.capture_done = in_position, capture_done
        self.timeout_s, self.joint_tol_deg, self.poll_s = timeout_s, joint_tol_deg, poll_s
        self.visits = None if visits is None else np.asarray(visits, float).reshape(-1, 6)
        self._next = 0  # the first visit the module can still stand at
        self._holding = False
        self._stopped = None  # (joints, flange2base) read on arrival at the held stop
        self.skipped = 0

    def _visit(self, q, start: int):
        """The first visit from ``start`` on whose joints are ``q``, or None."""
        if self.visits is None:
            return None
        d = np.degrees(np.max(np.abs(self.visits[start:] - q), axis=1))
        hit = np.nonzero(d <= self.joint_tol_deg)[0]
        return start + int(hit[0]) if len(hit) else None

    def move_to_joints(self, joints) -> None:
        """Wait until the controller's module stands at these joints (rad): the visits it
        passes on the way, captured before, are released at once.
        """
        q = np.asarray(joints, float)
        if q.shape != (6,):
            raise ValueError(f"joints must have shape (6,), got {q.shape}")
        for _ in range(1 if self.visits is None else len(self.visits) + 1):
            self.finish()
            self._wait(self.in_position, 1, "not in position at the next stop")
            self._holding = True
            here = read_joints(self.rws)
            # The module waits for capture-done: the robot stands still until released.
            self._stopped = (here, read_flange_pose(self.rws))
            at = self._visit(here, self._next)
            if np.degrees(np.max(np.abs(here - q))) <= self.joint_tol_deg:
                self._next = self._next if at is None else at + 1
                return
            want = None if at is None else self._visit(q, at + 1)
            if want is None:
                raise HardwareFault(
                    f"the robot stands at {np.degrees(here).round(3).tolist()} deg, not at the "
                    "stop the acquisition expects nor at a visit before it: the RAPID module on "
                    "the controller is not the one of this acquisition, or it was started past "
                    "the first stop still to capture"
                )
            log.info("robot: releasing visit %d, captured before", at)
            self._next = at + 1
            self.skipped += 1
        raise HardwareFault("the module did not reach the expected stop")  # pragma: no cover

    def _wait(self, signal, value, what):
        t_end = time.monotonic() + self.timeout_s
        while int(rws_call(f"reading {signal}", lambda: self.rws.get_digital_io(signal))) != value:
            if time.monotonic() > t_end:
                raise DeviceTimeout(f"robot: {what} ({signal} != {value} after {self.timeout_s} s)")
            time.sleep(self.poll_s)

    def _set(self, signal, value):
        rws_call(f"setting {signal}", lambda: self.rws.set_digital_io(signal, value))

    def finish(self) -> None:
        """Let the module go on from the stop it waits at."""
        if self._holding:
            self._stopped = None
            self._set(self.capture_done, 1)
            self._wait(self.in_position, 0, "the module did not take the capture-done signal")
            self._set(self.capture_done, 0)
            self._holding = False

    def joints(self) -> np.ndarray:
        """The reported joints (while the module waits at a stop: the values read on arrival)."""
        return self._stopped[0].copy() if self._stopped else read_joints(self.rws)

    def flange_pose(self) -> np.ndarray:
        """The reported ``flange2base`` (at a stop: the one read on arrival)."""
        return self._stopped[1].copy() if self._stopped else read_flange_pose(self.rws)

    def close(self) -> None:
        """End the RWS session; the module keeps waiting at a stop not released."""
        close = getattr(self.rws, "close", None)
        if close is not None:
            close()
