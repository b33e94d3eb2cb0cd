"""The MERL binary BRDF format.

A file is three little-endian int32 dimensions ``(90, 90, 180)`` (theta_h,
theta_d, phi_d bins), then 3 x 1,458,000 little-endian float64 values,
channel-major (all red, then green, then blue), phi_d fastest:
``ind = phi_d_index + 180 * (theta_d_index + 90 * theta_h_index)``. Stored
values are the BRDF divided by the channel scales (1/1500, 1.15/1500,
1.66/1500); negative stored values mark cells with no data. In memory a cube
is a float64 array (90, 90, 180, 3) in 1/sr with NaN where there is no data.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from robogonio.brdf.merl import MERL_SHAPE
from robogonio.brdf.samples import MAX_BRDF
from robogonio.io.atomic import atomic_write

__all__ = ["MERL_SCALES", "MERL_SHAPE", "check_merl_channels", "read_merl", "write_merl"]

MERL_SCALES = np.array([1.0 / 1500.0, 1.15 / 1500.0, 1.66 / 1500.0])
_N = 90 * 90 * 180
FILE_BYTES = 12 + 3 * _N * 8


def read_merl(path) -> np.ndarray:
    """A MERL ``.binary`` file as a cube (90, 90, 180, 3), 1/sr, NaN where no data.

    Raises
    ------
    ValueError
        On a wrong header, a truncated file or a size that does not match.
    """
    path = Path(path)
    size = path.stat().st_size
    if size < 12:
        raise ValueError(f"{path}: truncated MERL file ({size} bytes, no header)")
    with open(path, "rb") as f:
        head = np.frombuffer(f.read(12), dtype="<i4")
        if tuple(head) != MERL_SHAPE:
            raise ValueError(
                f"{path}: MERL header {tuple(int(v) for v in head)}, expected {MERL_SHAPE}"
            )
        if size != FILE_BYTES:
            raise ValueError(
                f"{path}: {size} bytes, a MERL file has {FILE_BYTES}"
                + (" (truncated)" if size < FILE_BYTES else "")
            )
        data = np.frombuffer(f.read(), dtype="<f8")
    stored = data.reshape(3, *MERL_SHAPE)
    if np.isinf(stored).any():
        raise ValueError(f"{path}: holds {int(np.isinf(stored).sum())} infinite values")
    cube = np.moveaxis(stored, 0, -1) * MERL_SCALES
    return np.where(np.moveaxis(stored, 0, -1) < 0, np.nan, cube)  # NaN stays NaN


_NOT_RGB = (
    "MERL holds R, G and B: {what} is not written as MERL (the samples table holds every "
    "channel, and so does an HDF5 cube, .h5)"
)


def check_merl_channels(channels) -> None:
    """Refuse, before any work, to write MERL of channels other than R, G, B."""
    if not channels.is_rgb:
        raise ValueError(_NOT_RGB.format(what=f"a measurement of {', '.join(channels.names)}"))


def write_merl(path, cube) -> Path:
    """Write a cube (90, 90, 180, 3) in 1/sr as MERL binary; NaN cells are stored as -1.

    The file is written to a temporary name and renamed, so a reader never
    sees half a file.
    """
    if np.iscomplexobj(cube):
        raise ValueError("MERL cube holds complex values")
    cube = np.asarray(cube, dtype=float)
    if cube.ndim == 4 and cube.shape[:3] == MERL_SHAPE and cube.shape[3] != 3:
        raise ValueError(_NOT_RGB.format(what=f"a cube of {cube.shape[3]} channels"))
    if cube.shape != (*MERL_SHAPE, 3):
        raise ValueError(f"MERL cube must have shape {(*MERL_SHAPE, 3)}, got {cube.shape}")
    finite = np.isfinite(cube)
    if np.any(cube[finite] < 0):
        raise ValueError("MERL cube holds negative BRDF values")
    if np.any(np.isinf(cube)):
        raise ValueError("MERL cube holds infinite values")
    if finite.any() and cube[finite].max() > MAX_BRDF:
        raise ValueError(f"MERL cube holds values above {MAX_BRDF:g} 1/sr (max {cube.max():.3g})")
    stored = np.where(finite, cube / MERL_SCALES, -1.0)
    path = Path(path)
    with atomic_write(path) as f:
        f.write(np.array(MERL_SHAPE, dtype="<i4").tobytes())
        f.write(np.ascontiguousarray(np.moveaxis(stored, -1, 0), dtype="<f8").tobytes())
    return path
