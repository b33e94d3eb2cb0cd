"""The exit codes of the ``robogonio`` command, and the one line each failure prints.

==== =====================================================================================
code meaning
==== =====================================================================================
0    success
1    a bug: an error robogonio did not expect (the traceback is written to a log file,
     whose path the line names)
2    bad input or usage: the line names the file, key, row or column and what was expected
3    the scan was stopped by the rig (a fault that retries did not clear); resume it
4    a device of the cell cannot be reached or misbehaves
130  interrupted (Ctrl-C); a scan resumes with ``--resume``
143  terminated (SIGTERM); a scan resumes with ``--resume``
==== =====================================================================================
"""

from __future__ import annotations

import os
import time
import traceback
from pathlib import Path

__all__ = [
    "EXIT_BAD_INPUT",
    "EXIT_BUG",
    "EXIT_DEVICE",
    "EXIT_INTERRUPTED",
    "EXIT_SCAN_STOPPED",
    "EXIT_TERMINATED",
    "exit_for",
    "flag",
]

EXIT_BUG = 1
EXIT_BAD_INPUT = 2
EXIT_SCAN_STOPPED = 3
EXIT_DEVICE = 4
EXIT_INTERRUPTED = 130
EXIT_TERMINATED = 143


def _log_dir() -> Path:
    base = Path(os.environ.get("ROBOGONIO_CACHE", Path.home() / ".cache" / "robogonio"))
    return base / "logs"


def _log_bug(exc: BaseException, command: str) -> Path | None:
    """Write the traceback of an unexpected error to a log file; its path (None if the log
    cannot be written).
    """
    try:
        folder = _log_dir()
        folder.mkdir(parents=True, exist_ok=True)
        path = folder / f"{time.strftime('%Y%m%dT%H%M%S')}-{command}-{os.getpid()}.log"
        path.write_text("".join(traceback.format_exception(exc)))
        return path
    except OSError:
        return None


def exit_for(exc: BaseException, command: str) -> tuple[int, str]:
    """The exit code and the one line to print for an exception that ended ``command``."""
    from robogonio.acquire.runner import AcquisitionError
    from robogonio.rig.protocols import HardwareFault

    name = f"robogonio {command}"
    if isinstance(exc, KeyboardInterrupt):
        return EXIT_INTERRUPTED, f"{name}: interrupted"
    if isinstance(exc, SystemExit):
        code = exc.code if isinstance(exc.code, int) else EXIT_BAD_INPUT
        return code, f"{name}: terminated" if code == EXIT_TERMINATED else ""
    if isinstance(exc, AcquisitionError):
        return EXIT_SCAN_STOPPED, f"{name}: scan stopped: {exc}"
    if isinstance(exc, HardwareFault):
        return EXIT_DEVICE, f"{name}: device error: {exc}"
    if isinstance(exc, ValueError | OSError | ImportError):
        return EXIT_BAD_INPUT, f"{name}: error: {_one_line(exc)}"
    log = _log_bug(exc, command)
    where = f"; the traceback is in {log}" if log else ""
    return EXIT_BUG, f"{name}: internal error (a bug): {type(exc).__name__}: {exc}{where}"


#: The keywords whose flag is not ``--`` and the keyword with dashes.
FLAGS = {"overwrite": "--force"}


def flag(name: str) -> str:
    """The command line's flag for a keyword of the library (``step_deg``: ``--step-deg``)."""
    return FLAGS.get(name, "--" + name.replace("_", "-"))


def _one_line(exc: BaseException) -> str:
    """An error's message (an OSError's with the file it names first), with the flags of
    the value at fault and of the option that changes the outcome when the error names them
    (``robogonio.errors.ParameterError``).
    """
    if isinstance(exc, OSError) and exc.filename and exc.strerror:
        return f"{exc.filename}: {exc.strerror}"
    if isinstance(exc, FileNotFoundError) and not exc.filename and not _cwd_exists():
        return "the working folder no longer exists: change to an existing one (cd) and run again"
    text = str(exc)
    parameter, option = getattr(exc, "parameter", None), getattr(exc, "option", None)
    if parameter:
        text = f"{flag(parameter)}: {text}"
    return f"{text} ({flag(option)})" if option else text


def _cwd_exists() -> bool:
    import os

    try:
        os.getcwd()
    except FileNotFoundError:
        return False
    return True
