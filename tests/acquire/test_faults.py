"""One test per fault kind: retried, then a clear stop with a consistent journal."""

import numpy as np
import pytest

from conftest import no_sleep
from robogonio.acquire import AcquireOptions, AcquisitionError, RetryPolicy, Session, acquire_twin
from robogonio.rig.sim.twin import Faults

#: One worker runs this module: its module fixtures are built once.
pytestmark = pytest.mark.xdist_group("test_faults")

RETRY = RetryPolicy(retries=2, backoff_s=0.0)


def run(plan, out, tiny, faults=None, resume=False):
    return acquire_twin(
        plan,
        "material",
        out,
        material="plastic",
        seed=7,
        params=tiny,
        faults=faults,
        options=AcquireOptions(resume=resume, progress=False, retry=RETRY, sleep=no_sleep),
    )


@pytest.fixture(scope="module")
def clean(coarse_plan, tiny, tmp_path_factory):
    out = tmp_path_factory.mktemp("clean") / "s"
    run(coarse_plan, out, tiny)
    with Session.open(out) as s:
        return {c.capture: c.checksums for c in s.captures()}


@pytest.mark.parametrize("kind", ["robot_timeout", "dropped_frame"])
def test_transient_fault_is_retried(kind, coarse_plan, tiny, tmp_path, clean):
    faults = Faults(**{kind: {3}})
    out = tmp_path / "s"
    run(coarse_plan, out, tiny, faults)
    with Session.open(out) as s:
        assert {c.capture: c.checksums for c in s.captures()} == clean
        assert any("attempt 1" in m for _, lvl, m in s.events() if lvl == "warning")
        # The retried frame may be a capture's (counted in its attempts) or a dark frame's.
        assert max(c.attempts for c in s.captures()) <= 1


@pytest.mark.parametrize(
    ("kind", "message"), [("robot_timeout", "move to stop"), ("dropped_frame", "capture")]
)
def test_persistent_fault_stops_the_scan_consistently(
    kind, message, coarse_plan, tiny, tmp_path, clean
):
    faults = Faults(**{kind: set(range(5, 40))})
    out = tmp_path / "s"
    with pytest.raises(AcquisitionError, match=message) as info:
        run(coarse_plan, out, tiny, faults)
    assert "--resume" in str(info.value)
    with Session.open(out) as s:
        done = s.captures()
        assert 0 < len(done) < len(clean)
        assert s.verified_captures() == {c.capture for c in done}
        assert all(clean[c.capture] == c.checksums for c in done)
    # Fixed: the resumed scan ends exactly like an uninterrupted one.
    run(coarse_plan, out, tiny, resume=True)
    with Session.open(out) as s:
        assert {c.capture: c.checksums for c in s.captures()} == clean


def test_dead_bulb_is_detected_from_the_image(coarse_plan, tiny, tmp_path, clean):
    out = tmp_path / "s"
    with pytest.raises(AcquisitionError, match="bulb 5 does not light") as info:
        run(coarse_plan, out, tiny, Faults(dead_bulbs={5}))
    assert "dark frame" in str(info.value)
    with Session.open(out) as s:
        done = s.captures()
        assert all(c.light != 5 for c in done)
        assert all(clean[c.capture] == c.checksums for c in done)
        assert sum("did not light" in m for _, _, m in s.events()) == RETRY.retries + 1


def test_the_next_bulb_is_switched_on_while_a_frame_reads_out(
    coarse_plan, tiny, tmp_path, clean, monkeypatch
):
    """Every frame is exposed under its own bulb whether or not the next one is switched on
    during its readout: the same files both ways, and the switch does happen in between.
    """
    import dataclasses

    from robogonio.rig.sim.twin import SimCamera, SimLights

    events = []
    for cls, name in ((SimCamera, "trigger"), (SimCamera, "fetch"), (SimLights, "on")):
        orig = getattr(cls, name)

        def logged(self, *a, _orig=orig, _name=name):
            events.append(_name)
            return _orig(self, *a)

        monkeypatch.setattr(cls, name, logged)
    run(coarse_plan, tmp_path / "on", tiny)
    between = sum(events[i : i + 3] == ["trigger", "on", "fetch"] for i in range(len(events) - 2))
    assert between >= len(clean) - len(coarse_plan.stops)  # all but each stop's last capture
    cap = dataclasses.replace(coarse_plan.config.capture, switch_during_readout=False)
    off = dataclasses.replace(coarse_plan, config=coarse_plan.config.replace(capture=cap))
    events.clear()
    run(off, tmp_path / "off", tiny)
    assert not any(events[i : i + 3] == ["trigger", "on", "fetch"] for i in range(len(events) - 2))
    # The same pixels (the files differ in the plan their metadata name: another capture
    # setting is another plan).
    from robogonio.acquire.session import read_image

    with Session.open(tmp_path / "on") as a, Session.open(tmp_path / "off") as b:
        assert {c.capture: c.checksums for c in a.captures()} == clean
        for ca, cb in zip(a.captures(), b.captures(), strict=True):
            for fa, fb in zip(ca.images, cb.images, strict=True):
                np.testing.assert_array_equal(
                    read_image(tmp_path / "on" / fa), read_image(tmp_path / "off" / fb)
                )
