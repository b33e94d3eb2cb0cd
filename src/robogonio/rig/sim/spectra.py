"""The twin's spectra: its R, G, B world seen through a filter wheel's bands.

The twin's materials, its reference panel and its bulbs are given in R, G, B (the neural
fits, the PTFE fit, the bulbs' tint). Seen through a narrow band, each is taken to be a
smooth spectrum through its three values placed at the twin's own primaries
(``PRIMARIES_NM``): linear in wavelength between them, flat beyond. A band's value is that
spectrum at the band's centre. This is the twin's law, not the reduction's: the reduction's
reference model interpolates the measured PTFE at the bands' wavelengths instead.
"""

from __future__ import annotations

import numpy as np

__all__ = ["PRIMARIES_NM", "band_mix"]

#: Where the twin places its R, G and B values on the wavelength axis, nm.
PRIMARIES_NM = (605.0, 545.0, 460.0)


def band_mix(bands_nm) -> np.ndarray:
    """(C, 3): the weights of R, G and B in each band (rows sum to 1), by the module's law."""
    bands = np.asarray(bands_nm, float).reshape(-1)
    nodes = np.asarray(PRIMARIES_NM)
    order = np.argsort(nodes)  # the primaries by increasing wavelength
    # Column c: the hat function of primary c in the linear interpolation through the nodes
    # (np.interp holds the end values flat beyond them).
    return np.stack([np.interp(bands, nodes[order], np.eye(3)[c][order]) for c in range(3)], -1)
