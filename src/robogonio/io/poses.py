"""Robot pose files as robot controllers export them: one flange-to-base pose per line.

``read_robot_poses(path, fmt, units)`` gives ``flange2base`` (n, 4, 4) in mm, and the name
of each pose when its line starts with one (an image's name, to pair poses and images by
name rather than by order). Blank lines and lines starting with ``#`` are skipped; numbers
may be separated by spaces, tabs, commas, semicolons or brackets.

=================  ===========================================================================
format             one line
=================  ===========================================================================
``matrix``         16 numbers: the 4x4 flange-to-base matrix, row by row
``xyz-quat-wxyz``  x y z qw qx qy qz (scalar-first quaternion)
``xyz-quat-xyzw``  x y z qx qy qz qw (scalar-last quaternion)
``abb-robtarget``  ``[[x,y,z],[q1,q2,q3,q4],...]``: ABB's robtarget, q1 the scalar (the rest
                   of the robtarget, confdata and external axes, is ignored)
``kuka-xyzabc``    X Y Z A B C: KUKA's frame, A about z, then B about y', then C about x''
                   (intrinsic z-y'-x''), degrees
``ur-rotvec``      x y z rx ry rz: Universal Robots' pose, a rotation vector in radians
=================  ===========================================================================

Translations are in ``units`` (``mm`` or ``m``); a file in mm whose translations are all
under 5 mm is refused as probably in metres.
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from robogonio.frames import check_transform, transform_from_rotation

__all__ = ["POSE_FORMATS", "read_robot_poses"]

#: Each format, and how many numbers a line holds (at least).
POSE_FORMATS = {
    "matrix": 16,
    "xyz-quat-wxyz": 7,
    "xyz-quat-xyzw": 7,
    "abb-robtarget": 7,
    "kuka-xyzabc": 6,
    "ur-rotvec": 6,
}
UNITS = {"mm": 1.0, "m": 1000.0}
#: A quaternion whose norm is off by more than this is not a rotation (rounding aside).
QUAT_NORM_TOL = 1e-3
#: A matrix's rotation block may depart this far from orthonormal (printed decimals).
MATRIX_TOL = 1e-4
_NUMBER = re.compile(r"[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?")
#: A NaN or an infinity written out (which ``_NUMBER`` would skip, miscounting the line).
_NOT_A_NUMBER = re.compile(r"(?i)(?<![a-z])[-+]?(?:nan|inf(?:inity)?)(?![a-z])")


def _split(line: str) -> tuple[str | None, list[float]]:
    """A line's leading name (if it starts with a non-number) and its numbers."""
    text = line.strip()
    name = None
    first = re.split(r"[\s,;]+", text, maxsplit=1)[0].strip("[]")
    if first and not _NUMBER.fullmatch(first):
        name, text = first, text[len(first) :]
    return name, [float(v) for v in _NUMBER.findall(text)]


def _rotation(fmt: str, v: list[float], where: str) -> Rotation:
    if fmt in ("xyz-quat-wxyz", "abb-robtarget", "xyz-quat-xyzw"):
        q = np.array(v[3:7])
        if fmt != "xyz-quat-xyzw":
            q = q[[1, 2, 3, 0]]  # scalar-first to scipy's scalar-last
        norm = float(np.linalg.norm(q))
        if abs(norm - 1) > QUAT_NORM_TOL:
            raise ValueError(
                f"{where}: quaternion of norm {norm:.4f}, not a rotation (is the format "
                f"{fmt!r} the file's? scalar first and scalar last are easily swapped)"
            )
        return Rotation.from_quat(q / norm)
    if fmt == "kuka-xyzabc":
        return Rotation.from_euler("ZYX", v[3:6], degrees=True)
    return Rotation.from_rotvec(v[3:6])  # ur-rotvec


def read_robot_poses(path, fmt: str = "matrix", units: str = "mm"):
    """``flange2base`` (n, 4, 4) in mm and the names (None where a line has none)."""
    if fmt not in POSE_FORMATS:
        raise ValueError(f"pose format must be one of {sorted(POSE_FORMATS)}, got {fmt!r}")
    if units not in UNITS:
        raise ValueError(f"units must be one of {sorted(UNITS)}, got {units!r}")
    path = Path(path)
    try:
        lines = path.read_text().splitlines()
    except (OSError, UnicodeDecodeError) as exc:
        raise ValueError(f"{path}: not a readable pose file ({exc})") from exc
    poses, names = [], []
    for k, line in enumerate(lines, start=1):
        if not line.strip() or line.lstrip().startswith("#"):
            continue
        where = f"{path}: line {k}"
        name, v = _split(line)
        odd = _NOT_A_NUMBER.search(line if name is None else line.split(name, 1)[1])
        if odd:
            raise ValueError(f"{where}: {odd.group(0)!r} is not a number a robot pose can hold")
        need = POSE_FORMATS[fmt]
        if len(v) < need or (fmt == "matrix" and len(v) != 16):
            raise ValueError(f"{where}: {len(v)} numbers, a {fmt!r} pose has {need}")
        if fmt == "matrix":  # printed to a few decimals: checked loosely, then made exact
            T = check_transform(np.array(v, float).reshape(4, 4), where, tol=MATRIX_TOL)
            T = transform_from_rotation(Rotation.from_matrix(T[:3, :3]), T[:3, 3])
        else:
            T = transform_from_rotation(_rotation(fmt, v, where), v[:3])
        T = T.copy()
        T[:3, 3] *= UNITS[units]
        poses.append(T)
        names.append(name)
    if not poses:
        raise ValueError(f"{path}: no poses")
    F = np.array(poses)
    if units == "mm" and np.linalg.norm(F[:, :3, 3], axis=1).max() < 5.0:
        raise ValueError(
            f"{path}: every translation is under 5 mm: the poses look like metres (--units m)"
        )
    return F, names
