"""A registry of named variants: the fills, the hand-eye methods, the cube writers.

Each place where the instrument varies keeps its variants in a ``Registry`` (a dict from
name to a spec that carries its ``name``): ``register`` adds one and refuses a name taken
twice, ``lookup`` finds one or says which names there are. The command line's choices, the
demo and the report loop over the registry, so a new variant is its module and one
registration.
"""

from __future__ import annotations

__all__ = ["Registry"]


class Registry(dict):
    """Named specs of one kind (``what``: how an error names them, ``"fill method"``)."""

    def __init__(self, what: str):
        super().__init__()
        self.what = what

    def register(self, spec):
        """Add ``spec`` under ``spec.name`` (a name taken twice is refused); returns it."""
        if spec.name in self:
            raise ValueError(f"a {self.what} named {spec.name!r} is registered already")
        self[spec.name] = spec
        return spec

    def lookup(self, name):
        """The spec of this name, or a ValueError listing the names."""
        try:
            return self[name]
        except (KeyError, TypeError):
            raise ValueError(f"{self.what} must be one of {tuple(self)}, got {name!r}") from None
