"""URScript export of a checked plan for a Universal Robots controller (``scan.script``),
the counterpart of the ABB's RAPID module (``robogonio.plan.rapid``).

The program sets the camera as its TCP, then visits the plan's stops in the chosen order
with ``movej`` to the planned joints (so each move is the joint-space move the plan
checked), and at each stop hands over to the capture computer through two standard
digital signals: the output ``[hardware] ur_in_position_do`` (set at a stop) and the input
``[hardware] ur_capture_done_di`` (set by the capture computer when the stop's images are
on disk). The stop index is written to output integer register 0 and the visit to register
1, so that the capture computer can read where the arm is. ``first_visit`` (1 unless edited
on the pendant) lets a resumed acquisition skip the visits captured before.

Positions in the program are URScript's: metres, and rotation vectors in radians.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

__all__ = ["ur_pose", "urscript_program"]

#: The capture computer's longest time to store a stop's images, s.
CAPTURE_TIMEOUT_S = 600


def ur_pose(A2B) -> list:
    """URScript's pose ``p[x, y, z, rx, ry, rz]`` (metres, rotation vector) of a transform."""
    T = np.asarray(A2B, float)
    rv = Rotation.from_matrix(T[:3, :3]).as_rotvec()
    return [*(T[:3, 3] / 1000.0).tolist(), *rv.tolist()]


def _num(x: float) -> str:
    s = f"{x:.7f}".rstrip("0").rstrip(".")
    return "0" if s in ("-0", "") else s


def _list(v) -> str:
    return "[" + ", ".join(_num(x) for x in v) + "]"


def urscript_program(plan, order: str | None = None, name: str = "robogonio_scan",
                     visits=None, kind: str = "") -> str:  # fmt: skip
    """The URScript program text of a checked plan (``visits``, ``kind``: as
    ``robogonio.plan.rapid.rapid_module``'s).
    """
    from robogonio.plan.planner import check_visits

    if not getattr(plan, "checked", False):
        raise ValueError("refusing to export motion for a plan that was not checked")
    cfg = plan.config
    if visits is None:
        order = order or cfg.schedule.order
        visits = plan.schedules[order].robot_visits()
    else:
        visits = np.asarray(visits, int)
        check_visits(plan, visits)
        order = kind or "custom"
    r, hw = cfg.robot, cfg.hardware
    v = float(np.radians(min(r.axis_speed_deg_s)) * r.speed_fraction)
    a = float(np.radians(min(r.axis_accel_deg_s2)))
    ik = plan.ik
    tcp = "p" + _list(ur_pose(cfg.camera.cam2flange))
    lines = [
        f"def {name}():",
        f"  # robogonio scan: {len(ik.joints)} stops, {len(visits)} visits, order {order},",
        f"  # for a {r.model}. Generated from a checked plan: every target is reachable and",
        "  # outside the keep-out volumes, and so is every movej between consecutive visits.",
        "  # Run first at reduced speed. Joints in rad; the TCP is the camera (m, rad).",
        f"  set_tcp({tcp})",
        "  first_visit = 1",
        "  def capture(stop, visit):",
        "    write_output_integer_register(0, stop)",
        "    write_output_integer_register(1, visit)",
        f"    set_standard_digital_out({hw.ur_in_position_do}, True)",
        "    t = 0",
        f"    while not get_standard_digital_in({hw.ur_capture_done_di}):",
        "      sleep(0.01)",
        "      t = t + 0.01",
        f"      if t > {CAPTURE_TIMEOUT_S}:",
        '        popup("robogonio: no capture-done signal", error=True, blocking=True)',
        "      end",
        "    end",
        f"    set_standard_digital_out({hw.ur_in_position_do}, False)",
        f"    while get_standard_digital_in({hw.ur_capture_done_di}):",
        "      sleep(0.01)",
        "    end",
        "  end",
    ]
    for k, stop in enumerate(visits, start=1):
        q = ik.joints[int(stop)]
        lines += [
            f"  if first_visit <= {k}:  # visit {k}: stop {int(stop)}",
            f"    movej({_list(q)}, a={_num(a)}, v={_num(v)})",
            f"    capture({int(stop)}, {k})",
            "  end",
        ]
    lines += ["end", f"{name}()", ""]
    return "\n".join(lines)
