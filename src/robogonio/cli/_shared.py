"""What the command line's modules share: printing a result, and the arguments several
commands take.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from robogonio.io.materials import DEFAULT_MATERIAL
from robogonio.targets import ARUCO_DICTIONARY

__all__ = ["HelpWithDefaults", "add", "common", "pick", "rig_of", "say", "show_json", "twin_params"]


class HelpWithDefaults(argparse.HelpFormatter):
    """Help that ends each option with its default, unless the text names one already or
    the option has none (a flag, or a value the command works out).
    """

    def _get_help_string(self, action):
        text = action.help or ""
        if (
            "default" in text
            or not action.option_strings
            or action.default in (None, False, True, argparse.SUPPRESS)
        ):
            return text
        return f"{text} (default: %(default)s)"


def say(lines) -> int:
    """Print a result's lines; exit code 0."""
    print("\n".join(lines))
    return 0


def show_json(obj) -> int:
    """Print a result as JSON; exit code 0."""
    print(json.dumps(obj, indent=2))
    return 0


def pick(args, *names) -> dict:
    """The parsed arguments of these names, as keywords for a library call."""
    return {n: getattr(args, n) for n in names}


def twin_params(args):
    """The ``TwinParams`` of ``--twin FILE.toml`` and ``--scale`` (which wins over the file)."""
    from robogonio.rig.sim.twin import TwinParams
    from robogonio.rig.sim.world import load_twin_file

    scale = {} if args.scale is None else {"scale": args.scale}
    return TwinParams(**scale) if args.twin is None else load_twin_file(args.twin, **scale)


def add(sub, name: str, func, help: str, description: str | None = None):
    """A command's parser, run by ``func``."""
    q = sub.add_parser(
        name, help=help, description=description or help, formatter_class=HelpWithDefaults
    )
    q.set_defaults(func=func)
    return q


_MATERIAL = (
    "a shipped name (robogonio materials lists them), an .h5 fit or a MERL .binary file "
    f"(default {DEFAULT_MATERIAL})"
)
_BOARD = "inner corners, or charuco:COLSxROWS squares (default: rig.toml [calibration.board])"


def _arms() -> list:
    from robogonio.arms import ARM_MODELS

    return list(ARM_MODELS)


_ROBOT = ("the arm in place of the rig's (the maker's data, its hemisphere centre, its "
          "driver): " + ", ".join(_arms()))  # fmt: skip
#: Arguments several commands share, by name.
_SHARED = {
    "config": [("--config", {"type": Path, "help": "rig.toml (the default rig if omitted)"})],
    "json": [("--json", {"action": "store_true", "help": "print the result as JSON"})],
    "robot": [("--robot", {"choices": _arms(), "metavar": "MODEL", "help": _ROBOT})],
    "twin": [("--seed", {"type": int, "default": 0, "help": "seed of the simulated cell"}),
             ("--scale", {"type": float, "help": "image size / the sensor's (default: the twin "
                          "file's, else 0.125)"}),
             ("--twin", {"type": Path, "metavar": "FILE.toml", "help": "the twin's world: its "
                         "error sources (robogonio twin --write FILE.toml; default: the twin's "
                         "defaults)"}),
             ("--material", {"default": DEFAULT_MATERIAL, "help": _MATERIAL})],
    "session": [("session", {"type": Path, "help": "the session folder"})],
    "calibration": [("--calibration", {"type": Path, "help": "folder of intrinsics.json etc."})],
    "cache": [("--cache", {"type": Path, "help": "prior cache folder (default: "
                           "$ROBOGONIO_CACHE, else ~/.cache/robogonio)"})],
    "images": [("--images", {"help": "a folder or glob of a lab's own board images"})],
    "board": [("--board", {"metavar": "COLSxROWS", "help": _BOARD}),
              ("--square-mm", {"type": float, "help": "--board: its square size, mm "
                               "(default 11)"}),
              ("--marker-mm", {"type": float, "help": "charuco:COLSxROWS (squares): markers, mm"}),
              ("--dictionary", {"default": ARUCO_DICTIONARY, "help": "the ArUco dictionary"})],
}  # fmt: skip


def common(q, *names) -> None:
    """Add the shared arguments of these names (``_SHARED``) to a parser."""
    for n in names:
        for flag, kw in _SHARED[n]:
            q.add_argument(flag, **kw)


def rig_of(args):
    """The rig of ``--config`` (the default if omitted), with ``--robot``'s arm in place of
    its own when given.
    """
    from robogonio.config import load_config

    cfg = load_config(getattr(args, "config", None))
    if getattr(args, "robot", None):
        from robogonio.plan.arms import config_for_arm

        cfg = config_for_arm(cfg, args.robot)
    return cfg
