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
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from robogonio.io.atomic import atomic_write, fsync_dir, write_json
from robogonio.io.checksum import (
    TILE_CHECKSUM_TAG,
    file_checksum,
    file_matches,
    matches,
    tile_checksum,
    tile_checksums,
    tile_layout,
    tiles_digest,
    tiles_part,
    with_tiles,
)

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


class SessionDamaged(ValueError):
    """A session's description, journal or frames are not what they should be."""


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


#: Frames are stored losslessly compressed: deflate after horizontal differencing, at its
#: fastest level, in tiles of 64 x 64 pixels, so that a region of interest decodes only the
#: tiles it crosses (a 127 x 146 region of a 844 x 676 frame: 12 tiles, a seventh of the
#: frame, where strips of 51 rows decode a third). With imagecodecs, writing a 844 x 676
#: frame takes 26 ms and decoding it whole 13 ms; the tiles cost 6 % more disk than strips.
FRAME_COMPRESSION = {
    "compression": "zlib",
    "predictor": True,
    "compressionargs": {"level": 1},
    "tile": (64, 64),
}


def write_image_atomic(path: Path, image: np.ndarray, metadata: dict | None = None) -> str:
    """Write a 16-bit TIFF durably (temp file, fsync, rename, fsync folder), compressed
    losslessly (``FRAME_COMPRESSION``); return its checksum (``robogonio.io.checksum``).
    """
    import tifffile

    path, image, tile = Path(path), np.ascontiguousarray(image), FRAME_COMPRESSION["tile"]
    sums = tile_checksums(image, tile)
    # A frame of other than 3 channels (a filter wheel's) as one page of that many samples:
    # tifffile would otherwise store an (h, w, C) array as h pages of (w, C).
    planes = {} if image.ndim != 3 or image.shape[2] == 3 else {"photometric": "minisblack"}
    with atomic_write(path) as f:
        tifffile.imwrite(
            f,
            image,
            metadata=metadata or {},
            extratags=[(TILE_CHECKSUM_TAG, 7, len(sums), sums, True)],
            planarconfig="contig",
            **planes,
            **FRAME_COMPRESSION,
        )
    return with_tiles(file_checksum(path), sums, tile_layout(image.shape, image.dtype, tile))


def frame_checksum(path: Path) -> str:
    """A frame file's checksum as the journal stores it: the whole file's, with its tiles'
    part when the file carries tile checksums (``robogonio.io.checksum``).
    """
    import tifffile

    stored = file_checksum(path)
    try:
        with tifffile.TiffFile(path) as tif:
            page = tif.pages[0]
            tag = page.tags.get(TILE_CHECKSUM_TAG)
            if tag is None:
                return stored
            layout = tile_layout(page.shape, page.dtype, _chunk_shape(page))
            return with_tiles(stored, bytes(tag.value), layout)
    except Exception:  # not a readable TIFF: the whole file's checksum only
        return stored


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


def read_image(path: Path) -> np.ndarray:
    """A frame written by ``write_image_atomic``, (h, w, 3) uint16."""
    import tifffile

    return tifffile.imread(path)


#: The largest frame a session may hold: a 3376 x 2704 RGB sensor at 16 bits is 55 MB.
MAX_FRAME_BYTES = 1 << 30


def open_image(path: Path) -> np.ndarray:
    """A frame, memory-mapped read-only when its data are stored uncompressed in one block
    (only what is indexed is read from disk), else decoded whole.

    A file whose header claims more data than it holds, or a frame over
    ``MAX_FRAME_BYTES``, is refused (``SessionDamaged``) before anything is allocated.
    """
    import tifffile

    path = Path(path)
    try:
        with tifffile.TiffFile(path) as tif:
            page = tif.pages[0]
            need = int(np.prod(page.shape)) * page.dtype.itemsize
            compressed = page.compression != 1
    except Exception as exc:  # any decoding failure: not a frame
        raise SessionDamaged(f"{path} is not a readable frame ({exc})") from exc
    size = path.stat().st_size
    if need > MAX_FRAME_BYTES or (not compressed and need > size):
        raise SessionDamaged(
            f"{path}: its header claims a {'x'.join(map(str, page.shape))} frame "
            f"({need / 1e6:.0f} MB) in a file of {size / 1e6:.1f} MB: the file is damaged"
        )
    try:
        return tifffile.memmap(path, mode="r")
    except ValueError:  # compressed or not contiguous: decoded whole
        pass
    try:
        return tifffile.imread(path)
    except Exception as exc:  # a damaged compressed stream
        raise SessionDamaged(f"{path} is not a readable frame ({exc})") from exc


def read_image_window(path: Path, window) -> np.ndarray:
    """The part ``image[window]`` of a frame (see ``open_image``), as an array of its own."""
    return np.array(open_image(path)[window])


def read_verified_window(path: Path, window, stored: str) -> np.ndarray:
    """The part ``image[window]`` (a (rows, columns) pair of slices) of a frame, from one
    read of its file: the bytes are checked against the checksum ``stored``
    (``robogonio.io.checksum``; ``SessionDamaged`` when they
    differ, or when the file is missing or not a frame), and only the tiles that hold the
    window (the strips, in a frame stored in strips) are decoded.
    """
    return VerifiedFrame(path, stored).window(window)


class VerifiedFrame:
    """A frame's file checked against its checksum ``stored`` (``SessionDamaged`` when it
    differs, or when the file is missing or not a frame), then decoded window by window:
    only the tiles (or strips) a window crosses, each at most once (a frame read through
    many windows, such as a dark frame, decodes what they cover).

    A frame with tile checksums (``stored`` carries their part, ``robogonio.io.checksum``)
    is read tile by tile: its header is read and its tile checksums checked against the
    journal's, then each tile a window needs is read, decoded and checked against its own.
    Any other frame is read whole once and checked against the whole file's checksum.
    """

    def __init__(self, path: Path, stored: str):
        import io

        import tifffile

        self.path = path = Path(path)
        self._chunks, self._whole, self._decode, self._sums = {}, None, None, None
        try:
            tiles = tiles_part(stored)
        except ValueError:
            raise SessionDamaged(
                f"{path}: its journaled checksum {stored!r} is malformed"
            ) from None
        if tiles is not None and self._read_header(tiles):
            return
        try:
            data = path.read_bytes()
        except FileNotFoundError:
            raise SessionDamaged(f"{path} is missing") from None
        if not matches(data, stored):
            raise SessionDamaged(f"{path} fails its checksum (it changed since it was taken)")
        self._data = data
        try:
            with tifffile.TiffFile(io.BytesIO(data)) as tif:
                page = tif.pages[0]
                many = len(tif.pages) != 1  # a frame of many planes stored as pages
                whole = tif.series[0] if many else page
                if int(np.prod(whole.shape)) * whole.dtype.itemsize > MAX_FRAME_BYTES:
                    raise SessionDamaged(f"{path}: a frame over {MAX_FRAME_BYTES} bytes")
                if many:  # decoded whole
                    self._whole = tif.asarray()
                self._page = page
        except SessionDamaged:
            raise
        except Exception as exc:  # any decoding failure: not a frame
            raise SessionDamaged(f"{path} is not a readable frame ({exc})") from exc
        self.shape = self._whole.shape if self._whole is not None else tuple(page.shape)

    def _read_header(self, tiles: str) -> bool:
        """Read the header of a frame with tile checksums and check them against ``tiles``;
        False for a frame whose layout is read whole (many pages, or not in tiles).
        """
        import tifffile

        path = self.path
        try:
            with open(path, "rb") as fh, tifffile.TiffFile(fh) as tif:
                page, pages = tif.pages[0], len(tif.pages)
                tag = page.tags.get(TILE_CHECKSUM_TAG)
                sums = None if tag is None else bytes(tag.value)
                layout = tile_layout(page.shape, page.dtype, _chunk_shape(page))
        except FileNotFoundError:
            raise SessionDamaged(f"{path} is missing") from None
        except Exception as exc:  # any decoding failure: not a frame
            raise SessionDamaged(f"{path} is not a readable frame ({exc})") from exc
        try:  # the header is not covered by the tiles' checksums: any nonsense is damage
            if pages != 1 or not page.is_tiled or not _chunked(page):
                return False  # read whole, against the whole file's checksum
        except Exception as exc:
            raise SessionDamaged(f"{path} is not a readable frame ({exc})") from exc
        if sums is None or tiles_digest(sums, layout) != tiles:
            raise SessionDamaged(f"{path} fails its checksum (it changed since it was taken)")
        try:
            frame_bytes = int(np.prod(page.shape)) * page.dtype.itemsize
            tiles_ok = len(sums) == 8 * len(page.dataoffsets) and frame_bytes <= MAX_FRAME_BYTES
            # More than any deflate stream of a tile holds: a damaged byte count.
            self._max_segment = 2 * _chunk_bytes(page) + 4096
        except Exception as exc:
            raise SessionDamaged(f"{path} is not a readable frame ({exc})") from exc
        if not tiles_ok:
            raise SessionDamaged(f"{path}: its header does not hold its tiles (it is damaged)")
        end = max(o + n for o, n in zip(page.dataoffsets, page.databytecounts, strict=True))
        if path.stat().st_size < end:
            raise SessionDamaged(
                f"{path} fails its checksum (it is shorter than its tiles: it changed since "
                "it was taken)"
            )
        self._page, self._data, self.shape = page, None, tuple(page.shape)
        self._sums = np.frombuffer(sums, "<u8")
        return True

    def window(self, window, need=None) -> np.ndarray:
        """``image[window]``, as an array of its own; a window that reaches outside the
        frame is refused (``SessionDamaged``: the frame is not of the size it should be).

        ``need``: the pixels of the window that will be used (bool, the window's shape; a
        region of interest's mask). A tile that holds none of them is not decoded, and its
        pixels come out 0.
        """
        for sl, n, what in zip(window, self.shape[:2], ("rows", "columns"), strict=False):
            if max(sl.start or 0, sl.stop or 0) > n:
                raise SessionDamaged(
                    f"{self.path}: a frame of {self.shape[0]} x {self.shape[1]} pixels, where "
                    f"{what} {sl.start or 0} to {sl.stop} are asked for: not a frame of this "
                    "session's camera"
                )
        try:
            if self._data is None:  # tile by tile from the file
                segments: dict = {}
                with open(self.path, "rb", buffering=0) as f:
                    return _decode_window(
                        self._page,
                        lambda i: self._chunk(i, segments),
                        window,
                        need,
                        fetch=lambda ids: segments.update(self._read_tiles(f, ids)),
                    )
            if self._whole is None and _chunked(self._page):
                return _decode_window(self._page, self._chunk, window, need)
            if self._whole is None:
                self._whole = self._page.asarray()
            return np.array(self._whole[window])
        except SessionDamaged:
            raise
        except FileNotFoundError:
            raise SessionDamaged(f"{self.path} is missing") from None
        except Exception as exc:  # a damaged compressed stream
            raise SessionDamaged(f"{self.path} is not a readable frame ({exc})") from exc

    def _read_tiles(self, f, ids) -> dict:
        """The stored bytes of the tiles ``ids`` not decoded yet, from ``f``: one read for
        each run of tiles that lie end to end in the file (a window's tiles of one row).
        """
        offsets, counts = self._page.dataoffsets, self._page.databytecounts
        runs: list = []
        for i in sorted((i for i in ids if i not in self._chunks), key=lambda i: offsets[i]):
            if counts[i] > self._max_segment:
                raise SessionDamaged(f"{self.path}: tile {i} claims {counts[i]} bytes")
            if runs and runs[-1][1] == offsets[i]:
                runs[-1][1] += counts[i]
                runs[-1][2].append(i)
            else:
                runs.append([offsets[i], offsets[i] + counts[i], [i]])
        out = {}
        for start, end, run in runs:
            data = memoryview(os.pread(f.fileno(), end - start, start))
            for i in run:
                out[i] = data[offsets[i] - start : offsets[i] - start + counts[i]]
        return out

    def _chunk(self, i: int, segments=None) -> np.ndarray:
        got = self._chunks.get(i)
        if got is None:
            page = self._page
            if self._decode is None:
                self._decode = _tile_decoder(page) or (lambda seg, k: page.decode(seg, k)[0])
            if segments is None:
                at = page.dataoffsets[i]
                got = self._decode(memoryview(self._data)[at : at + page.databytecounts[i]], i)
            else:
                try:
                    got = self._decode(segments[i], i)
                except Exception as exc:  # its bytes changed: it is checked by decoding
                    raise SessionDamaged(
                        f"{self.path}: tile {i} fails its checksum (it no longer decodes: {exc})"
                    ) from exc
            if self._sums is not None:
                self._check_tile(i, got)
            self._chunks[i] = got
        return got

    def _check_tile(self, i: int, got: np.ndarray) -> None:
        page = self._page
        (h, w), (th, tw) = page.shape[:2], _chunk_shape(page)
        k, j = divmod(i, -(-w // tw))
        tile = got.reshape(th, tw, *page.shape[2:])[: min(th, h - k * th), : min(tw, w - j * tw)]
        if tile_checksum(tile) != int(self._sums[i]):
            raise SessionDamaged(
                f"{self.path}: tile {i} fails its checksum (the frame changed since it was taken)"
            )


def _tile_decoder(page):
    """A decoder of one tile of a frame as this software writes them (``FRAME_COMPRESSION``:
    deflate, the horizontal predictor, 16 bits, channels interleaved), straight through
    imagecodecs' libdeflate, a fifth faster than tifffile's own path; None for any other
    page, which tifffile decodes.
    """
    import imagecodecs

    if not (
        page.is_tiled
        and page.compression in (8, 32946)  # deflate (Adobe's code, and the old one)
        and page.predictor == 2
        and page.dtype == np.uint16
        and page.planarconfig == 1
    ):
        return None
    th, tw, spp = int(page.tilelength), int(page.tilewidth), int(page.samplesperpixel)
    stored = np.dtype(page.parent.byteorder + "u2")

    def decode(seg, _i) -> np.ndarray:
        raw = imagecodecs.deflate_decode(seg, out=th * tw * spp * 2)
        tile = np.frombuffer(raw, stored).reshape(th, tw, spp).astype(np.uint16)
        return imagecodecs.delta_decode(tile, axis=-2, out=tile)

    return decode


def _chunk_shape(page) -> tuple[int, int]:
    """The rows and columns of a page's tiles, or of its strips (rows, the page's width)."""
    if page.is_tiled:
        return int(page.tilelength), int(page.tilewidth)
    return int(page.rowsperstrip or 0), int(page.shape[1])


def _chunk_bytes(page) -> int:
    """The bytes of one decoded tile (or strip) of a page."""
    th, tw = _chunk_shape(page)
    spp = int(np.prod(page.shape[2:])) if len(page.shape) > 2 else 1
    return th * tw * spp * page.dtype.itemsize


def _chunked(page) -> bool:
    """Whether a page decodes tile by tile (or strip by strip) in ``_decode_window``."""
    th, tw = _chunk_shape(page)
    if page.planarconfig != 1 or page.compression == 1 or th <= 0 or len(page.shape) < 2:
        return False
    if page.is_tiled and (page.imagedepth != 1 or page.tiledepth != 1):
        return False
    h, w = page.shape[:2]
    return len(page.dataoffsets) == -(-w // tw) * -(-h // th)


def _decode_window(page, chunk, window, need=None, fetch=None) -> np.ndarray:
    """``window`` of a TIFF page, from the tiles (or strips) it crosses, ``chunk(i)`` giving
    chunk ``i`` decoded; with ``need`` (bool, the window's shape), only those holding a
    needed pixel (the others' pixels 0). ``fetch(ids)`` is told every chunk it will ask for
    first (to read them together).
    """
    rows, cols = window
    h, w = page.shape[:2]
    r0, r1, _ = rows.indices(h)
    c0, c1, _ = cols.indices(w)
    tail = page.shape[2:]
    if r1 <= r0 or c1 <= c0:
        return np.empty((max(r1 - r0, 0), max(c1 - c0, 0), *tail), page.dtype)
    th, tw = _chunk_shape(page)
    across = -(-w // tw)
    k0, k1, j0, j1 = r0 // th, -(-r1 // th), c0 // tw, -(-c1 // tw)
    if need is not None and np.shape(need) != (r1 - r0, c1 - c0):
        raise ValueError(f"need has shape {np.shape(need)}, the window {(r1 - r0, c1 - c0)}")
    out = (np.empty if need is None else np.zeros)(
        ((k1 - k0) * th, (j1 - j0) * tw, *tail), page.dtype
    )
    inside = (slice(r0 - k0 * th, r1 - k0 * th), slice(c0 - j0 * tw, c1 - j0 * tw))
    used = np.ones((k1 - k0, j1 - j0), bool)
    if need is not None:  # the chunks holding a needed pixel
        grid = np.zeros(out.shape[:2], bool)
        grid[inside] = need
        used = grid.reshape(k1 - k0, th, j1 - j0, tw).any(axis=(1, 3))
    if fetch is not None:
        fetch([(k0 + k) * across + j0 + j for k, j in zip(*np.nonzero(used), strict=True)])
    for k in range(k0, k1):
        n = min(th, h - k * th)  # the last row of chunks' rows (some decoders pad it)
        for j in range(j0, j1):
            if not used[k - k0, j - j0]:
                continue
            m = min(tw, w - j * tw)
            c = chunk(k * across + j).reshape(-1, tw if page.is_tiled else m, *tail)
            out[(k - k0) * th : (k - k0) * th + n, (j - j0) * tw : (j - j0) * tw + m] = c[:n, :m]
    return out[inside].copy()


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
        return DarkFiles(self.root, {exposure_key(k): v[0] for k, v in self.darks().items()})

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
