import numpy as np
import pytest

from robogonio.plan.schedule import (
    Schedule,
    build_schedule,
    capture_pairs,
    path_duration_s,
    readout_overlap_s,
    schedule_duration_s,
    switched_ahead,
)


def test_pairs_left_out_by_independent_angle(default_plan, cfg):
    p = default_plan
    wo = p.stops.wo
    wi = p.light_pos_sample / np.linalg.norm(p.light_pos_sample, axis=1, keepdims=True)
    for s in range(len(wo)):
        for k in range(len(wi)):
            ang = np.degrees(np.arccos(np.clip(wo[s] @ wi[k], -1, 1)))
            low = k == 0  # bulb 0 lies in the sample plane
            assert p.keep[s, k] == (not low and ang >= cfg.schedule.exclusion_deg)
    # The stops in the light's plane at the lights' elevations shadow them.
    az90 = np.isclose(np.degrees(p.stops.azimuth), 90.0)
    assert np.count_nonzero(p.reason[az90] == "camera shadow") == 11


def test_orders_hold_the_same_captures(default_plan):
    a, b = default_plan.schedules["per-stop"], default_plan.schedules["per-light"]
    assert len(a) == len(b) == default_plan.keep.sum()
    assert set(zip(a.stop, a.light, strict=True)) == set(zip(b.stop, b.light, strict=True))
    # per-stop visits every stop once; per-light sweeps the path, back and forth.
    assert len(a.robot_visits()) == len(default_plan.stops)
    first = b.stop[b.light == 1]
    second = b.stop[b.light == 2]
    assert np.all(np.diff(first) > 0) and np.all(np.diff(second) < 0)


def test_duration_model(default_plan, cfg):
    d = default_plan.durations
    for order in ("per-stop", "per-light"):
        parts = d[order]
        assert parts["total_s"] == pytest.approx(
            parts["moves_s"]
            + parts["settle_s"]
            + parts["lights_s"]
            + parts["images_s"]
            + parts["overlap_s"]
        )
    # per-stop: every capture but each stop's last switches the next bulb during its readout
    c = cfg.capture
    n_ahead = default_plan.keep.sum() - len(default_plan.stops)
    hidden = min(c.readout_s, c.light_switch_s)
    assert d["per-stop"]["overlap_s"] == pytest.approx(-n_ahead * hidden)
    images = default_plan.keep.sum() * (cfg.capture.exposure_s + cfg.capture.readout_s)
    assert d["per-stop"]["images_s"] == pytest.approx(images)
    assert d["per-light"]["moves_s"] > d["per-stop"]["moves_s"]
    assert d["per-stop"]["settle_s"] == pytest.approx(cfg.robot.settle_s * 276)


def test_empty_and_bad_orders():
    keep = np.zeros((3, 2), bool)
    assert len(build_schedule(keep, "per-stop")) == 0
    with pytest.raises(ValueError, match="per-stop"):
        build_schedule(keep, "zigzag")


def test_capture_pairs_small_case(cfg):
    wo = np.array([[0, 0, 1.0], [0, 1.0, 0.0]])
    wi = np.array([[0, 0, 1.0], [0, np.cos(0.1), np.sin(0.1)]])
    keep, reason = capture_pairs(wo, wi, np.array([np.pi / 2, 0.1]), np.radians(10), 0.0)
    np.testing.assert_array_equal(keep, [[False, True], [True, False]])
    assert reason[0, 0] == "camera shadow"
    s = build_schedule(keep, "per-stop")
    d = schedule_duration_s(s, np.zeros((2, 6)), cfg)
    assert d["moves_s"] == 0.0 and d["images_s"] > 0


def test_switching_during_readout_by_hand(cfg):
    """Two stops: bulbs 0, 1, 2 at the first, 2 and 3 at the second. Captures 0, 1 and 3 are
    followed by another bulb at their stop; capture 1 takes two frames and loses its bet.
    """
    s = Schedule("per-stop", np.array([0, 0, 0, 1, 1]), np.array([0, 1, 2, 2, 3]))
    np.testing.assert_array_equal(switched_ahead(s), [True, True, False, True, False])
    r, sw = 0.12, 0.3
    c = cfg.capture.__class__(readout_s=r, light_switch_s=sw)
    frames = [1, 2, 1, 1, 1]
    assert readout_overlap_s(s, frames, c) == pytest.approx(-2 * r + (sw - r + sw))
    assert readout_overlap_s(s, [1, 2, 1, 0, 1], c) == pytest.approx(-r + (sw - r + sw))
    slow = c.__class__(readout_s=0.5, light_switch_s=sw)  # a readout longer than the switch
    assert readout_overlap_s(s, frames, slow) == pytest.approx(-2 * sw + sw)
    off = c.__class__(readout_s=r, light_switch_s=sw, switch_during_readout=False)
    assert readout_overlap_s(s, frames, off) == 0.0


def _switches(schedule) -> int:
    light = schedule.light
    return 1 + int(np.count_nonzero(light[1:] != light[:-1])) if len(light) else 0


def _fewest_switches(keep) -> int:
    """Every order of every stop's bulbs, tried."""
    from itertools import pairwise, permutations, product

    per_stop = [list(permutations(np.flatnonzero(row).tolist())) for row in keep if row.any()]
    if not per_stop:
        return 0
    best = None
    for orders in product(*per_stop):
        seq = [b for order in orders for b in order]
        n = 1 + sum(a != b for a, b in pairwise(seq))
        best = n if best is None else min(best, n)
    return best


def test_per_stop_bulbs_switch_as_few_times_as_any_order():
    rng = np.random.default_rng(7)
    for _ in range(150):
        n, k = rng.integers(1, 5), rng.integers(1, 5)
        keep = rng.random((n, k)) < 0.7
        s = build_schedule(keep, "per-stop")
        pairs = sorted(zip(*np.nonzero(keep), strict=True))
        assert sorted(zip(s.stop, s.light, strict=True)) == pairs
        assert np.all(np.diff(s.stop) >= 0)  # each stop visited once, in path order
        assert _switches(s) == _fewest_switches(keep), keep


def test_per_stop_sweeps_the_arch_up_and_down():
    s = build_schedule(np.ones((3, 4), bool), "per-stop")
    np.testing.assert_array_equal(s.light, [3, 2, 1, 0, 0, 1, 2, 3, 3, 2, 1, 0])


def test_bulb_lit_across_the_move_in_the_default_plan(default_plan, cfg):
    s = default_plan.schedules["per-stop"]
    boundaries = len(s.robot_visits()) - 1
    assert _switches(s) == default_plan.keep.sum() - boundaries
    d = default_plan.durations["per-stop"]
    assert d["lights_s"] == pytest.approx(cfg.capture.light_switch_s * _switches(s))


def test_a_path_takes_the_time_of_its_slowest_axis_written_out(cfg):
    # Two moves: J1 by 90 deg (cruising), then J6 by 0.5 deg (too short to reach speed).
    r, c = cfg.robot, cfg.capture
    q = np.zeros((3, 6))
    q[1, 0] = np.pi / 2
    q[2, 0], q[2, 5] = np.pi / 2, np.radians(0.5)
    v = np.radians(r.axis_speed_deg_s) * r.speed_fraction
    a = np.radians(r.axis_accel_deg_s2)
    long = np.pi / 2 / v[0] + v[0] / a[0]
    short = 2 * np.sqrt(np.radians(0.5) / a[5])
    assert np.pi / 2 > v[0] ** 2 / a[0] and np.radians(0.5) < v[5] ** 2 / a[5]
    t = path_duration_s(q, cfg, frames_per_stop=2, exposure_s=0.05)
    assert t["moves_s"] == pytest.approx(long + short)
    assert t["settle_s"] == pytest.approx(3 * r.settle_s)
    assert t["images_s"] == pytest.approx(3 * 2 * (0.05 + c.readout_s))
    assert t["total_s"] == pytest.approx(long + short + 3 * r.settle_s + t["images_s"])
    assert path_duration_s(q[:1], cfg)["moves_s"] == 0.0
