"""``robogonio view``: the figures and a report of any MERL cube or samples table."""

from __future__ import annotations

from pathlib import Path

from robogonio.cli._shared import add, say

__all__ = ["parsers"]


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
