"""The PCA fill held to the measurements where they are dense.

The prior's reconstruction (``robogonio.brdf.pca.reconstruct``) is a few coefficients of
the training set's components: with thousands of samples it still cannot follow what the
training set does not span (the in-plane slice of a material outside it, say), and a dense
scan's nearest fill beats it. Here the prior constrains only what the samples do not: the
residual of each valid sample against the reconstruction, in the prior's mapping
(``ln(rho c + eps)``, ``c = cos theta_i cos theta_o``), is spread to the cells around it
with a Gaussian kernel of width ``length`` in the 6-D space of the nearest fill, and the
prior's pseudo-weight ``PRIOR_WEIGHT`` decides how far: next to a sample the fill takes
the sample, far from every sample the reconstruction stands.

``length`` defaults to the samples' own spacing (the median distance from a sample to its
nearest neighbour), clipped to ``LENGTH_RANGE``: a dense scan's samples join up, a sparse
plan's correct only their own neighbourhood.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

from robogonio.brdf.merl import MERL_SHAPE, lookup
from robogonio.brdf.nearest import _half_cells
from robogonio.brdf.pca import COS_MIN, EPS, reconstruct
from robogonio.brdf.samples import Samples, canonical

__all__ = ["LENGTH_RANGE", "NEIGHBOURS", "PRIOR_WEIGHT", "fill_pca", "sample_spacing"]

#: The kernel's width in the 6-D space of (light, view) unit vectors (0.13 is 7.5 deg).
LENGTH_RANGE = (0.03, 0.15)
#: Samples a cell's correction is drawn from.
NEIGHBOURS = 12
#: The reconstruction's weight against a sample's kernel weight (1 at the sample).
PRIOR_WEIGHT = 0.05


def _points(samples: Samples) -> np.ndarray:
    """The samples' canonical points in the nearest fill's 5-D space, both reciprocal
    configurations (first ``n``, then swapped).
    """
    wi, wo = canonical(samples.wi, samples.wo)
    si, so = canonical(samples.wo, samples.wi)
    return np.concatenate([np.hstack([wi, wo]), np.hstack([si, so])])[:, 1:]


def sample_spacing(samples: Samples) -> float:
    """Median distance from a sample to the nearest other sampled point (6-D, both
    reciprocal configurations, repeated points once: a dense grid measures some pairs in
    both configurations), the natural kernel width of a scan.
    """
    p = np.unique(np.round(_points(samples), 6), axis=0)
    if len(p) < 2:
        return float(LENGTH_RANGE[1])
    d, _ = cKDTree(p).query(p, k=2)
    return float(np.median(d[:, 1]))


def _cos(wi, wo):
    return np.clip(wi[:, 2] * wo[:, 2], COS_MIN, 1.0)


def fill_pca(prior, samples: Samples, k=None, eta=None, length: float | None = None):
    """The cube (90, 90, 180, 3), 1/sr: the prior's reconstruction, corrected toward the
    samples where they are near (module docstring). ``length``: the kernel's width (6-D);
    None: ``sample_spacing`` within ``LENGTH_RANGE``; 0: the reconstruction alone.
    """
    from robogonio.brdf.pca import ETA

    cube = reconstruct(prior, samples, k=k, eta=ETA if eta is None else eta)
    if length is None:
        length = float(np.clip(sample_spacing(samples), *LENGTH_RANGE))
    if not (np.isfinite(length) and length >= 0):
        raise ValueError(f"the correction's length must be a number >= 0, got {length}")
    if length == 0:
        return cube
    flat, partner, x5 = _half_cells()
    p = _points(samples)
    n = len(samples)
    c_s = _cos(samples.wi, samples.wo)
    # A cell and its partner at pi - phi_d are one configuration (mirrored and swapped); the
    # reconstruction need not give them one value, the nearest fill and this one do.
    out = cube.reshape(-1, 3).copy()
    out[flat] = out[partner] = 0.5 * (out[flat] + out[partner])
    at = lookup(out.reshape(cube.shape), samples.wi, samples.wo)  # at the samples
    c_cell = np.clip(x5[:, 1] * x5[:, 4], COS_MIN, 1.0)  # wi_z * wo_z of the cells
    for ch in range(3):
        ok = samples.valid[:, ch] & np.isfinite(samples.rgb[:, ch]) & np.isfinite(at[:, ch])
        if not ok.any():
            continue  # the reconstruction raised already for a channel without samples
        idx = np.flatnonzero(ok)
        rho = np.clip(samples.rgb[idx, ch], 0, None)
        r = np.log((rho * c_s[idx] + EPS) / (np.clip(at[idx, ch], 0, None) * c_s[idx] + EPS))
        tree = cKDTree(p[np.r_[idx, idx + n]])
        kk = min(NEIGHBOURS, 2 * len(idx))
        d, j = tree.query(x5, k=kk, distance_upper_bound=3 * length)
        d, j = d.reshape(len(x5), kk), j.reshape(len(x5), kk)
        w = np.where(np.isfinite(d), np.exp(-((d / length) ** 2)), 0.0)
        rr = np.where(np.isfinite(d), r[np.minimum(j, 2 * len(idx) - 1) % len(idx)], 0.0)
        corr = np.sum(w * rr, axis=1) / (np.sum(w, axis=1) + PRIOR_WEIGHT)
        base = np.clip(out[flat, ch], 0, None) * c_cell + EPS
        val = (base * np.exp(corr) - EPS) / c_cell
        out[flat, ch] = out[partner, ch] = np.clip(val, 0, None)
    return out.reshape(*MERL_SHAPE, 3)
