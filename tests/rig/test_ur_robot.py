"""The Universal Robots driver over ur-rtde's interfaces, a simulated controller behind them
(``rtde_fake``): the documented exchange of a move, and a refused pose, a protective stop,
a lost connection and an arm that ends off its target, each stopping the arm with a clear
error; the driver chosen from the rig.
"""

import json

import numpy as np
import pytest
from rtde_fake import TwinRTDE

from robogonio.config import default_config
from robogonio.plan import make_plan
from robogonio.plan.arms import config_for_arm, kinematics_for
from robogonio.rig.protocols import DeviceTimeout, HardwareFault, Robot
from robogonio.rig.safe_robot import SafeRobot
from robogonio.rig.sim.twin import TwinParams, make_twin
from robogonio.rig.ur_robot import URRobot


@pytest.fixture(scope="module")
def ur():
    cfg = config_for_arm(default_config(), "ur5e")
    return cfg, make_plan(cfg, step_deg=30)


def _robot(cfg, plan, **faults):
    twin = make_twin(cfg, seed=1, params=TwinParams(scale=0.02))
    twin.robot.move_to_joints(plan.ik.joints[0])  # the arm stands at the first stop
    ctl = TwinRTDE(twin, **faults)
    robot = URRobot(cfg, allowed=plan.ik.joints, control=ctl.control, receive=ctl.receive,
                    poll_s=0.0)  # fmt: skip
    return robot, ctl, twin


def test_a_move_is_the_documented_exchange(ur):
    cfg, plan = ur
    robot, ctl, twin = _robot(cfg, plan)
    assert isinstance(robot, Robot) and isinstance(robot, SafeRobot)
    assert ctl.named("setTcp") == [([0.0, 0.0, 0.12, 0.0, 0.0, 0.0],)]  # the camera, m
    assert ctl.named("setPayload") == [(1.2, [0.0, 0.0, 0.06])]
    q = plan.ik.joints[1]
    robot.move_to_joints(q)
    (args,) = ctl.named("moveJ")
    np.testing.assert_allclose(args[0], q)
    r = cfg.robot
    assert args[1] == pytest.approx(np.radians(min(r.axis_speed_deg_s)) * r.speed_fraction)
    assert args[3] is True  # asynchronous: polled, stoppable
    # The controller was asked about the joints and the camera's pose before the move.
    order = [n for _, n, _ in ctl.calls]
    assert order.index("isPoseWithinSafetyLimits") < order.index("moveJ")
    tcp = ctl.named("isPoseWithinSafetyLimits")[0][0]
    cam = kinematics_for(cfg.robot).forward(q) @ cfg.camera.cam2flange
    np.testing.assert_allclose(np.array(tcp[:3]) * 1000, cam[:3, 3], atol=1e-6)
    np.testing.assert_allclose(robot.joints(), q, atol=1e-9)
    np.testing.assert_allclose(robot.flange_pose(), twin.robot.flange_pose(), atol=1e-6)


def test_a_refused_pose_moves_nothing(ur):
    cfg, plan = ur
    robot, ctl, _ = _robot(cfg, plan, refuse_pose=True)
    with pytest.raises(HardwareFault, match="safety limits refuse the camera pose"):
        robot.move_to_joints(plan.ik.joints[1])
    assert not ctl.named("moveJ")


def test_a_protective_stop_stops_the_scan(ur):
    cfg, plan = ur
    robot, ctl, _ = _robot(cfg, plan, protective_at=0)
    with pytest.raises(HardwareFault, match="a protective stop during moveJ"):
        robot.move_to_joints(plan.ik.joints[1])
    assert ctl.named("stopJ")
    with pytest.raises(HardwareFault, match="held by a protective stop"):
        robot.move_to_joints(plan.ik.joints[2])  # refused until it is cleared


def test_a_lost_connection_is_a_timeout_and_stops_the_arm(ur):
    cfg, plan = ur
    robot, ctl, _ = _robot(cfg, plan, lost_at=0)
    with pytest.raises(DeviceTimeout, match="did not answer"):
        robot.move_to_joints(plan.ik.joints[1])
    assert ctl.named("stopJ")


def test_an_arm_off_its_target_is_a_fault(ur):
    cfg, plan = ur
    robot, _, _ = _robot(cfg, plan, off_deg=0.05)
    with pytest.raises(HardwareFault, match="deg from the target"):
        robot.move_to_joints(plan.ik.joints[1])


def test_an_unchecked_target_is_refused_before_anything_is_sent(ur):
    cfg, plan = ur
    robot, ctl, _ = _robot(cfg, plan)
    with pytest.raises(ValueError, match="not a checked one"):
        robot.move_to_joints(plan.ik.joints[1] + 0.01)
    assert not ctl.named("moveJ") and not ctl.named("isPoseWithinSafetyLimits")


def test_freedrive_and_the_driver_chosen_from_the_rig(ur):
    import dataclasses

    from robogonio.rig.connect import robot_driver

    cfg, plan = ur
    robot, ctl, _ = _robot(cfg, plan)
    with robot.freedrive():
        assert ctl.named("freedriveMode") and not ctl.named("endFreedriveMode")
    assert ctl.named("endFreedriveMode")
    assert robot_driver(cfg).name == "ur-rtde"
    assert robot_driver(default_config()).name == "abb-rws"
    wrong = cfg.replace(hardware=dataclasses.replace(cfg.hardware, robot="abb-rws"))
    with pytest.raises(ValueError, match='robot = "ur-rtde"'):
        robot_driver(wrong)


def test_the_urscript_program_is_the_plan(ur):
    from robogonio.plan.urscript import urscript_program

    cfg, plan = ur
    text = urscript_program(plan)
    visits = plan.schedules[cfg.schedule.order].robot_visits()
    moves = [line for line in text.splitlines() if line.strip().startswith("movej(")]
    assert len(moves) == len(visits) and text.count("capture(") == len(visits) + 1
    first = np.array(json.loads(moves[0].split("movej(")[1].split("], a=")[0] + "]"))
    np.testing.assert_allclose(first, plan.ik.joints[visits[0]], atol=1e-7)
    assert "set_tcp(p[0, 0, 0.12, 0, 0, 0])" in text and text.rstrip().endswith("robogonio_scan()")


def test_rig_freedrive_frees_the_arm_until_enter(ur, monkeypatch, capsys, tmp_path):
    import robogonio.rig.ur_robot as ur_robot
    from robogonio.cli import main
    from robogonio.config import render_toml

    cfg, plan = ur
    _, ctl, _ = _robot(cfg, plan)
    monkeypatch.setattr(ur_robot, "open_rtde", lambda host: (ctl.control, ctl.receive))
    monkeypatch.setattr("builtins.input", lambda prompt: "")
    rig = tmp_path / "rig.toml"
    rig.write_text(render_toml(cfg))
    assert main(["rig", "freedrive", "--config", str(rig)]) == 0
    assert ctl.named("freedriveMode") and ctl.named("endFreedriveMode")
    assert "held at" in capsys.readouterr().out
    assert main(["rig", "freedrive"]) == 2  # the ABB's driver has none
