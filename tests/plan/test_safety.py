import dataclasses

import numpy as np
import pytest

from robogonio.plan import SafetyError, make_plan
from robogonio.plan.safety import (
    ArcZone,
    BoxZone,
    StandZone,
    Workspace,
    interpolate_moves,
    part_spheres,
    tool_spheres,
)


def test_box_clearance_by_hand():
    z = BoxZone("b", lo=np.array([0.0, 0, 0]), hi=np.array([10.0, 10, 10]))
    c = z.clearance(np.array([[5.0, 5, 5], [15.0, 5, 5], [13.0, 14, 5], [5.0, 5, 9]]))
    np.testing.assert_allclose(c, [-5.0, 5.0, 5.0, -1.0])
    w = Workspace("w", lo=np.array([0.0, 0, 0]), hi=np.array([10.0, 10, 10]))
    np.testing.assert_allclose(w.clearance(np.array([[5.0, 5, 5], [12.0, 5, 5]])), [5.0, -2.0])


def test_arc_clearance_by_hand():
    z = ArcZone(
        "arch",
        centre=np.zeros(3),
        u=np.array([0.0, 1, 0]),
        radius=1000.0,
        el_range=(0.0, np.pi / 2),
        tube=50.0,
    )
    pts = np.array(
        [[0.0, 1000, 0], [0, 0, 1000], [0, 0, 0], [100, 0, 1000], [0, -1000, 0], [0, 700, 700]]
    )
    expect = [-50.0, -50.0, 950.0, 50.0, np.hypot(1000, 1000) - 50, 1000 - np.hypot(700, 700) - 50]
    np.testing.assert_allclose(z.clearance(pts), expect, atol=1e-9)


def test_stand_cylinder_by_hand():
    z = StandZone("stand", level=100.0, centre=np.array([500.0, 0, 100]), radius=200.0)
    np.testing.assert_allclose(
        z.clearance(np.array([[500.0, 0, 150], [500.0, 0, 90], [800.0, 0, 0], [500, 0, -500]])),
        [50.0, -10.0, 100.0, -200.0],
    )


def test_checked_spheres_cover_camera_and_arm(cfg, default_plan):
    c, _r, parts = tool_spheres(cfg)
    spacing = np.linalg.norm(np.diff(c[[p == "camera" for p in parts]], axis=0), axis=1)
    assert spacing.max() <= cfg.camera.housing_radius_mm / 2 + 1e-9
    assert c[[p == "camera" for p in parts]][:, 2].max() == pytest.approx(160.0)
    centres, radii, parts = part_spheres(default_plan.kinematics, default_plan.ik.joints[:3], cfg)
    assert centres.shape == (3, len(radii), 3)
    assert {"camera", "flange", "arm"} == set(parts)


def with_box(cfg, name, centre, half_mm):
    """The rig with one more keep-out cube of half-edge ``half_mm`` about ``centre``."""
    s = cfg.safety
    return cfg.replace(
        safety=dataclasses.replace(
            s,
            box_names=(*s.box_names, name),
            box_min_mm=(*s.box_min_mm, tuple(centre - half_mm)),
            box_max_mm=(*s.box_max_mm, tuple(centre + half_mm)),
        )
    )


def test_stop_inside_a_keep_out_box_is_refused(cfg, coarse_plan):
    i = 7
    cam = coarse_plan.ik.cam2base[i, :3, 3]
    with pytest.raises(SafetyError, match="fixture") as info:
        make_plan(with_box(cfg, "fixture", cam, 5.0), step_deg=30.0)
    assert f"stop {i} " in str(info.value)


def test_move_through_a_keep_out_box_is_refused(cfg, coarse_plan):
    """A box on the path between two stops, clear of both stops, refuses the move."""
    kin = coarse_plan.kinematics
    q = coarse_plan.ik.joints
    a, b = 3, 4
    mid = kin.forward(0.5 * (q[a] + q[b]))[:3, 3]
    ends = coarse_plan.ik.flange2base[[a, b], :3, 3]
    assert np.linalg.norm(ends - mid, axis=1).min() > 60
    with pytest.raises(SafetyError, match="post") as info:
        make_plan(with_box(cfg, "post", mid, 2.0), step_deg=30.0)
    moves = [v for v in info.value.violations if v.to_stop is not None]
    assert moves and {(v.stop, v.to_stop) for v in moves} & {(a, b), (b, a)}
    assert all(v.to_stop is not None for v in info.value.violations if v.zone == "post")


def test_interpolated_moves_respect_the_step():
    q = np.array([[0.0] * 6, [0.1, 0, 0, 0, 0, -0.05], [0.1] * 6])
    pts, dest = interpolate_moves(q, 0.01)
    full = np.vstack([q[:1], pts[dest == 1], q[1:2], pts[dest == 2], q[2:]])
    assert np.abs(np.diff(full, axis=0)).max() <= 0.01 + 1e-12


def test_default_plan_is_safe(default_plan):
    assert default_plan.checked
