"""The PCA fill held to the measurements where they are dense.

The prior's reconstruction (``robogonio.brdf.pca.reconstruct``) is a few coefficients of
the training set's components: with thousands of samples it still cannot follow what the
training set does not span (the in-plane slice of a material outside it, say), and it
carries the training set's fine structure (the specular peaks of its glossy materials near
``theta_h = 0``) into cells no sample sees. Here the prior constrains only what the samples
do not. Each cell has two estimates from the samples around it, both kernel averages
(a Gaussian of width ``length`` in the 6-D space of the nearest fill, over the
``NEIGHBOURS`` nearest sampled points within ``3 length``):

- **held**: the reconstruction, corrected by the residuals of the samples against it (in
  the prior's mapping ``ln(rho c + eps)``, ``c = cos theta_i cos theta_o``); the prior's
  pseudo-weight ``PRIOR_WEIGHT`` decides how far: next to a sample the correction is the
  sample's, far from every sample the reconstruction stands;
- **local**: the samples' own values (``ln(rho + eps / c)``), which keep no trace of the
  prior: smooth where the material is, but blurred where it changes within the kernel
  (a highlight).

Each estimate's error is measured where it matters, at the samples: each sample predicted
from its neighbours without it (leave one out), the squared errors averaged over the
cell's neighbours with the same kernel. The cell takes the two estimates' weighted mean in
the log, the least-variance weights of two estimates whose errors correlate (both stand on
the same neighbours; ``WEIGHTS``; ``ERROR_FLOOR`` keeps them finite), and fades to the held
estimate where the samples are sparse (with the same ``PRIOR_WEIGHT``). A diffuse material
is thus filled from its own samples, a glossy one's highlight from the prior held to them.

``length`` defaults to the samples' own spacing (the median distance from a sample to its
nearest neighbour), clipped to ``LENGTH_RANGE``: a dense scan's samples join up, a sparse
plan's correct only their own neighbourhood.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

from robogonio.brdf.merl import MERL_SHAPE, lookup
from robogonio.brdf.nearest import half_cells
from robogonio.brdf.pca import COS_MIN, EPS, reconstruct
from robogonio.brdf.samples import Samples, canonical

__all__ = [
    "ERROR_FLOOR",
    "LENGTH_RANGE",
    "NEIGHBOURS",
    "PRIOR_WEIGHT",
    "SAME_POINT",
    "WEIGHTS",
    "fill_pca",
    "reciprocal_points",
    "sample_spacing",
]

#: The kernel's width in the 6-D space of (light, view) unit vectors (0.13 is 7.5 deg).
LENGTH_RANGE = (0.03, 0.15)
#: Sampled points closer than this (6-D; about 1.1 deg) are one point to ``sample_spacing``.
SAME_POINT = 0.02
#: Sampled points a cell's estimates are drawn from.
NEIGHBOURS = 12
#: The reconstruction's weight against a sample's kernel weight (1 at the sample).
PRIOR_WEIGHT = 0.05
#: The leave-one-out error (log) of a sample without neighbours: the local estimate
#: has nothing to stand on there.
NO_ESTIMATE = 10.0
#: Added to both estimates' local error variances (log, squared): a 1 % error.
ERROR_FLOOR = 1e-4


def reciprocal_points(samples: Samples) -> np.ndarray:
    """The samples' canonical points in the nearest fill's 5-D space, both reciprocal
    configurations (first ``n``, then swapped).
    """
    wi, wo = canonical(samples.wi, samples.wo)
    si, so = canonical(samples.wo, samples.wi)
    return np.concatenate([np.hstack([wi, wo]), np.hstack([si, so])])[:, 1:]


def sample_spacing(samples: Samples) -> float:
    """Median distance from a sample to the nearest other sampled point farther than
    ``SAME_POINT`` (6-D, both reciprocal configurations), the natural kernel width of a
    scan. A dense grid measures some pairs in both configurations; through a calibrated
    geometry the two lie a few tenths of a degree apart, and are one point here.
    """
    p = reciprocal_points(samples)
    if len(p) < 2:
        return float(LENGTH_RANGE[1])
    d, _ = cKDTree(p).query(p, k=min(len(p), 16))
    d = np.where(d > SAME_POINT, d, np.inf).min(axis=1)
    d = d[np.isfinite(d)]
    return float(np.median(d)) if len(d) else float(LENGTH_RANGE[1])


def _cos(wi, wo):
    return np.clip(wi[:, 2] * wo[:, 2], COS_MIN, 1.0)


def _kernel(tree, x, m: int, length: float, k: int, own=None):
    """The kernel weights (len(x), k) of the sampled points near ``x`` and their samples'
    indices (a point ``j`` of the tree is sample ``j % m``); ``own``: the sample each row
    is, left out with its reciprocal point.
    """
    k = min(k + (2 if own is not None else 0), 2 * m)
    d, j = tree.query(x, k=k, distance_upper_bound=3 * length)
    d, j = d.reshape(len(x), k), j.reshape(len(x), k)
    near = np.isfinite(d)
    if own is not None:
        near &= j % m != own[:, None]
    w = np.where(near, np.exp(-((np.where(near, d, 0.0) / length) ** 2)), 0.0)
    return w, np.where(near, j % m, 0)


def _mean(w, v):
    """Kernel means of ``v`` (per row of ``w``; 0 where a row has no weight)."""
    s = w.sum(axis=1)
    return np.sum(w * v, axis=1) / np.where(s > 0, s, 1.0)


#: How a cell weighs its two estimates: ``"covariance"``, per cell, the least-variance
#: weights of two correlated errors from the neighbours' leave-one-out errors (the default);
#: ``"loo"``, one share per channel, the one whose blend predicts the samples best left out
#: in turn; ``"inverse-variance"``, per cell as if the errors were independent (they
#: correlate at 0.6 to 0.9); and the ablations ``"even"`` (half each), ``"held"`` and
#: ``"local"`` (one alone). On dense 7.5 deg scans (full prior, red log-RMSE of the cube)
#: ``covariance`` gives paper_blue 0.321, satin_gold 0.239, red-plastic 0.051; ``loo`` 0.300 /
#: 0.240 / 0.048; inverse variance 0.314 / 0.241 / 0.054; half each 0.276 / 0.274 / 0.079. One
#: share per channel cannot follow a material that is smooth in places: on a 15 deg scan of
#: paper_white with a small prior its in-plane slice is off by 10.7 % where per cell it is not.
WEIGHTS = ("covariance", "loo", "inverse-variance", "even", "held", "local")


def _share(weights: str, w, e_held, e_local) -> np.ndarray:
    """The local estimate's share per cell from the kernel-weighted leave-one-out errors of
    both estimates at the neighbouring samples. Their errors correlate (both stand on the
    same neighbours): the least-variance mean of two estimates whose errors have variances
    ``V_h``, ``V_l`` and covariance ``C`` gives the local one ``(V_h - C) / (V_h + V_l - 2C)``.
    """
    n = len(w)
    if weights == "held":
        return np.zeros(n)
    if weights == "local":
        return np.ones(n)
    if weights == "even":
        return np.full(n, 0.5)
    if weights == "loo":  # one share for the channel: the least leave-one-out error
        d = (e_held - e_local)[w > 0]
        den = float(np.sum(d * d))
        share = float(np.sum(e_held[w > 0] * d)) / den if den > 0 else 0.5
        return np.full(n, np.clip(share, 0.0, 1.0))
    v_h = _mean(w, e_held**2) + ERROR_FLOOR
    v_l = _mean(w, e_local**2) + ERROR_FLOOR
    if weights == "inverse-variance":
        return v_h / (v_h + v_l)
    c = _mean(w, e_held * e_local)
    den = v_h + v_l - 2 * c
    return np.clip((v_h - c) / np.where(den > 0, den, 1.0), 0.0, 1.0)


def fill_pca(prior, samples: Samples, k=None, eta=None, length=None, weights="covariance"):
    """The cube (90, 90, 180, 3), 1/sr: the prior's reconstruction, held to the samples
    where they are near and replaced by them where they predict each other better (module
    docstring). ``length``: the kernel's width (6-D); None: ``sample_spacing`` within
    ``LENGTH_RANGE``; 0: the reconstruction alone. ``weights``: how the two estimates are
    weighed (``WEIGHTS``).
    """
    from robogonio.brdf.pca import ETA

    if weights not in WEIGHTS:
        raise ValueError(f"weights must be one of {WEIGHTS}, got {weights!r}")

    cube = reconstruct(prior, samples, k=k, eta=ETA if eta is None else eta)
    if length is None:
        length = float(np.clip(sample_spacing(samples), *LENGTH_RANGE))
    if not (np.isfinite(length) and length >= 0):
        raise ValueError(f"the correction's length must be a number >= 0, got {length}")
    if length == 0:
        return cube
    flat, partner, x5 = half_cells()
    p = reciprocal_points(samples)
    n = len(samples)
    c_s = _cos(samples.wi, samples.wo)
    # A cell and its partner at pi - phi_d are one configuration (mirrored and swapped); the
    # reconstruction need not give them one value, the nearest fill and this one do.
    out = cube.reshape(-1, 3).copy()
    out[flat] = out[partner] = 0.5 * (out[flat] + out[partner])
    at = lookup(out.reshape(cube.shape), samples.wi, samples.wo)  # at the samples
    c_cell = np.clip(x5[:, 1] * x5[:, 4], COS_MIN, 1.0)  # wi_z * wo_z of the cells
    kernels = {}  # the channels' kernels, by their valid samples (mostly one set for all)
    for ch in range(3):
        ok = samples.valid[:, ch] & np.isfinite(samples.values[:, ch]) & np.isfinite(at[:, ch])
        if not ok.any():
            continue  # the reconstruction raised already for a channel without samples
        idx = np.flatnonzero(ok)
        m = len(idx)
        rho = np.clip(samples.values[idx, ch], 0, None)
        r = np.log((rho * c_s[idx] + EPS) / (np.clip(at[idx, ch], 0, None) * c_s[idx] + EPS))
        q = np.log(rho + EPS / c_s[idx])  # the local estimate's values
        key = idx.tobytes()
        if key not in kernels:
            pts = p[np.r_[idx, idx + n]]
            tree = cKDTree(pts)
            kernels = {key: (_kernel(tree, pts[:m], m, length, NEIGHBOURS, own=np.arange(m)),
                             _kernel(tree, x5, m, length, NEIGHBOURS))}  # fmt: skip
        (w, j), cells = kernels[key]
        # Leave one out: each sample predicted by both estimates from its neighbours.
        sw = w.sum(axis=1)
        err_held = r - np.sum(w * r[j], axis=1) / (sw + PRIOR_WEIGHT)
        err_local = np.where(sw > 0, q - _mean(w, q[j]), NO_ESTIMATE)
        # The cells.
        w, j = cells
        sw = w.sum(axis=1)
        corr = np.sum(w * r[j], axis=1) / (sw + PRIOR_WEIGHT)
        held = (np.clip(out[flat, ch], 0, None) * c_cell + EPS) * np.exp(corr) - EPS
        held = np.log(np.clip(held / c_cell, 0, None) + EPS / c_cell)
        beta = _share(weights, w, err_held[j], err_local[j]) * sw / (sw + PRIOR_WEIGHT)
        val = np.exp((1 - beta) * held + beta * _mean(w, q[j])) - EPS / c_cell
        out[flat, ch] = out[partner, ch] = np.clip(val, 0, None)
    return out.reshape(*MERL_SHAPE, 3)
