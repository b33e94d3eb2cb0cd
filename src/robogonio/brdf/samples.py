"""BRDF samples: measured values at direction pairs, with validity and uncertainty.

A ``Samples`` table holds, per measurement, the light and view directions in the sample
frame, the BRDF value per channel in 1/sr (R, G, B by default; the channels are named by
``robogonio.channels``), per-channel validity (below the noise floor or saturated is
invalid) and relative uncertainty, and the capture it came from. ``canonical`` maps pairs
to the measured configuration of the instrument, which is where 1-NN distances are taken.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from robogonio.channels import RGB, Channels
from robogonio.frames import check_points, rotate_about_z

__all__ = ["MAX_BRDF", "Samples", "canonical"]

#: The largest BRDF value a sample or a MERL cube may hold, 1/sr (a mirror-like peak is a
#: few thousand): the files refuse values above it.
MAX_BRDF = 1e7


def canonical(wi, wo) -> tuple[np.ndarray, np.ndarray]:
    """The instrument's configuration of isotropic direction pairs.

    Rotate each pair about the normal so that ``wi`` lies at azimuth 90 deg
    (the light on the semicircle through the zenith, in the arch's plane), then
    mirror it across that plane so that ``wo`` lies on the measured half
    (``x >= 0``, azimuths -90..90 deg). Both operations leave an isotropic BRDF
    unchanged.

    Parameters
    ----------
    wi, wo : ndarray, shape (..., 3)

    Returns
    -------
    wi_c, wo_c : ndarray, shape (..., 3)
    """
    wi = check_points(wi, "wi")
    wo = check_points(wo, "wo")
    a = np.pi / 2 - np.arctan2(wi[..., 1], wi[..., 0])
    wi_c, wo_c = rotate_about_z(wi, a), rotate_about_z(wo, a)
    flip = wo_c[..., 0] < 0
    wo_c[..., 0] = np.where(flip, -wo_c[..., 0], wo_c[..., 0])
    wi_c[..., 0] = 0.0  # exactly in the arch plane
    return wi_c, wo_c


@dataclass(frozen=True)
class Samples:
    """A table of BRDF samples.

    Attributes
    ----------
    wi, wo : ndarray, shape (n, 3)
        Unit vectors toward the light and the camera, sample frame.
    values : ndarray, shape (n, c)
        BRDF values per channel, 1/sr (NaN where not measured): R, G, B by default, the
        ``c`` channels of ``channels`` otherwise.
    valid : ndarray of bool, shape (n, c)
        Per channel: above the noise floor and not saturated.
    rel_unc : ndarray, shape (n, c)
        Relative standard uncertainty per channel.
    capture, stop, light : ndarray of int, shape (n,)
        Where each sample came from (-1 when not from a session).
    budget : Budget, optional
        The terms behind ``rel_unc`` (``robogonio.brdf.budget``), when the reduction made it.
    channels : Channels
        What each channel measures (``robogonio.channels``; default ``RGB``).
    """

    wi: np.ndarray
    wo: np.ndarray
    values: np.ndarray
    valid: np.ndarray
    rel_unc: np.ndarray
    capture: np.ndarray
    stop: np.ndarray
    light: np.ndarray
    budget: object = None
    channels: Channels = RGB

    def __post_init__(self):
        n, k = len(self.wi), len(self.channels)
        if np.shape(self.wo) != (n, 3):
            raise ValueError(f"samples.wo must have shape ({n}, 3), got {np.shape(self.wo)}")
        for name in ("values", "valid", "rel_unc"):
            a = getattr(self, name)
            if np.shape(a) != (n, k):
                raise ValueError(
                    f"samples.{name} must have shape ({n}, {k}) for {k} channels "
                    f"({', '.join(self.channels.names)}), got {np.shape(a)}"
                )
        for name in ("capture", "stop", "light"):
            if np.shape(getattr(self, name)) != (n,):
                raise ValueError(f"samples.{name} must have shape ({n},)")
        for name in ("wi", "wo"):
            norm = np.linalg.norm(getattr(self, name), axis=1)
            if n and np.abs(norm - 1).max() > 1e-6:
                raise ValueError(
                    f"samples.{name} must be unit vectors "
                    f"(norms {norm.min():.6f}..{norm.max():.6f})"
                )

    def __len__(self) -> int:
        return len(self.wi)

    @classmethod
    def from_arrays(
        cls, wi, wo, values, valid=None, rel_unc=None, ids=None, channels: Channels = RGB
    ) -> Samples:
        """A table from direction pairs and values; validity from finiteness by default.
        ``ids``: ``(capture, stop, light)`` (each (n,)), -1 each when not given.
        """
        values = np.asarray(values, float)
        n = len(values)
        valid = np.isfinite(values) if valid is None else np.asarray(valid, bool)
        rel_unc = np.zeros(values.shape) if rel_unc is None else np.asarray(rel_unc, float)
        ids = [np.full(n, -1) if a is None else np.asarray(a, int) for a in (ids or (None,) * 3)]
        wi, wo = np.asarray(wi, float), np.asarray(wo, float)
        return cls(wi, wo, values, valid, rel_unc, *ids, channels=channels)
