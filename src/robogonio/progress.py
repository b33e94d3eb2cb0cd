"""Progress on long work: tqdm bars on stderr, off when stderr is not a terminal or with
``--quiet`` (which sets ``QUIET_ENV``).
"""

from __future__ import annotations

import os
import sys

__all__ = ["QUIET_ENV", "progress_shown", "terminal_progress"]

#: Set (to anything) by ``--quiet``: no progress bars.
QUIET_ENV = "ROBOGONIO_QUIET"


def progress_shown() -> bool:
    """Whether progress bars are drawn: stderr is a terminal and ``--quiet`` was not given."""
    return sys.stderr.isatty() and not os.environ.get(QUIET_ENV)


def terminal_progress(label: str):
    """A ``progress(done, total)`` callback drawing a tqdm bar on stderr with the counts, the
    elapsed time and an estimate of the rest (nothing when ``progress_shown`` is false).
    """
    from tqdm import tqdm

    state = {}

    def report(done: int, total: int):
        if not progress_shown():
            return
        bar = state.get("bar")
        if bar is None:
            bar = state["bar"] = tqdm(total=total, desc=label, file=sys.stderr, leave=True)
        bar.update(done - bar.n)
        if done >= total:
            bar.close()

    return report
