"""The session store: one folder per acquisition with a crash-safe journal.

Layout of a session folder::

    session.json        kind, plan digest, rig, device description (written once)
    journal.sqlite      the journal (SQLite, WAL): captures, dark frames, events
    images/             16-bit TIFF frames, one per exposure of each capture
    darks/              dark frames, one per exposure time used
    previews/           PNG previews a person can look at
    plan/               the plan the session was acquired with
    truth/              the twin's ground truth (simulated rig only; never read by the pipeline)

A frame is written to a temporary file, flushed and fsynced, renamed into
place and its folder fsynced before its journal row commits, in one
transaction per capture; so a crash loses at most the capture in flight. No
frame is ever written over: a file in the way (the capture in flight when a
run stopped, or a frame that failed its checksum) is set aside in
``set_aside/`` first.

A session is written by one process at a time: the acquisition holds an
exclusive lock (``session.lock``, with ``session.owner`` saying who holds it)
for its whole run. Opened to write, a session whose journal does not match the
frames on disk (an emptied, deleted or foreign journal) is refused:
``check_session`` says what is wrong, ``repair_session`` rebuilds the journal
from the frames, whose TIFF metadata carry what the journal records.
"""

from __future__ import annotations

import json
import os
import socket
import sqlite3
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from robogonio.acquire.frames import (  # a session's frame files, re-exported here
    SessionDamaged,
    VerifiedFrame,
    open_image,
    read_image,
    read_image_window,
    read_verified_image,
    read_verified_window,
    write_image_atomic,
)
from robogonio.io.atomic import fsync_dir, write_json
from robogonio.io.checksum import file_matches

__all__ = [
    "CaptureRecord",
    "DarkFiles",
    "Session",
    "SessionBusy",
    "SessionDamaged",
    "SessionMismatch",
    "VerifiedFrame",
    "exposure_key",
    "journaled_captures",
    "open_image",
    "read_connection",
    "read_image",
    "read_image_window",
    "read_verified_image",
    "read_verified_window",
    "write_image_atomic",
]

SCHEMA = """
CREATE TABLE IF NOT EXISTS meta (key TEXT PRIMARY KEY, value TEXT NOT NULL);
CREATE TABLE IF NOT EXISTS captures (
    capture INTEGER PRIMARY KEY,
    stop INTEGER NOT NULL,
    light INTEGER NOT NULL,
    exposures_s TEXT NOT NULL,
    images TEXT NOT NULL,
    checksums TEXT NOT NULL,
    flange2base TEXT NOT NULL,
    joints TEXT NOT NULL,
    roi_mean_dn TEXT NOT NULL,
    attempts INTEGER NOT NULL,
    t_start REAL NOT NULL,
    t_end REAL NOT NULL
);
CREATE TABLE IF NOT EXISTS darks (
    exposure_s REAL PRIMARY KEY,
    image TEXT NOT NULL,
    checksum TEXT NOT NULL,
    t REAL NOT NULL
);
CREATE TABLE IF NOT EXISTS trials (
    capture INTEGER PRIMARY KEY,
    exposures_s TEXT NOT NULL
);
CREATE TABLE IF NOT EXISTS timing (
    capture INTEGER PRIMARY KEY,
    software_s REAL NOT NULL,
    waits_s REAL NOT NULL
);
CREATE TABLE IF NOT EXISTS events (
    id INTEGER PRIMARY KEY AUTOINCREMENT,
    t REAL NOT NULL,
    level TEXT NOT NULL,
    message TEXT NOT NULL
);
"""


#: How a session description's keys read in a message.
_DESCRIBED = {
    "plan_digest": "plan",
    "rig_digest": "rig configuration (rig.toml)",
    "captures": "number of captures",
    "kind": "kind of scan",
    "device": "device (twin or real cell, its seed and camera)",
    "twin": "simulated cell",
}


class SessionMismatch(ValueError):
    """A session folder belongs to another plan, rig or kind."""


class SessionBusy(ValueError):
    """Another process is writing the session."""


def _read_info(root: Path) -> dict:
    """``session.json``, or a ``SessionDamaged`` naming what is wrong with it."""
    path = root / "session.json"
    try:
        info = json.loads(path.read_text())
    except FileNotFoundError:
        if (root / "journal.sqlite").exists():
            kept = journal_info(root) is not None
            raise SessionDamaged(
                f"{root}: its session.json is gone, though its journal is here: "
                + (
                    f"`robogonio session repair {root}` restores it from the journal"
                    if kept
                    else "the journal does not keep it (an older session): restore it from a "
                    "copy of the folder"
                )
            ) from None
        raise FileNotFoundError(f"{root} holds no session (no session.json)") from None
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise SessionDamaged(f"{path} is not readable ({exc})") from exc
    if not isinstance(info, dict) or "kind" not in info:
        raise SessionDamaged(f"{path} is not a session description (a JSON object with a kind)")
    return info


class _Lock:
    """The exclusive lock of a session folder, held while it is written.

    ``fcntl.flock`` through ``filelock``: the system releases it when the process ends, even
    by SIGKILL, so a crashed scan never leaves the session locked.
    """

    def __init__(self, root: Path):
        from filelock import FileLock

        self.root = root
        self.lock = FileLock(root / "session.lock", timeout=0, thread_local=False)

    def acquire(self) -> _Lock:
        from filelock import Timeout

        try:
            self.lock.acquire()
        except Timeout:
            raise SessionBusy(f"{self.root} is being written by {self._holder()}") from None
        owner = {
            "pid": os.getpid(),
            "host": socket.gethostname(),
            "since": time.time(),
            "command": " ".join(sys.argv),
        }
        write_json(self.root / "session.owner", owner)
        return self

    def _holder(self) -> str:
        try:
            o = json.loads((self.root / "session.owner").read_text())
            since = time.strftime("%Y-%m-%d %H:%M:%S", time.localtime(o["since"]))
            return f"process {o['pid']} on {o['host']} since {since} ({o['command']})"
        except (OSError, ValueError, KeyError, TypeError):
            return "another process"

    def release(self) -> None:
        (self.root / "session.owner").unlink(missing_ok=True)
        self.lock.release()

    @classmethod
    def holder(cls, root: Path) -> str | None:
        """Who holds the lock of ``root`` now (None: nobody), found without writing: a
        shared ``flock`` tried on the lock file opened read-only, which a writer's exclusive
        one refuses. Works in a read-only folder.
        """
        import fcntl

        try:
            fd = os.open(Path(root) / "session.lock", os.O_RDONLY)
        except OSError:
            return None  # no lock file: no writer has ever held it
        try:
            fcntl.flock(fd, fcntl.LOCK_SH | fcntl.LOCK_NB)
        except BlockingIOError:
            return cls(Path(root))._holder()
        finally:
            os.close(fd)  # closing drops a shared lock taken
        return None


def read_connection(db: Path, timeout: float = 5.0) -> sqlite3.Connection:
    """A connection that reads a session's journal and writes nothing in its folder (a
    read-only mount, an archive): ``immutable`` when no writer holds the session and no
    write-ahead log is left to read (SQLite then creates no ``-wal`` or ``-shm`` file);
    else read-only through the log a writer keeps or a stopped one left.
    """
    db = Path(db)
    wal = db.with_name(db.name + "-wal")
    left = wal.exists() and wal.stat().st_size > 0
    if not left and _Lock.holder(db.parent) is None:
        return sqlite3.connect(f"file:{db}?mode=ro&immutable=1", uri=True, timeout=timeout)
    return sqlite3.connect(f"file:{db}?mode=ro", uri=True, timeout=timeout)


_fsync_dir = fsync_dir


#: The session's files the journal keeps a copy of (``Session.keep_text``).
KEPT = ("session.json", "plan/plan.json", "plan/rig.toml")


def journal_text(root, name: str) -> str | None:
    """The copy of the file ``name`` the journal keeps, or None: no readable journal, or
    one of a session taken before the journal kept it.
    """
    db = Path(root) / "journal.sqlite"
    if not db.exists():
        return None
    try:
        con = read_connection(db, timeout=1.0)
        try:
            row = con.execute("SELECT value FROM meta WHERE key = ?", (name,)).fetchone()
        finally:
            con.close()
    except sqlite3.Error:
        return None
    return row[0] if row else None


def journal_info(root) -> dict | None:
    """The session description the journal keeps (``Session.keep_text``), or None."""
    try:
        info = json.loads(journal_text(root, "session.json") or "null")
    except ValueError:
        return None
    return info if isinstance(info, dict) and "kind" in info else None


def journaled_captures(root) -> int:
    """How many captures a session's journal holds, read without a lock while a scan may be
    writing it (0 when there is no readable journal yet): for watching a scan's progress.
    """
    db = Path(root) / "journal.sqlite"
    if not db.exists():
        return 0
    try:
        con = read_connection(db, timeout=1.0)
        try:
            return int(con.execute("SELECT COUNT(*) FROM captures").fetchone()[0])
        finally:
            con.close()
    except sqlite3.Error:
        return 0


def _capture_of(name: str) -> int:
    """The capture a frame file belongs to (``c00012_e0.tiff`` -> 12); -1 if not a frame."""
    try:
        return int(name.split("_")[0][1:])
    except ValueError:
        return -1


def exposure_key(exposure_s: float) -> float:
    """An exposure as the key of its dark frame: exposures come from a ladder, and are
    compared to a picosecond.
    """
    return round(float(exposure_s), 12)


@dataclass(frozen=True)
class DarkFiles:
    """A session's dark frames: ``paths`` maps ``exposure_key`` to the frame's path relative
    to the session folder ``root``, ``checksums`` to its journaled checksum.
    """

    root: Path
    paths: dict
    checksums: dict = field(default_factory=dict)

    def __contains__(self, exposure_s) -> bool:
        return exposure_key(exposure_s) in self.paths

    def path(self, rec, exposure_s: float) -> Path:
        """The dark frame of one of capture ``rec``'s exposures; a clear error naming the
        capture and the exposures without one when it is missing.
        """
        rel = self.paths.get(exposure_key(exposure_s))
        if rel is None:
            missing = [e for e in rec.exposures_s if e not in self]
            raise ValueError(
                f"{self.root}: capture {rec.capture} has no dark frame for exposure(s) "
                f"{missing} s; acquire it again"
            )
        return Path(self.root) / rel

    def image(self, rec, exposure_s: float) -> np.ndarray:
        """That dark frame, read whole and checked against its journaled checksum
        (``SessionDamaged`` when it changed since it was taken).
        """
        path = self.path(rec, exposure_s)
        return read_verified_image(path, self.checksums[exposure_key(exposure_s)])


@dataclass(frozen=True)
class CaptureRecord:
    """One journaled capture."""

    capture: int
    stop: int
    light: int
    exposures_s: list
    images: list
    #: Each image's checksum (``robogonio.io.checksum``).
    checksums: list
    flange2base: np.ndarray
    joints: np.ndarray
    roi_mean_dn: list
    attempts: int
    t_start: float
    t_end: float
    #: Exposures of the trial frames the exposure control took and did not keep, s (robot
    #: time spent, journaled beside the capture; not kept in the frames' metadata).
    trial_exposures_s: tuple = ()
    #: The software's computation and writing before the capture's frames (from the frame
    #: before to each trigger, the devices' calls aside; ``robogonio.acquire.clock``), and
    #: its waits before retries, s (journaled beside the capture, as the trials are).
    software_s: float = 0.0
    waits_s: float = 0.0


class Session:
    """A session folder and its journal.

    Use ``Session.create`` for a new scan and ``Session.open`` to resume or read one.
    """

    def __init__(self, root: Path, lock: _Lock | None = None):
        self.root = Path(root)
        self.lock = lock  # held: the session is open to write
        path = self.root / "journal.sqlite"
        try:
            if lock is None:  # to read: the journal must exist; nothing is written
                if not path.exists():
                    raise sqlite3.OperationalError("there is no journal file")
                self.db = read_connection(path)
                self.db.isolation_level = None
                self.db.execute("SELECT count(*) FROM captures").fetchone()
            else:
                self.db = sqlite3.connect(path, isolation_level=None, timeout=30.0)
                self.db.execute("PRAGMA journal_mode=WAL")
                self.db.execute("PRAGMA synchronous=FULL")
                self.db.executescript(SCHEMA)
        except sqlite3.Error as exc:
            if lock is not None:
                lock.release()
            raise SessionDamaged(
                f"{path} is not a readable journal ({exc}): `robogonio session repair "
                f"{self.root}` rebuilds it from the frames"
            ) from exc
        if lock is not None:
            for sub in ("images", "darks", "previews", "plan", "truth", "set_aside"):
                (self.root / sub).mkdir(exist_ok=True)

    @classmethod
    def create(cls, root, info: dict) -> Session:
        """A new session folder with its description ``info`` (JSON-ready), locked to write.

        Raises ``FileExistsError`` if the folder already holds a session, ``SessionBusy``
        if another process is creating or writing one there.
        """
        root = Path(root)
        if root.exists() and not root.is_dir():
            raise FileExistsError(f"{root} is a file, not a session folder")
        root.mkdir(parents=True, exist_ok=True)
        lock = _Lock(root).acquire()
        try:
            if (root / "session.json").exists() or (root / "journal.sqlite").exists():
                raise FileExistsError(
                    f"{root} already holds a session; resume it with --resume or choose "
                    "another folder"
                )
            write_json(root / "session.json", info, sort_keys=True)
        except BaseException:
            lock.release()
            raise
        session = cls(root, lock)
        # A copy in the journal, for session repair to restore a deleted one.
        session.keep_text("session.json", (root / "session.json").read_text())
        return session

    @classmethod
    def open(cls, root, expect: dict | None = None, write: bool = False) -> Session:
        """Open an existing session to read, or (``write``) to resume it, locked.

        With ``expect``, refuse one whose description differs (``SessionMismatch`` naming
        the differing keys). To write, also refuse a session another process is writing
        (``SessionBusy``) and one whose journal does not match its frames
        (``SessionDamaged``).
        """
        root = Path(root)
        info = _read_info(root)
        if expect is not None:
            expect = json.loads(json.dumps(expect))  # compare as stored (tuples -> lists)
            diff = sorted(k for k in set(info) | set(expect) if info.get(k) != expect.get(k))
            if diff:
                words = ", ".join(_DESCRIBED.get(k, k.replace("_", " ")) for k in diff)
                raise SessionMismatch(
                    f"{root} was taken with another {words} than this one: it is not resumed. "
                    "Resume it with the plan and rig.toml it was taken with (its plan/ folder), "
                    "or start this scan in a new folder (--out)"
                )
        if not write:
            return cls(root)
        session = cls(root, _Lock(root).acquire())
        try:
            session.set_aside_partial_writes()
            session.check_journal_matches_frames()
        except BaseException:
            session.close()
            raise
        return session

    def keep_text(self, name: str, text: str) -> None:
        """Keep a copy of the session's file ``name`` (a path in the folder, ``KEPT``) in the
        journal, for ``session repair`` to restore (``journal_text``).
        """
        self.db.execute("INSERT OR REPLACE INTO meta (key, value) VALUES (?, ?)", (name, text))

    @property
    def info(self) -> dict:
        """The session's description (``session.json``)."""
        return _read_info(self.root)

    def close(self) -> None:
        """Close the journal (and release the lock of a session open to write)."""
        self.db.close()
        if self.lock is not None:
            self.lock.release()
            self.lock = None

    def set_aside(self, rel: str, why: str) -> Path | None:
        """Move the file ``rel`` (if there) into ``set_aside/`` instead of writing over it;
        journal why. Returns where it went.
        """
        src = self.root / rel
        if not src.exists():
            return None
        dst = self.root / "set_aside" / f"{time.strftime('%Y%m%dT%H%M%S')}_{src.name}"
        n = 1
        while dst.exists():
            dst = dst.with_name(f"{dst.stem}_{n}{dst.suffix}")
            n += 1
        os.replace(src, dst)
        fsync_dir(dst.parent)
        self.log("warning", f"{rel} set aside as {dst.relative_to(self.root)}: {why}")
        return dst

    def set_aside_partial_writes(self) -> None:
        """Move the temporary files of writes a killed run left unfinished (never renamed
        into place, so never journaled) into ``set_aside/``.
        """
        for sub in (".", "images", "darks", "plan", "truth"):
            for tmp in sorted((self.root / sub).glob(".*.tmp")):
                self.set_aside(str(tmp.relative_to(self.root)), "an unfinished write")

    def unjournaled_frames(self) -> tuple[dict, list]:
        """Frames on disk the journal does not know: ``{capture: [files]}`` of images and
        the list of dark frames (paths relative to the session folder).
        """
        known = {p for rec in self.captures() for p in rec.images}
        known |= {v[0] for v in self.darks().values()}
        images: dict = {}
        for p in sorted((self.root / "images").glob("*.tiff")):
            rel = f"images/{p.name}"
            if rel not in known:
                images.setdefault(_capture_of(p.name), []).append(rel)
        darks = [
            f"darks/{p.name}"
            for p in sorted((self.root / "darks").glob("*.tiff"))
            if f"darks/{p.name}" not in known
        ]
        return images, darks

    def check_journal_matches_frames(self) -> None:
        """Refuse (``SessionDamaged``) a journal that does not know the frames on disk: more
        than the one capture that can be in flight when a run stops (an emptied, deleted or
        foreign journal would otherwise have every capture taken again over the originals).
        """
        images, darks = self.unjournaled_frames()
        if len(images) > 1 or len(darks) > 1:
            n = len(self.captures())
            raise SessionDamaged(
                f"{self.root}: the journal knows {n} capture(s), but images/ holds frames of "
                f"{len(images)} more (and {len(darks)} unknown dark frame(s)): the journal is "
                f"not this session's. `robogonio session check {self.root}` lists them, "
                f"`robogonio session repair {self.root}` rebuilds the journal from the frames"
            )

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    # Journal -------------------------------------------------------------------------

    def log(self, level: str, message: str) -> None:
        """Journal an event (a retry, a fault, a resume) with its time."""
        self.db.execute(
            "INSERT INTO events (t, level, message) VALUES (?, ?, ?)", (time.time(), level, message)
        )

    def events(self) -> list[tuple[float, str, str]]:
        """The journaled events: ``(unix time, level, message)`` in order."""
        return self.db.execute("SELECT t, level, message FROM events ORDER BY id").fetchall()

    def commit_capture(self, rec: CaptureRecord) -> None:
        """Journal one capture whose images are already durable, in one transaction."""
        with self.db:
            self.db.execute("BEGIN IMMEDIATE")
            self.db.execute(
                "INSERT OR REPLACE INTO captures VALUES (?,?,?,?,?,?,?,?,?,?,?,?)",
                (
                    rec.capture,
                    rec.stop,
                    rec.light,
                    json.dumps(rec.exposures_s),
                    json.dumps(rec.images),
                    json.dumps(rec.checksums),
                    json.dumps(np.asarray(rec.flange2base).tolist()),
                    json.dumps(np.asarray(rec.joints).tolist()),
                    json.dumps(rec.roi_mean_dn),
                    rec.attempts,
                    rec.t_start,
                    rec.t_end,
                ),
            )
            self.db.execute(
                "INSERT OR REPLACE INTO trials VALUES (?,?)",
                (rec.capture, json.dumps(list(rec.trial_exposures_s))),
            )
            self.db.execute(
                "INSERT OR REPLACE INTO timing VALUES (?,?,?)",
                (rec.capture, float(rec.software_s), float(rec.waits_s)),
            )

    def commit_dark(self, exposure_s: float, image: str, sha: str) -> None:
        """Journal the dark frame of an exposure time (its file already durable)."""
        with self.db:
            self.db.execute("BEGIN IMMEDIATE")
            self.db.execute(
                "INSERT OR REPLACE INTO darks VALUES (?,?,?,?)",
                (exposure_s, image, sha, time.time()),
            )

    def forget_dark(self, exposure_s: float) -> None:
        """Remove a dark frame's row (its file failed its checksum; it is taken again)."""
        with self.db:
            self.db.execute("BEGIN IMMEDIATE")
            self.db.execute("DELETE FROM darks WHERE exposure_s = ?", (exposure_s,))

    def trial_exposures(self) -> dict[int, list]:
        """The trial exposures of each capture, s ({} for a journal from before they were
        kept, or rebuilt from the frames).
        """
        try:
            rows = self.db.execute("SELECT capture, exposures_s FROM trials").fetchall()
        except sqlite3.OperationalError:
            return {}
        return {int(c): json.loads(e) for c, e in rows}

    def software_times(self) -> dict[int, tuple[float, float]]:
        """Each capture's software time and waits, s (``CaptureRecord.software_s``,
        ``waits_s``; {} for a journal from before they were kept, or rebuilt from frames).
        """
        try:
            rows = self.db.execute("SELECT capture, software_s, waits_s FROM timing").fetchall()
        except sqlite3.OperationalError:
            return {}
        return {int(c): (float(a), float(w)) for c, a, w in rows}

    def captures(self) -> list[CaptureRecord]:
        """Every journaled capture, in capture order."""
        rows = self.db.execute("SELECT * FROM captures ORDER BY capture").fetchall()
        return [self._record(r) for r in rows]

    def _record(self, r) -> CaptureRecord:
        try:
            rec = CaptureRecord(
                int(r[0]),
                int(r[1]),
                int(r[2]),
                json.loads(r[3]),
                json.loads(r[4]),
                json.loads(r[5]),
                np.array(json.loads(r[6]), float),
                np.array(json.loads(r[7]), float),
                json.loads(r[8]),
                int(r[9]),
                float(r[10]),
                float(r[11]),
            )
            if rec.flange2base.shape != (4, 4) or len(rec.images) != len(rec.exposures_s):
                raise ValueError("pose or images malformed")
            if len(rec.checksums) != len(rec.images):
                raise ValueError("one checksum per image expected")
        except (TypeError, ValueError) as exc:
            raise SessionDamaged(
                f"{self.root}/journal.sqlite: the row of capture {r[0]} is damaged ({exc}); "
                f"`robogonio session repair {self.root}` rebuilds the journal from the frames"
            ) from exc
        return rec

    def darks(self) -> dict[float, tuple[str, str]]:
        """The dark frames: ``{exposure_s: (file, checksum)}``."""
        # Read by position: the checksum's column was named ``sha256`` in older journals.
        return {r[0]: (r[1], r[2]) for r in self.db.execute("SELECT * FROM darks")}

    def dark_files(self) -> DarkFiles:
        """The session's dark frames by exposure (``DarkFiles``)."""
        darks = self.darks().items()
        return DarkFiles(
            self.root,
            {exposure_key(k): v[0] for k, v in darks},
            {exposure_key(k): v[1] for k, v in darks},
        )

    def verified_captures(self, check_sha: bool = True) -> set[int]:
        """Captures whose every image exists (and matches its checksum)."""
        ok = set()
        for rec in self.captures():
            paths = [self.root / p for p in rec.images]
            if all(p.is_file() for p in paths) and (
                not check_sha
                or all(file_matches(p, s) for p, s in zip(paths, rec.checksums, strict=True))
            ):
                ok.add(rec.capture)
        return ok
