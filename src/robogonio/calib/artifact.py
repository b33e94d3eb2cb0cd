"""Camera poses from the 3D artifact of spheres (paper sec. 5.2).

The artifact is a base plate carrying matte white spheres of known centres
and radii (``ARTIFACT_SPHERES``); its frame coincides with the sample frame
(the sample surface is aligned with the base plate), so every pose found here
is a camera-to-sample pose.

The projection of a sphere is an ellipse whose centre is not the projection
of the sphere's centre, so the outlines are not fitted as circles or
ellipses. The model is the sphere's tangent cone: a camera ray ``r`` grazes a
sphere of centre ``c`` (camera frame) and radius ``R`` exactly when
``angle(r, c) = asin(R / |c|)``. The pose minimises that angular misfit (in
pixels, times the focal length) over every outline point of every sphere,
together with one edge bias per image: the outline found in an image sits a
fraction of a pixel inside the true one (the shading falls steeply at the
limb), the same for every sphere, which the spacing of the spheres tells
apart from their distance.

Outline points are found along radial profiles from each sphere's predicted
image: a sharp fall from the lit sphere to the dark plate. Where the sphere's
unlit side meets the plate there is no such step (and the terminator is a
gradual ramp), so those profiles are rejected by their contrast; profiles that
run into another sphere's predicted image are left out.

The first image is initialised from annotated sphere centres (PnP); each next
one from the previous pose moved by the robot's planned relative motion.
An image whose fit fails (too few outline points, too large a residual) is
reported and does not seed the next one.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

import numpy as np
from scipy.optimize import least_squares
from scipy.spatial.transform import Rotation

from robogonio.frames import (
    check_transform,
    invert_transform,
    rotation_angle_between,
    transform_from_rotation,
)
from robogonio.targets import ARTIFACT_SPHERES

__all__ = [
    "Artifact",
    "PoseFit",
    "fit_pose",
    "initial_pose",
    "outline_points",
    "pose_covariance",
    "set_aside_uncertain",
    "silhouette_residuals",
    "track_poses",
    "with_sphere_scatter",
]


@dataclass(frozen=True)
class Artifact:
    """Sphere centres (n, 3) in the artifact frame (mm) and radii (n,) mm."""

    centres: np.ndarray
    radii: np.ndarray

    @classmethod
    def default(cls) -> Artifact:
        """The shipped artifact (``robogonio.targets.ARTIFACT_SPHERES``)."""
        s = ARTIFACT_SPHERES
        return cls(centres=s[:, :3].copy(), radii=s[:, 3].copy())

    def __post_init__(self):
        c, r = np.asarray(self.centres, float), np.asarray(self.radii, float)
        if c.ndim != 2 or c.shape[1] != 3 or r.shape != (len(c),) or len(c) < 3:
            raise ValueError("an artifact needs three or more spheres: centres (n, 3), radii (n,)")
        if np.any(r <= 0):
            raise ValueError("sphere radii must be positive")


@dataclass
class PoseFit:
    """One image's result. ``artifact2cam`` is None when the fit failed (``reason`` says why).

    ``cov``: the pose's covariance (6, 6) in the sample (artifact) frame, in the order of
    ``robogonio.frames.POSE_COV_ORDER``: the camera's rotation about the sample's x, y and z
    (rad, applied on the left of cam2sample) and its centre's x, y and z (mm), with their
    correlation; from the fit's Jacobian and its residuals' scatter (``pose_covariance``),
    and in a tracked sequence each sphere's outline error (``with_sphere_scatter``).
    ``std_deg`` and ``std_mm``: the rotation's and the camera centre's standard uncertainty
    (the roots of the traces of ``cov``'s two blocks).
    """

    capture: int
    artifact2cam: np.ndarray | None
    rms_px: float = float("nan")
    points: int = 0
    spheres: int = 0
    std_deg: float = float("nan")
    std_mm: float = float("nan")
    edge_bias_px: float = float("nan")
    reason: str = ""
    rejected_points: int = 0
    per_sphere: list = field(default_factory=list)
    outline: tuple = field(default=(), repr=False)  # (uv (n, 2) px, sphere index (n,))
    cov: np.ndarray | None = field(default=None, repr=False)
    spheres_info: tuple = field(default=(), repr=False)  # (A'A (7, 7), excess px^2, dof)

    @property
    def ok(self) -> bool:
        """Whether the pose was fitted."""
        return self.artifact2cam is not None

    def to_dict(self) -> dict:
        """The fit as JSON-ready values (``poses.json``), without the outline points."""
        d = {
            "capture": self.capture,
            "ok": self.ok,
            "rms_px": self.rms_px,
            "points": self.points,
            "spheres": self.spheres,
            "std_deg": self.std_deg,
            "std_mm": self.std_mm,
            "edge_bias_px": self.edge_bias_px,
            "rejected_points": self.rejected_points,
        }
        if self.ok:
            d["cam2sample"] = invert_transform(self.artifact2cam).tolist()
            if self.cov is not None:
                d["cov_sample"] = np.asarray(self.cov).tolist()
        else:
            d["reason"] = self.reason
        return d


def _pose(x):
    return transform_from_rotation(Rotation.from_rotvec(x[:3]), x[3:])


def pose_covariance(artifact2cam, cov_params) -> np.ndarray:
    """The covariance (6, 6) of a camera pose in the sample frame (in the order of
    ``robogonio.frames.POSE_COV_ORDER``) from ``cov_params``, that of the fit's parameters
    of ``artifact2cam`` (its rotation vector,
    rad, and translation, mm): ``M cov_params M'`` with ``M`` the derivatives, taken
    numerically, of the camera's rotation ``log(R'(x) R(x0)')`` and centre in the sample
    frame by those parameters.
    """
    x0 = _params(check_transform(artifact2cam, "artifact2cam"))
    T0 = invert_transform(_pose(x0))
    M = np.zeros((6, 6))
    for k in range(6):
        h = 1e-6 if k < 3 else 1e-4
        cols = []
        for sgn in (1.0, -1.0):
            x = x0.copy()
            x[k] += sgn * h
            T = invert_transform(_pose(x))
            rot = Rotation.from_matrix(T[:3, :3] @ T0[:3, :3].T).as_rotvec()
            cols.append(np.r_[rot, T[:3, 3]])
        M[:, k] = (cols[0] - cols[1]) / (2 * h)
    cov = M @ np.asarray(cov_params, float) @ M.T
    return 0.5 * (cov + cov.T)


def _params(T):
    return np.concatenate([Rotation.from_matrix(T[:3, :3]).as_rotvec(), T[:3, 3]])


def silhouette_residuals(artifact2cam, artifact: Artifact, rays, sphere_index, f_px: float):
    """Tangent-cone misfit (n,) px of outline rays (n, 3) (unit, camera frame) assigned to
    spheres ``sphere_index`` (n,): ``f (angle(r, c) - asin(R / |c|))``.
    """
    c = (artifact.centres @ artifact2cam[:3, :3].T + artifact2cam[:3, 3])[sphere_index]
    R = artifact.radii[sphere_index]
    d = np.linalg.norm(c, axis=1)
    cosang = np.clip(np.sum(rays * c, axis=1) / d, -1.0, 1.0)
    # angle(r, c) from atan2 for accuracy at small angles
    sinang = np.linalg.norm(np.cross(rays, c), axis=1) / d
    return f_px * (np.arctan2(sinang, cosang) - np.arcsin(np.clip(R / d, 0.0, 1.0)))


def _predicted_circles(artifact2cam, artifact: Artifact, K):
    """Approximate image circle (u, v, radius px) and depth of each sphere."""
    c = artifact.centres @ artifact2cam[:3, :3].T + artifact2cam[:3, 3]
    uv = (c[:, :2] / c[:, 2:]) * [K[0, 0], K[1, 1]] + K[:2, 2]
    d = np.linalg.norm(c, axis=1)
    r = K[0, 0] * artifact.radii / np.sqrt(np.maximum(d * d - artifact.radii**2, 1e-9))
    return uv, r, c[:, 2]


def outline_points(image, artifact2cam, artifact: Artifact, K, angles: int = 72, min_contrast=0.3):
    """Outline points (n, 2) px of each visible sphere in an undistorted image, and their
    sphere index (n,).

    ``image`` (h, w) is linear, black removed, NaN where saturated (a saturated outline
    is displaced outward and is not used). Along ``angles`` radial profiles per sphere
    (from the predicted image of the sphere) the outline is the steepest fall (sub-sample)
    of a step from inside to outside of at least ``min_contrast`` times the sphere's
    brightness.
    """
    from scipy.ndimage import gaussian_filter1d, map_coordinates

    img = np.asarray(image, float)
    h, w = img.shape
    uv, rad, depth = _predicted_circles(artifact2cam, artifact, K)
    pts, idx = [], []
    th = np.linspace(0, 2 * np.pi, angles, endpoint=False)
    steps = np.arange(-8.0, 8.0 + 1e-9, 0.25)  # px about the predicted outline
    for j in range(len(rad)):
        if depth[j] <= 0 or not (rad[j] > 4):
            continue
        u0, v0, r0 = uv[j, 0], uv[j, 1], rad[j]
        if u0 - r0 < 10 or v0 - r0 < 10 or u0 + r0 > w - 11 or v0 + r0 > h - 11:
            continue  # not wholly in view
        # Brightness of the sphere: a high percentile of its predicted disc.
        yy, xx = np.mgrid[
            int(v0 - 0.8 * r0) : int(v0 + 0.8 * r0) + 1, int(u0 - 0.8 * r0) : int(u0 + 0.8 * r0) + 1
        ]
        inside = (xx - u0) ** 2 + (yy - v0) ** 2 < (0.8 * r0) ** 2
        bright = np.percentile(img[yy[inside], xx[inside]], 90)
        if bright <= 0:
            continue
        others = [k for k in range(len(rad)) if k != j and depth[k] > 0]
        for t in th:
            e = np.array([np.cos(t), np.sin(t)])
            s = r0 + steps
            p = np.array([u0, v0]) + s[:, None] * e
            # Leave out profiles that come near another sphere's image.
            if any(np.min(np.linalg.norm(p - uv[k], axis=1)) < rad[k] + 3.0 for k in others):
                continue
            raw = map_coordinates(img, [p[:, 1], p[:, 0]], order=1, cval=np.nan)
            if not np.all(np.isfinite(raw)):
                continue  # saturated (NaN) or outside the image
            prof = gaussian_filter1d(raw, 2.0)
            g = np.gradient(prof)
            k = int(np.argmin(g[8:-8])) + 8  # steepest fall, away from the ends
            hi, lo = prof[max(0, k - 6)], prof[min(len(prof) - 1, k + 6)]  # 1.5 px either side
            if hi - lo < min_contrast * bright or hi < min_contrast * bright:
                continue
            if np.any(g[: max(0, k - 8)] < 0.5 * g[k]):
                continue  # a second strong fall inside: not a clean outline
            # Sub-sample position of the steepest fall (parabola through three samples).
            den = g[k - 1] - 2 * g[k] + g[k + 1]
            a = 0.5 * (g[k - 1] - g[k + 1]) / den if den != 0 else 0.0
            sk = r0 + steps[k] + float(np.clip(a, -1, 1)) * (steps[1] - steps[0])
            pts.append([u0 + sk * e[0], v0 + sk * e[1]])
            idx.append(j)
    return np.array(pts).reshape(-1, 2), np.array(idx, dtype=int)


def initial_pose(centres_px, artifact: Artifact, K) -> np.ndarray:
    """``artifact2cam`` from annotated image positions (n, 2) of the sphere centres (PnP; the
    projected centre is near enough the centre of the outline to start the fit).
    """
    import cv2

    uv = np.asarray(centres_px, float)
    if uv.shape != (*artifact.centres.shape[:1], 2):
        raise ValueError(
            f"annotation: need {len(artifact.centres)} sphere centres (u, v) px, got shape "
            f"{uv.shape}"
        )
    ok, rvec, tvec = cv2.solvePnP(
        artifact.centres,
        uv.reshape(-1, 1, 2),
        np.asarray(K, float),
        np.zeros(5),
        flags=cv2.SOLVEPNP_SQPNP,
    )
    if not ok:
        raise ValueError("the annotated sphere centres give no camera pose")
    T = transform_from_rotation(Rotation.from_rotvec(rvec.ravel()), tvec.ravel())
    if np.any((artifact.centres @ T[:3, :3].T + T[:3, 3])[:, 2] <= 0):
        raise ValueError("the annotated sphere centres put the artifact behind the camera")
    return T


#: Fits of one outline measurement: the first on all points, then after each trimming.
_TRIM_PASSES = 4


def _trimmed_fit(rays, idx, T, bias, artifact, f, min_spheres):
    """Fit, trim outline points far off the fit (an edge of something else), refit: the
    last fit is always on the last set of points kept, converged or not.

    Returns the solution (or None with fewer than ``min_spheres`` spheres left), its
    residual function, the pose and edge bias, the points kept and the spheres outlined.
    """
    keep = np.ones(len(rays), bool)
    sol = None
    for trim in range(_TRIM_PASSES):
        n_sph = len(np.unique(idx[keep]))
        if n_sph < min_spheres:
            return None, None, T, bias, keep, n_sph

        def res(x, rays=rays[keep], idx=idx[keep]):
            return silhouette_residuals(_pose(x[:6]), artifact, rays, idx, f) + x[6]

        sol = least_squares(
            res, np.r_[_params(T), bias], loss="soft_l1", f_scale=0.3, x_scale="jac"
        )
        T, bias = _pose(sol.x[:6]), float(sol.x[6])
        if trim == _TRIM_PASSES - 1:
            break
        r_all = silhouette_residuals(T, artifact, rays, idx, f) + bias
        mad = 1.4826 * float(np.median(np.abs(r_all[keep] - np.median(r_all[keep]))))
        new = np.abs(r_all) <= max(4.0 * mad, 0.5)
        if np.array_equal(new, keep):
            break
        keep = new
    return sol, res, T, bias, keep, n_sph


def fit_pose(
    image,
    artifact2cam0,
    artifact: Artifact,
    K,
    capture: int = 0,
    max_rms_px: float = 2.0,
    min_spheres: int = 3,
    iterations: int = 3,
) -> PoseFit:
    """Fit ``artifact2cam`` to the sphere outlines of an undistorted image from a start pose.

    Outline points are re-measured about the current estimate ``iterations`` times; points
    more than four robust sigmas (and 0.5 px) off the fit are left out and counted. Fails
    (``PoseFit.ok`` False, with a reason) with fewer than ``min_spheres`` spheres outlined or
    an rms misfit above ``max_rms_px``.
    """
    K = np.asarray(K, float)
    T = check_transform(artifact2cam0, "artifact2cam0")
    Kinv = np.linalg.inv(K)
    f = float(K[0, 0])
    bias = 0.0
    for _ in range(max(1, iterations)):
        uv, idx = outline_points(image, T, artifact, K)
        rays = np.column_stack([uv, np.ones(len(uv))]) @ Kinv.T
        rays /= np.linalg.norm(rays, axis=1, keepdims=True)
        sol, res, T, bias, keep, n_sph = _trimmed_fit(rays, idx, T, bias, artifact, f, min_spheres)
        if sol is None:
            reason = f"outlines of {n_sph} sphere(s) found, {min_spheres} needed"
            return PoseFit(capture, None, points=int(keep.sum()), spheres=n_sph, reason=reason)
    uv, idx = uv[keep], idx[keep]
    r = res(sol.x)
    rms = float(np.sqrt(np.mean(r**2)))
    # The parameters' covariance with the edge bias marginalised (the full 7 x 7 inverse).
    cov_x = np.linalg.pinv(sol.jac.T @ sol.jac)[:6, :6] * float(r @ r) / max(1, len(r) - 7)
    info = _sphere_harmonics(r, sol.jac, uv, idx, T, artifact, K)
    cov = pose_covariance(T, cov_x)
    per = [
        {
            "sphere": int(j),
            "points": int(np.sum(idx == j)),
            "rms_px": float(np.sqrt(np.mean(r[idx == j] ** 2))),
        }
        for j in np.unique(idx)
    ]
    fit = PoseFit(
        capture,
        T,
        rms_px=rms,
        points=len(r),
        spheres=n_sph,
        std_deg=float(np.degrees(np.sqrt(np.trace(cov[:3, :3])))),
        std_mm=float(np.sqrt(np.trace(cov[3:, 3:]))),
        edge_bias_px=bias,
        per_sphere=per,
        rejected_points=int((~keep).sum()),
        outline=(uv, idx),
        cov=cov,
        spheres_info=info,
    )
    if rms > max_rms_px:
        fit.artifact2cam, fit.reason = None, f"rms misfit {rms:.2f} px above {max_rms_px} px"
    return fit


def _sphere_harmonics(r, J, uv, idx, T, artifact: Artifact, K) -> tuple:
    """What a view's residuals say of errors common to each sphere's outline: per sphere,
    the least-squares mean, ``cos`` and ``sin`` of its residuals (px) around its image (a
    sphere seen larger or smaller, or shifted). Returns ``(A'A, excess, dof)``: with ``A``
    those harmonics' derivatives by the fit's 7 parameters, ``excess`` the harmonics' sum of
    squares less what the points' own scatter gives them, and ``dof`` their number less the
    7 that the fit absorbs. () with too few spheres or points.
    """
    cen = _predicted_circles(T, artifact, K)[0]
    spheres = [j for j in np.unique(idx) if np.sum(idx == j) >= 8]
    if 3 * len(spheres) <= 7:
        return ()
    A, h, noise_tr, leftover, n_pts = [], [], 0.0, 0.0, 0
    for j in spheres:
        m = idx == j
        t = np.arctan2(uv[m, 1] - cen[j, 1], uv[m, 0] - cen[j, 0])
        H = np.column_stack([np.ones(m.sum()), np.cos(t), np.sin(t)])
        Hp = np.linalg.pinv(H)
        A.append(Hp @ J[m])
        h.append(Hp @ r[m])
        leftover += float(np.sum((r[m] - H @ h[-1]) ** 2))
        noise_tr += float(np.trace(np.linalg.pinv(H.T @ H)))
        n_pts += int(m.sum())
    A = np.concatenate(A)
    point_var = leftover / max(1, n_pts - 3 * len(spheres))
    excess = float(np.sum(np.concatenate(h) ** 2)) - point_var * noise_tr
    return (A.T @ A, excess, 3 * len(spheres) - 7)


def with_sphere_scatter(fits: list) -> list:
    """The good fits' covariances (``PoseFit.cov``) with each sphere's outline error as one
    more source: the points of an outline share an error (its shading, its sphere's make),
    which their own scatter does not show and which moves the pose several times more than
    it (about 4x on the twin). Its variance per harmonic, ``sigma_s^2``, is pooled over
    every view (their ``excess`` over their ``dof``); each view's covariance then gains
    ``sigma_s^2 (A'A)^-1``. Returns the list (the fits changed in place); the pooled
    ``sigma_s`` is in each fit's ``spheres_info``.
    """
    good = [f for f in fits if f.ok and f.cov is not None and len(f.spheres_info) == 3]
    dof = sum(f.spheres_info[2] for f in good)
    if not dof:
        return fits
    var = max(0.0, sum(f.spheres_info[1] for f in good) / dof)
    for f in good:
        AtA = f.spheres_info[0]
        extra = np.linalg.pinv(AtA)[:6, :6] * var
        f.cov = f.cov + pose_covariance(f.artifact2cam, extra)
        f.spheres_info = (*f.spheres_info, float(np.sqrt(var)))
        f.std_deg = float(np.degrees(np.sqrt(np.trace(f.cov[:3, :3]))))
        f.std_mm = float(np.sqrt(np.trace(f.cov[3:, 3:])))
    return fits


def track_poses(
    images,
    flange2base,
    cam2flange,
    K,
    first_centres_px,
    artifact: Artifact | None = None,
    captures=None,
    progress=None,
    **fit_kw,
) -> list[PoseFit]:
    """Poses of every image along a trajectory.

    ``images``: a sequence (or a callable ``i -> image``) of undistorted linear images;
    ``flange2base`` (n, 4, 4) the reported robot poses, ``cam2flange`` the hand-eye estimate.
    The first image starts from ``first_centres_px``; each next from the last good pose moved
    by the planned relative motion ``inv(F_k X) F_j X``.
    """
    artifact = artifact or Artifact.default()
    F = check_transform(flange2base, "flange2base")
    X = check_transform(cam2flange, "cam2flange")
    get = images if callable(images) else images.__getitem__
    captures = list(range(len(F))) if captures is None else list(captures)
    out: list[PoseFit] = []
    last = None  # (index, artifact2cam)
    for i in range(len(F)):
        if last is None:
            T0 = initial_pose(first_centres_px, artifact, K)
        else:
            j, Tj = last
            T0 = invert_transform(F[i] @ X) @ (F[j] @ X) @ Tj
        fit = fit_pose(get(i), T0, artifact, K, capture=captures[i], **fit_kw)
        if fit.ok:
            last = (i, fit.artifact2cam)
        elif last is None:
            raise ValueError(
                f"capture {captures[i]}: the first image's fit failed ({fit.reason}); check the "
                "annotated sphere centres (in the order of the artifact's spheres)"
            )
        out.append(fit)
        if progress is not None:
            progress(fit)
    return with_sphere_scatter(flag_inconsistent(out, F, X))


#: A pose fit is set aside when the artifact's pose in the base it implies lies this many
#: robust standard deviations (and at least the floor, mm and deg) from the other views'.
POSE_OUTLIER_SIGMAS = 6.0
POSE_OUTLIER_FLOOR_MM, POSE_OUTLIER_FLOOR_DEG = 2.0, 0.3


def flag_inconsistent(fits, flange2base, cam2flange) -> list[PoseFit]:
    """Set aside the fits that disagree with the others: every good fit implies the
    artifact's pose in the base, ``flange2base @ cam2flange @ artifact2cam``, the same for
    all up to the robot's, the hand-eye's and the fits' errors. A fit caught in a wrong
    local minimum (an outline given to the wrong sphere, a sphere at the image edge) lands
    millimetres away with a small misfit; here it fails, with how far it was, and the
    reduction takes the robot's pose for its stop.
    """
    good = [i for i, f in enumerate(fits) if f.ok]
    if len(good) < 4:
        return fits
    A = np.array([flange2base[i] @ cam2flange @ fits[i].artifact2cam for i in good])
    keep = np.ones(len(A), bool)
    for _ in range(2):  # the centre of all, then of those kept
        centre = transform_from_rotation(
            Rotation.from_matrix(A[keep, :3, :3]).mean(), np.median(A[keep, :3, 3], axis=0)
        )
        mm = np.linalg.norm(A[:, :3, 3] - centre[:3, 3], axis=1)
        deg = np.degrees(rotation_angle_between(A, centre))
        scale = POSE_OUTLIER_SIGMAS * 1.4826
        far_mm = mm > max(POSE_OUTLIER_FLOOR_MM, scale * float(np.median(mm[keep])))
        far_deg = deg > max(POSE_OUTLIER_FLOOR_DEG, scale * float(np.median(deg[keep])))
        keep = ~(far_mm | far_deg)
    for i, d_mm, d_deg, k in zip(good, mm, deg, keep, strict=True):
        if not k:
            fits[i].artifact2cam = None
            fits[i].reason = (
                f"{d_mm:.1f} mm and {d_deg:.2f} deg from where the other views and the robot's "
                "motion put the artifact: a wrong local fit, set aside"
            )
    return fits


def set_aside_uncertain(fits, angle_deg: float, position_mm: float) -> list[PoseFit]:
    """Set aside the fits less certain than the robot's own pose: a rotation or a centre
    whose standard uncertainty (``std_deg``, ``std_mm``: over the three axes) exceeds the
    robot's per-axis ``angle_deg`` and ``position_mm`` over the three axes. A view of three
    spheres close together can fit its outlines well and still leave its pose loose by
    degrees; the reduction then takes the robot's pose for its stop, with the robot's levels.
    """
    deg, mm = np.sqrt(3) * float(angle_deg), np.sqrt(3) * float(position_mm)
    for f in fits:
        if f.ok and (f.std_deg > deg or f.std_mm > mm):
            f.artifact2cam = None
            f.reason = (
                f"its pose's std {f.std_deg:.2f} deg and {f.std_mm:.1f} mm is wider than the "
                f"robot's own ({deg:.2f} deg, {mm:.1f} mm over the three axes): set aside"
            )
    return fits


def refine_intrinsics(fits, K, artifact: Artifact | None = None, principal_point: bool = True):
    """Joint refinement of the focal lengths and principal point with every good pose.

    ``principal_point=False`` holds the principal point: a shift of it and a rotation of
    every pose about the camera centre move the outlines almost alike, so the artifact
    determines it only weakly (about a pixel on 422 x 338 px images, benchmarks/
    bench_artifact.py), and a good checkerboard calibration may know it better.

    A 3D artifact seen from many directions is itself a calibration object: the spheres at
    different depths fix the perspective, and so the focal length apart from the distance,
    which a planar board near the image centre leaves uncertain. Minimises the tangent-cone
    misfit of all outline points over (fx, fy, cx, cy) and each image's pose and edge bias
    (sparse least squares). Returns the refined K (3, 3), the refitted ``PoseFit`` list (the
    failed ones unchanged) and the rms misfit px.
    """
    from scipy.sparse import lil_matrix

    artifact = artifact or Artifact.default()
    K = np.asarray(K, float)
    good = [i for i, f in enumerate(fits) if f.ok and len(f.outline)]
    if len(good) < 3:
        raise ValueError(f"refining the intrinsics needs three or more good poses, got {len(good)}")
    sizes = [len(fits[i].outline[1]) for i in good]
    x0 = [K[0, 0], K[1, 1], K[0, 2], K[1, 2]]
    for i in good:
        x0 += [*_params(fits[i].artifact2cam), fits[i].edge_bias_px]
    x0 = np.array(x0)

    held = np.array([K[0, 2], K[1, 2]])

    def residuals(x):
        fx, fy, cx, cy = x[:4]
        if not principal_point:
            cx, cy = held
        out = []
        for k, i in enumerate(good):
            uv, idx = fits[i].outline
            p = x[4 + 7 * k : 11 + 7 * k]
            rays = np.column_stack([(uv[:, 0] - cx) / fx, (uv[:, 1] - cy) / fy, np.ones(len(uv))])
            rays /= np.linalg.norm(rays, axis=1, keepdims=True)
            out.append(silhouette_residuals(_pose(p[:6]), artifact, rays, idx, fx) + p[6])
        return np.concatenate(out)

    J = lil_matrix((sum(sizes), len(x0)), dtype=int)
    row = 0
    for k, n in enumerate(sizes):
        J[row : row + n, : 4 if principal_point else 2] = 1
        J[row : row + n, 4 + 7 * k : 11 + 7 * k] = 1
        row += n
    sol = least_squares(
        residuals, x0, jac_sparsity=J, loss="soft_l1", f_scale=0.3, x_scale="jac", method="trf"
    )
    fx, fy, cx, cy = sol.x[:4]
    if not principal_point:
        cx, cy = held
    K1 = np.array([[fx, 0, cx], [0, fy, cy], [0, 0, 1.0]])
    out = list(fits)
    r = sol.fun
    row = 0
    for k, i in enumerate(good):
        n = sizes[k]
        p = sol.x[4 + 7 * k : 11 + 7 * k]
        f = dataclasses.replace(
            fits[i],
            artifact2cam=_pose(p[:6]),
            edge_bias_px=float(p[6]),
            rms_px=float(np.sqrt(np.mean(r[row : row + n] ** 2))),
        )
        out[i] = f
        row += n
    return K1, out, float(np.sqrt(np.mean(r**2)))
