"""The software's own time in a scan, apart from the devices' floor."""

import time

import pytest

import robogonio.acquire.clock as clock_module
import robogonio.acquire.runner as runner_module
from conftest import no_sleep
from robogonio.acquire import AcquireOptions, RetryPolicy, Session, acquire_twin, modeled_robot_time
from robogonio.acquire.clock import SoftwareClock
from robogonio.plan import make_plan
from robogonio.rig.sim.twin import Faults, SimCamera

#: Virtual seconds the twin's rendering of a frame takes (inside its camera's trigger): far
#: above the real time of the whole scan, so the counts tell what was counted.
RENDER_S = 1000.0
#: Real seconds a frame's writing takes in the test below: longer than the tiny twin takes
#: to render a capture, so the scan waits for the capture before it to be written.
WRITE_S = 0.1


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
    truth = clock.apart(lambda c: t.__setitem__(0, t[0] + 4.0) or {"capture": c})
    clock.arrival()
    t[0] += 0.5
    assert truth(3) == {"capture": 3}  # the twin's truth: not the software's time
    clock.trigger()
    assert clock.take() == pytest.approx((0.5, 0.0))


@pytest.fixture
def slow_world(monkeypatch):
    """The clock's time runs ahead by RENDER_S per frame the twin renders; each frame takes
    WRITE_S to write (on the writing thread).
    """
    ahead = [0.0]
    real = clock_module.time.perf_counter

    class Time:
        @staticmethod
        def perf_counter():
            return real() + ahead[0]

    write, trigger = runner_module.write_image_atomic, SimCamera.trigger

    def slow_write(*a, **k):
        time.sleep(WRITE_S)
        return write(*a, **k)

    def slow_trigger(self):
        ahead[0] += RENDER_S
        return trigger(self)

    monkeypatch.setattr(clock_module, "time", Time)
    monkeypatch.setattr(runner_module, "write_image_atomic", slow_write)
    monkeypatch.setattr(SimCamera, "trigger", slow_trigger)


def test_the_time_model_counts_the_wait_for_the_writing_not_the_twins_rendering(
    coarse_plan, tiny, tmp_path, slow_world
):
    out = tmp_path / "s"
    acquire_twin(coarse_plan, "mirror", out, seed=1, params=tiny, options=AcquireOptions(False))
    with Session.open(out) as s:
        recs = s.captures()
    t = modeled_robot_time(coarse_plan, "mirror", out)
    # Each capture waits for the one before to be written (most of WRITE_S), and none of
    # the rendering (RENDER_S a frame) is counted.
    assert 0.5 * WRITE_S * (len(recs) - 1) <= t["computation_s"] < WRITE_S * len(recs) + 5.0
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
