import numpy as np
import pytest

from robogonio.config import RobotConfig
from robogonio.plan.arms import kinematics_for
from robogonio.plan.kinematics import (
    FK_CHECK_TOL_MM,
    UnreachableError,
    move_time_s,
    roll_about_z,
    solve_stops,
)

#: One worker runs this module: its module fixtures are built once.
pytestmark = pytest.mark.xdist_group("test_kinematics")


@pytest.fixture(scope="module")
def kin():
    return kinematics_for(RobotConfig())


def wrist_by_hand(q, a1=150.0, c1=486.5, c2=700.0, c3=600.0):
    """Wrist centre of the IRB 1600 from its geometry: lower arm leans forward by q2 from
    vertical, the upper arm is horizontal at q3 = 0 and tilts down with q2 + q3.
    """
    r = a1 + c2 * np.sin(q[..., 1]) + c3 * np.cos(q[..., 1] + q[..., 2])
    z = c1 + c2 * np.cos(q[..., 1]) - c3 * np.sin(q[..., 1] + q[..., 2])
    return np.stack([r * np.cos(q[..., 0]), r * np.sin(q[..., 0]), z], -1)


def test_home_pose_is_abb_tool0(kin):
    T = kin.forward(np.zeros(6))
    np.testing.assert_allclose(T[:3, 3], [815.0, 0.0, 1186.5], atol=1e-9)
    # ABB tool0 at the calibration position: z along base +x, x along base -z.
    np.testing.assert_allclose(T[:3, 2], [1, 0, 0], atol=1e-12)
    np.testing.assert_allclose(T[:3, 0], [0, 0, -1], atol=1e-12)


def test_forward_kinematics_matches_geometry(kin, rng):
    q = rng.uniform(-1.0, 1.0, (50, 6))
    T = kin.forward(q)
    wrist = T[:, :3, 3] - 65.0 * T[:, :3, 2]
    np.testing.assert_allclose(wrist, wrist_by_hand(q), atol=1e-9)
    np.testing.assert_allclose(kin.joint_positions(q)[:, 4], wrist, atol=1e-9)


def test_every_ik_branch_round_trips(kin, rng):
    lo, hi = kin.limits[:, 0], kin.limits[:, 1]
    q = rng.uniform(np.maximum(lo, -2.5), np.minimum(hi, 2.5), (40, 6))
    T = kin.forward(q)
    br = kin.branches(T)
    found = 0
    for i in range(len(q)):
        for b in range(8):
            if np.isnan(br[i, b]).any():
                continue
            found += 1
            Tb = kin.forward(br[i, b])
            assert np.linalg.norm(Tb[:3, 3] - T[i, :3, 3]) < FK_CHECK_TOL_MM
            np.testing.assert_allclose(Tb[:3, :3], T[i, :3, :3], atol=1e-9)
    assert found >= 4 * len(q)


def test_limit_margin(kin):
    q = np.zeros(6)
    assert kin.limit_margin(q) == pytest.approx(np.radians(65.0))  # J3's +65 deg
    q[4] = np.radians(120)
    assert kin.limit_margin(q) < 0


def test_move_time_trapezoid_by_hand():
    v, a = np.full(6, 2.0), np.full(6, 4.0)
    z = np.zeros(6)
    one = np.array([1.0, 0, 0, 0, 0, 0])
    assert move_time_s(z, one, v, a) == pytest.approx(1.0)  # v^2/a = 1: both forms
    assert move_time_s(z, 0.25 * one, v, a) == pytest.approx(0.5)  # triangular 2 sqrt(d/a)
    assert move_time_s(z, 3 * one, v, a) == pytest.approx(2.0)  # d/v + v/a
    assert move_time_s(z, z, v, a) == 0.0


def test_roll_keeps_optical_axis(rng):
    R = roll_about_z(rng.uniform(0, 6, 5))
    np.testing.assert_allclose(R[:, :3, 2], np.broadcast_to([0, 0, 1.0], (5, 3)), atol=1e-12)


def test_solutions_of_the_default_plan(default_plan):
    ik = default_plan.ik
    assert ik.fk_error_mm.max() < FK_CHECK_TOL_MM
    assert np.all(ik.limit_margin > 0) and np.all(ik.wrist_margin > np.radians(5))
    # The roll turns the camera about its own optical axis only.
    s = default_plan.stops
    np.testing.assert_allclose(ik.cam2base[:, :3, 2], s.cam2sample[:, :3, 2], atol=1e-12)
    np.testing.assert_allclose(
        ik.cam2base[:, :3, 3] - default_plan.sample2base[:3, 3], s.cam2sample[:, :3, 3], atol=1e-9
    )
    # No wrist flip along the path: J4 and J6 never jump by more than 90 deg between stops.
    assert np.degrees(np.abs(np.diff(ik.joints[:, [3, 5]], axis=0))).max() < 90


def test_unreachable_stops_are_listed(cfg):
    from robogonio.plan.trajectory import hemisphere_stops, sample2base_from_centre

    h = cfg.hemisphere.with_step(30.0)
    s = hemisphere_stops(h)
    far = sample2base_from_centre([1100.0, 0.0, 0.0]) @ s.cam2sample
    kin = kinematics_for(cfg.robot)
    with pytest.raises(UnreachableError, match="cannot be reached") as info:
        solve_stops(
            kin,
            far,
            cfg.camera.cam2flange,
            np.radians(30),
            (np.ones(6), np.ones(6)),
            labels=[f"S{i}" for i in range(len(s))],
        )
    assert len(info.value.stops) > 0
    assert f"S{info.value.stops[0]}" in str(info.value)
