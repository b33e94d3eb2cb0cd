"""The ABB driver with the real client libraries, against replayed RWS HTTP exchanges."""

import numpy as np
import pytest

from robogonio.plan.arms import kinematics_for
from robogonio.rig.protocols import DeviceTimeout, HardwareFault, Robot

pytest.importorskip("abb_motion_program_exec")
pytest.importorskip("abb_robot_client")

from rws_replay import (
    PROGRAM,
    Exchange,
    ReplayController,
    decode_move_abs_j,
    execution,
    motion_start,
    reads,
    signal,
)

from robogonio.rig.abb_robot import ABBRobot, HandshakeRobot, open_rws

USER, PASSWORD = "robogonio", "s3cret"


@pytest.fixture
def plan_q(coarse_plan):
    return coarse_plan.ik.joints


def _robot(cfg, url, plan_q, password=PASSWORD, **kw):
    rws = open_rws(url, request_timeout_s=2.0, credentials=(USER, password))
    return ABBRobot(cfg, allowed=plan_q, rws=rws, poll_s=0.001, **kw)


def test_a_move_is_the_documented_exchange(cfg, plan_q):
    kin = kinematics_for(cfg.robot)
    here, target = np.degrees(plan_q[0]), np.degrees(plan_q[3])
    script = [
        reads(here, kin.forward(plan_q[0]))[0],  # where the robot stands: the move is checked
        *motion_start(),
        Exchange("GET", "/rw/rapid/execution", body=execution("running"), times=3),
        Exchange("GET", "/rw/rapid/execution", body=execution("stopped")),
        *reads(target, kin.forward(plan_q[3])),  # verification
    ]
    with ReplayController(script, USER, PASSWORD) as ctl:
        robot = _robot(cfg, ctl.url, plan_q)
        assert isinstance(robot, Robot)
        robot.move_to_joints(plan_q[3])
        ctl.check()
        n = len(ctl.requests)
        # Standing still after a verified move: the reads are the verified ones, no requests.
        np.testing.assert_allclose(robot.joints(), plan_q[3], atol=1e-6)
        np.testing.assert_allclose(robot.flange_pose(), kin.forward(plan_q[3]), atol=1e-4)
        assert len(ctl.requests) == n
        (program,) = ctl.uploads()
    assert ctl.requests[1].path == "/ctrl/$RAMDISK"
    assert any(r.path == PROGRAM for r in ctl.requests)
    joints, speed, fine = decode_move_abs_j(program)
    np.testing.assert_allclose(joints, target, atol=1e-4)  # float32 on the wire
    assert fine
    tcp, ori = robot.speed
    np.testing.assert_allclose(speed[:2], [tcp, ori], rtol=1e-6)
    assert tcp <= cfg.hardware.max_tcp_mm_s


def test_reads_are_scalar_first_quaternions_in_mm(cfg, plan_q):
    kin = kinematics_for(cfg.robot)
    T = kin.forward(plan_q[5])
    with ReplayController(reads(np.degrees(plan_q[5]), T), USER, PASSWORD) as ctl:
        robot = _robot(cfg, ctl.url, plan_q)
        np.testing.assert_allclose(robot.joints(), plan_q[5], atol=1e-7)
        np.testing.assert_allclose(robot.flange_pose(), T, atol=1e-5)
        ctl.check()


def test_wrong_credentials_are_a_fault(cfg, plan_q):
    with ReplayController(reads(np.zeros(6), np.eye(4)), USER, PASSWORD) as ctl:
        robot = _robot(cfg, ctl.url, plan_q, password="wrong")
        with pytest.raises(HardwareFault, match="reading the joints"):
            robot.joints()


def test_motors_off_is_refused_before_anything_is_uploaded(cfg, plan_q):
    kin = kinematics_for(cfg.robot)
    script = [reads(np.degrees(plan_q[0]), kin.forward(plan_q[0]))[0], *motion_start("motoroff")]
    with ReplayController(script, USER, PASSWORD) as ctl:
        robot = _robot(cfg, ctl.url, plan_q)
        with pytest.raises(HardwareFault, match="motoron"):
            robot.move_to_joints(plan_q[1])
        ctl.check()
        assert not ctl.uploads()


def test_a_move_that_never_ends_is_stopped(cfg, plan_q):
    kin = kinematics_for(cfg.robot)
    script = [
        reads(np.degrees(plan_q[0]), kin.forward(plan_q[0]))[0],
        *motion_start(),
        Exchange("GET", "/rw/rapid/execution", body=execution("running"), times=None),
        Exchange("POST", "/rw/rapid/execution?action=stop", status=204),
    ]
    with ReplayController(script, USER, PASSWORD) as ctl:
        robot = _robot(cfg, ctl.url, plan_q, timeout_s=0.05)
        with pytest.raises(DeviceTimeout, match="not in position"):
            robot.move_to_joints(plan_q[1])
        ctl.check()
        assert ctl.requests[-1].body == b"stopmode=stop"


def test_a_controller_that_is_gone_is_a_timeout(cfg, plan_q):
    ctl = ReplayController([])
    url = ctl.url
    ctl.server.server_close()  # nothing listens there any more
    robot = _robot(cfg, url, plan_q)
    with pytest.raises(DeviceTimeout, match="no answer"):
        robot.joints()


def test_handshake_over_http(cfg, plan_q):
    kin = kinematics_for(cfg.robot)
    q = plan_q[2]
    base = "/rw/iosystem/signals/Local/DRV_1/"
    script = [
        Exchange("GET", base + "doInPosition", body=signal("doInPosition", 0), times=2),
        Exchange("GET", base + "doInPosition", body=signal("doInPosition", 1)),
        *reads(np.degrees(q), kin.forward(q)),  # read once on arrival, then held
        Exchange("POST", base + "diCaptureDone?action=set", status=204),
        Exchange("GET", base + "doInPosition", body=signal("doInPosition", 0)),
        Exchange("POST", base + "diCaptureDone?action=set", status=204),
    ]
    with ReplayController(script, USER, PASSWORD) as ctl:
        rws = open_rws(ctl.url, request_timeout_s=2.0, credentials=(USER, PASSWORD))
        robot = HandshakeRobot(cfg, rws, poll_s=0.001, timeout_s=2.0)
        robot.move_to_joints(q)
        for _ in range(3):  # the acquisition's reads at the stop cost no requests
            robot.joints(), robot.flange_pose()
        robot.finish()
        ctl.check()
        sets = [r.body for r in ctl.requests if r.method == "POST"]
    assert sets == [b"lvalue=1", b"lvalue=0"]


def test_cell_check_reads_the_controller_state_and_mode(cfg, plan_q, coarse_plan):
    from rws_replay import ctrlstate, state

    from robogonio.rig.check import check_cell

    kin = kinematics_for(cfg.robot)
    q = plan_q[0]
    script = [
        *reads(np.degrees(q), kin.forward(q)),
        Exchange("GET", "/rw/panel/ctrlstate", body=ctrlstate("motoroff")),
        Exchange("GET", "/rw/panel/opmode", body=state({"_type": "pnl-opmode", "opmode": "MANR"})),
    ]
    with ReplayController(script, USER, PASSWORD) as ctl:
        robot = _robot(cfg, ctl.url, plan_q)
        report = check_cell(cfg, robot, None, None, plan=coarse_plan)
        ctl.check()
    text = report.lines()
    assert not report.ok  # no program runs with the motors off
    assert any("fault" in t and "controller state: motoroff" in t for t in text)
    assert any("warning" in t and "operation mode: MANR" in t for t in text)
    assert report.values["robot_joints_deg"] == pytest.approx(np.degrees(q).round(3).tolist())
    assert not ctl.uploads()  # nothing moved
