"""The camera's sensor as the software sees it: bit depth, black level, clipping and noise.

One model serves the exposure control, the reduction and the digital twin, so that the
three agree on when a pixel is clipped and how noisy a signal is. Values are in digital
numbers (DN) of the camera's output, black level included:

- ``saturation_dn = 2**bits - 1`` is the largest value a pixel can hold;
- a pixel at or above ``clip_dn = black + saturation_margin (saturation - black)`` is
  taken as clipped (a pixel near the top may be non-linear already);
- the variance of a black-subtracted signal ``s`` is ``gain s + read^2`` (shot noise
  through the conversion gain ``gain_dn_per_e``, plus read noise).

A session records its sensor in its device description (``to_dict``); the twin's comes
from its parameters, the real camera's from ``[hardware]`` (its data sheet, EMVA 1288).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, fields

import numpy as np

__all__ = ["QUANTISATION_SIGMA_DN", "SensorModel", "brighter_than_dark"]

#: Standard deviation of the difference of two frames rounded to whole DN, sqrt(2 / 12).
QUANTISATION_SIGMA_DN = float(np.sqrt(2 / 12))


@dataclass(frozen=True)
class SensorModel:
    """A linear sensor: bit depth, black level (DN), conversion gain (DN per electron),
    read noise (DN) and the fraction of the range above which a pixel counts as clipped.
    """

    bits: int = 14
    black_level_dn: float = 64.0
    gain_dn_per_e: float = 16383.0 / 10500.0
    read_noise_dn: float = 4.7
    saturation_margin: float = 0.98

    def __post_init__(self):
        if not (isinstance(self.bits, int | np.integer) and 8 <= self.bits <= 16):
            raise ValueError(f"sensor bits must be an integer from 8 to 16, got {self.bits!r}")
        if not 0 <= self.black_level_dn < self.saturation_dn:
            raise ValueError(
                f"sensor black level {self.black_level_dn} DN must be in [0, "
                f"{self.saturation_dn}) for a {self.bits}-bit sensor"
            )
        if not (self.gain_dn_per_e >= 0 and self.read_noise_dn >= 0):
            raise ValueError("sensor gain and read noise must be non-negative")
        if not 0 < self.saturation_margin <= 1:
            raise ValueError(f"saturation_margin must be in (0, 1], got {self.saturation_margin}")

    @property
    def saturation_dn(self) -> float:
        """The largest pixel value, DN."""
        return float(2**self.bits - 1)

    @property
    def clip_dn(self) -> float:
        """Pixels at or above this value (black included) are clipped, DN."""
        return self.black_level_dn + self.saturation_margin * self.full_range_dn

    @property
    def full_range_dn(self) -> float:
        """The signal range above the black level, DN."""
        return self.saturation_dn - self.black_level_dn

    def variance(self, signal_dn, reads: int = 1):
        """Variance (DN^2) of a black-subtracted pixel signal; ``reads`` frames of read noise
        (2 for a frame less its dark frame).
        """
        s = np.clip(np.asarray(signal_dn, float), 0, None)
        return self.gain_dn_per_e * s + reads * self.read_noise_dn**2

    def snr(self, signal_dn, reads: int = 1):
        """Per-pixel signal-to-noise ratio of a black-subtracted signal."""
        s = np.clip(np.asarray(signal_dn, float), 0, None)
        return s / np.sqrt(np.maximum(self.variance(s, reads), 1e-300))

    def to_dict(self) -> dict:
        """The sensor as JSON-ready values (a session's ``sensor`` table)."""
        return asdict(self)

    @classmethod
    def from_dict(cls, d: dict) -> SensorModel:
        """A sensor from ``to_dict``'s keys; unknown keys are an error."""
        if not isinstance(d, dict):
            raise ValueError(f"a sensor description must be a table, got {type(d).__name__}")
        names = {f.name for f in fields(cls)}
        extra = set(d) - names
        if extra:
            raise ValueError(f"sensor: unknown key(s) {sorted(extra)}; allowed {sorted(names)}")
        kw = dict(d)
        if "bits" in kw:
            kw["bits"] = int(kw["bits"])
        return cls(**kw)


def _lit_plane(a) -> np.ndarray:
    """The plane (h, w) a frame is tested for light in (``brighter_than_dark``)."""
    a = np.asarray(a, float)
    if a.ndim == 2:
        return a
    return a[..., 1] if a.shape[-1] == 3 else a.mean(axis=-1)


#: How many of its standard deviations the black level's drift between the two frames may
#: move the mean of their difference before the frame counts as lit.
DRIFT_SIGMAS = 5.0


def brighter_than_dark(image, dark, black_drift_dn: float = 0.0) -> bool:
    """Whether a frame differs from the dark frame of its exposure by more than its noise.

    Either the whole image is brighter (light on the stand and sample), or some pixels
    stand far above the noise (a highlight, or a bulb at grazing that lights only an edge).
    For a dark frame the 99.9th percentile of the difference is about 4.4 robust sigmas;
    ten are asked for. The noise is at least the rounding to whole DN of both frames
    (``QUANTISATION_SIGMA_DN``): a sensor quieter than 1 DN gives a difference of mostly
    zeros, whose robust spread is zero. The mean must also rise by more than the black
    level's drift between two frames can move it (``black_drift_dn`` rms in each frame,
    ``[uncertainty] black_level_dn``; ``DRIFT_SIGMAS`` of their difference). The green
    channel of (h, w, 3) colour frames, the mean of the planes of other (h, w, C) frames.
    """
    image, dark = np.asarray(image), np.asarray(dark)
    if min(image.shape[:2]) >= 4 * SUBSAMPLE_MIN:
        # Most frames are lit whole: the mean test on every fourth row and column decides
        # them at a sixteenth of the cost (its threshold is its own, for its own pixels).
        if _lit(_lit_plane(image[::4, ::4]) - _lit_plane(dark[::4, ::4]), black_drift_dn)[0]:
            return True
    mean_lit, peak_lit = _lit(_lit_plane(image) - _lit_plane(dark), black_drift_dn)
    return mean_lit or peak_lit


#: The fewest rows and columns of a frame's subsample in ``brighter_than_dark``.
SUBSAMPLE_MIN = 16


def _lit(diff, black_drift_dn: float) -> tuple[bool, bool]:
    """``brighter_than_dark``'s two tests on a difference image: its mean, its peak."""
    # The noise's robust spread from every other row and column (a quarter of the pixels:
    # the same estimate within its own scatter, at a quarter of the sorting).
    some = diff[::2, ::2] if diff.ndim == 2 and min(diff.shape) >= 16 else diff
    mad = 1.4826 * float(np.median(np.abs(some - np.median(some))))
    sigma = max(mad, QUANTISATION_SIGMA_DN)
    drift = DRIFT_SIGMAS * np.sqrt(2.0) * float(black_drift_dn)
    mean_lit = float(np.mean(diff)) > 8.0 * sigma / np.sqrt(diff.size) + 0.05 + drift
    if mean_lit:
        return True, False
    return False, float(np.percentile(diff, 99.9)) > 10.0 * sigma
