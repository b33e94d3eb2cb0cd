"""``robogonio view``: the figures and a report of any MERL cube or samples table."""

from __future__ import annotations

from pathlib import Path

from robogonio.cli._shared import add, say

__all__ = ["parsers", "render_parser"]


def _cmd_view(args) -> int:
    from robogonio.workflows.view import view

    r = view(args.inputs, args.out, args.truth)
    lines = [f"robogonio view: {len(r['figures'])} figures in {args.out / 'figures'}"]
    for heading, rows, head in r["tables"]:
        lines.append(f"  {heading}:")
        lines += ["    " + ", ".join(f"{h}: {v}" for h, v in zip(head, row, strict=True))
                  if len(head) > 2 else f"    {row[0]}: {row[1]}" for row in rows]  # fmt: skip
    lines.append(f"  the report: {r['report']} (open it in a browser)")
    return say(lines)


def parsers(sub) -> None:
    """The ``view`` command's parser."""
    q = add(sub, "view", _cmd_view, "figures and a report of MERL cubes or a samples table")
    q.add_argument("inputs", type=Path, nargs="+", help="MERL .binary files and/or a .csv")
    truth = "a material (name or file, as --material) to score them against"
    q.add_argument("--truth", metavar="MATERIAL", help=truth)
    q.add_argument("--out", type=Path, default=Path("view"), help="the folder written")


def _cmd_render(args) -> int:
    from robogonio.render.text import terminal_progress
    from robogonio.workflows.render import render_comparison

    objects = [o.strip() for o in args.objects.split(",") if o.strip()]
    r = render_comparison(args.brdf, args.out, args.size, args.spp,
                          progress=terminal_progress("renders"), fit_file=args.fit,
                          objects=objects)  # fmt: skip
    lines = [f"robogonio render: {args.brdf} in Mitsuba 3 through {r['bsdf']}, beside the "
             "project's renderer of the source cube (each row: the project's render of the "
             "measurement, the other, the difference), PSNR against the project's:"]  # fmt: skip
    lines += [f"  measured, {k}: PSNR {db:.1f} dB" for k, db in r["psnr_db"].items()]
    for name, f in r["fits"].items():
        dbs = ", ".join(f"{k} {db:.1f}" for k, db in f["psnr_db"].items())
        lines.append(f"  fit {name} ({f['renderer']}'s render): {dbs} dB")
    lines.append(f"  {len(r['images'])} images in {args.out}")
    return say(lines)


def render_parser(sub) -> None:
    """The ``render`` command's parser."""
    q = add(sub, "render", _cmd_render, "a BRDF rendered in Mitsuba 3 beside the project's own")
    q.add_argument(
        "brdf",
        help="a MERL .binary, an HDF5 cube, a samples table, a material, "
        "or a fit.json of robogonio fit (its source is the measurement)",
    )
    q.add_argument("--fit", type=Path, help="a fit.json whose fits are rendered beside it")
    q.add_argument("--objects", default="sphere,torus", help="the objects, comma-separated")
    q.add_argument("--renderer", choices=["mitsuba"], default="mitsuba", help="the renderer")
    q.add_argument("--out", type=Path, default=Path("render"), help="the folder written")
    q.add_argument("--size", type=int, default=128, help="image width and height, px")
    q.add_argument("--spp", type=int, default=64, help="Mitsuba's samples per pixel (point light)")
