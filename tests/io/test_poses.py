"""Robot pose files in the forms controllers export, each read against an independent
construction of the same pose (rotation matrices written out by hand).
"""

from pathlib import Path

import numpy as np
import pytest

from robogonio.io.poses import POSE_FORMATS, read_robot_poses

KUKA = Path(__file__).parents[1] / "data" / "kuka_2" / "RobotPosesVec.txt"


def rz(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])


def ry(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])


def rx(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[1, 0, 0], [0, c, -s], [0, s, c]])


def rodrigues(v):
    theta = np.linalg.norm(v)
    k = v / theta
    K = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + np.sin(theta) * K + (1 - np.cos(theta)) * K @ K


def pose(R, t):
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = R, t
    return T


AXIS = np.array([0.3, -0.5, 0.8]) / np.linalg.norm([0.3, -0.5, 0.8])
ANGLE = 1.1
T_MM = np.array([612.5, -140.25, 433.0])
R = rodrigues(AXIS * ANGLE)
W, XYZ = np.cos(ANGLE / 2), np.sin(ANGLE / 2) * AXIS


def fmt(v):
    return " ".join(f"{x:.12g}" for x in v)


LINES = {
    "matrix": fmt(pose(R, T_MM).ravel()),
    "xyz-quat-wxyz": fmt([*T_MM, W, *XYZ]),
    "xyz-quat-xyzw": fmt([*T_MM, *XYZ, W]),
    "abb-robtarget": "[["
    + ",".join(f"{x:.12g}" for x in T_MM)
    + "],["
    + ",".join(f"{x:.12g}" for x in (W, *XYZ))
    + "],[0,0,0,0],[9E9,9E9,9E9,9E9,9E9,9E9]]",
    "ur-rotvec": fmt([*T_MM, *(AXIS * ANGLE)]),
}


@pytest.mark.parametrize("form", sorted(LINES))
def test_every_format_gives_the_same_pose(form, tmp_path):
    p = tmp_path / "poses.txt"
    p.write_text("# exported\n\n" + LINES[form] + "\n" + LINES[form] + "\n")
    F, names = read_robot_poses(p, form)
    assert F.shape == (2, 4, 4) and names == [None, None]
    np.testing.assert_allclose(F[0], pose(R, T_MM), atol=1e-9)


def test_kuka_abc_is_z_then_y_then_x_intrinsic(tmp_path):
    a, b, c = 35.0, -20.0, 170.0
    p = tmp_path / "kuka.txt"
    p.write_text(fmt([*T_MM, a, b, c]) + "\n")
    F, _ = read_robot_poses(p, "kuka-xyzabc")
    expect = rz(np.radians(a)) @ ry(np.radians(b)) @ rx(np.radians(c))
    np.testing.assert_allclose(F[0, :3, :3], expect, atol=1e-12)


def test_names_units_and_mistakes(tmp_path):
    p = tmp_path / "named.txt"
    p.write_text(f"im_01.png {LINES['xyz-quat-wxyz']}\nim_02.png, {LINES['xyz-quat-wxyz']}\n")
    F, names = read_robot_poses(p, "xyz-quat-wxyz")
    assert names == ["im_01.png", "im_02.png"]
    metres = fmt([*(T_MM / 1000), W, *XYZ])
    p.write_text(metres + "\n")
    with pytest.raises(ValueError, match="look like metres"):
        read_robot_poses(p, "xyz-quat-wxyz")
    F, _ = read_robot_poses(p, "xyz-quat-wxyz", units="m")
    np.testing.assert_allclose(F[0, :3, 3], T_MM, atol=1e-9)
    p.write_text(fmt([*T_MM, 0.9, 0.1, 0.1, 0.1]) + "\n")  # not a unit quaternion
    with pytest.raises(ValueError, match="line 1: quaternion of norm"):
        read_robot_poses(p, "xyz-quat-wxyz")
    p.write_text(fmt(T_MM) + "\n")
    with pytest.raises(ValueError, match="3 numbers"):
        read_robot_poses(p, "ur-rotvec")
    with pytest.raises(ValueError, match="pose format must be one of"):
        read_robot_poses(p, "fanuc")
    assert set(POSE_FORMATS) >= set(LINES) | {"kuka-xyzabc"}


def test_the_real_kuka_file(tmp_path):
    F, _ = read_robot_poses(KUKA, "matrix", units="m")
    assert F.shape == (28, 4, 4)
    assert 500 < np.linalg.norm(F[0, :3, 3]) < 2000  # a real flange, in mm
    R = F[:, :3, :3]
    np.testing.assert_allclose(
        R @ np.swapaxes(R, 1, 2), np.broadcast_to(np.eye(3), R.shape), atol=1e-12
    )


@pytest.mark.parametrize("odd", ["nan", "NaN", "-inf", "Infinity"])
def test_a_pose_with_a_value_that_is_not_a_number_is_named_so(odd, tmp_path):
    """A NaN or an infinity is named as such, not miscounted as a line of 15 numbers."""
    values = [1, 0, 0, 100, 0, 1, 0, 0, 0, 0, 1, 500, 0, 0, 0, 1]
    line = " ".join(str(v) for v in values[:3]) + f" {odd} " + " ".join(map(str, values[4:]))
    p = tmp_path / "poses.txt"
    p.write_text(f"im_01.png {line}\n")
    with pytest.raises(ValueError, match=f"line 1: '{odd}' is not a number"):
        read_robot_poses(p, "matrix")
    p.write_text("nan_view.png " + " ".join(map(str, values)) + "\n")  # a name may say nan
    F, names = read_robot_poses(p, "matrix")
    assert names == ["nan_view.png"] and F[0][0, 3] == 100
