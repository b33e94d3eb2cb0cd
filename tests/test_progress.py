"""Progress without a terminal: a plain line every so often, never a flood, none when quiet."""

import pytest

import robogonio.progress as P


@pytest.fixture
def clock(monkeypatch):
    now = [0.0]
    monkeypatch.setattr(P.time, "monotonic", lambda: now[0])
    monkeypatch.delenv(P.QUIET_ENV, raising=False)
    return now


def _run(report, clock, times, total):
    for done, t in enumerate(times, start=1):
        clock[0] = t
        report(done, total)


def test_a_line_every_period_and_the_last_once(clock, capsys):
    e = P.PLAIN_EVERY_S
    report = P.terminal_progress("images")
    _run(report, clock, [0.1 * e, 0.5 * e, 1.1 * e, 1.2 * e, 2.3 * e, 2.4 * e], total=6)
    lines = capsys.readouterr().err.splitlines()
    assert lines == [
        f"images: 3 / 6, {1.1 * e:.0f} s",
        f"images: 5 / 6, {2.3 * e:.0f} s",
        f"images: 6 / 6, {2.4 * e:.0f} s",
    ]


def test_short_work_prints_nothing_and_the_end_is_not_repeated(clock, capsys):
    e = P.PLAIN_EVERY_S
    _run(P.terminal_progress("quick"), clock, [0.1 * e, 0.2 * e], total=2)
    assert capsys.readouterr().err == ""
    _run(P.terminal_progress("ends on a line"), clock, [0.5 * e, 1.5 * e], total=2)
    assert capsys.readouterr().err.count("2 / 2") == 1


def test_quiet_prints_nothing(clock, capsys, monkeypatch):
    monkeypatch.setenv(P.QUIET_ENV, "1")
    _run(P.terminal_progress("quiet"), clock, [0, 100, 200], total=3)
    assert capsys.readouterr().err == ""
