"""The real cell's devices from the rig configuration's ``[hardware]`` section."""

from __future__ import annotations

__all__ = ["connect_real"]


def connect_real(cfg, allowed_joints=None, dry_run: bool = False, offline: bool = False):
    """``(robot, camera, lights)`` for the cell ``cfg`` describes.

    ``allowed_joints``: the checked targets the robot may be sent to (``plan.ik.joints``).
    ``dry_run``: robot and lights log their commands instead of sending them (the camera is
    opened all the same when a ``.cti`` is configured, else None). ``offline``: the controller
    runs the plan's ``scan.mod`` and the robot side follows its handshake.
    """
    from robogonio.rig.abb_robot import ABBRobot, HandshakeRobot
    from robogonio.rig.serial_lights import SerialLights

    hw = cfg.hardware
    if not hw.camera_cti and not dry_run:
        raise ValueError("hardware.camera_cti is not set: name the camera's GenTL producer")
    if offline:
        if dry_run:
            raise ValueError("the offline mode follows the controller: there is nothing to dry-run")
        from abb_robot_client.rws import RWS

        from robogonio.rig.abb_robot import rws_credentials

        robot = HandshakeRobot(
            cfg,
            RWS(hw.robot_url, *rws_credentials()),
            in_position=hw.in_position_signal,
            capture_done=hw.capture_done_signal,
        )
    else:
        robot = ABBRobot(
            cfg,
            allowed=allowed_joints,
            base_url=hw.robot_url,
            dry_run=dry_run,
            timeout_s=hw.robot_timeout_s,
            joint_tol_deg=hw.joint_tol_deg,
            pose_tol_mm=hw.pose_tol_mm,
            max_tcp_mm_s=hw.max_tcp_mm_s,
        )
    lights = SerialLights(hw.lights_port, cfg.lights.count, dry_run=dry_run)
    camera = None
    if hw.camera_cti:
        from robogonio.rig.genicam_camera import GenICamCamera

        camera = GenICamCamera(
            hw.camera_cti,
            serial=hw.camera_serial or None,
            bits=hw.camera_bits,
            black_level_dn=hw.camera_black_level_dn,
        )
    return robot, camera, lights
