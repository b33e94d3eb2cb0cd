"""The ABB driver at its protocol boundary: a fake motion-program client and RWS."""

import numpy as np
import pytest
from fake_devices import FakeController, ModuleController

from robogonio.plan.arms import kinematics_for
from robogonio.rig.abb_robot import ABBRobot, rws_credentials
from robogonio.rig.protocols import DeviceTimeout, HardwareFault, Robot


@pytest.fixture
def plan_q(coarse_plan):
    return coarse_plan.ik.joints


def _robot(cfg, q, **kw):
    kw.setdefault("start_deg", np.degrees(q[0]))  # a clear position: the first stop
    ctl = FakeController(
        kinematics_for(cfg.robot),
        **{k: kw.pop(k) for k in ("offset_deg", "stuck", "start_deg") if k in kw},
    )
    return ABBRobot(cfg, allowed=q, client=ctl, rws=ctl, poll_s=0.001, **kw), ctl


def test_moves_to_plan_targets_and_reports_like_the_twin(cfg, plan_q):
    pytest.importorskip("abb_motion_program_exec")
    robot, ctl = _robot(cfg, plan_q)
    assert isinstance(robot, Robot)
    robot.move_to_joints(plan_q[2])
    np.testing.assert_allclose(robot.joints(), plan_q[2], atol=1e-9)
    np.testing.assert_allclose(
        robot.flange_pose(), kinematics_for(cfg.robot).forward(plan_q[2]), atol=1e-6
    )
    assert len(ctl.programs) == 1 and robot.sent[0].startswith("MoveAbsJ [")


def test_refuses_unchecked_targets(cfg, plan_q):
    robot, ctl = _robot(cfg, plan_q)
    with pytest.raises(ValueError, match="not a checked one"):
        robot.move_to_joints(plan_q[2] + 0.01)
    assert not ctl.programs
    robot.allow(plan_q[2] + 0.01)
    pytest.importorskip("abb_motion_program_exec")
    robot.move_to_joints(plan_q[2] + 0.01)


def test_refuses_a_move_from_where_the_robot_stands_into_a_keep_out_volume(cfg, plan_q):
    from robogonio.plan.safety import SafetyError, check_moves

    kin = kinematics_for(cfg.robot)
    # Independent construction: the straight joint move from the zero pose crosses the arch.
    assert check_moves(kin, np.stack([np.zeros(6), plan_q[2]]), cfg)
    robot, ctl = _robot(cfg, plan_q, start_deg=np.zeros(6))
    with pytest.raises(SafetyError, match="Jog the robot to a clear position"):
        robot.move_to_joints(plan_q[2])
    assert not ctl.programs and not robot.sent


def test_pose_mismatch_and_timeout_are_faults(cfg, plan_q):
    pytest.importorskip("abb_motion_program_exec")
    robot, _ = _robot(cfg, plan_q, offset_deg=0.5)
    with pytest.raises(HardwareFault, match="joints"):
        robot.move_to_joints(plan_q[1])
    robot, ctl = _robot(cfg, plan_q, stuck=True, timeout_s=0.02)
    with pytest.raises(DeviceTimeout, match="not in position"):
        robot.move_to_joints(plan_q[1])
    assert ctl.stopped


def test_dry_run_logs_and_sends_nothing(cfg, plan_q, caplog):
    import logging

    caplog.set_level(logging.INFO)
    robot = ABBRobot(cfg, allowed=plan_q, dry_run=True)
    robot.move_to_joints(plan_q[0])
    assert "dry run" in caplog.text and robot.sent and robot.client is None
    np.testing.assert_allclose(robot.joints(), plan_q[0])


def test_credentials_from_the_environment_or_a_file_outside_git(tmp_path):
    assert rws_credentials({"ROBOGONIO_RWS_USER": "u", "ROBOGONIO_RWS_PASSWORD": "p"}) == ("u", "p")
    f = tmp_path / "rws.json"
    f.write_text('{"username": "lab", "password": "x"}')
    assert rws_credentials({"ROBOGONIO_RWS_CREDENTIALS": str(f)}) == ("lab", "x")
    (tmp_path / ".git").mkdir()
    with pytest.raises(ValueError, match="inside the git work tree"):
        rws_credentials({"ROBOGONIO_RWS_CREDENTIALS": str(f)})
    with pytest.raises(ValueError, match="no RWS credentials"):
        rws_credentials({})


def test_handshake_follows_the_module(cfg, plan_q):
    from robogonio.rig.abb_robot import HandshakeRobot

    kin = kinematics_for(cfg.robot)
    ctl = ModuleController(kin, np.degrees(plan_q[:3]))
    robot = HandshakeRobot(cfg, ctl, poll_s=0.001, timeout_s=0.05)
    assert isinstance(robot, Robot)
    for q in plan_q[:3]:
        robot.move_to_joints(q)
        np.testing.assert_allclose(robot.joints(), q, atol=1e-9)
    robot.finish()
    assert ctl.k == 3 and ctl.do == 0
    ctl = ModuleController(kin, np.degrees(plan_q[[0, 2]]))
    robot = HandshakeRobot(cfg, ctl, poll_s=0.001, timeout_s=0.05)
    robot.move_to_joints(plan_q[0])
    with pytest.raises(HardwareFault, match="not the one of this acquisition"):
        robot.move_to_joints(plan_q[1])
    ctl.do = 0
    robot = HandshakeRobot(cfg, ctl, poll_s=0.001, timeout_s=0.05)  # a new connection
    with pytest.raises(DeviceTimeout, match="not in position"):
        robot.move_to_joints(plan_q[2])


def test_handshake_resumes_through_the_visits_captured_before(cfg, plan_q):
    from robogonio.rig.abb_robot import HandshakeRobot

    kin = kinematics_for(cfg.robot)
    visits = plan_q[:5]
    # The module restarted from its first visit; stops 0 and 1 were captured before.
    ctl = ModuleController(kin, np.degrees(visits))
    robot = HandshakeRobot(cfg, ctl, poll_s=0.001, timeout_s=0.05, visits=visits)
    for q in visits[2:]:
        robot.move_to_joints(q)
        np.testing.assert_allclose(robot.joints(), q, atol=1e-9)
    assert robot.skipped == 2
    robot.finish()
    assert ctl.k == 5
    # Started from nFirstVisit = 3 while stop 1 is still to capture: a fault, not a skip.
    ctl = ModuleController(kin, np.degrees(visits[2:]))
    robot = HandshakeRobot(cfg, ctl, poll_s=0.001, timeout_s=0.05, visits=visits)
    with pytest.raises(HardwareFault, match="started past"):
        robot.move_to_joints(visits[1])
    assert ctl.k == 0  # nothing released


def test_an_interrupted_wait_stops_the_robot(cfg, plan_q, monkeypatch):
    import robogonio.rig.abb_robot as abb

    pytest.importorskip("abb_motion_program_exec")
    robot, ctl = _robot(cfg, plan_q, stuck=True)

    def interrupt(_):  # Ctrl-C while the robot moves
        raise KeyboardInterrupt

    monkeypatch.setattr(abb.time, "sleep", interrupt)
    with pytest.raises(KeyboardInterrupt):
        robot.move_to_joints(plan_q[1])
    assert ctl.stopped
