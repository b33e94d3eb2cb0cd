"""The software's own time in a scan, apart from the devices' floor."""

import pytest

import robogonio.acquire.clock as clock_module
import robogonio.acquire.runner as runner_module
from conftest import no_sleep
from robogonio.acquire import AcquireOptions, RetryPolicy, Session, acquire_twin, modeled_robot_time
from robogonio.acquire.clock import SoftwareClock
from robogonio.plan import make_plan
from robogonio.rig.sim.twin import Faults, SimCamera

#: Virtual seconds a frame's writing and the twin's rendering take in the test below: far
#: above the real time of the whole scan, so the counts tell what was counted.
WRITE_S, RENDER_S = 1.0, 1000.0


def test_the_clock_counts_each_gap_less_device_calls_and_waits():
    t = [0.0]
    clock = SoftwareClock(now=lambda: t[0])

    class Device:
        def move(self):
            t[0] += 2.0

    dev = clock.timed(Device())
    clock.trigger()  # no frame has arrived yet: nothing counted
    clock.arrival()
    t[0] += 0.5  # the software's own work
    dev.move()  # the device's time, not the software's
    clock.wait(lambda s: t.__setitem__(0, t[0] + s), 3.0)  # a wait before a retry
    t[0] += 0.25
    clock.trigger()
    t[0] += 7.0  # exposure and readout: not in a gap
    clock.trigger()
    assert clock.take() == pytest.approx((0.75, 3.0))
    assert clock.take() == (0.0, 0.0)


@pytest.fixture
def virtual_time(monkeypatch):
    """The clock's time runs ahead by WRITE_S per frame written and RENDER_S per frame the
    twin renders (inside its camera's trigger).
    """
    ahead = [0.0]
    real = clock_module.time.perf_counter

    class Time:
        @staticmethod
        def perf_counter():
            return real() + ahead[0]

    write, trigger = runner_module.write_image_atomic, SimCamera.trigger

    def slow_write(*a, **k):
        ahead[0] += WRITE_S
        return write(*a, **k)

    def slow_trigger(self):
        ahead[0] += RENDER_S
        return trigger(self)

    monkeypatch.setattr(clock_module, "time", Time)
    monkeypatch.setattr(runner_module, "write_image_atomic", slow_write)
    monkeypatch.setattr(SimCamera, "trigger", slow_trigger)


def test_the_time_model_counts_the_writing_between_frames_not_the_twins_rendering(
    cfg, tiny, tmp_path, virtual_time
):
    plan = make_plan(cfg, step_deg=45.0)
    out = tmp_path / "s"
    acquire_twin(plan, "spectralon", out, seed=1, params=tiny, options=AcquireOptions(False))
    with Session.open(out) as s:
        recs = s.captures()
        writes = sum(len(r.images) for r in recs) + len(s.darks())
    t = modeled_robot_time(plan, "spectralon", out)
    last = len(recs[-1].images)  # the last capture's writing ends no gap
    assert writes - last <= t["computation_s"] < writes - last + 30.0
    assert t["total_s"] == pytest.approx(t["floor_s"] + t["software_s"])
    assert t["software_s"] >= t["computation_s"] + t["trial_exposure_s"]
    assert 0 < t["software_share"] < 1


def test_retakes_and_their_waits_are_the_softwares_share(cfg, tiny, tmp_path):
    plan = make_plan(cfg, step_deg=45.0)
    out = tmp_path / "s"
    opts = AcquireOptions(False, retry=RetryPolicy(retries=3, backoff_s=0.5), sleep=no_sleep)
    faults = Faults(dropped_frame={4})
    acquire_twin(plan, "material", out, seed=1, params=tiny, faults=faults, options=opts)
    t = modeled_robot_time(plan, "material", out)
    assert t["retakes"] == 1
    assert t["waits_s"] == pytest.approx(0.5)
    assert t["retake_s"] > plan.config.capture.readout_s
    assert t["software_s"] >= t["retake_s"] + t["waits_s"]
