"""Unbiased fill of a MERL cube by nearest neighbour (paper sec. 6).

Every cell above the horizon takes, per channel, the value of the valid
measurement nearest to it in the 6-D Euclidean space of (light vector, camera
vector), both in the instrument's canonical configuration (``canonical``).

Reciprocity and bilateral symmetry: a measurement at ``(wi, wo)`` is also one
at ``(wo, wi)``, so each sample enters the search twice, as it was taken and
with light and camera swapped (the paper's two reciprocal configurations of
one image). A cell ``(theta_h, theta_d, phi_d)`` and its partner at
``pi - phi_d`` (index ``179 - k``) are the same configuration mirrored and
swapped, so they hold one value: the search is made for the cells with
``phi_d < pi / 2`` and its answer written to both.

Cells that hold a measurement take that measurement (of those inside the cell,
the one nearest its centre), so the fill reproduces the data at their own
cells. Cells below the horizon stay NaN.
"""

from __future__ import annotations

import functools

import numpy as np
from scipy.spatial import cKDTree

from robogonio.brdf.coords import half_diff_from_in_out
from robogonio.brdf.merl import MERL_SHAPE, index_from_angles
from robogonio.brdf.samples import Samples, canonical

__all__ = ["cell_directions", "fill_nearest", "half_cells", "tabulate"]

#: The half of the phi_d bins searched; the other half are their mirror images.
_HALF = MERL_SHAPE[2] // 2


def _canonical_at(i, j, k):
    """Canonical ``(wi, wo)`` (..., 6) of the centres of bins ``(i, j, k)`` with
    ``phi_h = 0``, in closed form, and whether the centre is above the horizon (...).
    """
    n_h, n_d, n_p = MERL_SHAPE
    th = ((np.asarray(i, np.float64) + 0.5) / n_h) ** 2 * (np.pi / 2)
    td = (np.asarray(j, np.float64) + 0.5) / n_d * (np.pi / 2)
    pd = (np.asarray(k, np.float64) + 0.5) / n_p * np.pi
    sth, cth, std, ctd = np.sin(th), np.cos(th), np.sin(td), np.cos(td)
    dx, dy = std * np.cos(pd), std * np.sin(pd)
    # wi = R_y(theta_h) d; wo = 2 (wi . h) h - wi with h = (sin th, 0, cos th), wi . h = cos td.
    wix, wiz = cth * dx + sth * ctd, cth * ctd - sth * dx
    wiy = np.broadcast_to(dy, np.broadcast_shapes(wix.shape, dy.shape))
    wox, woy, woz = 2 * ctd * sth - wix, -wiy, 2 * ctd * cth - wiz
    # Rotate about z to put wi at azimuth 90 deg, mirror wo onto x >= 0 (``canonical``).
    rho = np.hypot(wix, wiy)
    safe = np.where(rho > 0, rho, 1.0)
    wo_cx = np.where(rho > 0, np.abs(wix * woy - wiy * wox) / safe, np.abs(woy))
    wo_cy = np.where(rho > 0, (wix * wox + wiy * woy) / safe, wox)
    x6 = np.stack([np.zeros_like(rho), rho, wiz, wo_cx, wo_cy, woz], -1)
    return x6, (wiz > 0) & (woz > 0)


def _grid(n_phi_d: int):
    """Bin indices (90, 90, n_phi_d) of the first ``n_phi_d`` phi_d bins, broadcastable."""
    n_h, n_d, _ = MERL_SHAPE
    return np.arange(n_h)[:, None, None], np.arange(n_d)[None, :, None], np.arange(n_phi_d)


@functools.lru_cache(maxsize=1)
def cell_directions():
    """Bin-centre direction pairs of the cube, with ``phi_h = 0``.

    Returns
    -------
    flat : ndarray of int, shape (m,)
        Flat indices of the cells above the horizon.
    x6 : ndarray, shape (m, 6), float32
        Canonical ``(wi, wo)`` of those cells.
    """
    x6, above = _canonical_at(*_grid(MERL_SHAPE[2]))
    flat = np.flatnonzero(above)
    x6 = x6.reshape(-1, 6)[flat].astype(np.float32)
    for a in (flat, x6):
        a.setflags(write=False)
    return flat, x6


@functools.lru_cache(maxsize=1)
def half_cells():
    """The searched cells (``phi_d`` bins below 90): flat index, partner's flat index, and
    the five varying canonical coordinates (``wi_x = 0``).
    """
    x6, above = _canonical_at(*_grid(_HALF))
    i, j, k = np.nonzero(above)
    flat = np.ravel_multi_index((i, j, k), MERL_SHAPE)
    partner = np.ravel_multi_index((i, j, MERL_SHAPE[2] - 1 - k), MERL_SHAPE)
    x5 = np.ascontiguousarray(x6[i, j, k, 1:])
    return flat, partner, x5


def _own_cells(wi, wo, s5):
    """For the samples' own cells (and their partners): the cells, and per cell the sample
    nearest its centre (ties to the lower sample index), from the canonical points ``s5``
    of the samples (first ``n``) and their swapped pairs (next ``n``).
    """
    n = len(wi)
    th, _, td, pd = half_diff_from_in_out(wi, wo)
    i, j, k = index_from_angles(th, td, pd)
    k = np.minimum(k, MERL_SHAPE[2] - 1 - k)  # the searched half holds the cell's centre
    x6, above = _canonical_at(i, j, k)
    c5 = x6[:, 1:]
    d = np.minimum(np.sum((s5[:n] - c5) ** 2, 1), np.sum((s5[n:] - c5) ** 2, 1))
    d[~above] = np.inf  # a cell whose centre is below the horizon stays empty
    cell = np.ravel_multi_index((i, j, k), MERL_SHAPE)
    order = np.lexsort((np.arange(n), d, cell))  # by cell, then distance, then index
    first = np.ones(n, bool)
    first[1:] = cell[order][1:] != cell[order][:-1]
    win = order[first & np.isfinite(d[order])]
    partner = np.ravel_multi_index((i[win], j[win], MERL_SHAPE[2] - 1 - k[win]), MERL_SHAPE)
    return np.concatenate([cell[win], partner]), np.concatenate([win, win])


def fill_nearest(samples: Samples, workers: int = -1) -> np.ndarray:
    """The cube (90, 90, 180, c), 1/sr, filled from the nearest valid sample per channel
    (``c``: the samples' channels, R, G, B by default).

    Raises
    ------
    ValueError
        If a channel has no valid sample.
    """
    flat, partner, x5 = half_cells()
    wi_c, wo_c = canonical(samples.wi, samples.wo)
    sw_i, sw_o = canonical(samples.wo, samples.wi)  # the reciprocal configuration
    n = len(samples)
    # Canonical light vectors have x = 0: the distance lives in the other five coordinates.
    s5 = np.concatenate([np.hstack([wi_c, wo_c]), np.hstack([sw_i, sw_o])])[:, 1:]
    k = len(samples.channels)
    cube = np.full((int(np.prod(MERL_SHAPE)), k), np.nan)
    ok_all = samples.valid & np.isfinite(samples.values)
    done = {}
    for c in range(k):
        ok = ok_all[:, c]
        if not ok.any():
            raise ValueError(
                f"channel {samples.channels.label(c)} has no valid sample to fill from"
            )
        key = ok.tobytes()
        if key not in done:  # channels with the same valid samples share one answer
            idx = np.flatnonzero(ok)
            tree = cKDTree(s5[np.r_[idx, idx + n]])
            nn = tree.query(x5, workers=workers)[1] % len(idx)
            own, win = _own_cells(samples.wi[idx], samples.wo[idx], s5[np.r_[idx, idx + n]])
            done[key] = idx[nn], own, idx[win]
        nn, own, win = done[key]
        cube[flat, c] = samples.values[nn, c]
        cube[partner, c] = cube[flat, c]
        cube[own, c] = samples.values[win, c]
    return cube.reshape(*MERL_SHAPE, k)


def tabulate(brdf, chunk: int = 200_000) -> np.ndarray:
    """A BRDF callable (``f(wi, wo) -> (n, C)``) at the MERL cells' centres: a cube (90, 90,
    180, C), NaN below the horizon.
    """
    flat, x6 = cell_directions()
    x6 = np.asarray(x6, float)
    first = np.asarray(brdf(x6[:1, :3], x6[:1, 3:]), float)
    cube = np.full((int(np.prod(MERL_SHAPE)), first.shape[-1]), np.nan)
    for a in range(0, len(flat), chunk):
        sl = slice(a, a + chunk)
        cube[flat[sl]] = np.asarray(brdf(x6[sl, :3], x6[sl, 3:]), float)
    return cube.reshape(*MERL_SHAPE, -1)
