r"""The light arch on a serial relay board (``pyserial``), behind the ``Lights`` Protocol.

Line protocol (Numato Lab's USB relay boards; a microcontroller that speaks
the same few commands works as well). Every command ends with ``\r``; the
board echoes it, prints its answer if any, and ends with the prompt ``>``:

====================  ==================================  =========================
command               meaning                             answer
====================  ==================================  =========================
``relay writeall H``  set every relay at once from the    none
                      hex mask ``H`` (bit k = relay k)
``relay readall``     read every relay                    the hex mask
``ver``               firmware version                    a version string
====================  ==================================  =========================

Switching goes through ``writeall`` only, so there is never a moment with two
bulbs on, and every switch is acknowledged by reading the mask back: an echo
that differs from the command, an answer that is not the mask written, or no
prompt within the timeout is a ``HardwareFault`` (``DeviceTimeout``). Any
error switches everything off before it is raised, and so does leaving the
``with`` block or ``close()``.

Bulb ``i`` is on relay ``channels[i]`` (default: relay ``i``).
"""

from __future__ import annotations

import logging
import time

from robogonio.rig.protocols import DeviceTimeout, HardwareFault

__all__ = ["SerialLights", "open_serial"]

log = logging.getLogger(__name__)

PROMPT = b">"


def open_serial(port: str, baudrate: int = 19200, timeout_s: float = 0.5):
    """A pyserial port from a device name (``/dev/ttyACM0``, ``COM3``) or a URL
    (``loop://``, ``socket://host:port``).
    """
    import serial

    try:
        return serial.serial_for_url(port, baudrate=baudrate, timeout=timeout_s)
    except (serial.SerialException, ValueError) as exc:
        raise HardwareFault(
            f"relay board: cannot open {port!r} ({exc}); check [hardware] lights_port"
        ) from exc


class SerialLights:
    """A relay board driving ``count`` bulbs, one at a time.

    Parameters
    ----------
    port : a pyserial-like object (``write``, ``read``, ``reset_input_buffer``, ``close``)
        or a port name / URL for ``open_serial``.
    count : int
        Number of bulbs.
    channels : sequence of int, optional
        Relay of each bulb.
    timeout_s : float
        How long to wait for the prompt after a command.
    dry_run : bool
        Log every command instead of sending it (no port is opened).
    settle_s : float
        How long a switched bulb takes to stabilise (``[capture] light_switch_s``): ``on``
        and ``all_off`` return after it when they change the arch. Switching the lit bulb on
        again sends nothing and returns at once.
    sleep : callable
        ``sleep(seconds)`` for the settling.
    """

    def __init__(
        self,
        port,
        count: int,
        channels=None,
        timeout_s: float = 1.0,
        dry_run=False,
        settle_s: float = 0.0,
        sleep=time.sleep,
    ):
        if count < 1:
            raise ValueError(f"the arch needs at least one bulb, got {count}")
        self._count = int(count)
        self.channels = list(range(count)) if channels is None else [int(c) for c in channels]
        if len(self.channels) != count or len(set(self.channels)) != count:
            raise ValueError(f"need {count} distinct relay channels, got {self.channels}")
        if min(self.channels) < 0 or max(self.channels) > 31:
            raise ValueError("relay channels must be in [0, 31]")
        self.timeout_s = float(timeout_s)
        if not settle_s >= 0:
            raise ValueError(f"settle_s must be >= 0, got {settle_s}")
        self.settle_s, self.sleep = float(settle_s), sleep
        self.dry_run = bool(dry_run)
        self.sent: list[str] = []
        self._width = 8 if max(self.channels) > 15 else 4
        if dry_run:
            self._port = None
        else:
            self._port = open_serial(port) if isinstance(port, str) else port
        self._on = None
        self._mask = None
        self.all_off()

    # Protocol ---------------------------------------------------------------------

    @property
    def count(self) -> int:
        """The number of bulbs."""
        return self._count

    def state(self):
        """The bulb that is on, or None."""
        return self._on

    def on(self, index: int) -> None:
        """Switch bulb ``index`` on, every other off."""
        if not 0 <= int(index) < self._count:
            raise ValueError(f"bulb index must be in [0, {self._count}), got {index}")
        self._set(1 << self.channels[int(index)])
        self._on = int(index)

    def all_off(self) -> None:
        """Switch every bulb off."""
        self._set(0)
        self._on = None

    # Lifetime ---------------------------------------------------------------------

    def close(self) -> None:
        """Switch every bulb off and close the port."""
        try:
            self.all_off()
        finally:
            if self._port is not None:
                self._port.close()
                self._port = None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    # The wire ---------------------------------------------------------------------

    def _set(self, mask: int) -> None:
        if mask == self._mask:
            return  # the arch is as asked: nothing to send, nothing to settle
        self._mask = None  # unknown until the board confirms
        try:
            self.command(f"relay writeall {mask:0{self._width}x}")
            if self.dry_run:
                self._mask = mask
                return
            back = self.command("relay readall")
            if len(back) != 1 or int(back[0], 16) != mask:
                raise HardwareFault(
                    f"relay board reports mask {back!r} after writing {mask:0{self._width}x}"
                )
        except Exception:
            self._emergency_off(mask)
            raise
        self._mask = mask
        if self.settle_s:
            self.sleep(self.settle_s)

    def _emergency_off(self, mask: int) -> None:
        if mask == 0 or self._port is None:
            return
        try:
            self.command(f"relay writeall {0:0{self._width}x}")
            self._on = None
        except Exception as exc:  # the original error is the one raised
            log.error("could not switch the lights off after an error: %s", exc)

    def command(self, text: str) -> list[str]:
        """Send one command; return the answer lines between the echo and the prompt."""
        self.sent.append(text)
        if self.dry_run:
            log.info("lights (dry run): %s", text)
            return []
        port = self._port
        port.reset_input_buffer()
        port.write(text.encode("ascii") + b"\r")
        buf = b""
        t_end = time.monotonic() + self.timeout_s
        while not buf.rstrip().endswith(PROMPT):
            chunk = port.read(64)
            buf += chunk
            if not chunk and time.monotonic() > t_end:
                raise DeviceTimeout(
                    f"relay board: no prompt within {self.timeout_s} s after {text!r} "
                    f"(got {buf!r}); check the port and the board's power"
                )
        lines = [x.strip() for x in buf.decode("ascii", "replace").replace("\r", "\n").split("\n")]
        lines = [x for x in lines if x and x != ">"]
        if lines and lines[-1].endswith(">"):
            lines[-1] = lines[-1][:-1].strip()
            lines = [x for x in lines if x]
        if not lines or lines[0] != text:
            raise HardwareFault(f"relay board echoed {lines[:1]!r} for {text!r}")
        return lines[1:]
