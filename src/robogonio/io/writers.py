"""The writers of a filled cube: one registry that the command line, the demo and the
report read (``CUBE_WRITERS``).

A ``CubeWriter`` names a format, its file suffix, the function that writes a cube
(90, 90, 180, c) to a path (``write(path, cube, channels)``), the check that refuses,
before any work, channels the format cannot hold, and whether the demo writes it. A new
format (the RGL ``.bsdf`` of issue 28, a fitted model's file) is its module and one
``register_writer``: ``robogonio fill --to NAME`` and the demo then write it.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from robogonio.io.cube import write_cube
from robogonio.io.merl import check_merl_channels, write_merl
from robogonio.registry import Registry

__all__ = ["CUBE_WRITERS", "CubeWriter", "cube_writer", "register_writer", "writer_for"]


@dataclass(frozen=True)
class CubeWriter:
    """One file format of a filled cube (module docstring)."""

    name: str
    suffix: str
    write: Callable
    check: Callable
    doc: str
    in_demo: bool = True


#: The registered writers, by name.
CUBE_WRITERS: Registry = Registry("cube writer")


def register_writer(writer: CubeWriter) -> CubeWriter:
    """Add a writer (its name must be new, its suffix start with a dot); returns it."""
    if not writer.suffix.startswith("."):
        raise ValueError(f"a writer's suffix starts with a dot, got {writer.suffix!r}")
    return CUBE_WRITERS.register(writer)


def cube_writer(name: str) -> CubeWriter:
    """The registered writer of this name, or a ValueError listing the names."""
    return CUBE_WRITERS.lookup(name)


def writer_for(path, name: str | None = None) -> CubeWriter:
    """The writer ``name``, else the one whose suffix ``path`` has (MERL when none has)."""
    if name is not None:
        return cube_writer(name)
    suffix = Path(path).suffix.lower()
    for w in CUBE_WRITERS.values():
        if w.suffix == suffix:
            return w
    return CUBE_WRITERS["merl"]


register_writer(
    CubeWriter(
        "merl",
        ".binary",
        lambda path, cube, channels: write_merl(path, cube),
        check_merl_channels,
        "MERL binary (90 x 90 x 180 cells, R, G, B, 1/sr; read by most BRDF tools)",
    )
)


def _write_rgl(path, cube, channels):
    from robogonio.brdf.merl import MerlBRDF
    from robogonio.io.rgl import write_rgl

    return write_rgl(path, MerlBRDF(cube), channels, description=f"robogonio: {Path(path).stem}")


def _check_rgl(channels) -> None:
    if not channels.is_rgb and channels.wavelengths_nm is None:
        raise ValueError(
            f"an RGL file holds R, G, B or spectra: the channels {', '.join(channels.names)} "
            "name no wavelengths"
        )


register_writer(
    CubeWriter(
        "rgl",
        ".bsdf",
        _write_rgl,
        _check_rgl,
        "RGL .bsdf (Mitsuba 3 and pbrt-v4 measured material; R, G, B or a wheel's bands)",
    )
)
register_writer(
    CubeWriter(
        "h5",
        ".h5",
        write_cube,
        lambda channels: None,
        "HDF5 (the same cells, any channels, named: a filter wheel's bands)",
        in_demo=False,
    )
)
