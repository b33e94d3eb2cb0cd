"""Validation of measured and filled BRDFs: energy, reciprocity, coverage.

- ``directional_albedo``: ``a(theta_i) = integral of f_r cos(theta_o) d(omega_o)``
  over the hemisphere, per channel; values above 1 break energy conservation
  (1-NN fills can, the paper warns).
- ``reciprocity_residual``: measured samples come in Helmholtz pairs where one
  sample's light and camera directions are the other's camera and light
  directions; the relative difference of their values.
- ``coverage``: which cube cells above the horizon hold a measurement, overall
  and per (theta_h, theta_d).

A MERL cube is reciprocal by construction (``phi_d`` is folded by
reciprocity), so reciprocity is checked on the samples.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

from robogonio.brdf.coords import half_diff_from_in_out
from robogonio.brdf.merl import MERL_SHAPE, index_from_angles, lookup
from robogonio.brdf.nearest import cell_directions
from robogonio.brdf.samples import Samples, canonical
from robogonio.frames import cartesian_from_spherical

__all__ = ["coverage", "directional_albedo", "energy_check", "reciprocity_residual"]


def directional_albedo(brdf, theta_i, n_theta: int = 90, n_phi: int = 180) -> np.ndarray:
    """Directional albedo (len(theta_i), 3) of a cube (90, 90, 180, 3) or a BRDF callable.

    Midpoint quadrature over ``theta_o`` in [0, pi/2) and ``phi_o`` in [0, 2 pi);
    cells without data count as zero.
    """
    f = (lambda wi, wo: lookup(brdf, wi, wo)) if isinstance(brdf, np.ndarray) else brdf
    to = (np.arange(n_theta) + 0.5) * (np.pi / 2) / n_theta
    po = (np.arange(n_phi) + 0.5) * 2 * np.pi / n_phi
    T, P = np.meshgrid(to, po, indexing="ij")
    wo = cartesian_from_spherical(1.0, T.ravel(), P.ravel())
    w = (np.cos(T) * np.sin(T)).ravel() * (np.pi / 2 / n_theta) * (2 * np.pi / n_phi)
    out = []
    for t in np.atleast_1d(theta_i):
        wi = np.broadcast_to(cartesian_from_spherical(1.0, t, 0.0), wo.shape)
        v = np.nan_to_num(np.asarray(f(wi, wo), float))
        out.append((v * w[:, None]).sum(axis=0))
    return np.array(out)


def reciprocity_residual(samples: Samples, tol: float = 0.02):
    """Relative differences of Helmholtz pairs among the samples.

    Pairs are samples whose (light, camera) equals another's (camera, light)
    within ``tol`` (6-D Euclidean distance of the canonical unit vectors).

    Returns
    -------
    residual : ndarray, shape (p, 3)
        ``|f_a - f_b| / mean(f_a, f_b)`` per pair and channel (NaN if invalid).
    pairs : ndarray of int, shape (p, 2)
    """
    a = np.hstack(canonical(samples.wi, samples.wo))
    b = np.hstack(canonical(samples.wo, samples.wi))
    tree = cKDTree(a)
    d, j = tree.query(b, k=1)
    i = np.arange(len(samples))
    keep = (d <= tol) & (i < j)
    pairs = np.stack([i[keep], j[keep]], -1)
    fa, fb = samples.values[pairs[:, 0]], samples.values[pairs[:, 1]]
    ok = samples.valid[pairs[:, 0]] & samples.valid[pairs[:, 1]]
    with np.errstate(divide="ignore", invalid="ignore"):
        res = np.abs(fa - fb) / (0.5 * (fa + fb))
    return np.where(ok, res, np.nan), pairs


def coverage(samples: Samples) -> dict:
    """Cells holding a measurement: overall fraction and a (90, 90) map over (theta_h, theta_d)."""
    flat, _ = cell_directions()
    th, _, td, pd = half_diff_from_in_out(samples.wi, samples.wo)
    i, j, k = index_from_angles(th, td, pd)
    cells = np.unique(np.ravel_multi_index((i, j, k), MERL_SHAPE))
    above = np.isin(cells, flat)
    hit = np.zeros(MERL_SHAPE, bool)
    hit.ravel()[cells[above]] = True
    total = np.zeros(int(np.prod(MERL_SHAPE)), bool)
    total[flat] = True
    total = total.reshape(MERL_SHAPE)
    with np.errstate(invalid="ignore", divide="ignore"):
        frac_map = hit.sum(axis=2) / total.sum(axis=2)
    return {
        "cells": int(above.sum()),
        "cells_above_horizon": len(flat),
        "fraction": float(above.sum() / len(flat)),
        "theta_h_theta_d": frac_map,
    }


def energy_check(cube, step_deg: float = 5.0) -> dict:
    """Directional albedo of a cube at incidences ``0, step, ... < 90`` deg: its maximum,
    and the incidences (deg) where it exceeds 1 (a fill that creates energy).
    """
    theta = np.radians(np.arange(0, 90, step_deg))
    albedo = directional_albedo(cube, theta)
    over = theta[(albedo > 1).any(axis=1)]
    return {
        "albedo_max": float(albedo.max()),
        "over_1_at_deg": [round(float(np.degrees(t)), 3) for t in over],
    }
