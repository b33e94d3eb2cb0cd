"""The real cell's devices from the rig configuration's ``[hardware]`` section."""

from __future__ import annotations

import contextlib
import sys
from collections.abc import Callable
from dataclasses import dataclass

from robogonio.registry import Registry
from robogonio.rig.protocols import Devices

__all__ = [
    "ROBOT_DRIVERS",
    "RobotDriver",
    "close_devices",
    "connect_real",
    "real_cell",
    "register_robot_driver",
    "sigterm_as_exit",
]


@dataclass(frozen=True)
class RobotDriver:
    """A robot driver: ``open(cfg, allowed_joints, dry_run) -> Robot`` (a ``SafeRobot``
    over the maker's protocol), ``offline(cfg, visits) -> Robot`` when the controller can
    run the plan's own program while the driver follows its handshake (None: it cannot),
    and a line of ``doc``.
    """

    name: str
    open: Callable
    doc: str
    offline: Callable | None = None


#: The robot drivers, by ``[hardware] robot``.
ROBOT_DRIVERS: Registry = Registry("robot driver")


def register_robot_driver(driver: RobotDriver) -> RobotDriver:
    """Add a robot driver; returns it."""
    return ROBOT_DRIVERS.register(driver)


def _abb(cfg, allowed_joints, dry_run):
    from robogonio.rig.abb_robot import ABBRobot

    return ABBRobot(cfg, allowed=allowed_joints, dry_run=dry_run)


def _abb_offline(cfg, visits):
    from robogonio.rig.abb_robot import HandshakeRobot, open_rws

    hw = cfg.hardware
    return HandshakeRobot(cfg, open_rws(hw.robot_url), in_position=hw.in_position_signal,
                          capture_done=hw.capture_done_signal, visits=visits)  # fmt: skip


def _ur(cfg, allowed_joints, dry_run):
    from robogonio.rig.ur_robot import URRobot

    return URRobot(cfg, allowed=allowed_joints, dry_run=dry_run)


register_robot_driver(RobotDriver(
    "abb-rws", _abb, "ABB IRC5 over Robot Web Services (abb-motion-program-exec)",
    offline=_abb_offline))  # fmt: skip
register_robot_driver(RobotDriver("ur-rtde", _ur, "Universal Robots over RTDE (ur-rtde)"))


def robot_driver(cfg) -> RobotDriver:
    """The driver ``[hardware] robot`` names, checked against the arm it must drive."""
    from robogonio.arms import arm_model

    driver = ROBOT_DRIVERS.lookup(cfg.hardware.robot)
    arm = arm_model(cfg.robot.model)
    if arm.driver != driver.name:
        raise ValueError(
            f"hardware.robot is {driver.name!r}, and the {arm.name} is driven by "
            f'{arm.driver!r}: set [hardware] robot = "{arm.driver}"'
        )
    return driver


def close_devices(devices) -> None:
    """Close every device that can be closed; the lights first (all off)."""
    robot, camera, lights = devices
    for dev in (lights, camera, robot):
        close = getattr(dev, "close", None)
        if close is not None:
            try:
                close()
            except Exception as exc:  # closing must not hide the error that ended the scan
                print(f"robogonio: closing {type(dev).__name__}: {exc}", file=sys.stderr)


def _terminate(signum, frame):
    raise SystemExit(128 + signum)


@contextlib.contextmanager
def sigterm_as_exit():
    """SIGTERM (a closed terminal, a batch system's kill) raised as ``SystemExit`` while in
    the block, so that the cleanup runs: lights off, a moving robot stopped, the journal
    closed. Outside the main thread (where signals cannot be set) it does nothing.
    """
    import signal
    import threading

    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = signal.signal(signal.SIGTERM, _terminate)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)


@contextlib.contextmanager
def real_cell(cfg, **kw):
    """``(robot, camera, lights)`` of the cell (``connect_real``), closed on exit whatever
    happens (the lights off first).
    """
    devices = connect_real(cfg, **kw)
    try:
        yield devices
    finally:
        close_devices(devices)


def connect_real(
    cfg,
    allowed_joints=None,
    dry_run: bool = False,
    offline: bool = False,
    visits=None,
    camera: bool = True,
):
    """``(robot, camera, lights)`` for the cell ``cfg`` describes.

    ``allowed_joints``: the checked targets the robot may be sent to (``plan.ik.joints``).
    ``dry_run``: robot and lights log their commands instead of sending them (the camera is
    opened all the same when a ``.cti`` is configured, else None). ``offline``: the controller
    runs the plan's RAPID module and the robot side follows its handshake; ``visits`` (m, 6)
    are the joints of the module's visits, in order. ``camera=False`` opens no camera.
    The robot's driver is ``[hardware] robot``'s (``ROBOT_DRIVERS``).
    """
    from robogonio.rig.serial_lights import SerialLights

    hw = cfg.hardware
    if camera and not hw.camera_cti and not dry_run:
        raise ValueError("hardware.camera_cti is not set: name the camera's GenTL producer")
    if camera and not hw.channels.is_rgb:
        raise ValueError(
            "hardware.camera_filter_wheel_nm is set, and the real cell has no filter wheel's "
            "driver yet (its camera delivers R, G, B): the twin takes a wheel (--rig twin)"
        )
    driver = robot_driver(cfg)
    if offline:
        if dry_run:
            raise ValueError("the offline mode follows the controller: there is nothing to dry-run")
        if driver.offline is None:
            raise ValueError(
                f"the {driver.name} driver has no offline mode: it drives the arm online "
                "(the plan's scan.script runs from the pendant without the capture side)"
            )
        robot = driver.offline(cfg, visits)
    else:
        robot = driver.open(cfg, allowed_joints, dry_run)
    channels = [int(c) for c in hw.lights_channels] or None
    lights = SerialLights(
        hw.lights_port,
        cfg.lights.count,
        channels=channels,
        dry_run=dry_run,
        settle_s=cfg.capture.light_switch_s,
    )
    cam = None
    if camera and hw.camera_cti:
        from robogonio.rig.genicam_camera import GenICamCamera

        try:
            cam = GenICamCamera(
                hw.camera_cti,
                serial=hw.camera_serial or None,
                bits=hw.camera_bits,
                black_level_dn=hw.camera_black_level_dn,
            )
        except BaseException:
            lights.close()  # all off before the error goes up
            raise
    return Devices(robot, cam, lights)
