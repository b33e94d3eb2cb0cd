"""What the acquisition relies on from each rig Protocol, checked on any implementation: the
twin's devices and every real driver (behind its stand-in) pass the same checks.
"""

import numpy as np
import pytest

from robogonio.rig.protocols import Camera, Frame, Lights, Robot


def check_lights(lights):
    """What the acquisition relies on, for any implementation of the Protocol."""
    assert isinstance(lights, Lights)
    assert lights.state() is None
    lights.on(3)
    assert lights.state() == 3
    lights.on(5)
    assert lights.state() == 5
    lights.all_off()
    assert lights.state() is None
    with pytest.raises(ValueError, match="bulb index"):
        lights.on(lights.count)


def check_robot(robot, targets, kin, joint_tol=1e-6, pose_tol_mm=1e-3):
    """Moves to each target (n, 6); the reported joints are the target and the reported
    flange pose is the rig's kinematics at the reported joints.
    """
    assert isinstance(robot, Robot)
    for q in targets:
        robot.move_to_joints(q)
        got = np.asarray(robot.joints(), float)
        assert got.shape == (6,)
        np.testing.assert_allclose(got, q, atol=joint_tol)
        T = np.asarray(robot.flange_pose(), float)
        assert T.shape == (4, 4)
        np.testing.assert_allclose(T[3], [0, 0, 0, 1])
        np.testing.assert_allclose(T[:3, :3] @ T[:3, :3].T, np.eye(3), atol=1e-6)
        np.testing.assert_allclose(T[:3, 3], kin.forward(got)[:3, 3], atol=pose_tol_mm)
    with pytest.raises(ValueError, match="shape"):
        robot.move_to_joints(np.zeros(5))


def check_camera(camera, exposure_s=0.01):
    """A frame of the announced shape and type, in [0, saturation], at the set exposure."""
    assert isinstance(camera, Camera)
    h, w = camera.shape
    assert 0 <= camera.black_level_dn < camera.saturation <= 65535
    camera.set_exposure(exposure_s)
    f = camera.capture()
    assert isinstance(f, Frame)
    assert f.image.shape == (h, w, 3) and f.image.dtype == np.uint16
    assert f.image.max() <= camera.saturation
    assert f.exposure_s == pytest.approx(exposure_s, rel=1e-3)
    assert (f.black_level_dn, f.saturation) == (camera.black_level_dn, camera.saturation)
    # The same frame in two calls: the exposure, then its readout.
    assert isinstance(camera.triggered, bool)
    camera.trigger()
    g = camera.fetch()
    assert g.image.shape == f.image.shape and g.exposure_s == f.exposure_s
    with pytest.raises(ValueError, match="exposure"):
        camera.set_exposure(0.0)
    return f
