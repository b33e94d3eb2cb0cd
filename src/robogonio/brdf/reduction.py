"""From linear frames to BRDF samples (paper Eq. 1 and sec. 7), as pure functions.

1. ``roi_signal``: per channel, the mean over the region of interest of each
   bracketed frame after black-level and dark-frame subtraction, divided by its
   exposure; exposures merged by inverse-variance weighting over those where
   the channel is not saturated; a per-pixel signal-to-noise estimate from the
   sensor model; the relative uncertainty of the merged mean.
2. ``ratio``: ``f_r = I_material / (pi I_spectralon)`` per channel for the
   same (stop, light), or with the reference's measured BRDF in place of
   ``1/pi`` (``reference=f``): ``f_r = I_material / I_spectralon * f(wi, wo)``.
3. ``directions``: ``wi`` and ``wo`` from the bulb and the camera centre to
   the region's centre on the surface, sample frame, rotated about the normal
   so the light lies at azimuth 90 deg (isotropy).

A channel whose per-pixel SNR is below ``snr_min`` in every usable exposure, or
that saturates in all of them, is marked invalid instead of producing a value
from noise divided by noise.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import numpy as np

from robogonio.frames import rotate_about_z
from robogonio.sensor import SensorModel

__all__ = [
    "SURFACE_TERMS",
    "RoiSignal",
    "SensorModel",
    "SurfaceBasis",
    "directions",
    "log_ratio_slope",
    "ratio",
    "roi_signal",
    "surface_fit",
]


@dataclass(frozen=True)
class RoiSignal:
    """Merged signal of one capture's region of interest.

    Attributes
    ----------
    rate : ndarray, shape (C,)
        Dark-subtracted mean per second of exposure, DN/s (NaN where invalid), per channel.
    rel_unc : ndarray, shape (C,)
        Relative standard uncertainty of ``rate``.
    snr : ndarray, shape (C,)
        Per-pixel signal-to-noise ratio of the best exposure.
    valid : ndarray of bool, shape (C,)
    level : ndarray, shape (C,)
        The merged exposures' mean signal as a fraction of the sensor's range, each weighted
        as in ``rate`` (NaN when not from an image).
    shape : ndarray, shape (C, 6)
        The best exposure's ``surface_fit`` (NaN when not from an image).
    brackets : ndarray, shape (k, C, 4)
        For each two exposures of the capture next to each other in length, both unclipped:
        their levels (shorter, longer), the longer's rate over the shorter's minus one, and
        that figure's variance (NaN in a channel clipped or under the floor in either): what
        ``robogonio.brdf.linearity`` fits the response's departure from linear to.
    """

    rate: np.ndarray
    rel_unc: np.ndarray
    snr: np.ndarray
    valid: np.ndarray
    level: np.ndarray | None = None
    shape: np.ndarray | None = None
    brackets: np.ndarray | None = None

    def __post_init__(self):
        c = len(np.atleast_1d(self.rate))
        if self.level is None:
            object.__setattr__(self, "level", np.full(c, np.nan))
        if self.shape is None:
            object.__setattr__(self, "shape", np.full((c, 6), np.nan))
        if self.brackets is None:
            object.__setattr__(self, "brackets", np.zeros((0, c, 4)))


#: The terms of the quadratic ``surface_fit`` fits over a region, in the sample plane.
SURFACE_TERMS = ("1", "x", "y", "x^2/2", "xy", "y^2/2")


class SurfaceBasis:
    """The least-squares operator of ``surface_fit`` for one set of sample-plane positions
    ``xy`` (m, 2), mm, computed once: a region seen from one camera pose is fitted under
    every bulb with the same operator. Calling it with values (m, C) gives the coefficients
    (C, 6); NaN with fewer than 12 positions.
    """

    def __init__(self, xy):
        xy = np.asarray(xy, float)
        if xy.ndim != 2 or xy.shape[1] != 2:
            raise ValueError(f"xy must have shape (m, 2), got {xy.shape}")
        self.xy = xy
        self._pinv = None
        if len(xy) >= 12:
            x, y = xy[:, 0], xy[:, 1]
            A = np.column_stack([np.ones_like(x), x, y, 0.5 * x * x, x * y, 0.5 * y * y])
            self._pinv = np.linalg.pinv(A)

    def __len__(self) -> int:
        return len(self.xy)

    def __call__(self, values) -> np.ndarray:
        """The coefficients (C, 6) of values (m, C) at the basis's positions."""
        values = np.asarray(values, float)
        if self._pinv is None:
            return np.full((np.shape(values)[-1], 6), np.nan)
        return (self._pinv @ values).T


def surface_fit(values, xy) -> np.ndarray:
    """Least-squares quadratic ``a + b.x + x'Hx/2`` of pixel values (m, C) over their
    sample-plane positions ``xy`` (m, 2, mm, or their ``SurfaceBasis``): coefficients
    (C, 6) in ``SURFACE_TERMS``'s order (``a, b_x, b_y, H_xx, H_xy, H_yy``). NaN with fewer
    than 12 pixels.
    """
    basis = xy if isinstance(xy, SurfaceBasis) else SurfaceBasis(xy)
    return basis(values)


def log_ratio_slope(shape_m, shape_r) -> tuple[np.ndarray, np.ndarray]:
    """Gradient (C, 2) per mm and Hessian (C, 2, 2) of ``ln(S_m / S_r)`` at the region's
    centre, from both images' ``surface_fit`` coefficients: what the images say of how the
    ratio (the BRDF, the irradiance cancelled) varies across the region.
    """

    def ln_parts(c):
        a = c[:, 0]
        b = c[:, 1:3] / a[:, None]
        H = np.stack([np.stack([c[:, 3], c[:, 4]], -1), np.stack([c[:, 4], c[:, 5]], -1)], 1)
        return b, H / a[:, None, None] - b[:, :, None] * b[:, None, :]

    with np.errstate(divide="ignore", invalid="ignore"):
        gm, hm = ln_parts(np.asarray(shape_m, float))
        gr, hr = ln_parts(np.asarray(shape_r, float))
    return gm - gr, hm - hr


def _cv_image(a, channels: int) -> np.ndarray:
    """A frame (h, w, C) as OpenCV takes it: contiguous, 16-bit unsigned or float64."""
    a = np.asarray(a)
    if a.ndim != 3 or a.shape[2] != channels:
        raise ValueError(f"frames must have shape (h, w, {channels}), got {a.shape}")
    if a.dtype not in (np.uint16, np.uint8, np.float32, np.float64):
        a = a.astype(np.float64)
    return np.ascontiguousarray(a)


def _masked_mean(a, m8) -> np.ndarray:
    """Per-channel mean (C,) of ``a`` (h, w, C) over the non-zero pixels of ``m8`` (h, w)."""
    import cv2

    c = a.shape[2]
    if c <= 4:  # OpenCV's limit
        return np.array(cv2.mean(a, mask=m8)[:c])
    return np.array([cv2.mean(np.ascontiguousarray(a[..., k]), mask=m8)[0] for k in range(c)])


def roi_signal(
    frames, darks, exposures_s, mask, sensor: SensorModel, snr_min: float = 3.0, xy=None
) -> RoiSignal:
    """Merge the bracketed frames of one capture into a signal rate per channel.

    Parameters
    ----------
    frames, darks : sequence of ndarray, shape (h, w, C)
        Raw frames and the dark frame of the same exposure, DN (C channels, as the first
        frame has).
    exposures_s : sequence of float
    mask : ndarray of bool, shape (h, w)
        The region of interest.
    sensor : SensorModel
        The camera's sensor (the session's): its clipping level and noise model.
    xy : ndarray, shape (m, 2), or SurfaceBasis, optional
        Sample-plane position (mm) of each pixel of the mask in row-major order (or their
        ``SurfaceBasis``): the signal's ``shape`` is then the ``surface_fit`` of the best
        unclipped frame's rate.
    """
    if not isinstance(sensor, SensorModel):
        raise TypeError(f"sensor must be a SensorModel, got {type(sensor).__name__}")
    if not np.any(mask):
        raise ValueError("region of interest is empty")
    if not (len(frames) == len(darks) == len(exposures_s)) or not len(frames):
        raise ValueError("need one dark frame and one exposure per frame")
    clip = sensor.clip_dn
    n = int(mask.sum())
    m8 = np.ascontiguousarray(mask, dtype=np.uint8)
    inside = np.flatnonzero(mask)  # the region's pixels, row-major (as ``xy``)
    if np.ndim(frames[0]) != 3:
        raise ValueError(f"frames must have shape (h, w, C), got {np.shape(frames[0])}")
    c = np.shape(frames[0])[-1]
    num, den, lev = np.zeros(c), np.zeros(c), np.zeros(c)
    best_snr, shape = np.zeros(c), np.full((c, 6), np.nan)
    each = []  # per frame: its exposure, level, rate and the rate's variance (NaN: unusable)
    for img, dark, t in zip(frames, darks, exposures_s, strict=True):
        img, dark = _cv_image(img, c), _cv_image(dark, c)
        # Means over the region (OpenCV sums in double precision, without copying pixels).
        sat = _masked_mean(np.ascontiguousarray(img >= clip).view(np.uint8), m8) > 1e-3
        diff = np.subtract(img, dark, dtype=np.float64)
        s = _masked_mean(diff, m8)
        var_px = sensor.variance(s, reads=2)  # frame and dark both carry read noise
        snr = sensor.snr(s, reads=2)
        var_rate = var_px / n / (t * t)
        use = ~sat
        w = np.where(use, 1.0 / var_rate, 0.0)
        num += w * s / t
        den += w
        lev += w * s / sensor.full_range_dn
        usable = use & (snr >= snr_min)
        each.append((t, s / sensor.full_range_dn, np.where(usable, s / t, np.nan), var_rate))
        better = use & (snr > best_snr)
        if xy is not None and better.any():
            px = np.take(diff.reshape(-1, c), inside, axis=0) / t
            shape = np.where(better[:, None], surface_fit(px, xy), shape)
        best_snr = np.where(better, snr, best_snr)
    with np.errstate(divide="ignore", invalid="ignore"):
        rate = num / den
        rel = 1.0 / np.sqrt(den) / np.abs(rate)
        level = np.where(den > 0, lev / den, np.nan)
    valid = (den > 0) & (best_snr >= snr_min) & (rate > 0)
    return RoiSignal(
        rate=np.where(valid, rate, np.nan),
        rel_unc=np.where(valid, rel, np.nan),
        snr=best_snr,
        valid=valid,
        level=level,
        shape=shape,
        brackets=_brackets(each, c),
    )


def _brackets(each, channels: int) -> np.ndarray:
    """``RoiSignal.brackets`` (k, C, 4) of a capture's frames, ``each`` holding per frame
    (exposure, level (C,), rate (C,), rate's variance (C,)).
    """
    each = sorted(each, key=lambda e: e[0])
    out = np.full((max(len(each) - 1, 0), channels, 4), np.nan)
    with np.errstate(divide="ignore", invalid="ignore"):
        for k, (lo, hi) in enumerate(itertools.pairwise(each)):
            q = hi[2] / lo[2]
            var = q**2 * (hi[3] / hi[2] ** 2 + lo[3] / lo[2] ** 2)
            out[k] = np.stack([lo[1], hi[1], q - 1, var], -1)
    return out


def ratio(material: RoiSignal, reference: RoiSignal, wi=None, wo=None, reference_brdf=None):
    """BRDF value, relative uncertainty and validity (each (C,)) from a signal pair.

    Plain: ``I_m / (pi I_s)``; with ``reference_brdf``: ``I_m / I_s * f_s(wi, wo)``.
    """
    with np.errstate(divide="ignore", invalid="ignore"):
        q = material.rate / reference.rate
    if reference_brdf is None:
        f = q / np.pi
    else:
        f = q * np.asarray(reference_brdf(np.asarray(wi)[None], np.asarray(wo)[None]))[0]
    valid = material.valid & reference.valid & np.isfinite(f)
    unc = np.sqrt(material.rel_unc**2 + reference.rel_unc**2)
    return np.where(valid, f, np.nan), np.where(valid, unc, np.nan), valid


def directions(cam_centre_sample, bulb_sample, point=(0.0, 0.0, 0.0)):
    """``wi``, ``wo`` (..., 3) from a surface point to the bulb and the camera centre,
    rotated about the normal so that ``wi`` lies at azimuth 90 deg.
    """
    x = np.asarray(point, float)
    wi = np.asarray(bulb_sample, float) - x
    wo = np.asarray(cam_centre_sample, float) - x
    wi = wi / np.linalg.norm(wi, axis=-1, keepdims=True)
    wo = wo / np.linalg.norm(wo, axis=-1, keepdims=True)
    a = np.pi / 2 - np.arctan2(wi[..., 1], wi[..., 0])
    return rotate_about_z(wi, a), rotate_about_z(wo, a)


INTENSITY_COLUMNS = [
    "theta_i_deg",
    "phi_i_deg",
    "theta_o_deg",
    "phi_o_deg",
    "mat_r",
    "mat_g",
    "mat_b",
    "ref_r",
    "ref_g",
    "ref_b",
]


def samples_from_intensities(table: dict, reference_brdf=None, rel_unc: float = 0.0):
    """Samples from a plain table of per-capture intensities (no images, no sessions).

    ``table`` maps ``INTENSITY_COLUMNS`` to equal-length arrays: the directions
    (degrees, sample frame) and the dark-subtracted signal rates of the material
    and of the Spectralon for the same (stop, light). Non-positive or
    non-finite rates are invalid.
    """
    from robogonio.brdf.samples import Samples
    from robogonio.frames import cartesian_from_spherical

    missing = [c for c in INTENSITY_COLUMNS if c not in table]
    if missing:
        raise ValueError(f"intensity table: missing column(s) {missing}")
    a = {c: np.asarray(table[c], float) for c in INTENSITY_COLUMNS}
    wi = cartesian_from_spherical(1.0, np.radians(a["theta_i_deg"]), np.radians(a["phi_i_deg"]))
    wo = cartesian_from_spherical(1.0, np.radians(a["theta_o_deg"]), np.radians(a["phi_o_deg"]))
    m = np.stack([a["mat_r"], a["mat_g"], a["mat_b"]], -1)
    r = np.stack([a["ref_r"], a["ref_g"], a["ref_b"]], -1)
    with np.errstate(divide="ignore", invalid="ignore"):
        q = m / r
    f = q / np.pi if reference_brdf is None else q * reference_brdf(wi, wo)
    valid = np.isfinite(f) & (m > 0) & (r > 0)
    return Samples.from_arrays(
        wi, wo, np.where(valid, f, np.nan), valid=valid, rel_unc=np.where(valid, rel_unc, np.nan)
    )
