"""``robogonio fill``: a filled cube from a samples table, written by a registered writer."""

from __future__ import annotations

import time
from pathlib import Path

from robogonio.cli._shared import add, common, say
from robogonio.io.atomic import check_output
from robogonio.render import text

__all__ = ["export_parser", "fit_parser", "parsers"]


def _cmd_fill(args) -> int:
    from robogonio.brdf import (
        check_fill_channels,
        fill_arguments,
        fill_cube,
        fill_method,
        fill_parameters,
    )
    from robogonio.io import read_samples
    from robogonio.io.prior import open_prior
    from robogonio.io.writers import writer_for

    method = fill_method(args.method)
    given = {k: getattr(args, k) for k in fill_parameters()}
    fill_arguments(method.name, **given)  # a parameter of another fill: refused before work
    writer = writer_for(args.out, args.to)
    check_output(args.out, args.samples, folder_exists=True)
    samples = read_samples(args.samples)
    writer.check(samples.channels)  # what the format cannot hold: before the work
    check_fill_channels(method.name, samples.channels)
    prior = None
    if method.needs_prior:
        prior = open_prior(args.prior, args.cache, text.terminal_progress("prior"))
    t0 = time.perf_counter()
    cube = fill_cube(samples, method.name, prior, **given)
    seconds = time.perf_counter() - t0
    writer.write(args.out, cube, samples.channels)
    return say(text.fill_text(len(samples), args.out, args.method, cube, seconds))


def parsers(sub) -> None:
    """The ``fill`` command's parser: a choice of every registered fill and writer."""
    from robogonio.brdf import FILL_METHODS, fill_parameters
    from robogonio.io.writers import CUBE_WRITERS

    q = add(sub, "fill", _cmd_fill, "fill a cube from a samples table, and write it")
    common(q, "cache")
    q.add_argument("samples", type=Path, help="a samples table (robogonio reduce)")
    help = "; ".join(f"{k}: {m.doc}" for k, m in FILL_METHODS.items())
    q.add_argument("--method", choices=FILL_METHODS, default="nearest", help=help)
    q.add_argument("--out", type=Path, default=Path("brdf.binary"), help="the cube's file")
    formats = "; ".join(f"{k} ({w.suffix}): {w.doc}" for k, w in CUBE_WRITERS.items())
    q.add_argument(
        "--to", choices=CUBE_WRITERS, help=f"the format, default by --out's suffix: {formats}"
    )
    need = ", ".join(k for k, m in FILL_METHODS.items() if m.needs_prior)
    q.add_argument("--prior", type=Path, help=f"a prior folder, or a folder of MERL files ({need})")
    for name, (p, methods) in fill_parameters().items():
        default = "" if p.default is None else f", default {p.default:g}"
        q.add_argument(f"--{name}", type=p.type, help=f"{p.help} ({', '.join(methods)}{default})")


def _cmd_export(args) -> int:
    from robogonio.io.cube import source_cube
    from robogonio.io.writers import writer_for

    writer = writer_for(args.out, args.to)
    check_output(args.out, Path(args.brdf), folder_exists=True)
    t0 = time.perf_counter()
    cube, channels = source_cube(args.brdf)
    writer.check(channels)
    writer.write(args.out, cube, channels)
    size = Path(args.out).stat().st_size / 1e6
    return say([f"robogonio export: {args.brdf} -> {args.out} ({writer.name}, {size:.1f} MB, "
                f"{len(channels)} channels, {time.perf_counter() - t0:.1f} s)"])  # fmt: skip


def export_parser(sub) -> None:
    """The ``export`` command's parser: a BRDF into any registered format."""
    from robogonio.io.writers import CUBE_WRITERS

    q = add(sub, "export", _cmd_export, "write a BRDF in a renderer's format (RGL .bsdf, ...)")
    q.add_argument("brdf", help="a MERL .binary, an HDF5 cube, a samples table, or a material")
    q.add_argument("--out", type=Path, required=True, help="the file, its format by its suffix")
    formats = "; ".join(f"{k} ({w.suffix}): {w.doc}" for k, w in CUBE_WRITERS.items())
    q.add_argument("--to", choices=CUBE_WRITERS, help=f"the format: {formats}")


def _cmd_fit(args) -> int:
    from robogonio.brdf.fit import FIT_MODELS, fit_brdf
    from robogonio.io.cube import source_cube
    from robogonio.io.fits import write_fit_files

    names = list(FIT_MODELS) if args.model == "all" else [args.model]
    check_output(args.out, Path(args.brdf), folder_exists=True)
    cube, _ = source_cube(args.brdf)
    fits = {n: fit_brdf(cube, n) for n in names}
    skipped = []
    files = write_fit_files(args.out, fits, args.brdf, skipped)
    lines = [f"robogonio fit: {args.brdf}, cosine-weighted log error (R / G / B):"]
    for n, f in sorted(fits.items(), key=lambda kv: sum(kv[1].log_error)):
        err = " / ".join(f"{v:.3f}" for v in f.log_error)
        lines.append(f"  {n:18s} {err}   ({FIT_MODELS[n].doc}; {f.seconds:.1f} s)")
    lines.append("  written: " + ", ".join(str(p) for p in files))
    lines += [f"  {s}" for s in skipped]
    return say(lines)


def fit_parser(sub) -> None:
    """The ``fit`` command's parser: a choice of every registered model, or all."""
    from robogonio.brdf.fit import FIT_MODELS

    q = add(sub, "fit", _cmd_fit, "fit analytic models to a BRDF; glTF, MaterialX, Mitsuba files")
    q.add_argument("brdf", help="a MERL .binary, an HDF5 cube, a samples table, or a material")
    models = "; ".join(f"{k}: {m.doc}" for k, m in FIT_MODELS.items())
    q.add_argument("--model", choices=[*FIT_MODELS, "all"], default="all", help=models)
    q.add_argument("--out", type=Path, default=Path("fit.json"),
                   help="the fits' record; the material files are written beside it")  # fmt: skip
