"""The tensor file: named arrays in one binary file, the container of the RGL ``.bsdf``.

Layout (little-endian): the 12 bytes ``tensor_file`` and a zero byte; the version, two
bytes (1, 0); the number of fields, uint32; per field its name (uint16 length, UTF-8
bytes), its number of dimensions (uint16), its type (uint8: 1 uint8, 2 int8, 3 uint16,
4 int16, 5 uint32, 6 int32, 7 uint64, 8 int64, 9 float16, 10 float32, 11 float64), the
offset of its data from the file's start (uint64) and its shape (uint64 each); then each
field's data, C order, at an offset aligned to 8 bytes. A string is stored as a uint8
array of its UTF-8 bytes.
"""

from __future__ import annotations

import struct
from pathlib import Path

import numpy as np

from robogonio.io.atomic import atomic_write

__all__ = ["read_tensor_file", "write_tensor_file"]

MAGIC = b"tensor_file\0"
VERSION = (1, 0)
#: Type codes of the file, by NumPy type.
_NAMES = ("u1", "i1", "<u2", "<i2", "<u4", "<i4", "<u8", "<i8", "<f2", "<f4", "<f8")
CODES = {np.dtype(t).newbyteorder("<"): c for c, t in enumerate(_NAMES, start=1)}
TYPES = {c: t for t, c in CODES.items()}
ALIGN = 8


def write_tensor_file(path, fields: dict) -> Path:
    """Write ``fields`` (name -> array, or str) as a tensor file, atomically."""
    arrays = {}
    for name, v in fields.items():
        a = np.frombuffer(v.encode(), np.uint8) if isinstance(v, str) else np.asarray(v)
        dt = a.dtype.newbyteorder("<")
        if dt not in CODES:
            raise ValueError(
                f"tensor field {name!r}: type {a.dtype} is not one a tensor file holds"
            )
        arrays[name] = np.ascontiguousarray(a, dtype=dt)
    head = bytearray(MAGIC + bytes(VERSION) + struct.pack("<I", len(arrays)))
    where = {}
    for name, a in arrays.items():
        label = name.encode()
        head += struct.pack("<H", len(label)) + label + struct.pack("<HB", a.ndim, CODES[a.dtype])
        where[name] = len(head)
        head += struct.pack("<Q", 0) + struct.pack(f"<{a.ndim}Q", *a.shape)
    body, pos = bytearray(), len(head)
    for name, a in arrays.items():
        pad = -(pos + len(body)) % ALIGN
        body += b"\0" * pad
        struct.pack_into("<Q", head, where[name], pos + len(body))
        body += a.tobytes()
    path = Path(path)
    with atomic_write(path) as f:
        f.write(bytes(head) + bytes(body))
    return path


def read_tensor_file(path) -> dict:
    """The fields (name -> array) of a tensor file; a ValueError naming what is wrong with a
    file that is not one (a bad header, a field beyond the file's end, an unknown type).
    """
    path = Path(path)
    data = path.read_bytes()
    if data[:12] != MAGIC:
        raise ValueError(f"{path} is not a tensor file (its header is not 'tensor_file')")
    if len(data) < 18 or tuple(data[12:14]) != VERSION:
        raise ValueError(f"{path}: a tensor file of version {tuple(data[12:14])}, not {VERSION}")
    (n,) = struct.unpack_from("<I", data, 14)
    pos, out = 18, {}
    try:
        for _ in range(n):
            (k,) = struct.unpack_from("<H", data, pos)
            name = data[pos + 2 : pos + 2 + k].decode()
            pos += 2 + k
            ndim, code = struct.unpack_from("<HB", data, pos)
            (offset,) = struct.unpack_from("<Q", data, pos + 3)
            shape = struct.unpack_from(f"<{ndim}Q", data, pos + 11)
            pos += 11 + 8 * ndim
            if code not in TYPES:
                raise ValueError(f"field {name!r} has the unknown type code {code}")
            dt = TYPES[code]
            size = int(np.prod(shape, dtype=np.int64)) * dt.itemsize
            if offset + size > len(data):
                raise ValueError(f"field {name!r} runs past the file's end")
            out[name] = np.frombuffer(data, dt, count=size // dt.itemsize,
                                      offset=offset).reshape(shape)  # fmt: skip
    except (struct.error, UnicodeDecodeError) as exc:
        raise ValueError(f"{path}: its field table is damaged ({exc})") from None
    except ValueError as exc:
        raise ValueError(f"{path}: {exc}") from None
    return out
