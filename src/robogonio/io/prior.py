"""The PCA prior's folder, its cache, and the training sets it is built from.

A prior folder holds ``flat.npy``, ``cos.npy``, ``median.npy``, ``mean.npy``, ``pcs.npy``
(float32, one component per row) and ``singular.npy`` (the fields of
``robogonio.brdf.pca.Prior``) and ``names.json`` (the training materials), written last:
a folder without it is an unfinished build. ``read_prior`` maps ``pcs.npy`` from disk on
request, so a reconstruction reads only the components it uses.

``load_or_build_prior`` keys a cache folder by the training set (shipped neural fits, or a
folder of MERL ``.binary`` files) and builds there once; the build streams block by block
and publishes the finished folder in one rename, so an interrupted build leaves nothing a
later run would take for a prior.
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import tempfile
from pathlib import Path

import numpy as np

from robogonio.brdf.nearest import cell_directions
from robogonio.brdf.pca import BLOCK_CELLS, EPS, Prior, build_prior, fits_source
from robogonio.io.atomic import atomic_write, fsync_dir
from robogonio.io.materials import load_material, shipped_fits
from robogonio.io.merl import read_merl

__all__ = [
    "PRIOR_VERSION",
    "PriorFolderSink",
    "load_or_build_prior",
    "merl_source",
    "open_prior",
    "read_prior",
    "shipped_source",
    "write_prior",
]

PRIOR_VERSION = 4  # 3: training values at each cell's own angles; 4: continuous fits
_ARRAYS = ("flat", "cos", "median", "mean", "pcs", "singular")


def write_prior(prior: Prior, path) -> Path:
    """Write a prior folder (each array atomically, ``names.json`` last)."""
    path = Path(path)
    path.mkdir(parents=True, exist_ok=True)
    for name in _ARRAYS:
        with atomic_write(path / f"{name}.npy", "wb") as f:
            np.save(f, getattr(prior, name))
    with atomic_write(path / "names.json", "w") as f:
        json.dump(list(prior.names), f)
    return path


def read_prior(path, mmap: bool = False) -> Prior:
    """A prior folder; ``mmap``: its components mapped from disk, not read."""
    path = Path(path)
    if not (path / "names.json").is_file():
        raise ValueError(f"{path}: not a prior folder (no names.json)")
    try:
        arrs = {
            n: np.load(path / f"{n}.npy", mmap_mode="r" if mmap and n == "pcs" else None)
            for n in _ARRAYS
        }
        names = tuple(json.loads((path / "names.json").read_text()))
    except (OSError, ValueError) as exc:
        raise ValueError(f"{path}: not a readable prior folder ({exc})") from exc
    m = len(arrs["flat"])
    if arrs["pcs"].ndim != 2 or arrs["pcs"].shape[1] != m:
        raise ValueError(f"{path}: components of shape {arrs['pcs'].shape} for {m} cells")
    for name in ("cos", "median", "mean"):
        if arrs[name].shape != (m,):
            raise ValueError(f"{path}: {name}.npy has shape {arrs[name].shape}, expected ({m},)")
    if arrs["singular"].shape != (arrs["pcs"].shape[0],):
        raise ValueError(
            f"{path}: singular.npy does not match the {arrs['pcs'].shape[0]} components"
        )
    if m and (arrs["flat"].min() < 0 or arrs["flat"].max() >= 90 * 90 * 180):
        raise ValueError(f"{path}: flat.npy holds cells outside the MERL cube")
    for name in ("cos", "median", "mean", "singular"):
        if not np.isfinite(arrs[name]).all():
            raise ValueError(f"{path}: {name}.npy holds values that are not finite")
    if not len(arrs["singular"]):
        raise ValueError(f"{path}: a prior of no components")
    return Prior(names=names, **arrs)


class PriorFolderSink:
    """The build's components written straight into a prior folder: a staging folder
    beside ``out``, filled block by block and moved to ``out`` in one rename.
    """

    def __init__(self, out):
        self.out = Path(out)
        self.out.parent.mkdir(parents=True, exist_ok=True)
        self.scratch_parent = self.out.parent
        self.stage, self.fd = None, None

    def start(self, k: int, m: int) -> None:
        """Create the staging folder and ``pcs.npy`` for ``k`` components over ``m`` cells."""
        self.m = m
        self.stage = Path(tempfile.mkdtemp(prefix=".prior-stage-", dir=self.scratch_parent))
        path = self.stage / "pcs.npy"
        header = {"descr": "<f4", "fortran_order": False, "shape": (k, m)}
        with open(path, "wb") as f:
            np.lib.format.write_array_header_1_0(f, header)
            self.header = f.tell()
            f.truncate(self.header + k * m * 4)
        self.fd = os.open(path, os.O_WRONLY)

    def write(self, a: int, b: int, proj: np.ndarray) -> None:
        """Write the components (k, b - a) of cells ``a`` to ``b`` into ``pcs.npy``."""
        for c in range(len(proj)):
            row = np.ascontiguousarray(proj[c], np.float32)
            os.pwrite(self.fd, row.tobytes(), self.header + (c * self.m + a) * 4)

    def _close(self) -> None:
        if self.fd is not None:
            os.fsync(self.fd)
            os.close(self.fd)
            self.fd = None

    def abort(self) -> None:
        """Remove the staging folder of a failed build."""
        self._close()
        if self.stage is not None:
            shutil.rmtree(self.stage, ignore_errors=True)

    def finish(self, names, **parts) -> Prior:
        """Write the other arrays and ``names.json``, publish the folder, map it back."""
        self._close()
        try:
            for name, arr in parts.items():
                np.save(self.stage / f"{name}.npy", arr)
            (self.stage / "names.json").write_text(json.dumps(list(names)))
            return read_prior(self._publish(), mmap=True)
        finally:
            shutil.rmtree(self.stage, ignore_errors=True)

    def _publish(self) -> Path:
        """Move the finished folder to ``out`` in one rename; a prior another process
        published there first is kept (the same inputs give the same prior).
        """
        out = self.out
        if out.exists() and not (out / "names.json").exists():
            shutil.rmtree(out)  # the remains of a build that was interrupted
        try:
            os.replace(self.stage, out)
        except OSError:
            if not (out / "names.json").exists():
                raise
        fsync_dir(out.parent)
        return out


def shipped_source(names):
    """The training values of shipped neural fits (``merl/NAME``, ``rgl/NAME``) or fit
    files, evaluated block by block (``robogonio.brdf.pca.fits_source``).
    """
    return fits_source([load_material(n) for n in names])


def merl_source(files, tmpdir: Path, progress=None):
    """Training values of MERL files at given flat cells, from a scratch copy of their
    above-horizon cells laid out block by block (each file is read once).
    """
    flat, _ = cell_directions()
    n = len(files)
    scratch = Path(tmpdir) / "merl-columns.f32"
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


#: A build's scratch or staging folder older than this is the remains of a killed build.
STALE_SCRATCH_S = 6 * 3600.0


def _remove_stale_scratch(parent: Path, max_age_s: float = STALE_SCRATCH_S) -> list[Path]:
    """Remove the ``.prior-scratch-*`` and ``.prior-stage-*`` folders a killed build left in
    the cache, older than ``max_age_s`` (a running build's are younger); return them.
    """
    import time

    gone = []
    if not parent.is_dir():
        return gone
    now = time.time()
    for p in [*parent.glob(".prior-scratch-*"), *parent.glob(".prior-stage-*")]:
        try:
            if p.is_dir() and now - p.stat().st_mtime > max_age_s:
                shutil.rmtree(p, ignore_errors=True)
                gone.append(p)
        except OSError:
            continue
    return gone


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
        names = list(names) if names is not None else shipped_fits("merl")
        h.update(json.dumps(names).encode())
        label = names
    path = (Path(cache) if cache else _cache_dir()) / f"prior-{h.hexdigest()[:16]}"
    _remove_stale_scratch(path.parent)
    if (path / "pcs.npy").exists() and (path / "names.json").exists():
        try:
            return read_prior(path, mmap=True)
        except ValueError:
            shutil.rmtree(path)  # a damaged cache entry (derived data): built again below
    if merl_dir is None:
        return build_prior(shipped_source(names), label, k_max, progress, PriorFolderSink(path))
    path.parent.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix=".prior-scratch-", dir=path.parent) as tmp:
        source = merl_source(files, Path(tmp), progress)
        return build_prior(source, label, k_max, progress, PriorFolderSink(path))


def open_prior(path=None, cache=None, progress=None) -> Prior:
    """The prior a command names: a saved prior folder, a folder of MERL ``.binary`` files
    to train on (built once, cached), or, without ``path``, the shipped MERL fits.
    """
    if path is not None:
        path = Path(path)
        if (path / "pcs.npy").exists():
            return read_prior(path)
        if not path.is_dir():
            raise ValueError(f"{path}: neither a saved prior nor a folder of MERL .binary files")
    return load_or_build_prior(merl_dir=path, cache=cache, progress=progress)
