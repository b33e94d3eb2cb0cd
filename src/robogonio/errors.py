"""The errors the numerical core raises about a caller's values, in the domain's words.

A ``ParameterError`` names the value at fault (``parameter``, the keyword it was given with)
and may name the ``option`` that would change the outcome; the message itself says what was
expected in the instrument's words. The command line turns both names into its flags
(``robogonio.exits``: ``step_deg`` is ``--step-deg``), so the core never speaks of a flag.
"""

from __future__ import annotations

__all__ = ["ParameterError", "naming"]


class ParameterError(ValueError):
    """A value out of its domain: ``parameter`` names it, ``option`` what would change it."""

    def __init__(self, message: str, parameter: str | None = None, option: str | None = None):
        super().__init__(message)
        self.parameter, self.option = parameter, option


def naming(exc: BaseException, parameter: str | None = None, option: str | None = None):
    """``exc`` with the names of ``ParameterError`` attached (for an error of another type,
    such as ``FileExistsError``); returned, to be raised.
    """
    exc.parameter, exc.option = parameter, option
    return exc
