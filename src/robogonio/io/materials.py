"""Materials from files: the shipped neural fits, a lab's own fits and MERL files.

``load_material(spec)`` resolves a name (``"lambertian"``, ``"lambertian:0.5"``,
``"plastic"``, ``"conductor"``, ``"spectralon"``, ``"merl/gold-metallic-paint"``,
``"rgl/paper_white_rgb"``), a path to a neural-fit ``.h5`` file, a MERL ``.binary`` file
or an RGL ``.bsdf`` file (R, G, B), to a BRDF callable of ``robogonio.brdf.models``.

A neural-fit file (``read_nbrdf``) is a Keras HDF5 file of three dense layers 6 -> 21 ->
21 -> 3, its arrays under ``dense_{1,2,3}/dense_{1,2,3}/{kernel,bias}:0``.
"""

from __future__ import annotations

from importlib import resources
from pathlib import Path

import numpy as np

from robogonio.brdf.merl import MerlBRDF
from robogonio.brdf.models import (
    Lambertian,
    NeuralBRDF,
    RoughConductor,
    RoughPlastic,
    spectralon,
)
from robogonio.io.merl import read_merl

__all__ = ["available_materials", "load_material", "read_nbrdf", "shipped_fits"]

_LAYERS = [(6, 21), (21,), (21, 21), (21,), (21, 3), (3,)]


def read_nbrdf(path, name: str | None = None) -> NeuralBRDF:
    """A neural BRDF fit from its HDF5 file; a clear error for any other file."""
    import h5py

    path = Path(path)
    keys = [f"dense_{i}/dense_{i}/{k}:0" for i in (1, 2, 3) for k in ("kernel", "bias")]
    try:
        with h5py.File(path, "r") as f:
            w = tuple(np.asarray(f[k], dtype=np.float64) for k in keys)
    except (OSError, KeyError) as exc:
        raise ValueError(f"{path}: not a neural BRDF fit ({exc})") from exc
    if [a.shape for a in w] != _LAYERS:
        raise ValueError(f"{path}: layer shapes {[a.shape for a in w]}, expected {_LAYERS}")
    return NeuralBRDF(weights=w, name=name or path.stem)


def _nbrdf_dir():
    return resources.files("robogonio") / "data" / "nbrdf"


def shipped_fits(group: str) -> list[str]:
    """Names (``group/NAME``) of the shipped neural fits of a group (``merl`` or ``rgl``)."""
    d = _nbrdf_dir() / group
    return sorted(f"{group}/{p.name[:-3]}" for p in d.iterdir() if p.name.endswith(".h5"))


#: The twin's material when none is named (demo and acquire): not in the PCA prior's training set.
DEFAULT_MATERIAL = "rgl/paper_blue_rgb"


def available_materials() -> list[str]:
    """Names of the shipped measured materials and the analytic ones."""
    analytic = ["lambertian", "plastic", "conductor", "spectralon"]
    return analytic + shipped_fits("merl") + shipped_fits("rgl")


def load_material(spec: str):
    """A BRDF callable from a material name or a path (see the module docstring)."""
    if not isinstance(spec, str) or not spec:
        raise ValueError(f"material must be a name or a path, got {spec!r}")
    base, _, arg = spec.partition(":")
    if base == "lambertian":
        a = float(arg) if arg else 0.8
        if not 0 <= a <= 1:
            raise ValueError(f"lambertian albedo must be in [0, 1], got {a}")
        return Lambertian((a, a, a), name=spec)
    analytic = {"plastic": RoughPlastic, "conductor": RoughConductor, "spectralon": spectralon}
    if spec in analytic:
        return analytic[spec]()
    group, _, name = spec.partition("/")
    if group in ("merl", "rgl") and name:
        ref = _nbrdf_dir() / group / f"{name}.h5"
        if not ref.is_file():
            raise ValueError(f"unknown material {spec!r}; robogonio materials lists them")
        with resources.as_file(ref) as p:
            return read_nbrdf(p, name=spec)
    p = Path(spec)
    if p.suffix == ".h5" and p.is_file():
        return read_nbrdf(p)
    if p.suffix == ".bsdf" and p.is_file():
        from robogonio.io.rgl import RGLBRDF

        brdf = RGLBRDF(p)
        if not brdf.tables.channels.is_rgb:
            raise ValueError(f"{p} holds spectra: the twin's materials are R, G, B")
        return brdf
    if p.suffix == ".binary" and p.is_file():
        cube = read_merl(p)
        if not (np.isfinite(cube) & (cube >= 0)).any(axis=-1).any():
            raise ValueError(
                f"{p}: no cell of this MERL file holds a BRDF value (all are negative, the "
                "mark of an unmeasured cell, or not finite): nothing to scan"
            )
        return MerlBRDF(cube, name=p.stem)
    raise ValueError(
        f"unknown material {spec!r}: not a shipped fit (merl/NAME or rgl/NAME, listed by "
        "robogonio materials), an analytic model (lambertian[:albedo], "
        "plastic, conductor, spectralon), nor an existing neural-fit .h5, MERL .binary or RGL "
        ".bsdf file"
    )
