"""Checking a session folder, and rebuilding its journal from the frames.

``check_session`` reads a session and says, finding by finding, what is sound and what is
not: its description, its journal, every journaled frame and dark frame against its
checksum, the frames the journal does not know, and whether a process is writing it. It
changes nothing.

``repair_session`` rebuilds a lost, emptied or damaged journal from the frames on disk: each
frame's TIFF metadata carry what the journal records of its capture (capture, stop, light,
exposures, flange pose, joints, its region of interest's mean, the session's kind and
plan), and its checksum is computed from the file. The old journal is set aside, never
deleted. A frame that does not decode is set aside too (a resumed scan takes its capture
again), and so is one that is not its capture's: of another kind of scan or plan, whose
pixels no longer give the mean recorded with them (rescaled, replaced), or that changed
since the old journal recorded it, where that journal still reads. One without metadata
is left where it is and named. ``check_session`` applies the same tests to the journaled
frames.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from robogonio.acquire.frames import frame_checksum
from robogonio.acquire.session import (
    KEPT,
    CaptureRecord,
    Session,
    SessionDamaged,
    _capture_of,
    _Lock,
    _read_info,
    exposure_key,
    journal_text,
    read_image,
)
from robogonio.io.atomic import atomic_write
from robogonio.io.checksum import file_matches

__all__ = ["SessionReport", "check_session", "repair_session"]


@dataclass
class SessionReport:
    """The findings on a session folder (``ok``, ``warning`` or ``fault``) and its counts."""

    root: str
    findings: list = field(default_factory=list)
    counts: dict = field(default_factory=dict)

    def add(self, level: str, text: str) -> None:
        """Add a finding."""
        self.findings.append({"level": level, "text": text})

    @property
    def ok(self) -> bool:
        """Whether no finding is a fault."""
        return not any(f["level"] == "fault" for f in self.findings)

    def lines(self) -> list[str]:
        """One line per finding."""
        return [f"{f['level']:>7}  {f['text']}" for f in self.findings]

    def to_dict(self) -> dict:
        """The report as JSON-ready values."""
        return {"session": self.root, "ok": self.ok, "findings": self.findings, **self.counts}


#: A frame's region-of-interest mean recomputed from its pixels may differ from the one
#: recorded with it by this much (relative, or DN, per channel) before the frame is called
#: not the one that was taken: the same mask and black level, so rounding alone separates
#: them, and a frame rescaled, replaced or taken of something else departs far more.
ROI_MEAN_RTOL, ROI_MEAN_ATOL_DN = 0.005, 1.0


@dataclass
class _FrameAudit:
    """What a session's frames must agree with: its kind and plan (``session.json``), and
    each frame's own record of its region of interest's mean (the rig and sensor of the
    session recompute it).
    """

    info: dict
    cfg: object = None
    sensor: object = None

    @classmethod
    def of(cls, root: Path, info: dict) -> _FrameAudit:
        from robogonio.acquire import session_sensor
        from robogonio.config import load_config

        try:
            cfg = load_config(root / "plan" / "rig.toml")
        except (OSError, ValueError):
            cfg = None  # check names the missing plan files; the pixels go unchecked
        try:
            sensor = session_sensor(info)
        except ValueError:
            sensor = None
        return cls(info, cfg, sensor)

    def faults(self, path: Path, meta: dict | None, rec: CaptureRecord | None = None) -> list:
        """Why the frame at ``path`` (its metadata ``meta``) is not this session's capture
        (the journal's ``rec`` when given): empty when it is.
        """
        if meta is None:
            return []
        out = [
            f"{path.name} is a frame of another session (its {key} {meta[key]!r}, this "
            f"session's {self.info[key]!r})"
            for key in ("kind", "plan_digest")
            if key in meta and self.info.get(key) is not None and meta[key] != self.info[key]
        ]
        named = _capture_of(path.name)
        if "capture" in meta and named >= 0 and int(meta["capture"]) != named:
            out.append(f"{path.name} holds the frame of capture {meta['capture']}")
        if rec is not None:
            out += [
                f"{path.name}: its metadata say {key} {meta[key]}, the journal {getattr(rec, key)}"
                for key in ("capture", "stop", "light")
                if key in meta and int(meta[key]) != int(getattr(rec, key))
            ]
        recorded = meta.get("roi_mean_dn")
        if recorded is None or self.cfg is None or self.sensor is None:
            return out
        from robogonio.acquire.exposure import roi_stats
        from robogonio.acquire.runner import capture_mask

        img = read_image(path)
        pose = np.asarray(meta["flange2base"], float)
        mean = roi_stats(img, capture_mask(self.cfg, self.info["kind"], img.shape, pose),
                         self.sensor).mean  # fmt: skip
        recorded = np.asarray(recorded, float)
        if np.any(np.abs(mean - recorded) > np.maximum(ROI_MEAN_ATOL_DN, ROI_MEAN_RTOL * recorded)):
            out.append(
                f"{path.name}: its pixels are not the frame that was taken (region-of-interest "
                f"mean {np.round(mean, 1).tolist()} DN, recorded {np.round(recorded, 1).tolist()})"
            )
        return out


def _frame_faults(root: Path, rec: CaptureRecord, audit: _FrameAudit) -> list[str]:
    out = []
    for rel, sha in zip(rec.images, rec.checksums, strict=True):
        path = root / rel
        if not path.is_file():
            out.append(f"{rel} is missing")
            continue
        if not file_matches(path, sha):
            out.append(f"{rel} fails its checksum")
        try:
            out += audit.faults(path, _frame_metadata(path), rec)
        except ValueError as exc:
            out.append(str(exc))
    return out


def check_session(root) -> SessionReport:
    """What is sound and what is not in a session folder (read only)."""
    root = Path(root)
    report = SessionReport(str(root))
    try:
        info = _read_info(root)
    except (FileNotFoundError, SessionDamaged) as exc:
        report.add("fault", str(exc))
        return report
    report.add("ok", f"session.json: a {info['kind']} session of {info.get('captures')} captures")
    _check_plan_files(report, root, info)
    try:
        session = Session.open(root)
        captures = session.captures()
    except SessionDamaged as exc:
        report.add("fault", str(exc))
        return report
    audit = _FrameAudit.of(root, info)
    with session:
        bad = {r.capture: _frame_faults(root, r, audit) for r in captures}
        bad = {c: f for c, f in bad.items() if f}
        good = len(captures) - len(bad)
        report.add(
            "ok" if not bad else "fault",
            f"{good} of {len(captures)} journaled captures "
            "have every frame, each matching its checksum",
        )
        for c, faults in sorted(bad.items())[:20]:
            report.add("fault", f"capture {c}: " + "; ".join(faults) + " (resume takes it again)")
        _check_darks(report, root, session, captures)
        images, darks = session.unjournaled_frames()
        if images or darks:
            level = "fault" if len(images) > 1 or len(darks) > 1 else "warning"
            report.add(
                level,
                f"frames the journal does not know: {len(images)} capture(s) "
                f"{sorted(images)[:10]}, {len(darks)} dark frame(s)"
                + (
                    "; `robogonio session repair` rebuilds the journal from the frames"
                    if level == "fault"
                    else " (the capture in flight when a run stopped)"
                ),
            )
        total = info.get("captures")
        if total is not None and good < total:
            report.add(
                "warning",
                f"incomplete: {total - good} of {total} captures to take (acquire --resume)",
            )
        report.counts = {"captures": total, "journaled": len(captures), "verified": good}
    holder = _Lock.holder(root)  # found without writing (a read-only folder is checked too)
    if holder is not None:
        report.add("warning", f"{root} is being written by {holder}")
    return report


def _check_plan_files(report: SessionReport, root: Path, info: dict) -> None:
    """The plan the session was taken along (``plan/plan.json``, ``plan/rig.toml``): there,
    and the one ``session.json`` names; a missing one is restored by repair when the
    journal kept it.
    """
    import json

    missing = [n for n in KEPT[1:] if not (root / n).is_file()]
    for name in missing:
        way = (
            "`robogonio session repair` restores it from the journal"
            if journal_text(root, name) is not None
            else "copy the plan folder the session was taken along into it"
        )
        report.add("fault", f"{name} is gone (the reduction reads it): {way}")
    if missing or "plan_digest" not in info:
        return
    try:
        digest = json.loads((root / "plan" / "plan.json").read_text()).get("digest")
    except (OSError, ValueError, AttributeError):
        digest = None
    if digest != info["plan_digest"]:
        report.add(
            "fault",
            "plan/plan.json is not the plan this session was taken along (another digest): "
            "put that plan's folder back",
        )


def _check_darks(report: SessionReport, root: Path, session: Session, captures) -> None:
    darks = session.darks()
    have = set()
    for e, (rel, sha) in sorted(darks.items()):
        path = root / rel
        if not file_matches(path, sha):
            report.add(
                "fault",
                f"dark frame {rel} is missing or fails its checksum (resume takes it again)",
            )
        else:
            have.add(exposure_key(e))
    needed = {exposure_key(e) for r in captures for e in r.exposures_s}
    missing = sorted(needed - have)
    report.add(
        "ok" if not missing else "fault",
        f"{len(have)} dark frames sound"
        + (f"; none for exposure(s) {missing} s" if missing else ", one for every exposure"),
    )


def _frame_metadata(path: Path) -> dict | None:
    """The journal's fields stored with a frame, None if it has none; raises ``ValueError``
    for a file that does not decode.
    """
    import tifffile

    try:
        with tifffile.TiffFile(path) as tif:
            tif.pages[0].asarray()
            meta = tif.shaped_metadata[0] if tif.shaped_metadata else {}
    except Exception as exc:  # any decoding failure: a damaged file
        raise ValueError(f"{path.name} does not decode ({exc})") from exc
    return meta if "capture" in meta or meta.get("dark") else None


def _rebuilt_record(c: int, frames: dict, root: Path) -> CaptureRecord | None:
    """The journal row of capture ``c`` from its frames' metadata (``{k: (rel, meta)}``);
    None if a frame of it is missing.
    """
    first = frames[min(frames)][1]
    exposures = first.get("exposures_s") or [frames[k][1]["exposure_s"] for k in sorted(frames)]
    if sorted(frames) != list(range(len(exposures))):
        return None
    rels = [frames[k][0] for k in range(len(exposures))]
    t = (root / rels[0]).stat().st_mtime
    return CaptureRecord(
        capture=c,
        stop=int(first["stop"]),
        light=int(first["light"]),
        exposures_s=[float(e) for e in exposures],
        images=rels,
        checksums=[frame_checksum(root / r) for r in rels],
        flange2base=np.array(first["flange2base"], float),
        joints=np.array(first["joints"], float),
        roi_mean_dn=[frames[k][1].get("roi_mean_dn") for k in range(len(exposures))],
        attempts=0,
        t_start=t,
        t_end=t,
    )


def repair_session(root) -> SessionReport:
    """Rebuild a session's journal from its frames (see the module docstring)."""
    root = Path(root)
    report = SessionReport(str(root))
    kept = {n: journal_text(root, n) for n in KEPT}
    for name, text in kept.items():
        if text is not None and not (root / name).exists():
            (root / name).parent.mkdir(exist_ok=True)
            with atomic_write(root / name, "w") as f:
                f.write(text)
            report.add("ok", f"{name} restored from the journal, which kept it")
    info = _read_info(root)  # a session folder with a readable description
    journaled = _old_records(root)
    lock = _Lock(root).acquire()
    stamp = time.strftime("%Y%m%dT%H%M%S")
    try:
        (root / "set_aside").mkdir(exist_ok=True)
        for suffix in ("", "-wal", "-shm"):
            old = root / f"journal.sqlite{suffix}"
            if old.exists():
                old.replace(root / "set_aside" / f"{stamp}_journal.sqlite{suffix}")
        report.add("ok", f"old journal (if any) set aside in set_aside/{stamp}_journal.sqlite")
        session = Session(root, lock)
        for name in KEPT:  # the rebuilt journal keeps the copies again
            if (root / name).is_file():
                session.keep_text(name, (root / name).read_text())
        _rebuild(session, report, _FrameAudit.of(root, info), journaled)
    finally:
        lock.release()
    return report


def _frames_with_metadata(session: Session, sub: str, damaged: list):
    """``(path, metadata)`` of the frames in ``sub``; those that do not decode are set aside
    (and named in ``damaged``).
    """
    for path in sorted((session.root / sub).glob("*.tiff")):
        try:
            meta = _frame_metadata(path)
        except ValueError as exc:
            damaged.append(str(exc))
            session.set_aside(f"{sub}/{path.name}", "does not decode (repair)")
            continue
        yield path, meta


def _old_records(root: Path) -> dict:
    """The captures of the journal about to be set aside, where it still reads: what the
    frames must agree with (empty for a journal that is gone or damaged).
    """
    try:
        with Session.open(root) as s:
            return {r.capture: r for r in s.captures()}
    except (SessionDamaged, OSError):
        return {}


def _disagreement(path: Path, meta: dict, audit: _FrameAudit, old: dict) -> list:
    """Why a frame is not its capture's: its metadata against the session and its pixels,
    and against the old journal's record of it (its checksum, where that journal reads).
    """
    c, k = _capture_of(path.name), int(path.stem.split("_e")[-1])
    rec = old.get(c)
    out = audit.faults(path, meta, rec)
    if rec is not None and k < len(rec.checksums) and not file_matches(path, rec.checksums[k]):
        out.append(f"{path.name} changed since the journal recorded it (another checksum)")
    return out


def _rebuild(session: Session, report: SessionReport, audit: _FrameAudit, old: dict) -> None:
    root = session.root
    groups: dict = {}
    plain, damaged = [], []
    for path, meta in _frames_with_metadata(session, "images", damaged):
        if meta is None:
            plain.append(path.name)
            continue
        why = _disagreement(path, meta, audit, old)
        if why:
            damaged.append("; ".join(why))
            session.set_aside(f"images/{path.name}", "; ".join(why) + " (repair)")
            continue
        k = int(path.stem.split("_e")[-1])
        groups.setdefault(_capture_of(path.name), {})[k] = (f"images/{path.name}", meta)
    rebuilt, partial = 0, []
    for c, frames in sorted(groups.items()):
        rec = _rebuilt_record(c, frames, root)
        if rec is None:
            partial.append(c)
            continue
        session.commit_capture(rec)
        rebuilt += 1
    darks = 0
    for path, meta in _frames_with_metadata(session, "darks", damaged):
        e = meta["exposure_s"] if meta else float(path.stem.removeprefix("dark_"))
        session.commit_dark(float(e), f"darks/{path.name}", frame_checksum(path))
        darks += 1
    session.log("warning", f"journal rebuilt from the frames: {rebuilt} captures, {darks} darks")
    session.db.close()
    report.add("ok", f"journal rebuilt: {rebuilt} capture(s) and {darks} dark frame(s)")
    if partial:
        report.add("warning", f"captures with frames missing, left to take again: {partial}")
    if damaged:
        report.add("warning", f"{len(damaged)} frame(s) set aside: " + "; ".join(damaged[:5]))
    if plain:
        report.add(
            "fault",
            f"{len(plain)} frame(s) without metadata (written before it was "
            f"kept) could not be journaled: {plain[:5]}",
        )
    report.counts = {"rebuilt": rebuilt, "darks": darks, "set_aside": len(damaged)}
