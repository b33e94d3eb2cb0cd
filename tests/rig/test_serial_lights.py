"""The serial relay-board lights: replayed command/response pairs, an emulated board, and the
same interface checks as the twin's lights.
"""

import pytest
from fake_devices import Board, Replay

from robogonio.rig.protocols import DeviceTimeout, HardwareFault
from robogonio.rig.serial_lights import SerialLights, open_serial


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


def test_a_switch_waits_for_the_bulb_and_the_lit_bulb_is_not_switched_again():
    board, slept = Board(), []
    lights = SerialLights(board, 13, settle_s=0.3, sleep=slept.append)
    assert slept == [0.3]  # the arch's state was unknown: switched off, and dark after it
    sent = len(board.log)
    lights.on(3)
    assert slept == [0.3] * 2 and len(board.log) > sent
    sent = len(board.log)
    lights.on(3)  # already on: nothing sent, nothing to wait for
    assert slept == [0.3] * 2 and len(board.log) == sent
    lights.on(4)
    lights.all_off()
    assert slept == [0.3] * 4 and board.mask == 0
    with pytest.raises(ValueError, match="settle_s"):
        SerialLights(Board(), 13, settle_s=-1.0)
