"""The channel axis: what each value of a sample, a frame or a cube measures.

A ``Channels`` names its channels and, where known, their wavelengths: ``RGB`` (``r, g,
b``, a colour camera; the default everywhere, and the only one the MERL format and the PCA
prior of MERL fits hold), or the bands of a monochrome camera behind a filter wheel
(``filter_wheel``: ``nm450, nm500, ...``). The samples table carries it, its CSV columns are
generated from it (``r, valid_r, rel_unc_r`` and so on), and a reader finds it again in a
table's header (``channels_from_columns``).
"""

from __future__ import annotations

import re
from dataclasses import dataclass

__all__ = ["RGB", "Channels", "channels_from_columns", "filter_wheel"]

#: A channel's name: lower-case letters, digits and dots, starting with a letter.
NAME = re.compile(r"^[a-z][a-z0-9.]*$")
#: A filter wheel's band, named by its centre wavelength in nm.
BAND = re.compile(r"^nm(\d+(?:\.\d+)?)$")


@dataclass(frozen=True)
class Channels:
    """The channels of a measurement, in order: their names and, where known, their centre
    wavelengths, nm.
    """

    names: tuple
    wavelengths_nm: tuple | None = None

    def __post_init__(self):
        names = tuple(str(n) for n in self.names)
        if not names:
            raise ValueError("a measurement has at least one channel")
        bad = [n for n in names if not NAME.match(n)]
        if bad:
            raise ValueError(f"channel names are lower-case words (r, nm450), not {bad}")
        if len(set(names)) != len(names):
            raise ValueError(f"channel names must differ, got {list(names)}")
        object.__setattr__(self, "names", names)
        if self.wavelengths_nm is not None:
            w = tuple(float(v) for v in self.wavelengths_nm)
            if len(w) != len(names) or not all(0 < v < 1e5 for v in w):
                raise ValueError(
                    f"wavelengths must be one positive value, nm, per channel: got {list(w)} "
                    f"for {list(names)}"
                )
            object.__setattr__(self, "wavelengths_nm", w)

    def __len__(self) -> int:
        return len(self.names)

    @property
    def is_rgb(self) -> bool:
        """Whether these are a colour camera's R, G, B."""
        return self.names == RGB.names

    def label(self, c: int) -> str:
        """How channel ``c`` reads in a message or a plot: ``R`` or ``450 nm``."""
        if self.is_rgb:
            return self.names[c].upper()
        if self.wavelengths_nm is not None:
            return f"{self.wavelengths_nm[c]:g} nm"
        return self.names[c]

    def columns(self, prefix: str = "") -> list[str]:
        """The CSV columns of these channels, ``prefix`` before each name."""
        return [f"{prefix}{n}" for n in self.names]

    def to_dict(self) -> dict:
        """JSON-ready, as ``session.json`` records it."""
        out: dict = {"names": list(self.names)}
        if self.wavelengths_nm is not None:
            out["wavelengths_nm"] = list(self.wavelengths_nm)
        return out

    @classmethod
    def from_dict(cls, d) -> Channels:
        """The channels of a record (``to_dict``); a clear error for anything else."""
        if not isinstance(d, dict) or "names" not in d:
            raise ValueError(f"channels are a table with 'names', got {d!r}")
        return cls(tuple(d["names"]), d.get("wavelengths_nm"))


#: A colour camera's channels: the default.
RGB = Channels(("r", "g", "b"))


def filter_wheel(wavelengths_nm) -> Channels:
    """The bands of a monochrome camera behind a filter wheel, named by their centre
    wavelengths (``nm450``).
    """
    w = [float(v) for v in wavelengths_nm]
    return Channels(tuple(f"nm{v:g}" for v in w), tuple(w))


def channels_from_columns(header) -> Channels | None:
    """The channels a samples table's header holds: ``r, g, b`` when all three are there,
    else the columns named by a wavelength (``nm450``) in their order; None when neither.
    """
    header = [h.strip() for h in header]
    if all(n in header for n in RGB.names):
        return RGB
    bands = [(h, float(m.group(1))) for h in header if (m := BAND.match(h))]
    if not bands:
        return None
    return Channels(tuple(h for h, _ in bands), tuple(w for _, w in bands))
