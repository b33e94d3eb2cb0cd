"""The plan folder: what ``robogonio plan`` writes and every later step reads back.

``targets.csv`` (one row per stop: camera and flange poses as position and scalar-last
quaternion, joints in degrees, IK branch and margins), ``schedule.csv`` (one row per
capture), ``plan.json`` (``plan_summary``: the figures and the plan's digest), ``rig.toml``
and ``scan.mod``. A plan of listed stops and captures (a few-capture plan) has
``stops.json`` too: each stop's ``cam2sample`` (4x4, mm), elevation and azimuth (deg) and
the bulbs captured there. ``read_plan`` plans again from the folder's ``rig.toml`` (and
``stops.json``) and refuses a folder whose ``plan.json`` is not that plan.
"""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np

from robogonio import __version__
from robogonio.config import load_config, render_toml
from robogonio.frames import pq_from_transform
from robogonio.io.atomic import atomic_write, write_json
from robogonio.plan.lights import light_elevations
from robogonio.plan.rapid import rapid_module

__all__ = ["TARGET_COLUMNS", "listed_stops", "plan_summary", "read_plan", "write_plan"]

TARGET_COLUMNS = [
    "stop",
    "elevation_deg",
    "azimuth_deg",
    "cam_x_mm",
    "cam_y_mm",
    "cam_z_mm",
    "cam_qx",
    "cam_qy",
    "cam_qz",
    "cam_qw",
    "flange_x_mm",
    "flange_y_mm",
    "flange_z_mm",
    "flange_qx",
    "flange_qy",
    "flange_qz",
    "flange_qw",
    "q1_deg",
    "q2_deg",
    "q3_deg",
    "q4_deg",
    "q5_deg",
    "q6_deg",
    "roll_deg",
    "branch",
    "wrist_margin_deg",
    "joint_margin_deg",
]


def plan_summary(plan, **extra) -> dict:
    """The plan's summary (``Plan.summary``) with the version of robogonio that wrote it,
    and the ``extra`` items given (those that are not None).
    """
    return {"version": __version__, **plan.summary(), **{k: v for k, v in extra.items() if v}}


def listed_stops(plan) -> dict:
    """A listed plan's stops and captures as ``stops.json`` holds them."""
    return {
        "cam2sample": plan.stops.cam2sample.tolist(),
        "elevation_deg": np.degrees(plan.stops.elevation).tolist(),
        "azimuth_deg": np.degrees(plan.stops.azimuth).tolist(),
        "lights": [np.flatnonzero(k).tolist() for k in plan.keep],
    }


def _read_listed(path: Path, n_lights: int):
    """The stops and the capture mask of a ``stops.json``."""
    from robogonio.io.calibration import read_json
    from robogonio.plan.trajectory import Stops

    d = read_json(path, "stops.json of a few-capture plan")
    try:
        T = np.asarray(d["cam2sample"], float)
        el, az = np.radians(d["elevation_deg"]), np.radians(d["azimuth_deg"])
        keep = np.zeros((len(T), n_lights), bool)
        for i, lights in enumerate(d["lights"]):
            keep[i, np.asarray(lights, int)] = True
    except (KeyError, TypeError, ValueError, IndexError) as exc:
        raise ValueError(f"{path}: not the stops of a plan ({exc}); plan again") from exc
    if T.ndim != 3 or T.shape[1:] != (4, 4) or not (len(T) == len(el) == len(az) == len(keep)):
        raise ValueError(f"{path}: stops of inconsistent lengths or shapes; plan again")
    return Stops(el, az, T), keep


def write_plan(plan, out, extra: dict | None = None) -> dict[str, Path]:
    """Write a checked plan's files into the folder ``out``.

    Files: ``targets.csv``, ``schedule.csv`` (the configured order), ``plan.json``
    (``plan_summary`` with ``extra``), ``rig.toml`` (the rig the plan is for), ``scan.mod``
    (RAPID) and, for a listed plan, ``stops.json``; each written atomically. Returns their
    paths by name.
    """
    if not plan.checked:
        raise ValueError("refusing to write an unchecked plan")
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    files = {}
    ik = plan.ik
    cp, cq = pq_from_transform(ik.cam2base)
    fp, fq = pq_from_transform(ik.flange2base)
    qdeg = np.degrees(ik.joints)
    path = out / "targets.csv"
    with atomic_write(path, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(TARGET_COLUMNS)
        for i in range(len(plan.stops)):
            w.writerow(
                [
                    i,
                    f"{np.degrees(plan.stops.elevation[i]):.6f}",
                    f"{np.degrees(plan.stops.azimuth[i]):.6f}",
                    *(f"{v:.6f}" for v in cp[i]),
                    *(f"{v:.9f}" for v in cq[i]),
                    *(f"{v:.6f}" for v in fp[i]),
                    *(f"{v:.9f}" for v in fq[i]),
                    *(f"{v:.6f}" for v in qdeg[i]),
                    f"{np.degrees(ik.roll[i]):.3f}",
                    int(ik.branch[i]),
                    f"{np.degrees(ik.wrist_margin[i]):.4f}",
                    f"{np.degrees(ik.limit_margin[i]):.4f}",
                ]
            )
    files["targets"] = path

    sched = plan.schedule
    lights_el = np.degrees(light_elevations(plan.config.lights))
    path = out / "schedule.csv"
    with atomic_write(path, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(
            ["capture", "stop", "light", "light_elevation_deg", "elevation_deg", "azimuth_deg"]
        )
        for k, (s, li) in enumerate(zip(sched.stop, sched.light, strict=True)):
            w.writerow(
                [
                    k,
                    int(s),
                    int(li),
                    f"{lights_el[li]:.3f}",
                    f"{np.degrees(plan.stops.elevation[s]):.3f}",
                    f"{np.degrees(plan.stops.azimuth[s]):.3f}",
                ]
            )
    files["schedule"] = path

    if plan.listed:
        path = out / "stops.json"
        write_json(path, listed_stops(plan), indent=1)
        files["stops"] = path
    else:  # a listed plan's stops left in the folder would make it read as that plan
        (out / "stops.json").unlink(missing_ok=True)
    path = out / "plan.json"
    write_json(path, plan_summary(plan, **(extra or {})), indent=2)
    files["plan"] = path
    for name, path, text in (
        ("rig", out / "rig.toml", render_toml(plan.config)),
        _offline_program(plan, out),
    ):
        with atomic_write(path, "w") as f:
            f.write(text)
        files[name] = path
    return files


def _offline_program(plan, out: Path) -> tuple:
    """The controller's own program of the plan: an ABB's RAPID module (``scan.mod``) or a
    Universal Robots arm's URScript (``scan.script``), by the arm's family.
    """
    if plan.kinematics.family == "ur":
        from robogonio.plan.urscript import urscript_program

        return "urscript", out / "scan.script", urscript_program(plan)
    return "rapid", out / "scan.mod", rapid_module(plan)


def read_plan(path):
    """Plan again from a plan folder's ``rig.toml`` and check that it is the plan its
    ``plan.json`` describes (same digest).
    """
    from robogonio.plan import make_plan

    path = Path(path)
    for name in ("rig.toml", "plan.json"):
        if not (path / name).is_file():
            raise ValueError(
                f"{path} is not a plan folder (no {name}); make one with robogonio plan --out DIR"
            )
    cfg = load_config(path / "rig.toml")
    if (path / "stops.json").is_file():
        stops, keep = _read_listed(path / "stops.json", cfg.lights.count)
        plan = make_plan(cfg, stops=stops, captures=keep)
    else:
        plan = make_plan(cfg)
    try:
        digest = json.loads((path / "plan.json").read_text()).get("digest")
    except (json.JSONDecodeError, AttributeError) as exc:
        raise ValueError(f"{path}/plan.json is not a plan summary ({exc}); plan again") from exc
    if digest != plan.digest():
        raise ValueError(
            f"{path}/plan.json does not match the plan its rig.toml gives "
            "(edited or from another version); plan again"
        )
    return plan
