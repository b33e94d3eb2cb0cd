"""Biased fill of a MERL cube with a PCA prior (Nielsen, Jensen, Ramamoorthi 2015).

Mapping of a BRDF value ``rho`` in a cell with ``c = clip(cos theta_i cos
theta_o, 0.01, 1)`` at the cell's centre:

    rho_hat = ln((rho c + eps) / (m + eps)),   eps = 0.001,

with ``m`` the per-cell median of ``rho c`` over the training set. The prior
is a PCA of the mapped training BRDFs (each channel of each material one
column, the per-cell mean removed) over the cells above the horizon; its
basis is the principal components scaled by their singular values.

Reconstruction from samples: ridge-regularised least squares for the
coefficients of the first ``k`` components (``k`` at most the number of
samples, ``eta = 40``), solved through the SVD of the sampled rows, then back
through the inverse mapping; per channel.

``select_directions`` is Nielsen's greedy choice of the ``n`` cells whose
rows of the basis have the smallest condition number: the best ``n``
directions to measure when the prior does the rest.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from robogonio.brdf.coords import half_diff_from_in_out
from robogonio.brdf.merl import MERL_SHAPE, angles_from_index, index_from_angles
from robogonio.brdf.nearest import cell_directions

__all__ = [
    "BLOCK_CELLS",
    "EPS",
    "ETA",
    "MemorySink",
    "Prior",
    "build_prior",
    "cell_cos",
    "fits_source",
    "prior_rows",
    "reconstruct",
    "select_directions",
    "select_directions_table",
    "training_from_fits",
]

EPS = 0.001
ETA = 40.0
COS_MIN = 0.01


@dataclass(frozen=True)
class Prior:
    """A PCA prior over the cells above the horizon.

    Attributes
    ----------
    flat : ndarray of int, shape (m,)
        Flat cube indices of the cells the prior covers.
    cos : ndarray, shape (m,)
        ``clip(cos theta_i cos theta_o, 0.01, 1)`` at the cell centres.
    median, mean : ndarray, shape (m,)
        Median of ``rho c`` and mean of the mapped values per cell.
    pcs : ndarray, shape (k, m), float32
        Principal components scaled by their singular values, one per row (so
        that the first ``n`` components are one contiguous block).
    singular : ndarray, shape (k,)
    names : tuple of str
        Training materials.
    """

    flat: np.ndarray = field(repr=False)
    cos: np.ndarray = field(repr=False)
    median: np.ndarray = field(repr=False)
    mean: np.ndarray = field(repr=False)
    pcs: np.ndarray = field(repr=False)
    singular: np.ndarray = field(repr=False)
    names: tuple = ()

    @property
    def k(self) -> int:
        """The number of components."""
        return self.pcs.shape[0]


def _cell_angles(flat):
    """Bin-centre Rusinkiewicz angles ``(theta_h, theta_d, phi_d)`` of flat cube indices."""
    return angles_from_index(*np.unravel_index(flat, MERL_SHAPE))


def cell_cos(flat) -> np.ndarray:
    """``cos theta_i cos theta_o`` (clipped at 0.01) at the centres of the MERL cells
    ``flat`` (flat indices): the weight of the prior's log mapping.
    """
    from robogonio.brdf.coords import in_out_from_half_diff

    th, td, pd = _cell_angles(flat)
    wi, wo = in_out_from_half_diff(th, 0.0, td, pd)
    return np.clip(wi[:, 2] * wo[:, 2], COS_MIN, 1.0)


#: Cells per block of the streamed build: one block of a 300-column training set is 75 MB.
BLOCK_CELLS = 65536


def training_from_fits(fits, progress=None) -> np.ndarray:
    """Training matrix (m, 3 n) float32 of neural fits at the bin centres above the horizon
    (``cell_directions()`` order). Memory: the whole matrix; the streamed build evaluates
    the fits block by block instead (``fits_source``).
    """
    flat, _ = cell_directions()
    source = fits_source(fits)
    X = np.empty((len(flat), 3 * len(fits)), dtype=np.float32)
    for a in range(0, len(flat), BLOCK_CELLS):
        X[a : a + BLOCK_CELLS] = source(flat[a : a + BLOCK_CELLS])
        if progress:
            progress(min(len(flat), a + BLOCK_CELLS), len(flat))
    return X


#: Neural fits evaluated at once while a prior's training values are built.
FIT_THREADS = max(1, min(4, os.cpu_count() or 1))


def fits_source(fits):
    """Training values (cells, 3 n) float32 of neural fits at given flat cells: the
    network's input depends on the cell only, so it is built once per block for all fits.
    """
    from robogonio.brdf.models import NeuralBRDF

    for f in fits:
        if not isinstance(f, NeuralBRDF):
            raise ValueError(
                f"{getattr(f, 'name', f)!r} is not a neural fit; a prior trains on neural fits "
                "or MERL files"
            )

    def one(f, a, b):
        return 0.5 * (f.network(a) + f.network(b))  # NeuralBRDF.at_angles

    def values(flat):
        from concurrent.futures import ThreadPoolExecutor

        from threadpoolctl import threadpool_limits

        a, b = NeuralBRDF.reciprocal_features(*_cell_angles(flat))
        # The fits on the cores at once, each on one BLAS thread: their networks' many
        # elementwise steps release the interpreter's lock, which BLAS threads alone leave
        # on one core. The same values as one after the other.
        with threadpool_limits(limits=1, user_api="blas"), ThreadPoolExecutor(FIT_THREADS) as ex:
            out = list(ex.map(lambda f: one(f, a, b), fits))
        return np.concatenate(out, axis=1).astype(np.float32)

    return values


def build_prior(X, names=(), k_max: int | None = None, progress=None, sink=None) -> Prior:
    """PCA prior from a training matrix ``X`` (m, columns) of BRDF values at the covered cells
    (``cell_directions()`` order), each column one channel of one material; ``X`` is not
    changed.

    ``X`` may also be a callable giving the rows of given flat cells (the streamed build:
    memory stays at a few blocks of cells whatever the size of the training set, the
    mapped blocks kept in a scratch file). ``sink`` receives the components block by block
    (``robogonio.io.prior`` writes them to a prior folder); by default they are kept in
    memory.
    """
    import tempfile

    flat, _ = cell_directions()
    if callable(X):
        source = X
    else:
        X = np.asarray(X)
        if X.ndim != 2 or X.shape[0] != len(flat):
            raise ValueError(
                f"training matrix has {X.shape[0] if X.ndim else 0} rows, the cube has "
                f"{len(flat)} cells above the horizon"
            )

        def source(cells, X=X):
            a = int(np.searchsorted(flat, cells[0]))
            return X[a : a + len(cells)]

    sink = sink if sink is not None else MemorySink()
    with tempfile.TemporaryDirectory(prefix=".prior-scratch-", dir=sink.scratch_parent) as tmp:
        try:
            return _build(source, flat, tuple(names), k_max, progress, Path(tmp), sink)
        except BaseException:
            sink.abort()
            raise


class MemorySink:
    """Where the build puts the components: here, an array in memory."""

    scratch_parent = None  # the system's temporary folder

    def start(self, k: int, m: int) -> None:
        """Make room for ``k`` components over ``m`` cells."""
        self.pcs = np.empty((k, m), np.float32)

    def write(self, a: int, b: int, proj: np.ndarray) -> None:
        """Store the components (k, b - a) of cells ``a`` to ``b``."""
        self.pcs[:, a:b] = proj

    def finish(self, names, **parts) -> Prior:
        """The finished prior, from the components and the other fields ``parts``."""
        return Prior(pcs=self.pcs, names=names, **parts)

    def abort(self) -> None:
        """Drop what a failed build wrote."""
        self.pcs = None


def _gram(source, flat, cos, progress, mapped: Path):
    """The first pass: map every block, keep it on scratch disk, sum the Gram matrix of the
    mapped columns. Returns the per-cell median and mean, the Gram matrix and the columns.
    """
    m = len(flat)
    median = np.empty(m, np.float32)
    mean = np.empty(m, np.float32)
    G, ncols = None, None
    with open(mapped, "wb") as f:
        for a in range(0, m, BLOCK_CELLS):
            b = min(m, a + BLOCK_CELLS)
            blk = np.array(source(flat[a:b]), dtype=np.float32)  # a copy, mapped in place
            if ncols is None:
                ncols = blk.shape[1]
                if ncols < 2:
                    raise ValueError("a prior needs at least two training columns")
                G = np.zeros((ncols, ncols))
            if not np.all(np.isfinite(blk)):
                raise ValueError("training matrix holds non-finite values")
            blk *= cos[a:b, None]  # rho c
            median[a:b] = np.median(blk, axis=1)
            np.log((blk + EPS) / (median[a:b, None] + EPS), out=blk)
            mean[a:b] = blk.mean(axis=1)
            blk -= mean[a:b, None]
            G += blk.T.astype(np.float64) @ blk.astype(np.float64)
            f.write(blk.tobytes())
            if progress:
                progress(b, 2 * m)
    return median, mean, G, ncols


def _build(source, flat, names, k_max, progress, tmp: Path, sink) -> Prior:
    """The two passes: the Gram matrix of the mapped blocks (``_gram``), then the blocks
    projected on the principal axes, into ``sink``.
    """
    m = len(flat)
    cos = cell_cos(flat).astype(np.float32)
    mapped = tmp / "mapped.f32"
    median, mean, G, ncols = _gram(source, flat, cos, progress, mapped)
    w, V = np.linalg.eigh(G)
    order = np.argsort(w)[::-1]
    w, V = np.clip(w[order], 0, None), V[:, order]
    k = ncols if k_max is None else min(int(k_max), ncols)
    keep = w[:k] > w[0] * 1e-12
    if not keep.any():
        raise ValueError(
            f"the {ncols // 3} training BRDFs do not vary: no component to build a prior of "
            "(are the MERL files empty, all zero or all the same?)"
        )
    V = V[:, :k][:, keep].astype(np.float32)
    singular = np.sqrt(w[:k][keep])
    # Principal axes times singular values, one component per row, block by block.
    sink.start(V.shape[1], m)
    for a in range(0, m, BLOCK_CELLS):
        b = min(m, a + BLOCK_CELLS)
        blk = np.fromfile(mapped, np.float32, (b - a) * ncols, offset=a * ncols * 4)
        sink.write(a, b, (blk.reshape(b - a, ncols) @ V).T)
        if progress:
            progress(m + b, 2 * m)
    parts = dict(flat=flat.copy(), cos=cos, median=median, mean=mean, singular=singular)
    return sink.finish(names, **parts)


def prior_rows(prior: Prior, wi, wo):
    """Row of the prior (or -1) of each direction pair's cell."""
    th, _, td, pd = half_diff_from_in_out(wi, wo)
    cell = np.ravel_multi_index(index_from_angles(th, td, pd), MERL_SHAPE)
    pos = np.full(int(np.prod(MERL_SHAPE)), -1)
    pos[prior.flat] = np.arange(len(prior.flat))
    return pos[cell]


def _ridge(A, B, eta):
    """``x = argmin |A x - b|^2 + eta |x|^2`` for each column of B (the SVD form
    ``V diag(s / (s^2 + eta)) U^T b``, solved through the normal equations).
    """
    G = A.T @ A
    G[np.diag_indices_from(G)] += eta
    return np.linalg.solve(G, A.T @ B)


def reconstruct(prior: Prior, samples, k: int | None = None, eta: float = ETA) -> np.ndarray:
    """The cube (90, 90, 180, 3), 1/sr, from samples and the prior (NaN below the horizon).

    Per channel, the valid samples in covered cells give ``b = rho_hat - mean``;
    the coefficients of the first ``min(k, n_samples)`` components solve the
    ridge problem; the cube is ``mean + pcs @ x`` mapped back.
    """
    if not (np.isfinite(eta) and eta > 0):
        raise ValueError(f"eta must be a positive finite number, got {eta}")
    if k is not None and int(k) < 1:
        raise ValueError(f"k (components used) must be at least 1, got {k}")
    rows = prior_rows(prior, samples.wi, samples.wo)
    coefs = np.zeros((prior.k, 3))
    groups = {}
    for c in range(3):
        ok = samples.valid[:, c] & np.isfinite(samples.values[:, c]) & (rows >= 0)
        if not ok.any():
            raise ValueError(f"channel {'RGB'[c]} has no valid sample in the prior's cells")
        groups.setdefault(ok.tobytes(), (ok, []))[1].append(c)
    for ok, chans in groups.values():
        r = rows[ok]
        rho_c = np.clip(samples.values[np.ix_(ok, chans)], 0, None) * prior.cos[r, None]
        b = np.log((rho_c + EPS) / (prior.median[r, None] + EPS)) - prior.mean[r, None]
        n = min(prior.k if k is None else int(k), int(ok.sum()), prior.k)
        coefs[:n, chans] = _ridge(np.asarray(prior.pcs[:n, r], float).T, b, eta)
    used = int(np.max(np.flatnonzero(np.any(coefs != 0, axis=1)), initial=-1)) + 1
    y = coefs[:used].T.astype(np.float32) @ prior.pcs[:used]  # (3, m); a prefix, no copy
    y += prior.mean
    np.exp(y, out=y)
    y *= prior.median + EPS
    y -= EPS
    y /= prior.cos
    np.clip(y, 0, None, out=y)
    cube = np.full((3, int(np.prod(MERL_SHAPE))), np.nan)
    cube[:, prior.flat] = y
    return np.moveaxis(cube.reshape(3, *MERL_SHAPE), 0, -1)


def select_directions(prior: Prior, n: int, candidates: int = 3000, seed: int = 0):
    """Nielsen's greedy sampling: ``n`` cells whose basis rows are best conditioned.

    At step ``t`` the cell (of a random candidate set) that minimises the
    condition number of the ``t x t`` matrix of the selected rows and the first
    ``t`` components joins the selection.

    Returns
    -------
    wi, wo : ndarray, shape (n, 3)
        Canonical directions of the selected cells (light at azimuth 90 deg).
    cond : ndarray, shape (n,)
        Condition number after each step.
    """
    from robogonio.brdf.coords import in_out_from_half_diff
    from robogonio.brdf.samples import canonical

    if not 1 <= n <= prior.k:
        raise ValueError(f"n must be in [1, {prior.k}] (the prior's components), got {n}")
    rng = np.random.default_rng(seed)
    cand = rng.choice(len(prior.flat), size=min(candidates, len(prior.flat)), replace=False)
    P = np.asarray(prior.pcs[:, cand], float).T
    chosen, conds = [], []
    for t in range(1, n + 1):
        stack = np.concatenate(
            [np.broadcast_to(P[chosen, :t], (len(cand), t - 1, t)), P[:, None, :t]], axis=1
        )
        sv = np.linalg.svd(stack, compute_uv=False)
        with np.errstate(divide="ignore"):
            cond = sv[:, 0] / sv[:, -1]
        cond[chosen] = np.inf
        best = int(np.argmin(cond))
        chosen.append(best)
        conds.append(float(cond[best]))
    flat = prior.flat[cand[chosen]]
    i, j, k = np.unravel_index(flat, MERL_SHAPE)
    th, td, pd = angles_from_index(i, j, k)
    wi, wo = in_out_from_half_diff(th, 0.0, td, pd)
    wi, wo = canonical(wi, wo)
    return wi, wo, np.array(conds)


def select_directions_table(prior: Prior, n: int):
    """``select_directions`` as rows of spherical angles in degrees (``theta_i_deg``,
    ``phi_i_deg``, ``theta_o_deg``, ``phi_o_deg``) and the condition numbers.
    """
    from robogonio.frames import spherical_from_cartesian

    wi, wo, cond = select_directions(prior, n)
    _, ti, pi_ = spherical_from_cartesian(wi)
    _, to, po = spherical_from_cartesian(wo)
    keys = ("theta_i_deg", "phi_i_deg", "theta_o_deg", "phi_o_deg")
    rows = [
        {k: round(float(np.degrees(v)), 3) for k, v in zip(keys, r, strict=True)}
        for r in zip(ti, pi_, to, po, strict=True)
    ]
    return rows, cond
