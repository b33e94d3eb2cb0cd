"""A check of the cell before a scan: each device alone, then together.

``check_cell`` reads where the robot stands and what its controller says, whether the
first move of a plan is clear from there, what the camera delivers in the dark, and
whether each bulb brightens the image (a dead bulb, a wrong relay map or a camera that
looks elsewhere show up here, not at stop 40 of a scan). It moves nothing. Each finding is
a line with a level: ``ok``, ``warning`` (the scan can run, but look) or ``fault`` (it
cannot).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

__all__ = ["CellReport", "check_cell"]


@dataclass
class CellReport:
    """The findings of a cell check, and the values read."""

    findings: list = field(default_factory=list)
    values: dict = field(default_factory=dict)

    def add(self, level: str, device: str, text: str) -> None:
        """Add a finding: ``ok``, ``warning`` or ``fault`` of a device."""
        self.findings.append({"level": level, "device": device, "text": text})

    @property
    def ok(self) -> bool:
        """Whether the scan can run: no finding is a fault."""
        return not any(f["level"] == "fault" for f in self.findings)

    def lines(self) -> list[str]:
        """One line per finding."""
        return [f"{f['level']:>7}  {f['device']:<7} {f['text']}" for f in self.findings]

    def to_dict(self) -> dict:
        """The report as JSON-ready values."""
        return {"ok": self.ok, "findings": self.findings, "values": self.values}


def _robot(report, cfg, robot, plan):
    from robogonio.plan.safety import check_moves
    from robogonio.rig.protocols import HardwareFault

    try:
        q = np.asarray(robot.joints(), float)
        T = np.asarray(robot.flange_pose(), float)
    except HardwareFault as exc:
        report.add("fault", "robot", f"no joints or pose from the controller: {exc}")
        return
    report.values["robot_joints_deg"] = np.degrees(q).round(3).tolist()
    report.values["robot_flange_mm"] = T[:3, 3].round(2).tolist()
    report.add("ok", "robot", f"stands at {np.degrees(q).round(2).tolist()} deg")
    rws = getattr(robot, "rws", None)
    # Motors off: no program runs, a fault. Manual mode: the online mode cannot start
    # programs, but the offline module may run at reduced speed from the pendant: a warning.
    for name, want, level_if_not in (
        ("get_controller_state", "motoron", "fault"),
        ("get_operation_mode", "AUTO", "warning"),
    ):
        fn = getattr(rws, name, None)
        if fn is None:
            continue
        try:
            got = str(fn())
        except Exception as exc:  # reported, not fatal: the reads above worked
            report.add("warning", "robot", f"{name.removeprefix('get_')}: not read ({exc})")
            continue
        report.values[name.removeprefix("get_")] = got
        level = "ok" if got.lower() == want.lower() else level_if_not
        report.add(level, "robot", f"{name.removeprefix('get_').replace('_', ' ')}: {got}")
    if plan is not None:
        from robogonio.plan.arms import kinematics_for

        first = plan.ik.joints[plan.schedules[cfg.schedule.order].robot_visits()[0]]
        bad = check_moves(kinematics_for(cfg.robot), np.stack([q, first]), cfg)
        if bad:
            v = max(bad, key=lambda b: b.depth_mm)
            report.add(
                "fault",
                "robot",
                f"the move to the plan's first stop enters {v.zone} ({v.part} {v.depth_mm:.1f} "
                "mm deep): jog the robot to a clear position first",
            )
        else:
            report.add("ok", "robot", "the move to the plan's first stop is clear")


def _camera(report, camera, lights, exposure_s):
    from robogonio.rig.protocols import HardwareFault

    missing = list(getattr(camera, "missing_features", []))
    report.values["camera_shape"] = list(camera.shape)
    report.values["camera_pixel_format"] = getattr(camera, "pixel_format", None)
    if missing:
        report.add("warning", "camera", f"features it lacks: {', '.join(missing)}")
    else:
        report.add("ok", "camera", f"{camera.shape[1]} x {camera.shape[0]} px, all features set")
    lights.all_off()
    try:
        camera.set_exposure(exposure_s)
        dark = camera.capture().image.astype(float)
    except HardwareFault as exc:
        report.add("fault", "camera", f"no frame: {exc}")
        return None
    level, black_dn = float(np.median(dark)), camera.black_level_dn
    report.values["dark_median_dn"] = level
    off = level - black_dn
    if abs(off) > max(5.0, 0.002 * (camera.saturation - black_dn)):
        report.add(
            "warning",
            "camera",
            f"dark frame at {level:.1f} DN, black level configured {black_dn:.1f} DN: set "
            "[hardware] camera_black_level_dn (or cover the lens: is there light in the cell?)",
        )
    else:
        report.add("ok", "camera", f"dark frame at {level:.1f} DN (black level {black_dn:.1f})")
    if np.mean(dark >= camera.saturation) > 1e-4:
        report.add("fault", "camera", "the dark frame saturates: the camera is not linear raw")
    return dark


def _lights(report, camera, lights, dark, exposure_s, used=None, drift_dn: float = 0.0):
    from robogonio.rig.protocols import HardwareFault
    from robogonio.sensor import brighter_than_dark

    gains, lit = [], []
    for i in range(lights.count):
        try:
            lights.on(i)
            if camera is not None and dark is not None:
                camera.set_exposure(exposure_s)
                img = camera.capture().image.astype(float)
                gains.append(float(np.mean(img) - np.mean(dark)))
                lit.append(brighter_than_dark(img, dark, drift_dn))
        except HardwareFault as exc:
            report.add("fault", "lights", f"bulb {i}: {exc}")
            gains.append(float("nan"))
            lit.append(False)
        finally:
            lights.all_off()
    if lights.state() is not None:
        report.add("fault", "lights", "a bulb is still on after all off")
    if camera is None or dark is None:
        report.add("ok", "lights", f"{lights.count} bulbs switched on and off, read back")
        return
    g = np.array(gains)
    report.values["bulb_signal_dn"] = [round(v, 3) for v in gains]
    dead = [i for i, ok in enumerate(lit) if not ok]  # the acquisition's own test
    needed = [i for i in dead if used is None or i in used]
    if needed:
        report.add(
            "fault",
            "lights",
            f"bulbs {needed} do not brighten the image: a dead bulb, a relay channel that is "
            "not the bulb's ([hardware] lights_channels), or the camera looks away from the "
            "stand",
        )
    if len(needed) < len(dead):
        report.add(
            "warning",
            "lights",
            f"bulbs {sorted(set(dead) - set(needed))} do not brighten the image from here; "
            "the plan's scans do not use them",
        )
    if not dead:
        report.add(
            "ok", "lights", f"every bulb brightens the image (mean {np.nanmin(g):.2f} DN at least)"
        )


def check_cell(cfg, robot, camera, lights, plan=None, exposure_s: float = 0.02) -> CellReport:
    """Check the cell's devices without moving the robot; see the module's description.

    ``plan``: also check the move from where the robot stands to the plan's first stop; a
    bulb that its scans never use and that does not light the image here (the horizon bulb
    lights no flat sample) is a warning only.
    ``camera``: None to check the robot and the lights only.
    """
    report = CellReport()
    if robot is not None:
        _robot(report, cfg, robot, plan)
    dark = None
    if camera is not None:
        dark = _camera(report, camera, lights, exposure_s)
    if lights is not None:
        used = None if plan is None else set(np.unique(plan.schedule.light).tolist())
        _lights(report, camera, lights, dark, exposure_s, used, cfg.uncertainty.black_level_dn)
    return report
