"""MERL cube coordinates: bins <-> angles, and lookup at arbitrary directions.

Bins: ``theta_h`` index ``floor(90 sqrt(theta_h / (pi/2)))``, ``theta_d`` index
``floor(theta_d / (pi/2) * 90)``, ``phi_d`` index ``floor(phi_d / pi * 180)``
with ``phi_d`` folded into [0, pi) by reciprocity; indices clamped to the
valid range. From index to angle the bin centres are used.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from robogonio.brdf.coords import half_diff_from_in_out

__all__ = ["MERL_SHAPE", "MerlBRDF", "angles_from_index", "index_from_angles", "lookup"]

#: Bins of the cube: (theta_h, theta_d, phi_d).
MERL_SHAPE = (90, 90, 180)


def index_from_angles(theta_h, theta_d, phi_d):
    """Bin indices (int arrays) of Rusinkiewicz angles, radians."""
    th = np.asarray(theta_h, float)
    td = np.asarray(theta_d, float)
    pd = np.mod(np.asarray(phi_d, float), np.pi)
    i = np.floor(90.0 * np.sqrt(np.clip(th, 0, None) / (np.pi / 2)))
    j = np.floor(td / (np.pi / 2) * 90.0)
    k = np.floor(pd / np.pi * 180.0)
    return (
        np.clip(i, 0, 89).astype(int),
        np.clip(j, 0, 89).astype(int),
        np.clip(k, 0, 179).astype(int),
    )


def angles_from_index(i, j, k):
    """Bin-centre angles ``(theta_h, theta_d, phi_d)``, radians, of bin indices."""
    i, j, k = (np.asarray(a, float) for a in (i, j, k))
    return (
        ((i + 0.5) / 90.0) ** 2 * (np.pi / 2),
        (j + 0.5) / 90.0 * (np.pi / 2),
        (k + 0.5) / 180.0 * np.pi,
    )


def lookup(cube, wi, wo) -> np.ndarray:
    """Values (..., 3) of a cube at direction pairs (nearest bin); NaN where no data."""
    th, _, td, pd = half_diff_from_in_out(wi, wo)
    i, j, k = index_from_angles(th, td, pd)
    return np.asarray(cube)[i, j, k]


@dataclass(frozen=True)
class MerlBRDF:
    """A MERL cube as a BRDF callable (nearest bin; cells without data read as 0)."""

    cube: np.ndarray = field(repr=False)
    name: str = "merl"

    def __call__(self, wi, wo):
        """RGB values (..., 3), 1/sr, of the cube's cells at direction pairs (..., 3)."""
        v = lookup(self.cube, wi, wo)
        above = (np.asarray(wi)[..., 2] > 0) & (np.asarray(wo)[..., 2] > 0)
        return np.where(above[..., None] & np.isfinite(v), np.nan_to_num(v), 0.0)
