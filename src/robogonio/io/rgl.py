"""The RGL ``.bsdf`` file (Dupuy and Jakob 2018; the ``measured`` material of Mitsuba 3 and
pbrt-v4 reads it): a measured BRDF's adaptive parameterisation in a tensor file.

Fields (``robogonio.io.tensor_file``), all float32 unless said: ``description`` (uint8, the
UTF-8 text), ``jacobian`` (uint8 [1]: the values are over the VNDF's density), ``theta_i``
(N,) and ``phi_i`` ((1,): isotropic) radians, ``ndf`` and ``sigma`` (2, n), ``vndf`` (1, N, ny,
nx), ``luminance`` (1, N, ny, nx), and the values: ``rgb`` (1, N, 3, ny, nx) for R, G, B, or
``spectra`` (1, N, C, ny, nx) with ``wavelengths`` (C,) nm for a filter wheel's bands (a
spectral renderer interpolates between them). What the tables are: ``robogonio.brdf.rgl``.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from robogonio.brdf.rgl import RGLTables, build_tables, evaluate
from robogonio.channels import RGB, Channels, filter_wheel
from robogonio.io.tensor_file import read_tensor_file, write_tensor_file

__all__ = ["RGLBRDF", "RGL_THETA_I_DEG", "read_rgl", "write_rgl"]

#: The incident elevations of robogonio's files, deg.
RGL_THETA_I_DEG = tuple(float(v) for v in np.linspace(0.0, 87.5, 16))


def write_rgl(path, brdf, channels: Channels = RGB, description: str = "robogonio",
              theta_i_deg=RGL_THETA_I_DEG) -> Path:  # fmt: skip
    """Write ``brdf`` (``f(wi, wo) -> (n, C)``, 1/sr, isotropic) as an RGL file of its
    channels: R, G, B as ``rgb``, other channels (they need wavelengths) as ``spectra``.
    """
    from robogonio.io.writers import cube_writer

    cube_writer("rgl").check(channels)
    t = build_tables(brdf, channels, np.radians(np.asarray(theta_i_deg, float)))
    fields = {
        "description": description,
        "jacobian": np.array([1], np.uint8),
        "theta_i": t.theta_i,
        "phi_i": np.zeros(1, np.float32),
        "ndf": t.ndf,
        "sigma": t.sigma,
        "vndf": t.vndf,
        "luminance": t.luminance,
    }
    if channels.is_rgb:
        fields["rgb"] = t.values
    else:
        fields["spectra"] = t.values
        fields["wavelengths"] = np.asarray(channels.wavelengths_nm, np.float32)
    return write_tensor_file(path, fields)


def read_rgl(path) -> RGLTables:
    """The tables of an isotropic RGL file, checked; a ValueError naming what is wrong."""
    path = Path(path)
    f = read_tensor_file(path)
    need = ["theta_i", "phi_i", "ndf", "sigma", "vndf", "luminance", "jacobian"]
    missing = [k for k in need if k not in f] + ([] if "rgb" in f or "spectra" in f else ["rgb"])
    if missing:
        raise ValueError(f"{path} is not an RGL file: it has no {', '.join(missing)}")
    if len(f["phi_i"]) > 1:
        raise ValueError(f"{path} holds an anisotropic material ({len(f['phi_i'])} incident "
                         "azimuths): robogonio reads isotropic ones")  # fmt: skip
    if int(f["jacobian"][0]) != 1:
        raise ValueError(f"{path}: its values are not over the VNDF (jacobian 0): not read")
    values = f["rgb"] if "rgb" in f else f["spectra"]
    n = len(f["theta_i"])
    ok = (values.ndim == 5 and values.shape[:2] == (1, n) and f["vndf"].shape[:2] == (1, n)
          and f["ndf"].ndim == 2 and f["sigma"].ndim == 2)  # fmt: skip
    if not ok:
        raise ValueError(f"{path}: its tables' shapes disagree (values {values.shape}, vndf "
                         f"{f['vndf'].shape}, {n} incident elevations)")  # fmt: skip
    channels = RGB if "rgb" in f else filter_wheel(np.asarray(f["wavelengths"], float))
    return RGLTables(f["theta_i"], f["ndf"], f["sigma"], f["vndf"], values, f["luminance"],
                     channels)  # fmt: skip


class RGLBRDF:
    """An RGL file as a BRDF callable (``f(wi, wo) -> (n, C)``, 1/sr): a twin's material."""

    def __init__(self, path):
        self.path = Path(path)
        self.tables = read_rgl(self.path)
        self.name = self.path.stem

    def __call__(self, wi, wo):
        """The file's BRDF (..., C), 1/sr, at direction pairs (..., 3)."""
        wi, wo = np.asarray(wi, float), np.asarray(wo, float)
        shape = np.broadcast_shapes(wi.shape, wo.shape)
        a, b = (np.broadcast_to(w, shape).reshape(-1, 3) for w in (wi, wo))
        return evaluate(self.tables, a, b).reshape(*shape[:-1], -1)
