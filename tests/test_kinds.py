"""Session kinds: each has a spec, and what reads the spec does what it says."""

import numpy as np
import pytest

from robogonio.acquire.runner import kind_schedule
from robogonio.plan.lights import light_positions
from robogonio.targets import KIND_SPECS, KINDS, SCAN_KINDS, Kind, kind_spec


def test_every_kind_has_a_spec_and_an_unknown_one_is_named():
    assert set(KIND_SPECS) == set(Kind) and KINDS == tuple(k.value for k in Kind)
    assert kind_spec("mirror") is KIND_SPECS[Kind.MIRROR]
    with pytest.raises(ValueError, match="kind must be one of"):
        kind_spec("sample")
    assert set(SCAN_KINDS) == {k for k, s in KIND_SPECS.items() if s.scan}


def test_the_top_bulb_is_the_highest_on_the_arch(cfg):
    """Against the bulbs' own positions: the one farthest above the sample plane."""
    z = light_positions(cfg.lights)[:, 2]
    assert cfg.lights.top_bulb == int(np.argmax(z))


def test_each_kind_is_scheduled_as_its_spec_says(cfg, coarse_plan):
    n = len(coarse_plan.stops)
    for kind, spec in KIND_SPECS.items():
        stops, lights = kind_schedule(coarse_plan, kind)
        if spec.lights == "schedule":
            np.testing.assert_array_equal(stops, coarse_plan.schedule.stop)
            np.testing.assert_array_equal(lights, coarse_plan.schedule.light)
        elif spec.lights == "top":
            np.testing.assert_array_equal(stops, np.arange(n))
            assert set(lights.tolist()) == {cfg.lights.top_bulb}
        elif spec.lights == "trap":  # a few stops of the schedule, with their bulbs
            pairs = set(zip(coarse_plan.schedule.stop.tolist(),
                            coarse_plan.schedule.light.tolist(), strict=True))  # fmt: skip
            assert set(zip(stops.tolist(), lights.tolist(), strict=True)) <= pairs
            assert 1 < len(set(stops.tolist())) < len(set(coarse_plan.schedule.stop.tolist()))
        else:  # the mirror: only where a bulb's reflection is in view, by stop
            assert spec.lights == "mirror" and len(stops) and np.all(np.diff(stops) >= 0)
            assert len(set(lights.tolist())) > 1
