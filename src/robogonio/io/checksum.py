"""Checksums of a session's frames: what the journal records to tell a frame that changed.

A checksum is stored as ``"<algorithm>:<hex digest>"``. New frames get ``FRAME_CHECKSUM``,
XXH3 with 128 bits (``xxh3-128:``): its purpose is to catch damage (a flipped bit, a
truncated or rewritten file, a frame put in another's place), which a 128-bit hash misses
with a chance of 2^-128, and it runs at 25 GB/s a core against SHA-256's 1.4 GB/s (with the
CPU's SHA instructions). It is not a cryptographic seal: it does not stand against someone
who sets out to forge a frame.

A frame stored in tiles also carries each tile's own checksum (``tile_checksums``: XXH3-64
of the tile's pixels) in a private TIFF tag (``TILE_CHECKSUM_TAG``), and its stored checksum
adds the checksum of that tag's bytes and of the frame's layout (shape, pixel type, tile
size: ``tile_layout``): ``"xxh3-128:<file>;tiles=<hex>"``. A reader that
needs a few tiles (the reduction, through a region's window) reads the header, checks the
tag against the journal, and checks every tile it decodes against the tag, without reading
the rest of the file; the whole file's checksum is what a resume and ``session check``
verify.

A bare 64-digit hex string is the SHA-256 of a session taken before (``sha256:`` is read
the same way): such frames are verified with SHA-256, so old sessions stay readable.
"""

from __future__ import annotations

import hashlib
from pathlib import Path

import numpy as np

__all__ = [
    "ALGORITHMS",
    "FRAME_CHECKSUM",
    "TILE_CHECKSUM_TAG",
    "algorithm_of",
    "checksum",
    "file_checksum",
    "file_matches",
    "matches",
    "tile_checksum",
    "tile_checksums",
    "tile_layout",
    "tiles_digest",
    "tiles_part",
    "with_tiles",
]

#: The checksum new frames are journaled with.
FRAME_CHECKSUM = "xxh3-128"

#: The algorithms a stored checksum may name.
ALGORITHMS = ("xxh3-128", "sha256")

#: The private TIFF tag that holds a tiled frame's tile checksums (8 bytes a tile,
#: little-endian, in the TIFF's tile order).
TILE_CHECKSUM_TAG = 65100

_HEX = frozenset("0123456789abcdef")
_SIZES = {"xxh3-128": 32, "sha256": 64}


def _hasher(algorithm: str):
    if algorithm == "xxh3-128":
        import xxhash

        return xxhash.xxh3_128()
    if algorithm == "sha256":
        return hashlib.sha256()
    raise ValueError(f"unknown checksum algorithm {algorithm!r} (known: {', '.join(ALGORITHMS)})")


def _split(stored: str) -> tuple[str, str | None]:
    """The whole file's part of a stored checksum, and its tiles' digest (or None)."""
    if not isinstance(stored, str):
        raise ValueError(f"a checksum is a string, got {type(stored).__name__}")
    whole, sep, tiles = stored.partition(";tiles=")
    if sep and (len(tiles) != 32 or not set(tiles) <= _HEX):
        raise ValueError(f"{stored!r} is not a checksum: its tiles' part is malformed")
    return whole, (tiles if sep else None)


def algorithm_of(stored: str) -> str:
    """The algorithm a stored checksum names (a bare 64-digit hex string: SHA-256).

    Raises ``ValueError`` for a string that is no checksum of a known algorithm.
    """
    whole, _ = _split(stored)
    algorithm, sep, digest = whole.rpartition(":")
    if not sep:
        algorithm = "sha256"
    size = _SIZES.get(algorithm)
    if size is None or len(digest) != size or not set(digest) <= _HEX:
        raise ValueError(f"{stored!r} is not a checksum ({', '.join(ALGORITHMS)})")
    return algorithm


def tiles_part(stored: str) -> str | None:
    """The checksum of a frame's tile checksums that ``stored`` carries, or None."""
    algorithm_of(stored)
    return _split(stored)[1]


def tile_layout(shape, dtype, tile) -> bytes:
    """What a frame's tiles' checksum binds besides them: its shape (rows, columns,
    channels), its pixels' type and its tiles' size, which the header states and no tile's
    checksum covers.
    """
    h, w = (int(v) for v in shape[:2])
    c = int(np.prod(shape[2:])) if len(shape) > 2 else 1
    d = np.dtype(dtype)
    return f"{h}x{w}x{c}:{d.kind}{d.itemsize}:{int(tile[0])}x{int(tile[1])}".encode()


def tiles_digest(tag_bytes: bytes, layout: bytes) -> str:
    """The checksum of a frame's tile checksums (the tag's bytes) and its ``tile_layout``."""
    import xxhash

    return xxhash.xxh3_128_hexdigest(bytes(layout) + b";" + bytes(tag_bytes))


def with_tiles(stored: str, tag_bytes: bytes, layout: bytes) -> str:
    """``stored`` (a whole file's checksum) with the ``tiles_digest`` of the frame's
    tile-checksum tag ``tag_bytes`` and its ``tile_layout`` added.
    """
    algorithm_of(stored)
    return f"{_split(stored)[0]};tiles={tiles_digest(tag_bytes, layout)}"


def _stored(algorithm: str, hexdigest: str) -> str:
    return hexdigest if algorithm == "sha256" else f"{algorithm}:{hexdigest}"


def _digest(stored: str) -> str:
    return _split(stored)[0].rpartition(":")[2]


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


def tile_checksum(pixels: np.ndarray) -> int:
    """XXH3-64 of a tile's pixels (the part inside the frame), little-endian, row-major."""
    import xxhash

    a = np.ascontiguousarray(pixels)
    return xxhash.xxh3_64_intdigest(a.astype(a.dtype.newbyteorder("<"), copy=False).data)


def tile_checksums(image: np.ndarray, tile: tuple[int, int]) -> bytes:
    """Each tile's ``tile_checksum`` of a frame (h, w[, C]) stored in tiles of ``tile``
    (rows, columns), in the TIFF's tile order, as 8 little-endian bytes each: the
    ``TILE_CHECKSUM_TAG``'s value.
    """
    h, w = image.shape[:2]
    th, tw = tile
    sums = [
        tile_checksum(image[r : r + th, c : c + tw])
        for r in range(0, h, th)
        for c in range(0, w, tw)
    ]
    return np.array(sums, "<u8").tobytes()
