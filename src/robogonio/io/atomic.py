"""Atomic, durable writes: a reader sees the old file or the whole new one, never half.

The data go to a temporary file beside the target (same folder, so the rename cannot cross
file systems), which is flushed and fsynced, renamed over the target, and the folder is
fsynced so that the rename itself survives a crash.
"""

from __future__ import annotations

import contextlib
import json
import os
from pathlib import Path

__all__ = ["atomic_write", "check_output", "fsync_dir", "write_json"]


def fsync_dir(path) -> None:
    """Make a folder's entries (a rename into it) durable."""
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


@contextlib.contextmanager
def atomic_write(path, mode: str = "wb", **kw):
    r"""Open a temporary file to write ``path`` through; on a clean exit it replaces
    ``path`` durably, on an error it is removed and ``path`` is left as it was.

    >>> with atomic_write("out.csv", "w", newline="") as f:  # doctest: +SKIP
    ...     f.write("a,b\n")
    """
    if "w" not in mode:
        raise ValueError(f"atomic_write writes a file, got mode {mode!r}")
    path = Path(path)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    try:
        with open(tmp, mode, **kw) as f:
            yield f
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except OSError as exc:  # named by the file asked for, never the temporary one
        tmp.unlink(missing_ok=True)
        if exc.filename is not None and Path(exc.filename) != tmp:
            raise
        raise type(exc)(exc.errno, exc.strerror or str(exc), str(path)) from None
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    fsync_dir(path.parent)


def write_together(writers: dict) -> list[Path]:
    """Write several files all or none: ``{path: write}``, each ``write(tmp)`` writing its
    file under a temporary name beside it. Only when every one is written are they moved
    into place (a rename, which a full disk does not stop); on an error every temporary
    file is removed, each ``path`` is left as it was, and the error names the file asked for.
    """
    done: dict = {}
    try:
        for path, write in writers.items():
            path = Path(path)
            tmp = path.with_name(f".{path.name}.{os.getpid()}.part")
            done[path] = tmp
            write(tmp)
    except BaseException as exc:
        for tmp in done.values():
            tmp.unlink(missing_ok=True)
        if isinstance(exc, OSError) and exc.filename is not None:
            named = {str(t): str(p) for p, t in done.items()}
            if str(exc.filename) in named:
                raise type(exc)(
                    exc.errno, exc.strerror or str(exc), named[str(exc.filename)]
                ) from None
        raise
    for path, tmp in done.items():
        os.replace(tmp, path)
    for folder in {p.parent for p in done}:
        fsync_dir(folder)
    return list(done)


def write_json(path, obj, indent: int = 2, sort_keys: bool = False) -> Path:
    """Write ``obj`` as JSON (with a final newline) through ``atomic_write``."""
    text = json.dumps(obj, indent=indent, sort_keys=sort_keys) + "\n"
    with atomic_write(path, "w") as f:
        f.write(text)
    return Path(path)


def check_not_in_session(path) -> Path:
    """Refuse a path (a file or a folder to write) that is or lies in a session folder (one
    holding ``session.json``): its files belong to the acquisition. Returns ``path``.
    """
    path = Path(path)
    for folder in (path, *path.parents):
        if (folder / "session.json").is_file():
            raise ValueError(f"--out {path} lies in the session {folder}; write elsewhere")
    return path


def check_output(out, *inputs, folder_exists: bool = False) -> Path:
    """Refuse an output path that would destroy data: one of the command's ``inputs``, a
    file inside a session folder (a folder holding ``session.json``: its files belong to
    the acquisition), an existing folder, or a path under a file; with ``folder_exists``
    also a path whose folder does not exist (found before the work, not after it).
    Returns ``out``.
    """
    out = Path(out)
    if out.is_dir():
        raise IsADirectoryError(f"--out {out} is a folder; name the file to write")
    for parent in out.parents:
        if parent.exists() and not parent.is_dir():
            raise NotADirectoryError(f"--out {out}: {parent} is a file, not a folder")
    check_not_in_session(out)
    if folder_exists and not out.parent.is_dir():
        raise FileNotFoundError(f"--out {out}: there is no folder {out.parent}")
    target = out.resolve()
    for given in inputs:
        if given is not None and Path(given).resolve() == target:
            raise ValueError(f"--out {out} is one of the command's inputs; write elsewhere")
    return out
