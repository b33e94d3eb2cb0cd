"""The software's own time in a scan: what the runner spends between a frame's arrival and
the next trigger, apart from the devices' own calls.

The time model (``robogonio.acquire.modeled_robot_time``) holds the devices at their stated
values: moves, settling, bulb switching, exposures and readouts. What the scan costs beyond
them is the software's: its computation and writing between captures (measured here, on the
real cell and the twin alike, the twin's rendering excluded because it happens inside the
camera's trigger), its trial exposures and retakes, and its waits before retries.
"""

from __future__ import annotations

import time

__all__ = ["SoftwareClock"]


class SoftwareClock:
    """Measures the gaps between a frame's arrival (``arrival``) and the next trigger
    (``trigger``), less the time spent inside device calls (``timed`` wraps a device so that
    its calls count as the device's) and the waits (``wait``) in the gap.
    """

    def __init__(self, now=None):
        self.now = now or time.perf_counter
        self._arrived = None
        self._device_s = 0.0
        self.between_s = 0.0
        self.waits_s = 0.0

    def arrival(self) -> None:
        """A frame has arrived: a gap begins."""
        self._arrived, self._device_s = self.now(), 0.0

    def trigger(self) -> None:
        """The next frame is triggered: the gap since the last arrival ends."""
        if self._arrived is not None:
            self.between_s += max(self.now() - self._arrived - self._device_s, 0.0)
            self._arrived = None

    def wait(self, sleep, seconds: float) -> None:
        """``sleep(seconds)``: a wait before a retry, counted apart from the computation."""
        t = self.now()
        try:
            sleep(seconds)
        finally:
            self._device_s += self.now() - t
            self.waits_s += float(seconds)

    def take(self) -> tuple[float, float]:
        """The computation and the waits counted since the last ``take``, s."""
        out = (self.between_s, self.waits_s)
        self.between_s = self.waits_s = 0.0
        return out

    def timed(self, device) -> _Timed:
        """``device`` with every method call counted as the device's own time."""
        return _Timed(device, self)

    def apart(self, fn):
        """``fn`` with its calls' time counted apart from the software's, as a device's: what
        only the twin does between frames (its ground truth, written beside the session).
        """

        def call(*args, **kwargs):
            t = self.now()
            try:
                return fn(*args, **kwargs)
            finally:
                self._device_s += self.now() - t

        return call


class _Timed:
    """A device whose method calls the clock counts as the device's time."""

    def __init__(self, device, clock: SoftwareClock):
        self.__dict__["_device"], self.__dict__["_clock"] = device, clock

    def __getattr__(self, name):
        value = getattr(self._device, name)
        if not callable(value):
            return value
        clock = self._clock

        def call(*args, **kwargs):
            t = clock.now()
            try:
                return value(*args, **kwargs)
            finally:
                clock._device_s += clock.now() - t

        return call
