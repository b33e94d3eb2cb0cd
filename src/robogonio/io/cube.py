"""A filled cube of any channels in HDF5: what a filter wheel's bands are delivered in.

MERL binary holds R, G and B only. This file holds the same cells (``MERL_SHAPE``: theta_h,
theta_d, phi_d, MERL's indexing) for any channels, and says what they are:

- dataset ``brdf``: float32 (90, 90, 180, C), 1/sr, NaN where a cell holds no value;
  compressed (gzip);
- attributes ``format`` (``"robogonio-cube"``), ``version`` (1), ``units`` (``"1/sr"``),
  ``cells`` (the indexing, in words), ``channels`` (the channels' names) and, where known,
  ``wavelengths_nm`` (each channel's centre wavelength).

``read_cube`` refuses a file that is not one, or whose attributes disagree with its data,
with a line saying what is wrong.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from robogonio.channels import Channels
from robogonio.io.atomic import atomic_write
from robogonio.io.merl import MERL_SHAPE

__all__ = ["CUBE_FORMAT", "read_cube", "source_cube", "write_cube"]

CUBE_FORMAT = "robogonio-cube"
VERSION = 1
CELLS = "MERL's: theta_h (90, square-root spaced), theta_d (90), phi_d (180, 0 to pi)"


def write_cube(path, cube, channels: Channels) -> Path:
    """Write a cube (90, 90, 180, len(channels)), 1/sr, with its channels; atomically."""
    import h5py

    cube = np.asarray(cube, dtype=float)
    if cube.shape != (*MERL_SHAPE, len(channels)):
        raise ValueError(
            f"a cube of {len(channels)} channels ({', '.join(channels.names)}) has shape "
            f"{(*MERL_SHAPE, len(channels))}, got {cube.shape}"
        )
    path = Path(path)
    with atomic_write(path) as f, h5py.File(f, "w") as h:
        h.create_dataset("brdf", data=cube.astype(np.float32), compression="gzip",
                         compression_opts=4, chunks=(*MERL_SHAPE[:2], 45, 1))  # fmt: skip
        h.attrs.update({"format": CUBE_FORMAT, "version": VERSION, "units": "1/sr",
                        "cells": CELLS, "channels": list(channels.names)})  # fmt: skip
        if channels.wavelengths_nm is not None:
            h.attrs["wavelengths_nm"] = np.asarray(channels.wavelengths_nm, float)
    return path


def read_cube(path) -> tuple[np.ndarray, Channels]:
    """The cube (90, 90, 180, C) as float64, and its channels, of a ``write_cube`` file."""
    import h5py

    path = Path(path)
    try:
        h = h5py.File(path, "r")
    except OSError as exc:
        raise ValueError(f"{path} is not an HDF5 file ({exc})") from None
    with h:
        if h.attrs.get("format") != CUBE_FORMAT or "brdf" not in h:
            raise ValueError(f"{path} is HDF5 but not a {CUBE_FORMAT} file (no 'brdf' cube)")
        if int(h.attrs.get("version", 0)) > VERSION:
            raise ValueError(f"{path} is a {CUBE_FORMAT} of version {h.attrs['version']}, newer "
                             f"than this robogonio reads ({VERSION})")  # fmt: skip
        d = h["brdf"]
        names = [n.decode() if isinstance(n, bytes) else str(n) for n in h.attrs["channels"]]
        wl = h.attrs.get("wavelengths_nm")
        try:
            channels = Channels(tuple(names), None if wl is None else tuple(np.ravel(wl)))
        except ValueError as exc:
            raise ValueError(f"{path}: its channels: {exc}") from None
        if d.shape != (*MERL_SHAPE, len(channels)):
            raise ValueError(f"{path}: its cube has shape {d.shape}, where {len(channels)} "
                             f"channels need {(*MERL_SHAPE, len(channels))}")  # fmt: skip
        return np.asarray(d, dtype=float), channels


def source_cube(src: str) -> tuple[np.ndarray, Channels]:
    """The cube (90, 90, 180, C) and its channels of any BRDF a command takes: a MERL
    ``.binary``, an HDF5 cube, a samples table (filled by the nearest fill), or a material
    (``robogonio.io.materials.load_material``: a name, a neural fit, an RGL ``.bsdf``),
    tabulated at the cells' centres.
    """
    from robogonio.channels import RGB

    p = Path(src)
    if p.suffix == ".binary" and p.is_file():
        from robogonio.io.merl import read_merl

        return read_merl(p), RGB
    if p.suffix == ".csv" and p.is_file():
        from robogonio.brdf import fill_cube
        from robogonio.io.samples import read_samples

        samples = read_samples(p)
        return fill_cube(samples, "nearest"), samples.channels
    if p.suffix == ".h5" and p.is_file():
        import h5py

        with h5py.File(p, "r") as h:
            is_cube = "brdf" in h
        if is_cube:
            return read_cube(p)
    from robogonio.brdf.nearest import tabulate
    from robogonio.io.materials import load_material

    return tabulate(load_material(str(src))), RGB
