import dataclasses
import re

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from robogonio.plan.rapid import abb_quaternion, confdata, rapid_module

ROBTARGET = re.compile(r"\[\[([^\]]+)\],\[([^\]]+)\],\[([^\]]+)\],\[9E9")


def test_robtargets_are_scalar_first_unit_quaternions_of_the_camera(default_plan):
    text = rapid_module(default_plan)
    rows = ROBTARGET.findall(text.split("CONST robtarget")[1])
    assert len(rows) == len(default_plan.stops)
    for i, (pos, quat, conf) in enumerate(rows):
        p = np.array([float(v) for v in pos.split(",")])
        q = np.array([float(v) for v in quat.split(",")])
        assert np.linalg.norm(q) == pytest.approx(1.0, abs=1e-7)
        T = default_plan.ik.cam2base[i]
        np.testing.assert_allclose(p, T[:3, 3], atol=1e-5)
        R = Rotation.from_quat(q, scalar_first=True).as_matrix()
        np.testing.assert_allclose(R, T[:3, :3], atol=1e-7)
        cf = [int(v) for v in conf.split(",")]
        qdeg = np.degrees(default_plan.ik.joints[i])
        assert cf[:3] == [int(np.floor(qdeg[j] / 90 + 1e-9)) for j in (0, 3, 5)]
    assert "MODULE robogonio_scan" in text and text.rstrip().endswith("ENDMODULE")
    assert "MoveJ pStop{nVisits{i}}, vScan, fine, tCamera" in text


def test_tool_is_the_camera_mounting(default_plan):
    text = rapid_module(default_plan)
    m = re.search(r"tooldata tCamera := \[TRUE,\[\[([^\]]+)\],\[([^\]]+)\]\]", text)
    np.testing.assert_allclose([float(v) for v in m.group(1).split(",")], [0, 0, 120])
    np.testing.assert_allclose([float(v) for v in m.group(2).split(",")], [1, 0, 0, 0])


def test_abb_quaternion_scalar_first():
    T = np.eye(4)
    T[:3, :3] = Rotation.from_euler("y", 90, degrees=True).as_matrix()
    np.testing.assert_allclose(abb_quaternion(T), [np.sqrt(0.5), 0, np.sqrt(0.5), 0])


def test_confdata_encodes_the_eight_branches(default_plan):
    """Slot s = 4 wrist_flip + 2 shoulder + elbow of the IK; cfx bits: 4 behind axis 1,
    2 behind the lower arm, 1 negative q5. Every branch of a pose gets its own cfx.
    """
    kin = default_plan.kinematics
    T = default_plan.ik.flange2base[100:101]
    br = kin.branches(T)[0]
    ok = ~np.isnan(br).any(axis=1)
    cf = confdata(kin, br[ok])
    slots = np.flatnonzero(ok)
    assert len(set(cf[:, 3])) == len(slots)
    np.testing.assert_array_equal(cf[:, 3] & 1, br[ok, 4] < 0)
    np.testing.assert_array_equal((cf[:, 3] >> 2) & 1, (slots >> 1) & 1)


def test_confdata_home_pose(default_plan):
    q = np.radians([[0, 0, 0, 0, 30, 0], [0, 0, 0, 0, -30, 0], [100, 0, 0, -100, 30, 200]])
    cf = confdata(default_plan.kinematics, q)
    np.testing.assert_array_equal(cf, [[0, 0, 0, 0], [0, 0, 0, 1], [1, -2, 2, 0]])


def test_unchecked_plan_is_refused(default_plan):
    with pytest.raises(ValueError, match="not checked"):
        rapid_module(dataclasses.replace(default_plan, checked=False))


def test_module_of_a_calibration_kind_visits_its_stops_from_nfirstvisit(coarse_plan):
    from robogonio.acquire import kind_visits

    visits = kind_visits(coarse_plan, "mirror")
    text = rapid_module(coarse_plan, visits=visits, kind="mirror")
    assert f"{len(visits)} visits, order mirror" in text
    body = text.split("CONST num nVisits")[1].split("];")[0]
    listed = [int(v) for v in re.findall(r"\d+", body.split(":=")[1])]
    assert listed == (visits + 1).tolist()  # RAPID arrays are 1-based
    assert "PERS num nFirstVisit := 1;" in text
    assert f"FOR i FROM nFirstVisit TO {len(visits)} DO" in text
    with pytest.raises(ValueError, match="stops of the plan"):
        rapid_module(coarse_plan, visits=[0, len(coarse_plan.stops)])
