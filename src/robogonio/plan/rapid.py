"""RAPID export of a checked plan for offline use on an ABB IRC5.

The module holds one robtarget per stop (the camera's pose in ``wobj0`` with
the camera as tool ``tCamera``), the visit order of the chosen schedule, and a
loop that moves to each stop with ``MoveJ`` and a ``fine`` zone, then
handshakes with the capture computer through two digital signals:
``doInPosition`` (set by the robot at a stop) and ``diCaptureDone`` (set by the
capture computer when the stop's images are on disk). ``nStop`` and ``nVisit``
are persistent so the capture computer can read which stop it is at.

Quaternions are ABB's scalar-first ``[q1=w, q2, q3, q4]``; confdata
``[cf1, cf4, cf6, cfx]`` comes from the planned joints.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from robogonio.frames import check_transform

__all__ = ["abb_quaternion", "confdata", "rapid_module"]


def abb_quaternion(A2B) -> np.ndarray:
    """Scalar-first unit quaternions ``(w, x, y, z)`` of transforms (..., 4, 4), w >= 0."""
    T = check_transform(A2B)
    q = Rotation.from_matrix(T.reshape(-1, 4, 4)[:, :3, :3]).as_quat(canonical=True)
    return q[:, [3, 0, 1, 2]].reshape((*T.shape[:-2], 4))


def _quadrant(q_rad) -> np.ndarray:
    return np.floor(np.degrees(q_rad) / 90.0 + 1e-9).astype(int)


def confdata(kin, joints) -> np.ndarray:
    """ABB confdata ``[cf1, cf4, cf6, cfx]`` of joints (n, 6), radians.

    ``cf1``, ``cf4``, ``cf6`` are the quadrants of J1, J4, J6 (quadrant 0 is
    0..90 deg, -1 is -90..0 deg). ``cfx`` = 4 * (wrist centre behind axis 1)
    + 2 * (wrist centre behind the lower arm) + (q5 < 0), ABB's numbering.

    Parameters
    ----------
    kin : robogonio.plan.kinematics.Kinematics
    joints : ndarray, shape (n, 6)
    """
    q = np.asarray(joints, dtype=float).reshape(-1, 6)
    T = kin.forward(q)
    wrist = T[:, :3, 3] - kin.params["c4"] * T[:, :3, 2]
    # Wrist centre in the arm plane of J1: x' along the arm, z up.
    x = np.cos(q[:, 0]) * wrist[:, 0] + np.sin(q[:, 0]) * wrist[:, 1]
    z = wrist[:, 2]
    behind_axis1 = x < 0
    # Lower arm from the J2 axis, leaning forward by q2 from vertical.
    lx, lz = np.sin(q[:, 1]), np.cos(q[:, 1])
    cross = lx * (z - kin.params["c1"]) - lz * (x - kin.params["a1"])
    behind_lower = cross > 0
    cfx = 4 * behind_axis1 + 2 * behind_lower + (q[:, 4] < 0)
    return np.stack([_quadrant(q[:, 0]), _quadrant(q[:, 3]), _quadrant(q[:, 5]), cfx], -1)


def _num(x: float) -> str:
    s = f"{x:.6f}".rstrip("0").rstrip(".")
    return "0" if s in ("-0", "") else s


def _robtarget(T, conf) -> str:
    p = T[:3, 3]
    q = abb_quaternion(T)
    return (
        f"[[{', '.join(_num(v) for v in p)}],[{', '.join(f'{v:.8f}' for v in q)}],"
        f"[{', '.join(str(int(c)) for c in conf)}],[9E9,9E9,9E9,9E9,9E9,9E9]]"
    )


def _header(name: str, n: int, n_visits: int, order: str, c2f) -> list[str]:
    """The module's head: what it is, the camera as its tool, the handshake's variables."""
    tool_q = abb_quaternion(c2f)
    return [
        f"MODULE {name}",
        f"    ! robogonio scan: {n} stops, {n_visits} visits, order {order}.",
        "    ! Generated from a checked plan: every target is reachable and outside the",
        "    ! keep-out volumes, and so is every MoveJ between consecutive visits.",
        "    ! Run first at reduced speed. Positions in mm in wobj0, quaternions [w,x,y,z].",
        "    PERS tooldata tCamera := [TRUE,[["
        + ", ".join(_num(v) for v in c2f[:3, 3])
        + "],["
        + ", ".join(f"{v:.8f}" for v in tool_q)
        + "]],[1.2,[0,0,60],[1,0,0,0],0,0,0]];",
        "    CONST speeddata vScan := [200,90,5000,1000];",
        "    PERS num nStop := 0;",
        "    PERS num nVisit := 0;",
        "    PERS num nFirstVisit := 1;",
    ]


def _targets(ik, conf) -> list[str]:
    """One robtarget per stop, with its joints in a comment."""
    n = len(ik.joints)
    lines = [f"    CONST robtarget pStop{{{n}}} := ["]
    for i in range(n):
        sep = "," if i < n - 1 else ""
        deg = ", ".join(f"{v:.3f}" for v in np.degrees(ik.joints[i]))
        lines.append(f"        {_robtarget(ik.cam2base[i], conf[i])}{sep}  ! stop {i}: q [{deg}]")
    return [*lines, "    ];"]


def _procedures(n_visits: int) -> list[str]:
    """The visit loop from ``nFirstVisit``, and the capture handshake at each visit."""
    return [
        "    PROC main()",
        "        ConfJ \\On;",
        "        ConfL \\On;",
        f"        FOR i FROM nFirstVisit TO {n_visits} DO",
        "            nVisit := i;",
        "            nStop := nVisits{i} - 1;",
        "            MoveJ pStop{nVisits{i}}, vScan, fine, tCamera \\WObj:=wobj0;",
        "            Capture;",
        "        ENDFOR",
        "    ENDPROC",
        "",
        "    PROC Capture()",
        "        ! Hand over to the capture computer and wait until the images are stored.",
        "        SetDO doInPosition, 1;",
        "        WaitDI diCaptureDone, 1 \\MaxTime:=600;",
        "        SetDO doInPosition, 0;",
        "        WaitDI diCaptureDone, 0 \\MaxTime:=60;",
        "    ENDPROC",
    ]


def rapid_module(
    plan, order: str | None = None, name: str = "robogonio_scan", visits=None, kind: str = ""
) -> str:
    """The RAPID module text of a checked plan.

    Parameters
    ----------
    plan : robogonio.plan.Plan
        A plan that passed reachability and safety checks (``plan.checked``).
    order : str, optional
        Schedule whose visit order the module follows; the plan's configured order
        by default.
    name : str
        Module name.
    visits : sequence of int, optional
        Stops in the order to visit them instead (a calibration kind's, checked here);
        ``kind`` names them in the header.

    The loop starts at the visit ``nFirstVisit`` (1 unless set on the controller), so that a
    resumed acquisition need not pass through the visits captured before.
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
    ik = plan.ik
    c2f = cfg.camera.cam2flange
    lines = _header(name, len(ik.joints), len(visits), order, c2f)
    lines += _targets(ik, confdata(plan.kinematics, ik.joints))
    lines.append(f"    CONST num nVisits{{{len(visits)}}} := [")
    for k in range(0, len(visits), 20):
        chunk = ", ".join(str(int(v) + 1) for v in visits[k : k + 20])
        lines.append(f"        {chunk}{',' if k + 20 < len(visits) else ''}")
    lines += ["    ];", "", *_procedures(len(visits)), "ENDMODULE", ""]
    return "\n".join(lines)
