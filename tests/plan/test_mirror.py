"""The mirror scan designed for the bulbs' positions within its budget of robot time."""

import numpy as np
import pytest

from robogonio.plan import make_plan
from robogonio.plan.mirror import (
    RAY_ANGLE_SIGMA_DEG,
    RAY_OFFSET_SIGMA_MM,
    design_mirror_views,
    mirror_views,
)
from robogonio.plan.schedule import Schedule, schedule_duration_s

#: A budget under the 7.5 deg grid's 183 candidate views (2 min at the nominal exposure; the
#: default budget holds them all), so that the design has to choose, s.
BUDGET_S = 60.0


@pytest.fixture(scope="module")
def fine(cfg):
    return make_plan(cfg, step_deg=7.5)


def _modeled_s(plan, stops, bulbs):
    return schedule_duration_s(Schedule("per-stop", stops, bulbs), plan.ik.joints, plan.config)[
        "total_s"
    ]


def _summed_variance(plan, stops, bulbs):
    """The bulbs' summed posterior variance, mm^2, built here from the rays' geometry: each
    view's camera, its reflection point on the mirror and the ray from there to the bulb.
    """
    sigma0 = plan.config.lights.position_sigma_mm
    acc = np.repeat(np.eye(3)[None] / sigma0**2, plan.config.lights.count, axis=0)
    for s, k in zip(stops, bulbs, strict=True):
        cam = plan.stops.cam2sample[s, :3, 3]
        bulb = plan.light_pos_sample[k]
        image = bulb * [1.0, 1.0, -1.0]
        on_mirror = cam + (cam[2] / (cam[2] - image[2])) * (image - cam)
        assert abs(on_mirror[2]) < 1e-9
        u = (bulb - on_mirror) / np.linalg.norm(bulb - on_mirror)
        sigma = np.radians(RAY_ANGLE_SIGMA_DEG) * np.linalg.norm(image - cam) + RAY_OFFSET_SIGMA_MM
        acc[k] += (np.eye(3) - np.outer(u, u)) / sigma**2
    return float(sum(np.trace(np.linalg.inv(a)) for a in acc))


def test_the_mirror_design_fits_its_budget_and_sees_each_bulb_twice(fine):
    cs, ck = mirror_views(fine)
    s, k = design_mirror_views(fine, BUDGET_S)
    assert _modeled_s(fine, cs, ck) > 1.5 * BUDGET_S  # the design has to choose
    assert _modeled_s(fine, s, k) <= BUDGET_S
    assert set(zip(s, k, strict=True)) <= set(zip(cs, ck, strict=True))
    assert np.all(np.diff(s) >= 0)  # each stop visited once
    for b in np.unique(ck):
        assert np.count_nonzero(k == b) >= min(2, np.count_nonzero(ck == b)), b
    again = design_mirror_views(fine, BUDGET_S)
    assert np.array_equal(again[0], s) and np.array_equal(again[1], k)


def test_the_design_knows_the_bulbs_better_than_as_many_views_otherwise_chosen(fine):
    cs, ck = mirror_views(fine)
    s, k = design_mirror_views(fine, BUDGET_S)
    designed = _summed_variance(fine, s, k)
    # As many views in stop order, or drawn at random (time aside): all know less.
    assert designed < 0.9 * _summed_variance(fine, cs[: len(s)], ck[: len(s)])
    rng = np.random.default_rng(0)
    for _ in range(10):
        i = np.sort(rng.choice(len(cs), len(s), replace=False))
        assert designed < _summed_variance(fine, cs[i], ck[i])


def test_a_mirror_scan_within_its_budget_keeps_every_view(coarse_plan):
    cs, ck = mirror_views(coarse_plan)
    s, k = design_mirror_views(coarse_plan)
    assert np.array_equal(s, cs) and np.array_equal(k, ck)
