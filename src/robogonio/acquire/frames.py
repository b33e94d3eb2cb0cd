"""A session's frame files: how they are written (16-bit TIFF, deflate in tiles of 64 x 64
pixels, each tile's checksum in a private tag) and read back verified, window by window.

``write_image_atomic`` writes a frame durably and returns the checksum the journal keeps;
``VerifiedFrame`` reads a frame as far as a region of interest needs, checking what it
reads against that checksum (``robogonio.io.checksum``); ``open_image`` and ``read_image``
read a frame without a checksum, for the calibration steps and the twin's tests.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from robogonio.io.atomic import atomic_write
from robogonio.io.checksum import (
    TILE_CHECKSUM_TAG,
    file_checksum,
    matches,
    tile_checksum,
    tile_checksums,
    tile_layout,
    tiles_digest,
    tiles_part,
    with_tiles,
)

__all__ = [
    "FRAME_COMPRESSION",
    "MAX_FRAME_BYTES",
    "SessionDamaged",
    "VerifiedFrame",
    "frame_checksum",
    "open_image",
    "read_image",
    "read_image_window",
    "read_verified_image",
    "read_verified_window",
    "write_image_atomic",
]


class SessionDamaged(ValueError):
    """A session's description, journal or frames are not what they should be."""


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


def read_verified_image(path: Path, stored: str) -> np.ndarray:
    """A whole frame, checked against its journaled checksum ``stored`` (``SessionDamaged``
    when it changed since it was taken, or is missing, or is not a frame).
    """
    frame = VerifiedFrame(path, stored)
    return frame.window((slice(0, frame.shape[0]), slice(0, frame.shape[1])))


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
            raise SessionDamaged(f"{path}: its journaled checksum is malformed") from None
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
        try:  # the header is not covered by the tiles' checksums: any nonsense is damage
            with open(path, "rb") as fh, tifffile.TiffFile(fh) as tif:
                page, pages = tif.pages[0], len(tif.pages)
                by_tiles = pages == 1 and page.is_tiled and _chunked(page)
                tag = page.tags.get(TILE_CHECKSUM_TAG)
                sums = None if tag is None else bytes(tag.value)
                layout = tile_layout(page.shape, page.dtype, _chunk_shape(page))
                frame_bytes = int(np.prod(page.shape)) * page.dtype.itemsize
                offsets, counts = page.dataoffsets, page.databytecounts
                end = max(o + n for o, n in zip(offsets, counts, strict=True))
                # More than any deflate stream of a tile holds: a damaged byte count.
                self._max_segment = 2 * _chunk_bytes(page) + 4096
        except FileNotFoundError:
            raise SessionDamaged(f"{path} is missing") from None
        except Exception as exc:  # any decoding failure: not a frame
            raise SessionDamaged(f"{path} is not a readable frame ({exc})") from exc
        if not by_tiles:
            return False  # read whole, against the whole file's checksum
        if sums is None or tiles_digest(sums, layout) != tiles:
            raise SessionDamaged(f"{path} fails its checksum (it changed since it was taken)")
        if len(sums) != 8 * len(offsets) or frame_bytes > MAX_FRAME_BYTES:
            raise SessionDamaged(f"{path}: its header does not hold its tiles (it is damaged)")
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
