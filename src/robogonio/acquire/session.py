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
transaction per capture; so a crash loses at most the capture in flight, and a
file without a row is simply taken again.
"""

from __future__ import annotations

import hashlib
import json
import sqlite3
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from robogonio.io.atomic import atomic_write, fsync_dir, write_json

__all__ = [
    "CaptureRecord",
    "DarkFiles",
    "Session",
    "SessionMismatch",
    "exposure_key",
    "open_image",
    "read_image",
    "read_image_window",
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
    sha256 TEXT NOT NULL,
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
    sha256 TEXT NOT NULL,
    t REAL NOT NULL
);
CREATE TABLE IF NOT EXISTS events (
    id INTEGER PRIMARY KEY AUTOINCREMENT,
    t REAL NOT NULL,
    level TEXT NOT NULL,
    message TEXT NOT NULL
);
"""


class SessionMismatch(ValueError):
    """A session folder belongs to another plan, rig or kind."""


_fsync_dir = fsync_dir


def write_image_atomic(path: Path, image: np.ndarray, metadata: dict | None = None) -> str:
    """Write a 16-bit TIFF durably (temp file, fsync, rename, fsync folder); return its SHA-256."""
    import tifffile

    path = Path(path)
    with atomic_write(path) as f:
        tifffile.imwrite(f, np.ascontiguousarray(image), metadata=metadata or {})
    return sha256_file(path)


def sha256_file(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def read_image(path: Path) -> np.ndarray:
    """A frame written by ``write_image_atomic``, (h, w, 3) uint16."""
    import tifffile

    return tifffile.imread(path)


def open_image(path: Path) -> np.ndarray:
    """A frame, memory-mapped read-only when its data are stored uncompressed in one block
    (only what is indexed is read from disk), else decoded whole.
    """
    import tifffile

    try:
        return tifffile.memmap(path, mode="r")
    except ValueError:  # compressed or not contiguous
        return tifffile.imread(path)


def read_image_window(path: Path, window) -> np.ndarray:
    """The part ``image[window]`` of a frame (see ``open_image``), as an array of its own."""
    return np.array(open_image(path)[window])


def exposure_key(exposure_s: float) -> float:
    """An exposure as the key of its dark frame: exposures come from a ladder, and are
    compared to a picosecond.
    """
    return round(float(exposure_s), 12)


@dataclass(frozen=True)
class DarkFiles:
    """A session's dark frames: ``paths`` maps ``exposure_key`` to the frame's path relative
    to the session folder ``root``.
    """

    root: Path
    paths: dict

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


@dataclass(frozen=True)
class CaptureRecord:
    """One journaled capture."""

    capture: int
    stop: int
    light: int
    exposures_s: list
    images: list
    sha256: list
    flange2base: np.ndarray
    joints: np.ndarray
    roi_mean_dn: list
    attempts: int
    t_start: float
    t_end: float


class Session:
    """A session folder and its journal.

    Use ``Session.create`` for a new scan and ``Session.open`` to resume or read one.
    """

    def __init__(self, root: Path):
        self.root = Path(root)
        self.db = sqlite3.connect(self.root / "journal.sqlite", isolation_level=None, timeout=30.0)
        self.db.execute("PRAGMA journal_mode=WAL")
        self.db.execute("PRAGMA synchronous=FULL")
        self.db.executescript(SCHEMA)
        for sub in ("images", "darks", "previews", "plan", "truth"):
            (self.root / sub).mkdir(exist_ok=True)

    @classmethod
    def create(cls, root, info: dict) -> Session:
        """A new session folder with its description ``info`` (JSON-ready).

        Raises ``FileExistsError`` if the folder already holds a session.
        """
        root = Path(root)
        if (root / "session.json").exists():
            raise FileExistsError(
                f"{root} already holds a session; resume it with --resume or choose another folder"
            )
        root.mkdir(parents=True, exist_ok=True)
        write_json(root / "session.json", info, sort_keys=True)
        return cls(root)

    @classmethod
    def open(cls, root, expect: dict | None = None) -> Session:
        """Open an existing session; with ``expect``, refuse one whose description differs.

        Raises ``SessionMismatch`` naming the differing keys.
        """
        root = Path(root)
        if not (root / "session.json").exists():
            raise FileNotFoundError(f"{root} holds no session (no session.json)")
        info = json.loads((root / "session.json").read_text())
        if expect is not None:
            expect = json.loads(json.dumps(expect))  # compare as stored (tuples -> lists)
            diff = sorted(k for k in set(info) | set(expect) if info.get(k) != expect.get(k))
            if diff:
                raise SessionMismatch(
                    f"{root} was acquired with a different {', '.join(diff)}; refusing to "
                    "resume it with this plan and rig"
                )
        return cls(root)

    @property
    def info(self) -> dict:
        """The session's description (``session.json``)."""
        return json.loads((self.root / "session.json").read_text())

    def close(self) -> None:
        """Close the journal."""
        self.db.close()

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
                    json.dumps(rec.sha256),
                    json.dumps(np.asarray(rec.flange2base).tolist()),
                    json.dumps(np.asarray(rec.joints).tolist()),
                    json.dumps(rec.roi_mean_dn),
                    rec.attempts,
                    rec.t_start,
                    rec.t_end,
                ),
            )

    def commit_dark(self, exposure_s: float, image: str, sha: str) -> None:
        """Journal the dark frame of an exposure time (its file already durable)."""
        with self.db:
            self.db.execute("BEGIN IMMEDIATE")
            self.db.execute(
                "INSERT OR REPLACE INTO darks VALUES (?,?,?,?)",
                (exposure_s, image, sha, time.time()),
            )

    def captures(self) -> list[CaptureRecord]:
        """Every journaled capture, in capture order."""
        rows = self.db.execute("SELECT * FROM captures ORDER BY capture").fetchall()
        return [
            CaptureRecord(
                r[0],
                r[1],
                r[2],
                json.loads(r[3]),
                json.loads(r[4]),
                json.loads(r[5]),
                np.array(json.loads(r[6])),
                np.array(json.loads(r[7])),
                json.loads(r[8]),
                r[9],
                r[10],
                r[11],
            )
            for r in rows
        ]

    def darks(self) -> dict[float, tuple[str, str]]:
        """The dark frames: ``{exposure_s: (file, sha256)}``."""
        return {
            r[0]: (r[1], r[2])
            for r in self.db.execute("SELECT exposure_s, image, sha256 FROM darks")
        }

    def dark_files(self) -> DarkFiles:
        """The session's dark frames by exposure (``DarkFiles``)."""
        return DarkFiles(self.root, {exposure_key(k): v[0] for k, v in self.darks().items()})

    def verified_captures(self, check_sha: bool = True) -> set[int]:
        """Captures whose every image exists (and matches its checksum)."""
        ok = set()
        for rec in self.captures():
            paths = [self.root / p for p in rec.images]
            if all(p.is_file() for p in paths) and (
                not check_sha
                or all(sha256_file(p) == s for p, s in zip(paths, rec.sha256, strict=True))
            ):
                ok.add(rec.capture)
        return ok
