"""Acquisition: sessions with a crash-safe journal, exposure control, the runner, on the
simulated rig or the real cell.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import sys
from pathlib import Path

import numpy as np

from robogonio.acquire.exposure import ExposurePolicy
from robogonio.acquire.runner import AcquisitionError, RetryPolicy, Runner, kind_schedule
from robogonio.acquire.session import Session, SessionMismatch
from robogonio.channels import RGB, Channels
from robogonio.io.atomic import atomic_write, write_json
from robogonio.io.plan import plan_summary
from robogonio.rig.connect import close_devices
from robogonio.rig.protocols import Devices
from robogonio.sensor import SensorModel
from robogonio.targets import KIND_SPECS, Kind, kind_spec

__all__ = [
    "AcquireOptions",
    "AcquisitionError",
    "ExposurePolicy",
    "RetryPolicy",
    "Runner",
    "Session",
    "SessionMismatch",
    "acquire_real",
    "acquire_twin",
    "close_devices",
    "dry_run",
    "kind_schedule",
    "kind_visits",
    "modeled_robot_time",
    "rig_digest",
    "scan_plan",
    "sensor_from_hardware",
    "session_channels",
    "session_sensor",
    "twin_from_session",
]


def rig_digest(cfg) -> str:
    """SHA-256 of a rig configuration without its ``[hardware]`` section (the camera's
    identity, bit depth and black level are in a real session's device description).
    """
    text = json.dumps(cfg.measurement_dict(), sort_keys=True)
    return hashlib.sha256(text.encode()).hexdigest()


def modeled_robot_time(plan, kind: str, root) -> dict:
    """The modeled robot time of a session of ``kind`` along ``plan`` (in ``root``), s, by
    part, and what of it is the devices' floor and what the software's own.

    - The floor (``floor_s``): the plan's moves, settling and bulb switching, the kept
      exposures and their readouts at the devices' stated values, and what switching the
      next bulb during a readout saved or cost (``overlap_s``, ``robogonio.plan.schedule.
      readout_overlap_s``).
    - The software's share (``software_s``): the trial exposures and their readouts, the
      retakes of faulty frames (``retake_s``: each at its capture's first exposure and a
      readout), the computation and writing between captures as the session measured it
      (``computation_s``, ``robogonio.acquire.clock``; 0 for a session from before it was
      kept) and the waits before retries (``waits_s``).
    - ``total_s`` is their sum; ``software_share`` the software's part of it.
    """
    from robogonio.plan.schedule import Schedule, readout_overlap_s, schedule_duration_s

    s, k = kind_schedule(plan, kind)
    schedule = Schedule("per-stop", s, k)
    d = schedule_duration_s(schedule, plan.ik.joints, plan.config)
    with Session.open(root) as session:
        records = {r.capture: r for r in session.captures()}
        trial_of = session.trial_exposures()
        timing = session.software_times()
    kept = [e for r in records.values() for e in r.exposures_s]
    trials = [e for t in trial_of.values() for e in t]
    frames = [
        len(records[c].exposures_s) + len(trial_of.get(c, [])) if c in records else 0
        for c in range(len(schedule))
    ]
    readout = plan.config.capture.readout_s
    out = {k: d[k] for k in ("moves_s", "settle_s", "lights_s")}
    out["exposure_s"] = float(sum(kept))
    out["trial_exposure_s"] = float(sum(trials))
    out["readout_s"] = readout * (len(kept) + len(trials))
    out["overlap_s"] = readout_overlap_s(schedule, frames, plan.config.capture)
    out["frames"], out["trial_frames"] = len(kept), len(trials)
    out["retakes"] = int(sum(r.attempts for r in records.values()))
    out["retake_s"] = float(
        sum(r.attempts * (r.exposures_s[0] + readout) for r in records.values())
    )
    out["computation_s"] = float(sum(t[0] for t in timing.values()))
    out["waits_s"] = float(sum(t[1] for t in timing.values()))
    floor = ("moves_s", "settle_s", "lights_s", "exposure_s", "overlap_s")
    out["floor_s"] = sum(out[k] for k in floor) + readout * len(kept)
    out["software_s"] = (
        out["trial_exposure_s"] + readout * len(trials)
        + out["retake_s"] + out["computation_s"] + out["waits_s"]
    )  # fmt: skip
    out["total_s"] = out["floor_s"] + out["software_s"]
    out["software_share"] = out["software_s"] / out["total_s"] if out["total_s"] > 0 else 0.0
    return out


@dataclasses.dataclass(frozen=True)
class AcquireOptions:
    """How an acquisition runs, on the twin or the real cell.

    Attributes
    ----------
    resume : bool
        Continue the session in the folder (refused if it is of another plan, rig, kind or
        twin) instead of creating one (refused if the folder holds one).
    progress : bool
        A progress line on stderr.
    retry : RetryPolicy, optional
        Retries of a device fault (default ``RetryPolicy()``).
    exposure : ExposurePolicy, optional
        Exposure control (default ``ExposurePolicy()``).
    sleep : callable, optional
        ``sleep(seconds)`` between retries (``time.sleep``; tests pass a no-op).
    """

    resume: bool = False
    progress: bool = True
    retry: RetryPolicy | None = None
    exposure: ExposurePolicy | None = None
    sleep: object = None


def _run(plan, kind, out, info, devices, options: AcquireOptions, truth=None, on_create=None):
    """Create (or resume) the session and run the schedule of ``kind`` on ``devices``."""
    from robogonio.config import render_toml

    out = Path(out)
    if options.resume:
        session = Session.open(out, expect=info, write=True)
    else:
        session = Session.create(out, info)
        write_json(session.root / "plan" / "plan.json", plan_summary(plan))
        with atomic_write(session.root / "plan" / "rig.toml", "w") as f:
            f.write(render_toml(plan.config))
        for name in ("plan/plan.json", "plan/rig.toml"):  # for session repair to restore
            session.keep_text(name, (session.root / name).read_text())
        if on_create is not None:
            on_create(session)
    robot, camera, lights = devices
    kw = {} if options.sleep is None else {"sleep": options.sleep}
    try:
        runner = Runner(
            session=session,
            plan=plan,
            robot=robot,
            camera=camera,
            lights=lights,
            kind=kind,
            truth=truth,
            progress=options.progress,
            retry=options.retry or RetryPolicy(),
            exposure=options.exposure or ExposurePolicy(),
            sensor=session_sensor(info),
            **kw,
        )
        return runner.run()
    finally:
        session.close()


def sensor_from_hardware(hw) -> SensorModel:
    """The real camera's sensor from ``[hardware]``."""
    return SensorModel(
        bits=int(hw.camera_bits),
        black_level_dn=float(hw.camera_black_level_dn),
        gain_dn_per_e=float(hw.camera_gain_dn_per_e),
        read_noise_dn=float(hw.camera_read_noise_dn),
    )


def session_channels(info: dict) -> Channels:
    """The channels a session's frames hold (``device.channels``; RGB, the default, is not
    written, so an RGB session's description is what it always was).
    """
    dev = info.get("device") or {}
    if "channels" not in dev:
        return RGB
    try:
        return Channels.from_dict(dev["channels"])
    except ValueError as exc:
        raise ValueError(f"session.json: device.channels: {exc}") from None


def session_sensor(info: dict) -> SensorModel:
    """The sensor a session was acquired with (its device description).

    Sessions written before the sensor was recorded: the twin's from its parameters, a real
    camera's from its recorded bit depth and black level.
    """
    dev = info.get("device") or {}
    if not isinstance(dev, dict):
        raise ValueError("session.json: 'device' must be a table")
    if "sensor" in dev:
        try:
            return SensorModel.from_dict(dev["sensor"])
        except (TypeError, ValueError) as exc:
            raise ValueError(f"session.json: device.sensor: {exc}") from exc
    if dev.get("rig") == "twin" and isinstance(dev.get("params"), dict):
        from robogonio.rig.sim.twin import TwinParams

        return TwinParams.from_dict(dev["params"]).sensor_model()
    if "camera_bits" in dev:
        return SensorModel(
            bits=int(dev["camera_bits"]),
            black_level_dn=float(dev.get("camera_black_level_dn", 0.0)),
        )
    raise ValueError("session.json records no camera (device.sensor); acquire it again")


def _info(plan, kind, device) -> dict:
    kind_spec(kind)  # a known kind, or the kinds are named
    channels = plan.config.hardware.channels
    if not channels.is_rgb:  # an RGB session's description is what it always was
        device = {**device, "channels": channels.to_dict()}
    return {
        "kind": str(kind),
        "plan_digest": plan.digest(),
        "rig_digest": rig_digest(plan.config),
        "captures": len(kind_schedule(plan, kind)[0]),
        "device": device,
    }


def acquire_twin(
    plan,
    kind: str,
    out,
    *,
    material: str = "lambertian",
    seed: int = 0,
    params=None,
    faults=None,
    options: AcquireOptions | None = None,
) -> dict:
    """Acquire a session of ``kind`` on the simulated rig with a checked plan.

    ``material``, ``seed``, ``params`` (``TwinParams``) and ``faults`` make the twin;
    ``options``: how the acquisition runs (``AcquireOptions``: resume, progress, retries,
    exposure control). A new session refuses a folder that already holds one; a resumed
    one refuses a session of another plan, rig, kind or twin. The twin's truth is written
    to ``truth/`` beside the session.
    """
    from robogonio.io.truth import write_truth
    from robogonio.rig.sim.twin import TwinParams, make_twin

    params = params or TwinParams()
    info = _info(
        plan,
        kind,
        {
            "rig": "twin",
            "seed": int(seed),
            "material": material if kind == Kind.MATERIAL else None,
            "params": params.to_dict(),
            "sensor": params.sensor_model().to_dict(),
        },
    )
    twin = make_twin(plan.config, kind, material, seed, params, faults)

    def truth(c):
        return {
            "cam2base": twin.true_cam2base().tolist(),
            "flange2base": twin.robot.true_flange_pose().tolist(),
        }

    def on_create(session):
        write_truth(session.root, twin.truth())

    from threadpoolctl import threadpool_limits

    # The twin's rendering is many products of long, thin arrays, which BLAS threads speed
    # up by a tenth of the wall time at twice the CPU: one thread renders the frames.
    with threadpool_limits(limits=1, user_api="blas"):
        return _run(
            plan,
            kind,
            out,
            info,
            Devices(twin.robot, twin.camera, twin.lights),
            options or AcquireOptions(),
            truth=truth,
            on_create=on_create,
        )


def scan_plan(
    kind: str, config=None, plan_dir=None, step_deg=None, calibration_poses=None, seed: int = 0
):
    """The checked plan a session of ``kind`` is taken along.

    ``plan_dir``: a plan folder of ``robogonio plan`` (read back and checked); else planned
    here from ``config`` (a rig.toml, default the default rig) with ``step_deg``, or, for
    the checkerboard and the artifact, ``calibration_poses`` seeded poses of varied distance
    and placement instead of the hemisphere (for the checkerboard, each seeing all of the
    rig's board: ``robogonio.plan.calibration.calibration_plan``).
    """
    from robogonio.config import load_config
    from robogonio.io.plan import read_plan
    from robogonio.plan import make_plan

    if calibration_poses is not None:
        from robogonio.plan.calibration import calibration_plan, calibration_stops

        if not kind_spec(kind).calibration_poses:
            takes = [str(k) for k, s in KIND_SPECS.items() if s.calibration_poses]
            raise ValueError(f"calibration poses are for {' and '.join(takes)} captures")
        if plan_dir is not None:
            raise ValueError("calibration poses are planned here: give no plan folder")
        cfg = load_config(config)
        if kind == Kind.CHECKERBOARD:  # its views must see the whole board
            return calibration_plan(cfg, calibration_poses, seed=seed)
        return make_plan(cfg, stops=calibration_stops(cfg, calibration_poses, seed=seed))
    if plan_dir is not None:
        if config is not None or step_deg is not None:
            raise ValueError(
                "a plan folder carries its own rig.toml and grid: give the plan, or a rig and "
                "a step to plan here, not both"
            )
        return read_plan(plan_dir)
    return make_plan(load_config(config), step_deg=step_deg)


def kind_visits(plan, kind: str) -> np.ndarray:
    """Stops (m,) in the order an acquisition of ``kind`` visits them."""
    from robogonio.plan.planner import visits_of

    return visits_of(kind_schedule(plan, kind)[0])


def acquire_real(
    plan,
    kind: str,
    out,
    *,
    offline: bool = False,
    devices=None,
    options: AcquireOptions | None = None,
) -> dict:
    """Acquire a session of ``kind`` on the real cell of ``plan.config`` (its ``[hardware]``).

    Online, the robot is commanded over RWS to the plan's joints only. ``offline=True``: the
    controller runs the RAPID module of this acquisition's visits (written to
    ``plan/scan_<kind>.mod`` in the session, and to be loaded on the controller before the
    scan starts) and the acquisition follows its in-position handshake. ``devices``:
    ``(robot, camera, lights)`` to use instead of connecting (tests, a custom cell). The
    devices are closed at the end, all lights off, whatever happens. ``options``: how the
    acquisition runs (``AcquireOptions``).
    """
    from robogonio.plan.rapid import rapid_module

    cfg = plan.config
    visits = kind_visits(plan, kind)
    hw = cfg.hardware
    device = {  # what a resumed scan must share (not how the devices are reached)
        "rig": "real",
        "mode": "offline" if offline else "online",
        "camera_serial": hw.camera_serial,
        "camera_bits": hw.camera_bits,
        "camera_black_level_dn": hw.camera_black_level_dn,
        "sensor": sensor_from_hardware(hw).to_dict(),
        "lights_channels": [int(c) for c in hw.lights_channels],
    }
    info = _info(plan, kind, device)
    module = rapid_module(plan, visits=visits, kind=kind) if offline else None
    options = options or AcquireOptions()
    if options.resume and offline:
        first = _first_visit_to_capture(out, plan, kind)
        if first > 1:
            print(
                f"robogonio acquire: resuming at visit {first}: set nFirstVisit := {first} in "
                "the module before starting it (at 1, the robot passes through the visits "
                "captured before)",
                file=sys.stderr,
            )

    def write_module(session):
        if module is not None:
            path = session.root / "plan" / f"scan_{kind}.mod"
            path.write_text(module)
            print(
                f"robogonio acquire: load {path} on the controller and start it; waiting for "
                f"{hw.in_position_signal}",
                file=sys.stderr,
            )

    if devices is None:
        from robogonio.rig.connect import connect_real

        devices = connect_real(cfg, plan.ik.joints, offline=offline, visits=plan.ik.joints[visits])
    try:
        return _run(
            plan,
            kind,
            out,
            info,
            devices,
            options,
            on_create=write_module,
        )
    finally:
        close_devices(devices)


def _first_visit_to_capture(root, plan, kind) -> int:
    """The 1-based visit of the first capture still to take in a session."""
    stops = kind_schedule(plan, kind)[0]
    with Session.open(root) as s:
        done = s.verified_captures()
    todo = [c for c in range(len(stops)) if c not in done]
    if not todo:
        return 1
    boundaries = np.concatenate([[True], stops[1:] != stops[:-1]])
    return int(np.cumsum(boundaries)[todo[0]])


def dry_run(plan, kind: str, out=None, lights_port: str | None = None) -> dict:
    """Walk the schedule of ``kind`` with the real robot and lights drivers in dry-run mode:
    nothing is sent, every command is logged. Checks every move (the plan's and the robot's
    own check from the previous target) and writes the commands to ``out`` (a ``.txt`` file,
    or a folder to hold ``dry_run.txt``), atomically.
    """
    from robogonio.rig.connect import connect_real

    cfg = plan.config
    robot, _, lights = connect_real(cfg, plan.ik.joints, dry_run=True, camera=False)
    stops, bulbs = kind_schedule(plan, kind)
    from robogonio.plan.planner import check_visits

    check_visits(plan, kind_visits(plan, kind))
    lines, here = [], None
    for c, (s, k) in enumerate(zip(stops, bulbs, strict=True)):
        if s != here:
            robot.move_to_joints(plan.ik.joints[s])
            lines.append(f"capture {c}: robot  {robot.sent[-1]}")
            here = s
        lights.on(int(k))
        lines.append(f"capture {c}: lights {lights.sent[-1]}")
    lights.all_off()
    lines.append(f"end: lights {lights.sent[-1]}")
    text = "\n".join(lines) + "\n"
    if out is not None:
        out = Path(out) if Path(out).suffix == ".txt" else Path(out) / "dry_run.txt"
        out.parent.mkdir(parents=True, exist_ok=True)
        with atomic_write(out, "w") as f:
            f.write(text)
    moves = int(sum(1 for line in lines if " robot " in line))
    return {
        "kind": kind,
        "captures": len(stops),
        "moves": moves,
        "light_commands": len(lights.sent),
        "robot_commands": len(robot.sent),
        "commands_file": None if out is None else str(out),
    }


def twin_from_session(root, kind: str | None = None):
    """The simulated cell a twin session was acquired on (same seed and parameters), for
    procedures that drive the rig again (the photometric refinement).
    """
    from robogonio.config import load_config
    from robogonio.rig.sim.twin import TwinParams, make_twin

    root = Path(root)
    info = json.loads((root / "session.json").read_text())
    dev = info.get("device", {})
    if dev.get("rig") != "twin":
        raise ValueError(
            f"{root} was not acquired on the simulated rig: drive the cell itself (--rig real)"
        )
    params = TwinParams.from_dict(dev.get("params", {}))
    cfg = load_config(root / "plan" / "rig.toml")
    return make_twin(
        cfg, kind or info["kind"], dev.get("material") or "lambertian", dev["seed"], params
    )
