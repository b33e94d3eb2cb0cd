"""Acquisition: sessions with a crash-safe journal, exposure control, the runner."""

from __future__ import annotations

import dataclasses
import hashlib
import json
from pathlib import Path

from robogonio.acquire.exposure import ExposurePolicy
from robogonio.acquire.runner import AcquisitionError, RetryPolicy, Runner, kind_schedule
from robogonio.acquire.session import Session, SessionMismatch

__all__ = [
    "AcquisitionError",
    "ExposurePolicy",
    "RetryPolicy",
    "Runner",
    "Session",
    "SessionMismatch",
    "acquire_twin",
    "kind_schedule",
    "rig_digest",
    "twin_from_session",
]

KINDS = ("material", "spectralon", "checkerboard", "artifact", "mirror")


def rig_digest(cfg) -> str:
    """SHA-256 of a rig configuration."""
    return hashlib.sha256(json.dumps(cfg.to_dict(), sort_keys=True).encode()).hexdigest()


def acquire_twin(
    plan,
    kind: str,
    out,
    *,
    material: str = "lambertian",
    seed: int = 0,
    params=None,
    faults=None,
    resume: bool = False,
    progress: bool = True,
    retry: RetryPolicy | None = None,
    exposure: ExposurePolicy | None = None,
    sleep=None,
) -> dict:
    """Acquire a session of ``kind`` on the simulated rig with a checked plan.

    A new session refuses a folder that already holds one; ``resume=True``
    continues it and refuses a session of another plan, rig, kind or twin.
    The twin's truth is written to ``truth/`` beside the session.
    """
    from robogonio.config import render_toml
    from robogonio.rig.sim.twin import TwinParams, make_twin

    if kind not in KINDS:
        raise ValueError(f"kind must be one of {KINDS}, got {kind!r}")
    params = params or TwinParams()
    twin = make_twin(
        plan.config, kind if kind != "material" else "material", material, seed, params, faults
    )
    info = {
        "kind": kind,
        "plan_digest": plan.digest(),
        "rig_digest": rig_digest(plan.config),
        "captures": len(kind_schedule(plan, kind)[0]),
        "device": {
            "rig": "twin",
            "seed": int(seed),
            "material": material if kind == "material" else None,
            "params": dataclasses.asdict(params),
        },
    }
    out = Path(out)
    if resume:
        session = Session.open(out, expect=info)
    else:
        session = Session.create(out, info)
        (session.root / "plan" / "plan.json").write_text(json.dumps(plan.summary(), indent=2))
        (session.root / "plan" / "rig.toml").write_text(render_toml(plan.config))
        (session.root / "truth" / "truth.json").write_text(json.dumps(twin.truth(), indent=2))

    def truth(c):
        return {
            "cam2base": twin.true_cam2base().tolist(),
            "flange2base": twin.robot.true_flange_pose().tolist(),
        }

    kw = {}
    if sleep is not None:
        kw["sleep"] = sleep
    runner = Runner(
        session=session,
        plan=plan,
        robot=twin.robot,
        camera=twin.camera,
        lights=twin.lights,
        kind=kind,
        truth=truth,
        progress=progress,
        retry=retry or RetryPolicy(),
        exposure=exposure or ExposurePolicy(),
        **kw,
    )
    try:
        return runner.run()
    finally:
        session.close()


def twin_from_session(root, kind: str | None = None):
    """The simulated cell a twin session was acquired on (same seed and parameters), for
    procedures that drive the rig again (the photometric refinement)."""
    from robogonio.config import load_config
    from robogonio.rig.sim.twin import TwinParams, make_twin

    root = Path(root)
    info = json.loads((root / "session.json").read_text())
    dev = info.get("device", {})
    if dev.get("rig") != "twin":
        raise ValueError(f"{root} was not acquired on the simulated rig")
    fields = {f.name for f in dataclasses.fields(TwinParams)}
    params = TwinParams(
        **{
            k: (tuple(v) if isinstance(v, list) else v)
            for k, v in dev.get("params", {}).items()
            if k in fields
        }
    )
    cfg = load_config(root / "plan" / "rig.toml")
    return make_twin(
        cfg, kind or info["kind"], dev.get("material") or "lambertian", dev["seed"], params
    )
