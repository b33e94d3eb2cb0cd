"""The twin's devices and the real drivers pass the same Protocol checks (the real drivers
behind their stand-ins at the protocol boundary; see fake_devices.py).
"""

import numpy as np
import pytest
from fake_devices import (
    Board,
    FakeAcquirer,
    FakeController,
    FakeHarvester,
    ModuleController,
    bayer_frame,
    viky_cti,
)
from interface_checks import check_camera, check_lights, check_robot

from robogonio.plan.arms import kinematics_for
from robogonio.rig.sim.twin import TwinParams, make_twin

#: One worker runs this module: its module fixtures are built once.
pytestmark = pytest.mark.xdist_group("test_interfaces")


@pytest.fixture(scope="module")
def twin(cfg):
    return make_twin(cfg, "material", "lambertian", seed=1, params=TwinParams(scale=0.02))


@pytest.fixture
def targets(coarse_plan):
    return coarse_plan.ik.joints[[0, 4, 9]]


def test_robots(cfg, coarse_plan, twin, targets):
    from robogonio.rig.abb_robot import ABBRobot, HandshakeRobot

    kin = kinematics_for(cfg.robot)
    check_robot(twin.robot, targets, kin)
    pytest.importorskip("abb_motion_program_exec")
    ctl = FakeController(kin, start_deg=np.degrees(targets[0]))
    abb = ABBRobot(cfg, allowed=coarse_plan.ik.joints, client=ctl, rws=ctl, poll_s=0.001)
    check_robot(abb, targets, kin)
    dry = ABBRobot(cfg, allowed=coarse_plan.ik.joints, dry_run=True)
    check_robot(dry, targets, kin)
    module = ModuleController(kin, np.degrees(targets))
    follower = HandshakeRobot(cfg, module, poll_s=0.001, timeout_s=0.5, visits=targets)
    check_robot(follower, targets, kin)


def test_cameras(twin):
    from robogonio.rig.genicam_camera import GenICamCamera

    f = check_camera(twin.camera)
    check_camera(
        GenICamCamera(
            "fake.cti",
            bits=14,
            black_level_dn=64.0,
            harvester=FakeHarvester(FakeAcquirer([bayer_frame(v) for v in (100, 200, 300, 400)])),
        )
    )
    assert f.image.mean() > 0
    cti = viky_cti()
    if cti is None:
        pytest.skip("this genicam wheel ships no simulated producer")
    with GenICamCamera(cti, bits=14, black_level_dn=0.0) as cam:
        check_camera(cam)


def test_lights(twin):
    from robogonio.rig.serial_lights import SerialLights

    check_lights(twin.lights)
    board = Board()
    check_lights(SerialLights(board, 13))
    assert board.mask == 0
    check_lights(SerialLights("loop://", 13, dry_run=True))
