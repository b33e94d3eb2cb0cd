"""Exposure control: keep the region of interest below saturation and above the noise floor.

Exposures come from a ladder of steps of a factor ``sqrt(2)`` (so dark frames
can be shared between captures). For one capture the controller starts from a
fixed guess, shortens the exposure while the region saturates, lengthens it
while its brightest channel sits low, and then brackets longer exposures while
its darkest channel is below the signal-to-noise target (the dark channels and
grazing Spectralon views that make a plain ratio "noise divided by noise").
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from robogonio.sensor import SensorModel

__all__ = ["ExposurePolicy", "RoiStats", "ladder", "roi_stats", "snap"]

LADDER_BASE_S = 1e-4
LADDER_STEP = np.sqrt(2.0)


def ladder(exposure_s: float) -> int:
    """Index of the ladder step nearest to ``exposure_s``."""
    return round(float(np.log(exposure_s / LADDER_BASE_S) / np.log(LADDER_STEP)))


def snap(exposure_s: float) -> float:
    """The ladder exposure nearest to ``exposure_s``, s."""
    return float(LADDER_BASE_S * LADDER_STEP ** ladder(exposure_s))


@dataclass(frozen=True)
class RoiStats:
    """Per-channel statistics of a frame inside the region of interest (black removed)."""

    mean: np.ndarray  # (3,) DN
    high: np.ndarray  # (3,) 99.5th percentile DN
    saturated: float  # fraction of ROI pixels at saturation in any channel
    snr: np.ndarray  # (3,) estimated signal-to-noise of the ROI mean per pixel


def roi_stats(image, mask, sensor: SensorModel) -> RoiStats:
    """Statistics of ``image`` (h, w, 3) inside ``mask`` (h, w) after black-level removal.

    The per-pixel SNR is the sensor's shot-plus-read noise model (``SensorModel.snr``); a
    pixel at the sensor's clipping level counts as saturated.
    """
    px = image[mask].astype(float)
    if len(px) == 0:
        raise ValueError("region of interest is empty (outside the image?)")
    sig = px - sensor.black_level_dn
    mean = sig.mean(axis=0)
    high = np.percentile(sig, 99.5, axis=0)
    sat = float(np.mean(np.any(px >= sensor.clip_dn, axis=1)))
    return RoiStats(mean=mean, high=high, saturated=sat, snr=sensor.snr(mean))


@dataclass(frozen=True)
class ExposurePolicy:
    """Limits and targets of the exposure control."""

    start_s: float = 0.05
    min_s: float = 1e-4
    max_s: float = 4.0
    target_high: float = 0.7  # brightest channel's 99.5th percentile, fraction of range
    low_high: float = 0.2  # below this the exposure is lengthened
    max_saturated: float = 1e-3
    snr_target: float = 20.0  # per-pixel SNR wanted in every channel
    max_bracket: int = 3
    max_trials: int = 8

    def next_exposure(self, exposure_s: float, stats: RoiStats, full_range: float):
        """``(accept, next_exposure_s)`` after a trial at ``exposure_s``."""
        if stats.saturated > self.max_saturated:
            nxt = max(self.min_s, exposure_s / 4)
            return nxt >= exposure_s, snap(nxt)
        top = float(np.max(stats.high)) / full_range
        if top < self.low_high and exposure_s < self.max_s:
            factor = self.target_high / max(top, 1e-3)
            return False, snap(min(self.max_s, exposure_s * min(factor, 64.0)))
        return True, exposure_s

    def bracket(self, exposure_s: float, stats: RoiStats) -> float | None:
        """A longer exposure for the darkest channel, or None when it is good enough."""
        worst = float(np.min(stats.snr))
        if worst >= self.snr_target or exposure_s >= self.max_s:
            return None
        return snap(min(self.max_s, exposure_s * 4))
