"""Checksums of a session's frames: what the journal records to tell a frame that changed.

A checksum is stored as ``"<algorithm>:<hex digest>"``. New frames get ``FRAME_CHECKSUM``,
XXH3 with 128 bits (``xxh3-128:``): its purpose is to catch damage (a flipped bit, a
truncated or rewritten file, a frame put in another's place), which a 128-bit hash misses
with a chance of 2^-128, and it runs at 25 GB/s a core against SHA-256's 1.4 GB/s (with the
CPU's SHA instructions): the reduction verifies every frame it reads, so the checksum was a
third of its CPU time. It is not a cryptographic seal: it does not stand against someone who
sets out to forge a frame.

A bare 64-digit hex string is the SHA-256 of a session taken before (``sha256:`` is read
the same way): such frames are verified with SHA-256, so old sessions stay readable.
"""

from __future__ import annotations

import hashlib
from pathlib import Path

__all__ = [
    "ALGORITHMS",
    "FRAME_CHECKSUM",
    "algorithm_of",
    "checksum",
    "file_checksum",
    "file_matches",
    "matches",
]

#: The checksum new frames are journaled with.
FRAME_CHECKSUM = "xxh3-128"

#: The algorithms a stored checksum may name.
ALGORITHMS = ("xxh3-128", "sha256")


def _hasher(algorithm: str):
    if algorithm == "xxh3-128":
        import xxhash

        return xxhash.xxh3_128()
    if algorithm == "sha256":
        return hashlib.sha256()
    raise ValueError(f"unknown checksum algorithm {algorithm!r} (known: {', '.join(ALGORITHMS)})")


def algorithm_of(stored: str) -> str:
    """The algorithm a stored checksum names (a bare 64-digit hex string: SHA-256).

    Raises ``ValueError`` for a string that is no checksum of a known algorithm.
    """
    if not isinstance(stored, str):
        raise ValueError(f"a checksum is a string, got {type(stored).__name__}")
    algorithm, sep, digest = stored.rpartition(":")
    if not sep:
        algorithm = "sha256"
    size = {"xxh3-128": 32, "sha256": 64}.get(algorithm)
    if size is None or len(digest) != size or not all(c in "0123456789abcdef" for c in digest):
        raise ValueError(f"{stored!r} is not a checksum ({', '.join(ALGORITHMS)})")
    return algorithm


def _stored(algorithm: str, hexdigest: str) -> str:
    return hexdigest if algorithm == "sha256" else f"{algorithm}:{hexdigest}"


def _digest(stored: str) -> str:
    return stored.rpartition(":")[2]


def checksum(data, algorithm: str = FRAME_CHECKSUM) -> str:
    """The stored checksum of the bytes ``data``."""
    h = _hasher(algorithm)
    h.update(data)
    return _stored(algorithm, h.hexdigest())


def file_checksum(path, algorithm: str = FRAME_CHECKSUM) -> str:
    """The stored checksum of a file's bytes, read in blocks of 1 MiB."""
    h = _hasher(algorithm)
    with open(Path(path), "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return _stored(algorithm, h.hexdigest())


def matches(data, stored: str) -> bool:
    """Whether the bytes ``data`` have the checksum ``stored`` (in the algorithm it names);
    False for a ``stored`` that is no checksum.
    """
    try:
        return _digest(checksum(data, algorithm_of(stored))) == _digest(stored)
    except ValueError:
        return False


def file_matches(path, stored: str) -> bool:
    """Whether a file exists and its bytes have the checksum ``stored``."""
    path = Path(path)
    try:
        algorithm = algorithm_of(stored)
        return path.is_file() and _digest(file_checksum(path, algorithm)) == _digest(stored)
    except ValueError:
        return False
