"""Exposure control: keep the region of interest below saturation and its mean precise.

Exposures come from a ladder of steps of a factor ``sqrt(2)`` (so dark frames
can be shared between captures). What a sample needs is a precise mean over its region of
interest, not a precise pixel: the target is the relative standard uncertainty of the ROI
mean in every channel (``mean_rel_unc``, from the sensor's shot-and-read noise model and
the ROI's pixel count), so a large ROI on the real sensor (tens of thousands of pixels)
needs far less light than the twin's few thousand.

For one capture the controller starts from a prediction (``predict``: the exposure the
previous capture of the same bulb would have needed, else a fixed guess), shortens the
exposure while the region saturates, lengthens it toward the target while no channel is
near saturation (and at least until the brightest channel reaches ``min_high`` of the
range), and then brackets longer exposures while the darkest channel's mean is
above the target (the dark channels and grazing Spectralon views that make a plain ratio
"noise divided by noise"). Trial frames cost robot time like kept ones; the journal keeps
their exposures (``CaptureRecord.trial_exposures_s``). A Spectralon scan adds, at
``linearity_frames`` captures spread over it, one frame with its brightest channel near
``target_high`` (``linearity``): the reduction fits the sensor's departure from a linear
response to the two rates of one radiance.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from robogonio.sensor import SensorModel

__all__ = [
    "TRAP_MEAN_REL_UNC",
    "TRAP_MIN_HIGH",
    "ExposurePolicy",
    "RoiStats",
    "ladder",
    "roi_stats",
    "snap",
]

LADDER_BASE_S = 1e-4
LADDER_STEP = np.sqrt(2.0)
#: The ROI's 99.5th percentile over its mean, as a prediction from the mean assumes it (a
#: textured or glossy ROI has more; the trial that follows shortens a prediction too long).
HIGH_OVER_MEAN = 1.5


#: A brightest pixel under this many read-noise sigmas holds no bright image (a mirror view
#: whose bulb falls outside it): its exposure is not lengthened.
PEAK_SEEN_SIGMAS = 20.0


#: A predicted exposure aims this many times above ``min_high``, so that a capture somewhat
#: darker than the one it is predicted from is still accepted without a trial.
PREDICT_MARGIN = 2.0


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
    pixels: int = 1  # pixels in the region
    peak: np.ndarray | None = None  # (3,) the brightest pixel, DN (None: not computed)

    @property
    def mean_rel_unc(self) -> np.ndarray:
        """Relative standard uncertainty of the ROI mean per channel (3,)."""
        with np.errstate(divide="ignore"):
            return 1.0 / (np.maximum(self.snr, 1e-12) * np.sqrt(self.pixels))


def roi_stats(image, mask, sensor: SensorModel, high: bool = True) -> RoiStats:
    """Statistics of ``image`` (h, w, 3) inside ``mask`` (h, w) after black-level removal.

    The per-pixel SNR is the sensor's shot-plus-read noise model (``SensorModel.snr``); a
    pixel at the sensor's clipping level counts as saturated. ``high=False`` leaves the
    99.5th percentile out (NaN): an exposure set by the brightest pixel does not read it.
    An integer frame is read through each channel's histogram (a whole 1688 x 1352 frame in
    tens of milliseconds rather than hundreds); the figures are those of the pixels' own.
    """
    image = np.asarray(image)
    px = image.reshape(-1, image.shape[-1]) if image.ndim == 3 and mask.all() else image[mask]
    if len(px) == 0:
        raise ValueError("region of interest is empty (outside the image?)")
    q = 0.995 if high else None
    if np.issubdtype(px.dtype, np.unsignedinteger) and px.dtype.itemsize <= 2:
        mean, top, peak, clipped = _histogram_stats(px, q, int(np.ceil(sensor.clip_dn)))
    else:
        px = px.astype(float)
        mean, peak = px.mean(axis=0), px.max(axis=0)
        top = np.percentile(px, 100 * q, axis=0) if high else np.full(px.shape[1], np.nan)
        clipped = np.any(px >= sensor.clip_dn, axis=0)
    # The fraction of pixels clipped in any channel (none in most frames: not looked for).
    sat = float(np.mean(np.any(px >= sensor.clip_dn, axis=1))) if np.any(clipped) else 0.0
    black = sensor.black_level_dn
    mean = mean - black
    return RoiStats(
        mean=mean, high=top - black, saturated=sat, snr=sensor.snr(mean), pixels=len(px),
        peak=peak - black,
    )  # fmt: skip


def _histogram_stats(px, q, clip: int):
    """Per channel of integer pixels ``px`` (n, C): the mean, the ``q`` quantile (linear
    between order statistics, as ``np.percentile``; NaN when ``q`` is None), the largest
    value, and whether any pixel reaches ``clip``, from each channel's histogram.
    """
    n, c = px.shape
    mean, top, peak, clipped = np.empty(c), np.full(c, np.nan), np.empty(c), np.empty(c, bool)
    for k in range(c):
        hist = np.bincount(px[:, k])
        mean[k] = float(hist @ np.arange(len(hist), dtype=float)) / n
        peak[k] = len(hist) - 1
        clipped[k] = len(hist) > clip
        if q is not None:
            cum = np.cumsum(hist)
            pos = q * (n - 1)
            lo = int(np.floor(pos))
            a = np.searchsorted(cum, [lo + 1, min(lo + 2, n)])  # order statistics lo, lo + 1
            top[k] = a[0] + (a[1] - a[0]) * (pos - lo)
    return mean, top, peak, clipped


#: A light trap's frames: the relative uncertainty wanted of their ROI mean, and the floor
#: of their brightest channel, a fraction of the range (``ExposurePolicy.for_light_trap``).
TRAP_MEAN_REL_UNC, TRAP_MIN_HIGH = 5e-3, 2e-3


@dataclass(frozen=True)
class ExposurePolicy:
    """Limits and targets of the exposure control."""

    start_s: float = 0.05
    min_s: float = 1e-4
    max_s: float = 4.0
    target_high: float = 0.7  # brightest channel's 99.5th percentile, fraction of range
    #: The brightest channel's 99.5th percentile at least this fraction of the range (5 %:
    #: 800 DN on 14 bits, where a 0.1 DN black drift is 0.01 %), even
    #: when the noise target is met lower: the black level's drift and the response's
    #: non-linearity weigh on a faint image (the uncertainty budget's terms).
    min_high: float = 0.05
    max_saturated: float = 1e-3
    #: Relative standard uncertainty wanted of the ROI mean, every channel (0.1 %).
    mean_rel_unc: float = 1e-3
    max_bracket: int = 3
    max_trials: int = 8
    #: This many captures of a Spectralon scan, spread evenly over it, take one frame more
    #: at a longer exposure (its brightest channel near ``target_high``): pairs of one
    #: radiance at two levels far apart, to which the reduction fits the response's
    #: departure from linear (``robogonio.brdf.linearity``); 0: none. Twelve frames cost a
    #: scan about 3 s of robot time (their exposures and readouts), whatever its grid.
    linearity_frames: int = 12

    def for_light_trap(self) -> ExposurePolicy:
        """The policy for a light trap's frames: the trap's signal (the cell's stray light,
        about 1e-4 of a white diffuser's) is needed to a few tenths of a per cent, not to
        ``mean_rel_unc``, and lies far below ``min_high`` at any exposure a scan can afford;
        its frames aim at ``TRAP_MEAN_REL_UNC`` with ``TRAP_MIN_HIGH`` as their floor (a
        0.1 DN drift of the black level is then 0.1 % of the signal on 14 bits).
        """
        return dataclasses.replace(self, mean_rel_unc=TRAP_MEAN_REL_UNC, min_high=TRAP_MIN_HIGH,
                                   linearity_frames=0)  # fmt: skip

    def _needed(self, stats: RoiStats) -> float:
        """The factor on the exposure that brings the darkest channel's mean to the target
        (shot-noise limited: the uncertainty falls as the square root of the light).
        """
        worst = float(np.max(stats.mean_rel_unc))
        return (worst / self.mean_rel_unc) ** 2

    def _headroom(self, stats: RoiStats, full_range: float) -> float:
        """The factor on the exposure that puts the brightest channel at ``target_high``."""
        return self.target_high / max(float(np.max(stats.high)) / full_range, 1e-3)

    def next_exposure(self, exposure_s: float, stats: RoiStats, full_range: float):
        """``(accept, next_exposure_s)`` after a trial at ``exposure_s``: accepted when it
        does not saturate and either meets the target or is within a ladder step of the
        brightest channel's headroom (the darker channels are then bracketed).
        """
        if stats.saturated > self.max_saturated:
            nxt = max(self.min_s, exposure_s / 4)
            return nxt >= exposure_s, snap(nxt)
        headroom = self._headroom(stats, full_range)
        floor = headroom * self.min_high / self.target_high
        factor = min(max(self._needed(stats), floor), headroom, 64.0)
        if factor <= LADDER_STEP or exposure_s >= self.max_s:
            return True, exposure_s
        return False, snap(min(self.max_s, exposure_s * factor))

    def next_peak_exposure(
        self, exposure_s: float, stats: RoiStats, clip_dn: float, full_range, noise_dn=0.0
    ):
        """``(accept, next_exposure_s)`` for an image measured by its brightest pixels (a
        bulb's image in the mirror): accepted when the brightest pixel lies between
        ``min_high`` and ``target_high`` of the range, below the clipping level ``clip_dn``
        (black removed); a clipped one is shortened by 4, a dim one lengthened toward
        ``target_high`` (at most 64 times, up to ``max_s``). An image whose brightest pixel
        is within ``PEAK_SEEN_SIGMAS`` of the read noise ``noise_dn`` holds no bright image
        (the reflection falls outside the view; the calibration rejects the view) and is
        kept as it is, not exposed longer for nothing.
        """
        top = float(np.max(stats.peak))
        if top >= clip_dn:
            nxt = max(self.min_s, exposure_s / 4)
            return nxt >= exposure_s, snap(nxt)
        if top < PEAK_SEEN_SIGMAS * float(noise_dn):
            return True, exposure_s
        frac = max(top / full_range, 1e-4)
        if self.min_high <= frac <= self.target_high or exposure_s >= self.max_s:
            return True, exposure_s
        factor = min(self.target_high / frac, 64.0)
        if factor < 1 and frac <= self.target_high * LADDER_STEP:
            return True, exposure_s
        return False, snap(float(np.clip(exposure_s * factor, self.min_s, self.max_s)))

    def bracket(self, exposure_s: float, stats: RoiStats) -> float | None:
        """A longer exposure for the darkest channel, or None when its mean is good enough."""
        need = self._needed(stats)
        if need <= LADDER_STEP or exposure_s >= self.max_s:
            return None
        return snap(min(self.max_s, exposure_s * min(4.0, need)))

    def linearity(self, capture: int, captures: int, exposure_s: float, stats, full_range):
        """The exposure of capture ``capture``'s linearity frame (of a scan of ``captures``):
        its brightest channel brought near ``target_high`` from ``stats`` (the first kept
        frame's ``RoiStats``, at ``exposure_s``); None when the capture takes none (not its
        turn, or a frame already within a factor 2 of that level, or the longest exposure).
        """
        if not self.linearity_frames:
            return None
        every = max(1, int(captures) // self.linearity_frames)
        if capture % every or capture // every >= self.linearity_frames:
            return None
        longer = snap(min(self.max_s, exposure_s * min(self._headroom(stats, full_range), 64.0)))
        return longer if longer >= 2 * exposure_s else None

    def predict(self, exposure_s: float, mean_dn, sensor: SensorModel, pixels: int) -> float:
        """The exposure to start a capture from, after an earlier capture of the same bulb
        kept ``exposure_s`` with ROI means ``mean_dn`` (3,) (as the journal holds them), for
        a region of ``pixels``: what that capture would have needed. From journaled values
        only, so that a resumed scan starts each capture where an uninterrupted one would.
        """
        mean = np.maximum(np.asarray(mean_dn, float), 0.0)
        unc = 1.0 / (np.maximum(sensor.snr(mean), 1e-12) * np.sqrt(max(int(pixels), 1)))
        needed = (float(np.max(unc)) / self.mean_rel_unc) ** 2
        top = max(float(np.max(mean)) * HIGH_OVER_MEAN / sensor.full_range_dn, 1e-3)
        # Aim at twice the floor: the next view of the bulb may be darker than the last.
        floor = PREDICT_MARGIN * self.min_high / top
        factor = min(max(needed, floor), self.target_high / top, 64.0)
        return snap(float(np.clip(exposure_s * factor, self.min_s, self.max_s)))
