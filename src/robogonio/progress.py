"""Progress on long work: tqdm bars on stderr when it is a terminal; else a plain line at
most every ``PLAIN_EVERY_S`` (a log file or a batch job still sees the work move); nothing
with ``--quiet`` (which sets ``QUIET_ENV``).
"""

from __future__ import annotations

import os
import sys
import time

__all__ = ["QUIET_ENV", "progress_shown", "terminal_progress"]

#: Set (to anything) by ``--quiet``: no progress bars.
QUIET_ENV = "ROBOGONIO_QUIET"
#: Without a terminal: a progress line at most this often, s.
PLAIN_EVERY_S = 10.0


def progress_shown() -> bool:
    """Whether progress bars are drawn: stderr is a terminal and ``--quiet`` was not given."""
    return sys.stderr.isatty() and not os.environ.get(QUIET_ENV)


def terminal_progress(label: str):
    """A ``progress(done, total)`` callback: a tqdm bar on stderr with the counts, the
    elapsed time and an estimate of the rest when ``progress_shown``; without a terminal a
    line ``label: done / total, N s`` every ``PLAIN_EVERY_S`` (and the last one, once any
    was printed); nothing with ``--quiet``.
    """
    from tqdm import tqdm

    state = {"t0": time.monotonic(), "last": None, "shown": None}

    def plain(done: int, total: int):
        now = time.monotonic()
        due = now - (state["last"] or state["t0"]) >= PLAIN_EVERY_S
        last = done >= total and state["last"] is not None and state["shown"] != done
        if due or last:
            print(f"{label}: {done} / {total}, {now - state['t0']:.0f} s", file=sys.stderr)
            state["last"], state["shown"] = now, done

    def report(done: int, total: int):
        if os.environ.get(QUIET_ENV):
            return
        if not sys.stderr.isatty():
            return plain(done, total)
        bar = state.get("bar")
        if bar is None:
            bar = state["bar"] = tqdm(total=total, desc=label, file=sys.stderr, leave=True)
        bar.update(done - bar.n)
        if done >= total:
            bar.close()

    return report
