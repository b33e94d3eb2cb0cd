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
    pixels ``uv`` (n, 2) of undistorted images taken from ``cam2sample`` (n, 4, 4).
    """
    C = check_transform(cam2sample, "cam2sample")
    uv = np.asarray(uv, float).reshape(-1, 2)
    r = np.column_stack([uv, np.ones(len(uv))]) @ np.linalg.inv(np.asarray(K, float)).T
    d = np.einsum("nij,nj->ni", C[:, :3, :3], r)
    return C[:, :3, 3].copy(), d / np.linalg.norm(d, axis=1, keepdims=True)


def triangulate(origins, dirs):
    """Least-squares point nearest the lines (origins, unit dirs) (n, 3): the point, the rms
    distance of the lines from it (mm) and its standard error (mm) from the lines' geometry.
    """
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


#: Largest Mahalanobis distance squared (3 dof, 99.9 %) between a triangulation and the arch's
#: nominal bulb before the triangulation is taken as wrong; the rays' covariance is taken
#: ``CONSISTENT_INFLATION`` times larger for this test (a few rays estimate it poorly, and
#: the camera poses' errors are not independent of the geometry).
CONSISTENT_CHI2 = 16.27
CONSISTENT_INFLATION = 4.0
#: Smallest rms miss of a ray (mm) assumed when there are too few rays to estimate it.
RAY_SIGMA_FLOOR_MM = 0.3
#: The same test for one ray: the largest squared distance (2 dof, 99.9 %), in units of
#: its variance, at which the ray passes the arch's nominal bulb.
CONSISTENT_CHI2_RAY = 13.82


@dataclass
class BulbFit:
    """One bulb's result; ``position`` is None when no estimate could be made.

    ``status``: ``"triangulated"`` (the rays determine the bulb), ``"arch-constrained"`` (the
    rays determine its direction but not its distance: the distance comes from the arch's
    nominal radius within its tolerance), ``"nominal"`` (too few views, or rays that do not
    agree with the arch: the nominal position is kept and ``reason`` says why).
    ``std_mm`` and ``radial_std_mm`` / ``tangential_std_mm`` (along and across the direction
    from the sample centre) are standard uncertainties of the position; ``direction_std_deg``
    that of the bulb's direction from the sample centre.
    """

    bulb: int
    position: np.ndarray | None
    rms_mm: float = float("nan")
    std_mm: float = float("nan")
    views: list = field(default_factory=list)
    rejected: list = field(default_factory=list)
    spread_deg: float = float("nan")
    reason: str = ""
    status: str = "triangulated"
    radial_std_mm: float = float("nan")
    tangential_std_mm: float = float("nan")
    direction_std_deg: float = float("nan")
    outlier_views: list = field(default_factory=list)

    def to_dict(self) -> dict:
        """The bulb's result as JSON-ready values (``bulbs.json``)."""
        d = {
            "bulb": self.bulb,
            "ok": self.position is not None and self.status != "nominal",
            "status": self.status,
            "views": self.views,
            "rejected_views": self.rejected,
            "outlier_views": self.outlier_views,
        }
        if self.position is not None:
            d.update(
                position_mm=np.asarray(self.position).tolist(),
                rms_mm=self.rms_mm,
                std_mm=self.std_mm,
                radial_std_mm=self.radial_std_mm,
                tangential_std_mm=self.tangential_std_mm,
                direction_std_deg=self.direction_std_deg,
                spread_deg=self.spread_deg,
            )
        if self.reason:
            d["reason"] = self.reason
        return d

    def _uncertainty(self, cov) -> None:
        p = np.asarray(self.position, float)
        u = p / np.linalg.norm(p)
        self.std_mm = float(np.sqrt(np.trace(cov)))
        self.radial_std_mm = float(np.sqrt(u @ cov @ u))
        self.tangential_std_mm = float(np.sqrt(max(np.trace(cov) - u @ cov @ u, 0.0)))
        self.direction_std_deg = float(np.degrees(self.tangential_std_mm / np.linalg.norm(p)))


def _normal_equations(o, d):
    P = np.eye(3)[None] - d[:, :, None] * d[:, None, :]
    return P, P.sum(axis=0), np.einsum("nij,nj->i", P, o)


def _misses(P, o, x):
    return np.linalg.norm(np.einsum("nij,nj->ni", P, x - o), axis=1)


def _loo_misses(P, o, A, b, fallback):
    """How far each ray passes from the point the other rays give (leave one out)."""
    miss = np.empty(len(o))
    for i in range(len(o)):
        Ai, bi = A - P[i], b - P[i] @ o[i]
        x = np.linalg.solve(Ai, bi) if np.linalg.cond(Ai) < 1e8 else fallback
        miss[i] = np.linalg.norm(P[i] @ (x - o[i]))
    return miss


def _fit_one(fit: BulbFit, o, d, nominal_virtual, prior_sigma_mm, sigma2_min: float = 0.0):
    """Triangulate one bulb's virtual image from rays, with the arch's prior when given.

    A ray that misses the point the other rays give by more than four robust sigmas (an
    edge or another light taken for the bulb) is left out, the worst first, and listed.
    """
    views = list(fit.views)
    keep = np.ones(len(o), bool)
    while True:
        P, A, b = _normal_equations(o[keep], d[keep])
        n = int(keep.sum())
        x_u = np.linalg.solve(A, b) if np.linalg.cond(A) < 1e8 else None
        ref = x_u if x_u is not None else nominal_virtual
        if ref is None:
            raise ValueError("the rays are parallel: the views are too close together")
        miss = _misses(P, o[keep], ref)
        dof = 2 * n - 3
        sigma2 = max(float(miss @ miss) / dof if dof > 0 else 0.0, RAY_SIGMA_FLOOR_MM**2,
                     sigma2_min)  # fmt: skip
        if n < 4:
            break
        loo = _loo_misses(P, o[keep], A, b, ref)
        # Robust scale: a 2-D miss of sigma per axis has median 1.177 sigma.
        robust = max(float(np.median(loo)) / 1.177, RAY_SIGMA_FLOOR_MM)
        worst = int(np.argmax(loo))
        if loo[worst] <= 4.0 * robust:
            break
        keep[np.flatnonzero(keep)[worst]] = False
    fit.outlier_views = [v for v, k in zip(views, keep, strict=True) if not k]
    fit.views = [v for v, k in zip(views, keep, strict=True) if k]
    if nominal_virtual is None:  # the rays alone
        if x_u is None:
            raise ValueError("the rays are parallel: the views are too close together")
        return x_u, sigma2 * np.linalg.inv(A), float(np.sqrt(np.mean(miss**2)))
    prec0 = np.eye(3) / prior_sigma_mm**2
    if x_u is not None:
        C_u = sigma2 * np.linalg.inv(A)
        diff = x_u - nominal_virtual
        S = CONSISTENT_INFLATION * C_u + np.eye(3) * prior_sigma_mm**2
        m2 = float(diff @ np.linalg.solve(S, diff))
        if m2 > CONSISTENT_CHI2:
            fit.status = "nominal"
            fit.reason = (
                f"the rays meet {np.linalg.norm(diff):.1f} mm from the arch's nominal bulb, "
                f"beyond its tolerance and the rays' uncertainty: nominal position kept"
            )
            return nominal_virtual, np.eye(3) * prior_sigma_mm**2, float(np.sqrt(np.mean(miss**2)))
        radial = nominal_virtual / np.linalg.norm(nominal_virtual)
        if np.sqrt(radial @ C_u @ radial) > prior_sigma_mm:
            fit.status = "arch-constrained"
    else:  # one ray (or parallel ones): how far it passes the nominal bulb, across itself
        miss0 = float(_misses(P[:1], o[keep][:1], nominal_virtual)[0])
        m2 = miss0**2 / (CONSISTENT_INFLATION * sigma2 + prior_sigma_mm**2)
        if m2 > CONSISTENT_CHI2_RAY:
            fit.status = "nominal"
            fit.reason = (
                f"the ray passes {miss0:.1f} mm from the arch's nominal bulb, beyond its "
                "tolerance and the ray's uncertainty: nominal position kept"
            )
            return nominal_virtual, np.eye(3) * prior_sigma_mm**2, miss0
        fit.status = "arch-constrained"
    C = np.linalg.inv(A / sigma2 + prec0)
    x = C @ (b / sigma2 + prec0 @ nominal_virtual)
    return x, C, float(np.sqrt(np.mean(_misses(P, o[keep], x) ** 2)))


def _pooled_scatter(seen, shift, priors, prior_sigma_mm) -> float:
    """The variance (mm^2) of a ray's miss per axis pooled over the bulbs seen in two views
    or more: their rays' squared misses about their own bulbs over their degrees of freedom
    (0 when no bulb has them).
    """
    ss, dof = 0.0, 0
    for k, obs in seen.items():
        if len(obs) < 2:
            continue
        fit = BulbFit(k, None, views=[o[1] for o in obs])
        o = np.array([v[2] for v in obs]) - shift
        try:
            _, _, rms = _fit_one(fit, o, np.array([v[3] for v in obs]), priors[k], prior_sigma_mm)
        except ValueError:
            continue
        if fit.status != "nominal" and len(fit.views) >= 2:
            ss, dof = ss + rms**2 * len(fit.views), dof + 2 * len(fit.views) - 3
    return ss / dof if dof else 0.0


def triangulate_bulbs(
    observations,
    count: int,
    mirror_z_mm: float = 0.0,
    nominal=None,
    prior_sigma_mm: float | None = None,
    pose_sigma_deg: float = 0.0,
    single_view: bool = False,
) -> list[BulbFit]:
    """Bulb positions in the sample frame from mirror observations.

    ``observations``: ``(bulb, capture, origin (3,), direction (3,))`` for each view where the
    bulb's disc was found (``capture`` None marks a rejected view). ``mirror_z_mm``: height of
    the reflecting surface above the sample plane. With ``nominal`` (count, 3) and
    ``prior_sigma_mm``, each estimate combines the rays with the arch's nominal bulb
    (a Gaussian prior of that standard deviation per axis): the rays through a mirror meet
    at small angles and fix the bulb's direction far better than its distance, which then
    comes from the arch; rays that do not agree with the arch keep the nominal bulb.
    ``pose_sigma_deg``: an orientation error the camera poses share (their calibration's),
    which more views do not average away: it is added to the direction's uncertainty.
    Each bulb's rays are taken to err at least as the session's rays scatter about their
    bulbs (pooled over the bulbs of two views or more), and at least by
    ``RAY_SIGMA_FLOOR_MM``: a bulb of few views has little scatter of its own to tell.
    ``single_view`` (with ``nominal``): a bulb seen in one view is fixed across that ray and
    along it by the arch (``"arch-constrained"``), and kept nominal if the ray passes the
    nominal bulb beyond its tolerance. For camera poses measured one by one (the
    artifact's); a robot's poses share their errors stop to stop.
    """
    if (nominal is None) != (prior_sigma_mm is None):
        raise ValueError("give both nominal and prior_sigma_mm, or neither")
    if prior_sigma_mm is not None and not prior_sigma_mm > 0:
        raise ValueError(f"prior_sigma_mm must be positive, got {prior_sigma_mm}")
    shift = np.array([0.0, 0.0, mirror_z_mm])
    seen = {k: [o for o in observations if o[0] == k and o[2] is not None] for k in range(count)}
    single = single_view and nominal is not None
    priors = [None if nominal is None else (np.asarray(nominal[k], float) - shift) * MIRROR
              for k in range(count)]  # fmt: skip
    # Every bulb's rays err at least as the session's rays scatter about their bulbs: a
    # bulb of one view has no scatter of its own, one of two views a single degree of it.
    floor2 = _pooled_scatter(seen, shift, priors, prior_sigma_mm)
    fits = {}
    for k in range(count):
        bad = [o[1] for o in observations if o[0] == k and o[2] is None]
        fit = BulbFit(k, None, views=[o[1] for o in seen[k]], rejected=bad)
        prior = priors[k]
        fits[k] = fit
        if len(seen[k]) < (1 if single else 2):
            fit.reason = f"seen in {len(seen[k])} view(s), {'one' if single else 'two'} needed"
            fit.status = "nominal"
            if prior is not None:
                fit.position = np.asarray(nominal[k], float)
                fit._uncertainty(np.eye(3) * prior_sigma_mm**2)
            continue
        origins = np.array([o[2] for o in seen[k]]) - shift
        D = np.array([o[3] for o in seen[k]])
        try:
            virtual, cov, fit.rms_mm = _fit_one(fit, origins, D, prior, prior_sigma_mm, floor2)
        except ValueError as exc:
            fit.reason, fit.status = str(exc), "nominal"
            continue
        fit.position = virtual * MIRROR + shift
        cov = MIRROR[:, None] * cov * MIRROR[None, :]  # back from the mirror image
        u = fit.position / np.linalg.norm(fit.position)
        shared = (np.linalg.norm(fit.position) * np.radians(pose_sigma_deg)) ** 2
        fit._uncertainty(cov + shared * (np.eye(3) - np.outer(u, u)))
        ang = np.degrees(np.arccos(np.clip(D @ D.T, -1, 1)))
        fit.spread_deg = float(ang.max())
    return [fits[k] for k in range(count)]
