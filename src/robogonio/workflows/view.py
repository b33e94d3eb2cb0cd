"""A look at any result: the figures and a report of MERL cubes and a samples table that need
not come from the demo (``robogonio view``).

Each MERL ``.binary`` is a BRDF of its file's name; a ``.csv`` is a samples table (at most
one). With a ``truth`` material (a name or file ``load_material`` reads), the cubes are
scored against it (log-RMSE and median relative error, as the demo scores its fills) and
the samples at their reported directions.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

__all__ = ["view"]


def _read(inputs) -> tuple[dict, object]:
    """The cubes (name -> cube) and the samples table of the input files."""
    from robogonio.io import read_merl, read_samples

    cubes, samples = {}, None
    for p in map(Path, inputs):
        if p.suffix.lower() == ".binary":
            name = p.stem if p.stem not in cubes else str(p)
            if name == "truth":
                name = f"{p.stem} (file)"
            cubes[name] = read_merl(p)
        elif p.suffix.lower() == ".csv":
            if samples is not None:
                raise ValueError(f"{p}: one samples table at a time (view each on its own)")
            samples = read_samples(p)
        else:
            raise ValueError(
                f"{p}: a MERL .binary or a samples .csv, not {p.suffix or 'no suffix'}"
            )
    if not cubes and samples is None:
        raise ValueError("nothing to view: give MERL .binary files or a samples .csv")
    return cubes, samples


def _cube_rows(cubes: dict, truth_cube) -> list:
    """Per cube: the cells holding a value and, against the truth, its errors."""
    from robogonio.workflows.score import cube_errors

    rows = []
    for name, c in cubes.items():
        held = np.all(np.isfinite(c), axis=-1) & np.all(c >= 0, axis=-1)
        row = [name, f"{int(held.sum())} of {held.size}"]
        if truth_cube is not None:
            e = cube_errors(c, truth_cube)
            row += [" / ".join(f"{v:.3f}" for v in e["log_rmse"]),
                    " / ".join(f"{100 * v:.1f} %" for v in e["rel_err_median"])]  # fmt: skip
        rows.append(tuple(row))
    return rows


def _sample_rows(samples, truth) -> list:
    """The samples: how many are valid per channel, and against the truth their errors."""
    valid = samples.valid.sum(axis=0)
    names = " / ".join(samples.channels.label(c) for c in range(len(samples.channels)))
    rows = [("samples", str(len(samples))),
            (f"valid, {names}", " / ".join(str(int(v)) for v in valid))]  # fmt: skip
    if truth is not None:
        f = np.asarray(truth(samples.wi, samples.wo), float)
        ok = samples.valid & (f > 0)
        rel = np.where(ok, np.abs(samples.values / np.where(f > 0, f, 1.0) - 1), np.nan)
        med = [np.nanmedian(rel[:, c]) if ok[:, c].any() else np.nan for c in range(3)]
        rows.append(("against the truth at the reported directions: median relative error",
                     " / ".join(f"{100 * v:.2f} %" for v in med)))  # fmt: skip
    return rows


def view(inputs, out, truth: str | None = None) -> dict:
    """Write the figures of ``inputs`` (MERL cubes, a samples table) and ``report.html`` into
    ``out``; with ``truth``, their errors against that material. Returns what was written
    and the tables (heading, rows, head).
    """
    from robogonio.brdf.merl import MerlBRDF
    from robogonio.io.materials import load_material
    from robogonio.render.figures import brdf_figures
    from robogonio.render.report import write_view_report
    from robogonio.workflows.score import true_cube

    cubes, samples = _read(inputs)
    if samples is not None and not samples.channels.is_rgb and (truth or cubes):
        raise ValueError(
            f"the samples are of the channels {', '.join(samples.channels.names)}: the "
            "materials and MERL cubes they would be set beside are R, G, B (view them alone)"
        )
    truth_brdf = load_material(truth) if truth else None  # fails before any work
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise ValueError(f"{out} is a file: view writes a folder of figures")
    fig = out / "figures"
    fig.mkdir(parents=True, exist_ok=True)
    truth_cube = true_cube(truth_brdf) if truth_brdf is not None and cubes else None
    brdfs = {"truth": truth_brdf} if truth_brdf is not None else {}
    brdfs |= {name: MerlBRDF(c) for name, c in cubes.items()}
    all_cubes = ({"truth": truth_cube} if truth_cube is not None else {}) | cubes
    figures = brdf_figures(fig, brdfs, all_cubes, samples)
    tables = []
    if cubes:
        head = ["cube", "cells with a value"]
        if truth_cube is not None:
            head += [f"log-RMSE against {truth}, R / G / B", "median relative error"]
        tables.append(("MERL cubes", _cube_rows(cubes, truth_cube), tuple(head)))
    if samples is not None:
        tables.append(("Samples", _sample_rows(samples, truth_brdf), ("quantity", "value")))
    title = ", ".join(Path(p).name for p in inputs) + (f" against {truth}" if truth else "")
    viewer = ""
    if brdfs and (samples is None or samples.channels.is_rgb):
        from robogonio.render.viewer import viewer_section

        viewer = viewer_section(brdfs, samples)
    report = write_view_report(out / "report.html", title, tables, figures, viewer)
    return {"report": report, "figures": [p for _, _, p in figures], "tables": tables}
