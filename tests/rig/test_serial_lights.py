"""The serial relay-board lights: replayed command/response pairs, an emulated board, and the
same interface checks as the twin's lights."""

import pytest

from robogonio.rig.protocols import DeviceTimeout, HardwareFault, Lights
from robogonio.rig.serial_lights import SerialLights, open_serial
from robogonio.rig.sim.twin import Faults, SimLights


class Replay:
    """A serial port that expects exactly these writes and answers each with its reply."""

    def __init__(self, pairs):
        self.pairs = list(pairs)
        self.out = b""
        self.closed = False

    def reset_input_buffer(self):
        self.out = b""

    def write(self, data):
        assert self.pairs, f"unexpected write {data!r}"
        want, reply = self.pairs.pop(0)
        assert data == want, f"wrote {data!r}, expected {want!r}"
        self.out += reply

    def read(self, n):
        chunk, self.out = self.out[:n], self.out[n:]
        return chunk

    def close(self):
        self.closed = True


class Board(Replay):
    """An emulated Numato-style board: echo, answer, prompt; ``lie`` misreports the mask."""

    def __init__(self, lie=False):
        super().__init__([])
        self.mask, self.lie, self.log = 0, lie, []

    def write(self, data):
        cmd = data.decode().strip()
        self.log.append(cmd)
        ans = ""
        if cmd.startswith("relay writeall "):
            self.mask = int(cmd.split()[-1], 16)
        elif cmd == "relay readall":
            ans = f"{(self.mask | 1) if self.lie else self.mask:04x}\n\r"
        self.out += f"{cmd}\n\r{ans}>".encode()


def check_lights(lights):
    """What the acquisition relies on, for any implementation of the Protocol."""
    assert isinstance(lights, Lights)
    assert lights.state() is None
    lights.on(3)
    assert lights.state() == 3
    lights.on(5)
    assert lights.state() == 5
    lights.all_off()
    assert lights.state() is None
    with pytest.raises(ValueError, match="bulb index"):
        lights.on(lights.count)


def test_twin_and_serial_lights_pass_the_same_checks():
    check_lights(SimLights(13, Faults()))
    board = Board()
    check_lights(SerialLights(board, 13))
    assert board.mask == 0


def test_replayed_session_one_bulb_at_a_time():
    pairs = [
        (b"relay writeall 0000\r", b"relay writeall 0000\n\r>"),
        (b"relay readall\r", b"relay readall\n\r0000\n\r>"),
        (b"relay writeall 0004\r", b"relay writeall 0004\n\r>"),
        (b"relay readall\r", b"relay readall\n\r0004\n\r>"),
        (b"relay writeall 0000\r", b"relay writeall 0000\n\r>"),
        (b"relay readall\r", b"relay readall\n\r0000\n\r>"),
    ]
    port = Replay(pairs)
    with SerialLights(port, 13, channels=[12, 1, 2, *range(3, 12), 0]) as lights:
        lights.on(2)
    assert not port.pairs and port.closed


def test_channel_map_is_checked():
    with pytest.raises(ValueError, match="distinct"):
        SerialLights(Board(), 3, channels=[0, 0, 1])
    with pytest.raises(ValueError, match="at least one"):
        SerialLights(Board(), 0)


def test_a_board_that_misreports_is_a_fault_and_everything_goes_off():
    board = Board(lie=True)
    with pytest.raises(HardwareFault, match="reports mask"):
        SerialLights(board, 13)
    board = Board()
    lights = SerialLights(board, 13)
    board.lie = True
    with pytest.raises(HardwareFault):
        lights.on(4)
    assert board.log[-1] == "relay writeall 0000" and board.mask == 0
    assert lights.state() is None


def test_no_prompt_is_a_timeout():
    port = open_serial("loop://", timeout_s=0.01)  # echoes, never prompts
    with pytest.raises(DeviceTimeout, match="no prompt"):
        SerialLights(port, 13, timeout_s=0.05)


def test_a_wrong_echo_is_a_fault():
    port = Replay([(b"relay writeall 0000\r", b"relay writeall 0001\n\r>")])
    with pytest.raises(HardwareFault, match="echoed"):
        SerialLights(port, 13)


def test_dry_run_logs_the_commands(caplog):
    import logging

    caplog.set_level(logging.INFO)
    lights = SerialLights(None, 13, dry_run=True)
    lights.on(12)
    lights.close()
    assert lights.sent == ["relay writeall 0000", "relay writeall 1000", "relay writeall 0000"]
    assert "dry run" in caplog.text
