"""``robogonio rig freedrive``: the arm free to be moved by hand (placing the sample)."""

from __future__ import annotations

import math

from robogonio.cli._shared import add, common, rig_of, say

__all__ = ["rig_parser"]


def _cmd_rig(args) -> int:
    from robogonio.rig.connect import robot_driver

    cfg = rig_of(args)
    robot = robot_driver(cfg).open(cfg, None, False)
    try:
        freedrive = getattr(robot, "freedrive", None)
        if freedrive is None:
            raise ValueError(
                f"the {cfg.hardware.robot} driver offers no freedrive: move the arm with its "
                "pendant"
            )
        with freedrive():
            input("robogonio rig: the arm is free to be moved by hand; Enter holds it again ")
        q = robot.joints()
    finally:
        robot.close()
    deg = [round(math.degrees(float(v)), 2) for v in q]
    return say([f"robogonio rig: held at {deg} deg"])


def rig_parser(sub) -> None:
    """The ``rig`` command's parser."""
    q = add(sub, "rig", _cmd_rig, "the arm by hand: freedrive, for placing the sample")
    q.add_argument("action", choices=("freedrive",))
    common(q, "config", "robot")
