"""Bulb positions through a mirror on the sample plane (paper sec. 5.2).

With a front-surface mirror lying in the sample plane (z = 0 of the sample
frame), each lit bulb is seen as a small bright disc. The camera ray through
that disc's centre, reflected in the mirror, passes through the bulb;
equivalently the unreflected ray passes through the bulb's mirror image
``(x, y, -z)``. Rays from two or more known camera poses are intersected by
least squares (the point nearest all lines), and the result mirrored back.

Per bulb: the position, the rms distance of the rays from it (the
triangulation residual), its standard error from the geometry of the rays, the
views used and the views rejected (no disc near the predicted place, or a
blob that is not compact).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from robogonio.frames import check_transform

__all__ = ["BulbFit", "detect_bulb", "mirror_rays", "triangulate", "triangulate_bulbs"]

MIRROR = np.array([1.0, 1.0, -1.0])


def detect_bulb(image, predicted_px=None, window_px: float = 30.0, min_snr: float = 20.0):
    """Sub-pixel centre (u, v) of the bulb's disc in a linear, undistorted image, or None.

    The disc is the connected region above half the peak around the brightest pixel
    (within ``window_px`` of ``predicted_px`` when given); its centre is the centroid
    weighted by the signal above the threshold. Regions that are not compact (a glint
    along an edge) or too faint (peak below ``min_snr`` robust sigmas) give None.
    """
    import cv2

    img = np.nan_to_num(np.asarray(image, float), nan=0.0)
    h, w = img.shape
    v0, v1, u0, u1 = 0, h, 0, w
    if predicted_px is not None:
        pu, pv = float(predicted_px[0]), float(predicted_px[1])
        if not (-window_px < pu < w + window_px and -window_px < pv < h + window_px):
            return None
        u0, u1 = max(0, int(pu - window_px)), min(w, int(pu + window_px) + 1)
        v0, v1 = max(0, int(pv - window_px)), min(h, int(pv + window_px) + 1)
        if u1 - u0 < 3 or v1 - v0 < 3:
            return None
    win = img[v0:v1, u0:u1]
    bg = float(np.median(win))
    sigma = 1.4826 * float(np.median(np.abs(win - bg))) + 1.0
    peak = float(win.max())
    if peak - bg < min_snr * sigma:
        return None
    thr = bg + 0.5 * (peak - bg)
    _, lab = cv2.connectedComponents((win > thr).astype(np.uint8), connectivity=8)
    j, i = np.unravel_index(int(np.argmax(win)), win.shape)
    blob = lab == lab[j, i]
    ys, xs = np.nonzero(blob)
    span = max(np.ptp(xs), np.ptp(ys)) + 1
    if blob.sum() < 0.5 * span * span * np.pi / 4 or span > 0.5 * min(win.shape):
        return None  # not a compact disc
    wgt = win[ys, xs] - thr
    return np.array([u0 + np.sum(xs * wgt) / wgt.sum(), v0 + np.sum(ys * wgt) / wgt.sum()])


def mirror_rays(cam2sample, uv, K):
    """Origins (n, 3) and unit directions (n, 3), sample frame, of the camera rays through the
    pixels ``uv`` (n, 2) of undistorted images taken from ``cam2sample`` (n, 4, 4)."""
    C = check_transform(cam2sample, "cam2sample")
    uv = np.asarray(uv, float).reshape(-1, 2)
    r = np.column_stack([uv, np.ones(len(uv))]) @ np.linalg.inv(np.asarray(K, float)).T
    d = np.einsum("nij,nj->ni", C[:, :3, :3], r)
    return C[:, :3, 3].copy(), d / np.linalg.norm(d, axis=1, keepdims=True)


def triangulate(origins, dirs):
    """Least-squares point nearest the lines (origins, unit dirs) (n, 3): the point, the rms
    distance of the lines from it (mm) and its standard error (mm) from the lines' geometry."""
    o, d = np.asarray(origins, float), np.asarray(dirs, float)
    if len(o) < 2:
        raise ValueError("triangulation needs two or more rays")
    P = np.eye(3)[None] - d[:, :, None] * d[:, None, :]  # projectors onto the lines' normals
    A = P.sum(axis=0)
    cond = np.linalg.cond(A)
    if not np.isfinite(cond) or cond > 1e8:
        raise ValueError("the rays are parallel: the views are too close together")
    x = np.linalg.solve(A, np.einsum("nij,nj->i", P, o))
    dist = np.linalg.norm(np.einsum("nij,nj->ni", P, x - o), axis=1)
    rms = float(np.sqrt(np.mean(dist**2)))
    # Each line misses the point by two independent components of variance sigma^2: the
    # residual has 2n - 3 degrees of freedom; the covariance of the point is sigma^2 A^-1.
    sigma2 = float(np.sum(dist**2)) / max(1, 2 * len(o) - 3)
    std = float(np.sqrt(sigma2 * np.trace(np.linalg.inv(A))))
    return x, rms, std


@dataclass
class BulbFit:
    """One bulb's result; ``position`` is None when fewer than two views saw it."""

    bulb: int
    position: np.ndarray | None
    rms_mm: float = float("nan")
    std_mm: float = float("nan")
    views: list = field(default_factory=list)
    rejected: list = field(default_factory=list)
    spread_deg: float = float("nan")
    reason: str = ""

    def to_dict(self) -> dict:
        d = {
            "bulb": self.bulb,
            "ok": self.position is not None,
            "views": self.views,
            "rejected_views": self.rejected,
        }
        if self.position is not None:
            d.update(
                position_mm=np.asarray(self.position).tolist(),
                rms_mm=self.rms_mm,
                std_mm=self.std_mm,
                spread_deg=self.spread_deg,
            )
        else:
            d["reason"] = self.reason
        return d


def triangulate_bulbs(observations, count: int, mirror_z_mm: float = 0.0) -> list[BulbFit]:
    """Bulb positions in the sample frame from mirror observations.

    ``observations``: ``(bulb, capture, origin (3,), direction (3,))`` for each view where the
    bulb's disc was found (``capture`` None marks a rejected view). ``mirror_z_mm``: height of
    the reflecting surface above the sample plane.
    """
    out = []
    shift = np.array([0.0, 0.0, mirror_z_mm])
    for k in range(count):
        obs = [o for o in observations if o[0] == k]
        good = [o for o in obs if o[2] is not None]
        bad = [o[1] for o in obs if o[2] is None]
        fit = BulbFit(k, None, views=[o[1] for o in good], rejected=bad)
        if len(good) < 2:
            fit.reason = f"seen in {len(good)} view(s), two needed"
            out.append(fit)
            continue
        origins = np.array([o[2] for o in good]) - shift
        D = np.array([o[3] for o in good])
        try:
            virtual, fit.rms_mm, fit.std_mm = triangulate(origins, D)
        except ValueError as exc:
            fit.reason = str(exc)
            out.append(fit)
            continue
        fit.position = virtual * MIRROR + shift
        ang = np.degrees(np.arccos(np.clip(D @ D.T, -1, 1)))
        fit.spread_deg = float(ang.max())
        out.append(fit)
    return out
