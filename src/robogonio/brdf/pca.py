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

import hashlib
import json
import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from robogonio.brdf.coords import half_diff_from_in_out
from robogonio.brdf.merl import MERL_SHAPE, angles_from_index, index_from_angles
from robogonio.brdf.nearest import cell_directions

__all__ = [
    "EPS",
    "ETA",
    "Prior",
    "build_prior",
    "load_or_build_prior",
    "reconstruct",
    "select_directions",
    "training_from_nbrdf",
]

EPS = 0.001
ETA = 40.0
COS_MIN = 0.01
PRIOR_VERSION = 3  # 3: training values at each cell's own angles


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
        return self.pcs.shape[0]

    def save(self, path) -> Path:
        path = Path(path)
        path.mkdir(parents=True, exist_ok=True)
        for name in ("flat", "cos", "median", "mean", "pcs", "singular"):
            tmp = path / f"{name}.tmp.npy"
            np.save(tmp, getattr(self, name))
            os.replace(tmp, path / f"{name}.npy")
        (path / "names.json").write_text(json.dumps(list(self.names)))
        return path

    @classmethod
    def load(cls, path, mmap: bool = False) -> Prior:
        path = Path(path)
        arrs = {
            n: np.load(path / f"{n}.npy", mmap_mode="r" if mmap and n == "pcs" else None)
            for n in ("flat", "cos", "median", "mean", "pcs", "singular")
        }
        return cls(names=tuple(json.loads((path / "names.json").read_text())), **arrs)


def _cell_angles(flat):
    """Bin-centre Rusinkiewicz angles ``(theta_h, theta_d, phi_d)`` of flat cube indices."""
    return angles_from_index(*np.unravel_index(flat, MERL_SHAPE))


def _cell_cos(flat) -> np.ndarray:
    from robogonio.brdf.coords import in_out_from_half_diff

    th, td, pd = _cell_angles(flat)
    wi, wo = in_out_from_half_diff(th, 0.0, td, pd)
    return np.clip(wi[:, 2] * wo[:, 2], COS_MIN, 1.0)


#: Cells per block of the streamed build: one block of a 300-column training set is 75 MB.
BLOCK_CELLS = 65536


def training_from_nbrdf(names, progress=None) -> np.ndarray:
    """Training matrix (m, 3 n) float32 of shipped neural fits at the bin centres above the
    horizon (``cell_directions()`` order). Memory: the whole matrix; the streamed build
    (``load_or_build_prior``) evaluates the fits block by block instead."""
    flat, _ = cell_directions()
    source = _nbrdf_source(names)
    X = np.empty((len(flat), 3 * len(names)), dtype=np.float32)
    for a in range(0, len(flat), BLOCK_CELLS):
        X[a : a + BLOCK_CELLS] = source(flat[a : a + BLOCK_CELLS])
        if progress:
            progress(min(len(flat), a + BLOCK_CELLS), len(flat))
    return X


def _nbrdf_source(names):
    """Training values (cells, 3 n) float32 of shipped neural fits at given flat cells: the
    network's input depends on the cell only, so it is built once per block for all fits."""
    from robogonio.brdf.models import NeuralBRDF, load_material

    fits = [load_material(n) for n in names]
    for n, f in zip(names, fits, strict=True):
        if not isinstance(f, NeuralBRDF):
            raise ValueError(
                f"{n!r} is not a neural fit; a prior trains on neural fits or MERL files"
            )

    def values(flat):
        x = NeuralBRDF.features(*_cell_angles(flat))
        return np.concatenate([f.network(x) for f in fits], axis=1).astype(np.float32)

    return values


def _merl_source(files, tmpdir: Path, progress=None):
    """Training values of MERL files at given flat cells, from a scratch copy of their
    above-horizon cells laid out block by block (each file is read once)."""
    from robogonio.io.merl import read_merl

    flat, _ = cell_directions()
    n = len(files)
    scratch = tmpdir / "merl-columns.f32"
    with open(scratch, "wb") as f:
        f.truncate(len(flat) * 3 * n * 4)
    fd = os.open(scratch, os.O_WRONLY)
    try:
        for c, p in enumerate(files):
            vals = np.nan_to_num(np.clip(read_merl(p).reshape(-1, 3)[flat], 0, None))
            for a in range(0, len(flat), BLOCK_CELLS):
                blk = np.ascontiguousarray(vals[a : a + BLOCK_CELLS], np.float32)
                os.pwrite(fd, blk.tobytes(), (a * 3 * n + c * 3 * len(blk)) * 4)
            if progress:
                progress(c + 1, n)
    finally:
        os.close(fd)

    def values(cells):  # the cells of one block of the build
        a = int(np.searchsorted(flat, cells[0]))
        rows = len(cells)
        raw = np.fromfile(scratch, np.float32, rows * 3 * n, offset=a * 3 * n * 4)
        return raw.reshape(n, rows, 3).transpose(1, 0, 2).reshape(rows, 3 * n)

    return values


def build_prior(X, names=(), k_max: int | None = None, progress=None, out=None) -> Prior:
    """PCA prior from a training matrix ``X`` (m, columns) of BRDF values at the covered cells
    (``cell_directions()`` order), each column one channel of one material; ``X`` is not
    changed.

    ``X`` may also be a callable giving the rows of given flat cells (the streamed build).
    With ``out`` (a folder), the prior is written there and returned memory-mapped, its
    components written block by block: memory stays at a few blocks of cells whatever the
    size of the training set. Without it, the components are built in memory.
    """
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

    with _scratch_dir(out) as tmp:
        return _build(source, flat, tuple(names), k_max, progress, tmp, out)


class _scratch_dir:
    """A scratch folder beside ``out`` (or a temporary one), removed on exit."""

    def __init__(self, out):
        self.out = Path(out) if out is not None else None

    def __enter__(self) -> Path:
        import tempfile

        parent = None
        if self.out is not None:
            self.out.parent.mkdir(parents=True, exist_ok=True)
            parent = self.out.parent
        self.path = Path(tempfile.mkdtemp(prefix=".prior-scratch-", dir=parent))
        return self.path

    def __exit__(self, *exc):
        import shutil

        shutil.rmtree(self.path, ignore_errors=True)


def _build(source, flat, names, k_max, progress, tmp: Path, out) -> Prior:
    """The two passes: map every block, sum the Gram matrix of the mapped columns and keep
    the mapped block on scratch disk; then project the blocks on the principal axes."""
    m = len(flat)
    cos = _cell_cos(flat).astype(np.float32)
    median = np.empty(m, np.float32)
    mean = np.empty(m, np.float32)
    mapped = tmp / "mapped.f32"
    G, ncols = None, None
    starts = range(0, m, BLOCK_CELLS)
    with open(mapped, "wb") as f:
        for a in starts:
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
    w, V = np.linalg.eigh(G)
    order = np.argsort(w)[::-1]
    w, V = np.clip(w[order], 0, None), V[:, order]
    k = ncols if k_max is None else min(int(k_max), ncols)
    keep = w[:k] > w[0] * 1e-12
    V = V[:, :k][:, keep].astype(np.float32)
    singular = np.sqrt(w[:k][keep])
    kk = V.shape[1]
    # Principal axes times singular values, one component per row, written block by block.
    if out is None:
        pcs = np.empty((kk, m), np.float32)
    else:
        stage = tmp / "prior"
        stage.mkdir()
        pcs_path = stage / "pcs.npy"
        header = _npy_header(pcs_path, (kk, m))
        fd = os.open(pcs_path, os.O_WRONLY)
    try:
        for a in starts:
            b = min(m, a + BLOCK_CELLS)
            blk = np.fromfile(mapped, np.float32, (b - a) * ncols, offset=a * ncols * 4)
            proj = (blk.reshape(b - a, ncols) @ V).T  # (kk, b - a)
            if out is None:
                pcs[:, a:b] = proj
            else:
                for c in range(kk):
                    os.pwrite(fd, np.ascontiguousarray(proj[c]).tobytes(), header + (c * m + a) * 4)
            if progress:
                progress(m + b, 2 * m)
    finally:
        if out is not None:
            os.fsync(fd)
            os.close(fd)
    parts = dict(flat=flat.copy(), cos=cos, median=median, mean=mean, singular=singular)
    if out is None:
        return Prior(pcs=pcs, names=names, **parts)
    for name, arr in parts.items():
        np.save(stage / f"{name}.npy", arr)
    (stage / "names.json").write_text(json.dumps(list(names)))
    return Prior.load(_publish(stage, Path(out)), mmap=True)


def _npy_header(path: Path, shape) -> int:
    """Create an .npy file of float32 ``shape`` (its data still zero); its header length."""
    header = {"descr": "<f4", "fortran_order": False, "shape": tuple(shape)}
    with open(path, "wb") as f:
        np.lib.format.write_array_header_1_0(f, header)
        n = f.tell()
        f.truncate(n + int(np.prod(shape)) * 4)
    return n


def _publish(stage: Path, out: Path) -> Path:
    """Move a finished prior folder to ``out`` in one rename; a prior another process
    published there first is kept (the same inputs give the same prior)."""
    import shutil

    if out.exists() and not (out / "names.json").exists():
        shutil.rmtree(out)  # the remains of a build that was interrupted
    try:
        os.replace(stage, out)
    except OSError:
        if not (out / "names.json").exists():
            raise
    return out


def _cache_dir() -> Path:
    return Path(os.environ.get("ROBOGONIO_CACHE", Path.home() / ".cache" / "robogonio"))


def load_or_build_prior(
    names=None, merl_dir=None, k_max: int | None = None, cache=None, progress=None
) -> Prior:
    """The prior for a training set, built once and cached (keyed by its inputs), and
    returned with its components memory-mapped.

    ``names``: shipped neural fits (default: the 100 ``merl/*`` fits); or
    ``merl_dir``: a directory of MERL ``.binary`` files.
    """
    from robogonio.brdf.models import available_materials

    h = hashlib.sha256(f"v{PRIOR_VERSION} k{k_max} eps{EPS}".encode())
    if merl_dir is not None:
        files = sorted(Path(merl_dir).glob("*.binary"))
        if not files:
            raise ValueError(f"{merl_dir}: no .binary files")
        for p in files:
            h.update(p.name.encode())
            h.update(str(p.stat().st_size).encode())
            h.update(str(p.stat().st_mtime_ns).encode())
        label = [p.stem for p in files]
    else:
        names = (
            list(names)
            if names is not None
            else [n for n in available_materials() if n.startswith("merl/")]
        )
        h.update(json.dumps(names).encode())
        label = names
    path = (Path(cache) if cache else _cache_dir()) / f"prior-{h.hexdigest()[:16]}"
    if (path / "pcs.npy").exists() and (path / "names.json").exists():
        return Prior.load(path, mmap=True)
    if merl_dir is None:
        return build_prior(_nbrdf_source(names), label, k_max, progress, out=path)
    with _scratch_dir(path) as tmp:
        source = _merl_source(files, tmp, progress)
        return build_prior(source, label, k_max, progress, out=path)


def _rows(prior: Prior, wi, wo):
    """Row of the prior (or -1) of each direction pair's cell."""
    th, _, td, pd = half_diff_from_in_out(wi, wo)
    cell = np.ravel_multi_index(index_from_angles(th, td, pd), MERL_SHAPE)
    pos = np.full(int(np.prod(MERL_SHAPE)), -1)
    pos[prior.flat] = np.arange(len(prior.flat))
    return pos[cell]


def _ridge(A, B, eta):
    """``x = argmin |A x - b|^2 + eta |x|^2`` for each column of B (the SVD form
    ``V diag(s / (s^2 + eta)) U^T b``, solved through the normal equations)."""
    G = A.T @ A
    G[np.diag_indices_from(G)] += eta
    return np.linalg.solve(G, A.T @ B)


def reconstruct(prior: Prior, samples, k: int | None = None, eta: float = ETA) -> np.ndarray:
    """The cube (90, 90, 180, 3), 1/sr, from samples and the prior (NaN below the horizon).

    Per channel, the valid samples in covered cells give ``b = rho_hat - mean``;
    the coefficients of the first ``min(k, n_samples)`` components solve the
    ridge problem; the cube is ``mean + pcs @ x`` mapped back.
    """
    if eta <= 0:
        raise ValueError(f"eta must be positive, got {eta}")
    rows = _rows(prior, samples.wi, samples.wo)
    coefs = np.zeros((prior.k, 3))
    groups = {}
    for c in range(3):
        ok = samples.valid[:, c] & np.isfinite(samples.rgb[:, c]) & (rows >= 0)
        if not ok.any():
            raise ValueError(f"channel {'RGB'[c]} has no valid sample in the prior's cells")
        groups.setdefault(ok.tobytes(), (ok, []))[1].append(c)
    for ok, chans in groups.values():
        r = rows[ok]
        rho_c = np.clip(samples.rgb[np.ix_(ok, chans)], 0, None) * prior.cos[r, None]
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
