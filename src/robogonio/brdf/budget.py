"""The uncertainty budget of BRDF samples, after the GUM: each source's relative standard
uncertainty per sample and channel, and their combination.

A sample is ``f = (S_m / S_r) f_ref(wi, wo)``: the ratio of the material's and the
reference's region-of-interest signals times the reference's BRDF, assigned to the
directions from the sample centre to the camera and to the bulb. Its sources
(``TERMS``), each a relative standard uncertainty (k = 1):

- ``noise``: shot and read noise of both images and their darks (from the reduction);
- ``reference``: the reference panel's calibration (``reference_rel_unc``), plus, with a
  Lambertian reference, its known departure from the PTFE model;
- ``camera_pose``: the camera pose's error at its stop, a rotation and a move of its
  centre with their correlation (each stop's covariance from the artifact's fit, or the
  stated levels per axis), through the reduction's own chain: the region of interest is
  the pixels the estimated pose puts at the sample centre, so the true camera's ray through
  them meets the sample elsewhere (``pose_jacobians``), which changes the light's direction
  and the view's, and the camera's centre changes the view's;
- ``camera_calibration``: where the artifact's fit gave each stop's covariance, the stated
  camera levels (``camera_position_mm``, ``camera_angle_deg``) as the part that no single
  view's fit sees (the intrinsics, the artifact's make), common to every sample; zero
  otherwise, the stated levels being then the stops' own;
- ``bulb_direction``: the bulb's position uncertainty, through the BRDF's local gradient;
- ``sample_height``: each surface's height against the stand (the irradiance's distance
  and cosine, and the material's directions);
- ``roi_average``: the sample averages the BRDF over the region of interest's directions
  and over the bulb's extent; the second-order bias of that average against the value at
  the centre directions, from the BRDF's local curvature. Where the images give the
  ratio's own curvature across the region, the region's part is a signed bias the data
  determine: it is removed from the value (``Budget.corrections``) and the term keeps
  ``ROI_RESIDUAL`` of it, with the bulb's extent's part from the neighbours;
- ``stray_light``: a uniform veiling radiance at ``stray_fraction`` of a white diffuser's
  radiance, which the dark frame (bulb off) does not remove. Where a light-trap scan
  measured it (``BudgetInputs.stray``, a ``robogonio.brdf.stray.StrayFit``), it is
  removed from the value (``Budget.corrections``) and the term is the fit's standard error
  at any view;
- ``nonlinearity``: the sensor's response departs from linear by up to ``nonlinearity``
  across its range; the ratio of two images at different levels carries it. Where the
  scan's bracketed frames determine the departure (``BudgetInputs.linearity``, a
  ``robogonio.brdf.linearity.LinearityFit``), it is removed from the value
  (``Budget.corrections``) and the term is the fit's standard error at the two levels;
- ``black_level``: drift of the black level between a frame and its dark.

The sensitivities to positions are the BRDF's local log-gradient and log-Hessian in the
isotropic coordinates ``q = (cos theta_i, cos theta_o, wi . wo)``, which stay smooth at
the zenith, fitted over the nearest valid samples (a local quadratic), times the analytic
Jacobians of ``q`` with respect to the camera, bulb and surface point; across the region,
the images' own slope. The terms are independent of each other (the camera's position and
pointing, which share a cause, are one term) and combined in quadrature; a sample also gets
the term that dominates it.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from robogonio.targets import ROI_RADIUS_MM

__all__ = [
    "COMMON_TO",
    "RANDOM",
    "ROI_BIAS_MAX",
    "ROI_RESIDUAL",
    "TERMS",
    "Budget",
    "BudgetInputs",
    "UncertaintyLevels",
    "budget",
    "budget_summary",
    "direction_jacobians",
    "isotropic_q",
    "local_log_quadratic",
    "mean_uncertainty",
    "pose_jacobians",
    "reference_rel_unc",
    "regions",
    "slope_across",
]

#: The regions the budget is summarised over: the highlight (half vector within 10 deg of
#: the normal), grazing (light or view beyond 70 deg), and the diffuse rest.
HIGHLIGHT_DEG, GRAZING_DEG = 10.0, 70.0

TERMS = (
    "noise",
    "reference",
    "camera_pose",
    "camera_calibration",
    "bulb_direction",
    "sample_height",
    "roi_average",
    "stray_light",
    "nonlinearity",
    "black_level",
)

#: What each term is common to: the samples that share one draw of its error. A term of
#: ``"capture"`` is random (independent from sample to sample); the others are systematic
#: over their group, which a fit or a rendering of the samples must treat as correlated.
COMMON_TO = {
    "noise": "capture",
    "reference": "every sample",
    "camera_pose": "stop",
    "camera_calibration": "every sample",
    "bulb_direction": "bulb",
    "sample_height": "every sample",
    "roi_average": "configuration",
    "stray_light": "every sample",
    "nonlinearity": "every sample",
    "black_level": "capture",
}
#: The terms that scatter from capture to capture: what repeats and neighbours can check.
RANDOM = tuple(t for t, g in COMMON_TO.items() if g == "capture")

#: A term that could not be computed for a sample (too few valid neighbours for the local
#: fit, a region of too few pixels) takes this percentile of the same term over the samples
#: where it could (in any channel when none of its own), or with none anywhere, the position
#: terms of a log-slope of ``FALLBACK_SLOPE`` per unit of q; the sample is flagged
#: (``Budget.fallback``).
FALLBACK_PERCENTILE = 95.0
FALLBACK_SLOPE = 50.0

#: The largest region-curvature bias (in ``ln f``) taken from the images: beyond it the
#: region's quadratic says more of its pixels' noise than of the BRDF (the default demo's
#: largest is 0.10).
ROI_BIAS_MAX = 0.5
#: The share of the region's curvature bias (``Budget.corrections``) that stays in the
#: ``roi_average`` term once it is removed: on calibrated 15 deg twins (satin_gold,
#: blue-metallic-paint, paper_blue, three seeds) the corrected error's median is 0.3 to 0.7
#: of the bias where it exceeds 3 %, and the curved samples' rms error falls 2 to 3 times.
ROI_RESIDUAL = 0.7

#: Neighbours of a local quadratic fit of ln f (10 coefficients in 3 coordinates).
NEIGHBOURS = 20
#: The local fit's ridge, in its normal equations scaled by the neighbours' extent.
RIDGE = 1e-6
#: The shortest distance in q over which a change to a neighbour counts as a slope.
SECANT_MIN_Q = 0.005
#: The nearest neighbours whose steepest change floors the gradient's magnitude.
STEEPEST_OF = 6
#: Step of the numerical position derivatives, mm.
STEP_MM = 0.5


@dataclass(frozen=True)
class UncertaintyLevels:
    """The stated levels the budget assumes, as ``[uncertainty]`` in ``rig.toml`` gives them
    (``stated``: the config section owns the defaults).

    Attributes
    ----------
    reference_rel_unc : float
        The reference panel's calibration, relative, k = 1, at normal incidence and view.
    reference_grazing : float
        Its rise toward grazing: times ``1 + reference_grazing ((1 - cos_i)^2 + (1 - cos_o)^2)``.
    camera_position_mm, bulb_position_mm : float
        Standard uncertainty of the camera's centre and of a bulb, per axis, mm.
    camera_angle_deg : float
        Standard uncertainty of the camera's pointing, per axis, deg.
    camera_view_deg : float
        With each stop's covariance from the artifact's fit: the pointing error of each
        view that the fit's residuals do not show, per axis, deg (added to each stop's).
    camera_angle_robot_deg, camera_position_robot_mm : float, optional
        With the fits' covariances: the pose uncertainty of a stop the artifact did not
        measure (its fit failed or disagreed with the robot), whose pose is the robot's;
        None: the stated levels.
    sample_height_mm : float
        Standard uncertainty of each surface's height against the stand, mm.
    roi_radius_mm, bulb_radius_mm : float
        Radius of the region of interest on the sample and of a bulb, mm.
    stray_fraction : float
        Veiling radiance as a fraction of a white diffuser's at normal incidence.
    nonlinearity : float
        Largest relative departure of the response from linear across the range.
    black_level_dn : float
        Standard uncertainty of the black level between a frame and its dark, DN.
    """

    reference_rel_unc: float
    reference_grazing: float
    camera_position_mm: float
    camera_angle_deg: float
    bulb_position_mm: float
    sample_height_mm: float
    roi_radius_mm: float
    bulb_radius_mm: float
    stray_fraction: float
    nonlinearity: float
    black_level_dn: float
    camera_view_deg: float = 0.0
    camera_angle_robot_deg: float | None = None
    camera_position_robot_mm: float | None = None

    @classmethod
    def stated(
        cls, u=None, poses: bool = True, bulbs: bool = True, roi_radius_mm: float = ROI_RADIUS_MM
    ) -> UncertaintyLevels:
        """The levels ``u`` states (a ``robogonio.config.UncertaintyConfig``, default the
        default rig's): the calibrated camera's and bulbs' uncertainties where a calibration
        measured the camera poses (``poses``) or the bulbs (``bulbs``), else the nominal
        rig's tolerances; ``roi_radius_mm``: the region the reduction measured.
        """
        from robogonio.config import UncertaintyConfig

        u = u if u is not None else UncertaintyConfig()
        return cls(
            reference_rel_unc=u.reference_rel_unc,
            reference_grazing=u.reference_grazing,
            camera_position_mm=u.camera_position_mm if poses else u.camera_position_nominal_mm,
            camera_angle_deg=u.camera_angle_deg if poses else u.camera_angle_nominal_deg,
            bulb_position_mm=u.bulb_position_mm if bulbs else u.bulb_position_nominal_mm,
            sample_height_mm=u.sample_height_mm,
            roi_radius_mm=roi_radius_mm,
            bulb_radius_mm=u.bulb_radius_mm,
            stray_fraction=u.stray_fraction,
            nonlinearity=u.nonlinearity,
            black_level_dn=u.black_level_dn,
            camera_view_deg=u.camera_view_deg,
            camera_angle_robot_deg=u.camera_angle_nominal_deg,
            camera_position_robot_mm=u.camera_position_nominal_mm,
        )


def reference_rel_unc(wi, wo, level: float = 0.01, grazing: float = 1.0) -> np.ndarray:
    """The reference panel's calibration uncertainty (relative, k = 1) at pairs (..., 3)."""
    ci = np.clip(np.asarray(wi, float)[..., 2], 0, 1)
    co = np.clip(np.asarray(wo, float)[..., 2], 0, 1)
    return level * (1 + grazing * ((1 - ci) ** 2 + (1 - co) ** 2))


@dataclass(frozen=True)
class BudgetInputs:
    """What the budget needs of each of n samples (sample frame, mm).

    Attributes
    ----------
    wi, wo : (n, 3) directions at the sample centre;  cam, bulb : (n, 3) positions.
    rgb, valid : (n, 3) the values and their validity.
    noise : (n, 3) relative noise of the ratio.
    level_m, level_r : (n, 3) the material's and reference's ROI signal as a fraction of
        the sensor's range; ``range_dn``: that range, DN.
    f_ref : (n, 3) the reference BRDF the reduction divided by; ``ptfe``: (n, 3) the PTFE
        model at the same pairs (differs from ``f_ref`` with a Lambertian reference).
    roi_gradient, roi_hessian : (n, 3, 2) per mm and (n, 3, 2, 2) per mm^2, optional
        How ``ln(S_m / S_r)`` varies across each region of interest on the sample plane,
        as the images show it (``robogonio.brdf.reduction.log_ratio_slope``): the BRDF's
        slope at the scale of the region, which the neighbouring samples cannot resolve.
    bulb_sigma_mm : (n,), optional
        Each sample's bulb position uncertainty per axis, mm, where bulbs differ (a bulb the
        mirror calibration did not triangulate keeps the arch drawing's tolerance); else
        ``UncertaintyLevels.bulb_position_mm`` for every sample.
    pose_cov : (n, 6, 6), optional
        Each sample's camera pose covariance at its stop, in the sample frame
        (``robogonio.frames.POSE_COV_ORDER``), as the artifact's fit of that stop gives it;
        NaN where the fit gave none. Without it every stop takes the stated levels per axis.
    linearity : LinearityFit, optional
        The response's departure from linear as the scan's bracketed frames determine it
        (``robogonio.brdf.linearity``); without it the stated bound ``nonlinearity``.
    stray : StrayFit, optional
        The stray light's fraction as a light-trap scan measured it
        (``robogonio.brdf.stray``); without it the stated level ``stray_fraction``.
    """

    wi: np.ndarray
    wo: np.ndarray
    cam: np.ndarray
    bulb: np.ndarray
    rgb: np.ndarray
    valid: np.ndarray
    noise: np.ndarray
    level_m: np.ndarray
    level_r: np.ndarray
    range_dn: float
    f_ref: np.ndarray
    ptfe: np.ndarray
    roi_gradient: np.ndarray | None = None
    roi_hessian: np.ndarray | None = None
    bulb_sigma_mm: np.ndarray | None = None
    pose_cov: np.ndarray | None = None
    linearity: object = None
    stray: object = None

    def bulb_sigma(self, levels) -> np.ndarray | float:
        """The bulb position's uncertainty per axis, mm: (n,) or one for all."""
        if self.bulb_sigma_mm is None:
            return levels.bulb_position_mm
        return np.asarray(self.bulb_sigma_mm, float)

    def pose_covs(self, levels) -> tuple[np.ndarray, np.ndarray]:
        """The camera pose's covariance of each sample's stop (n, 6, 6) and the part common
        to every stop (6, 6): where the fits gave them, each fit's own plus the pointing error
        of a view that its residuals do not show (``camera_view_deg`` per axis), and the
        stated levels as the common part (a sample whose stop has none, its pose the robot's,
        takes ``camera_angle_robot_deg`` and ``camera_position_robot_mm`` as its own: the
        nominal rig's levels); else the stated levels per axis and nothing common.
        """
        n = len(self.wi)
        stated = np.diag([np.radians(levels.camera_angle_deg) ** 2] * 3
                         + [levels.camera_position_mm**2] * 3)  # fmt: skip
        if self.pose_cov is None:
            return np.broadcast_to(stated, (n, 6, 6)), np.zeros((6, 6))
        cov = np.array(self.pose_cov, float).reshape(n, 6, 6)
        cov[:, :3, :3] += np.eye(3) * np.radians(levels.camera_view_deg) ** 2
        none = ~np.isfinite(cov).all(axis=(1, 2))
        deg = levels.camera_angle_robot_deg
        mm = levels.camera_position_robot_mm
        cov[none] = stated if deg is None or mm is None else np.diag(
            [np.radians(deg) ** 2] * 3 + [mm**2] * 3)  # fmt: skip
        return cov, stated


@dataclass(frozen=True)
class Budget:
    """Each term's relative standard uncertainty (n, 3), their combination, the dominant
    term's index into ``TERMS`` per sample and channel, and ``fallback``: per term, the
    (n, 3) samples whose value is the conservative fallback (``FALLBACK_PERCENTILE``).

    ``loadings``: for the terms whose one error is common to many samples and moves each
    sample its own way, each sample's change of ``ln f`` per unit of that error's independent
    components, (n, 3, k): their norm is the term (before any floor), and two samples'
    difference is what a shared error does to their ratio, which a check of repeated
    measurements sees. Common to every sample: ``camera_calibration`` (the common pose
    error through each stop's chain), ``sample_height`` (each surface's height through
    each sample's directions), ``nonlinearity`` (the response's one departure, through
    each sample's two levels) and ``stray_light`` (the one veiling fraction, through each
    sample's ``(1/f - 1/f_ref) / (pi cos_i)``). Common to the samples of one group:
    ``camera_pose`` (a stop's pose error, k = 6) and ``bulb_direction`` (a bulb's position
    error, k = 3: the zenith bulb seen from every azimuth changes each view its own way).

    ``corrections``: per term, the signed bias of ``ln f`` (n, 3) that the data determine
    and the reduction removes from the value (``roi_average``: the region's mean against its
    centre, from the images' curvature; ``nonlinearity``: the response's fitted departure
    from linear at the two signals' levels; ``stray_light``: the light trap's stray light in
    the two signals); the term states what is left of it.
    """

    terms: dict
    combined: np.ndarray
    dominant: np.ndarray
    fallback: dict = dataclasses.field(default_factory=dict)
    loadings: dict = dataclasses.field(default_factory=dict)
    corrections: dict = dataclasses.field(default_factory=dict)

    def flagged(self) -> np.ndarray:
        """(n, 3): the samples with any term at its fallback."""
        out = np.zeros(self.combined.shape, bool)
        for m in self.fallback.values():
            out |= m
        return out

    def medians(self, select=None) -> dict:
        """Median of each term and of the combination over the finite (selected) samples,
        per channel: ``{term: [r, g, b]}``.
        """
        out = {}
        for name, u in [*self.terms.items(), ("combined", self.combined)]:
            sel = np.isfinite(u) & (True if select is None else select)
            out[name] = [
                float(np.median(u[sel[:, c], c])) if sel[:, c].any() else None
                for c in range(u.shape[1])
            ]
        return out


def isotropic_q(wi, wo) -> np.ndarray:
    """Isotropic coordinates (..., 3) of pairs: ``cos theta_i``, ``cos theta_o`` and
    ``wi . wo``. An isotropic BRDF is a function of them, and a smooth one wherever it is
    smooth in the directions, the zenith included (where the angles' azimuths, and a frame
    built on them, swing with the slightest move).
    """
    wi, wo = np.asarray(wi, float), np.asarray(wo, float)
    return np.stack([wi[..., 2], wo[..., 2], np.sum(wi * wo, axis=-1)], -1)


def _unit(v):
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def direction_jacobians(cam, bulb, point=None) -> dict:
    """The derivatives of q by the camera, bulb and surface point, each (n, 3, 3), per mm:
    with ``w = p / |p|``, ``dw/dp = (I - w w') / |p|``, so ``d cos/dp = (z - cos w) / |p|``
    and ``d (wi . wo) / d p_bulb = (wo - (wi . wo) wi) / |p_bulb|`` (and the camera's
    alike); a point moved by ``dx`` moves both directions as camera and bulb moved by
    ``-dx``.
    """
    x = np.zeros(3) if point is None else np.asarray(point, float)
    b, c = np.asarray(bulb, float) - x, np.asarray(cam, float) - x
    rb, rc = np.linalg.norm(b, axis=-1), np.linalg.norm(c, axis=-1)
    wi, wo = b / rb[:, None], c / rc[:, None]
    d = np.sum(wi * wo, axis=-1)
    z = np.array([0.0, 0.0, 1.0])
    Jb, Jc = np.zeros((len(b), 3, 3)), np.zeros((len(b), 3, 3))
    Jb[:, 0] = (z - wi[:, 2:] * wi) / rb[:, None]
    Jb[:, 2] = (wo - d[:, None] * wi) / rb[:, None]
    Jc[:, 1] = (z - wo[:, 2:] * wo) / rc[:, None]
    Jc[:, 2] = (wi - d[:, None] * wo) / rc[:, None]
    return {"cam": Jc, "bulb": Jb, "point": -(Jb + Jc)}


def pose_jacobians(cam) -> tuple[np.ndarray, np.ndarray]:
    """How a camera pose error moves what a sample measures: ``Dx`` (n, 3, 6), the region of
    interest's centre on the sample plane, and ``Dc`` (n, 3, 6), the camera's centre, per
    unit of the pose's error ``(omega, dc)`` (``robogonio.frames.POSE_COV_ORDER``) about a
    camera at ``cam`` (n, 3) that looks at the sample centre. The region is the pixels that
    the estimated pose puts at the centre; the true camera's ray through them leaves
    ``c + dc`` along ``u + omega x u`` (``u = -c / |c|``) and meets the plane at
    ``dx = P (dc + |c| omega x u)``, with ``P v = v - u v_z / u_z`` (along the ray onto the
    plane).
    """
    c = np.asarray(cam, float)
    r = np.linalg.norm(c, axis=-1)
    u = -c / r[:, None]
    ux = np.zeros((len(c), 3, 3))
    ux[:, 0, 1], ux[:, 0, 2], ux[:, 1, 2] = -u[:, 2], u[:, 1], -u[:, 0]
    ux -= ux.transpose(0, 2, 1)  # [u]x: [u]x v = u x v
    V = np.concatenate([-r[:, None, None] * ux, np.broadcast_to(np.eye(3), ux.shape)], axis=2)
    P = np.repeat(np.eye(3)[None], len(c), axis=0)
    P[:, :, 2] -= u / u[:, 2:]
    Dc = np.zeros_like(V)
    Dc[:, :, 3:] = np.eye(3)
    return P @ V, Dc


def local_log_quadratic(
    q, logf, ok, k: int = NEIGHBOURS, ridge: float = RIDGE, steepest: bool = True
):
    """Gradient (n, 3) and Hessian (n, 3, 3) of ``logf`` (n,) at each point ``q`` (n, 3)
    from a least-squares quadratic over its ``k`` nearest valid neighbours (``ok``, n).
    NaN where fewer than ``k`` valid points exist. ``steepest``: the gradient at least as
    steep as the steepest change to the nearest neighbours (an uncertainty's slope, which a
    coarse grid's quadratic flattens); False, the quadratic's own (a slope to correct by).
    """
    from scipy.spatial import cKDTree

    n = len(q)
    g, H = np.full((n, 3), np.nan), np.full((n, 3, 3), np.nan)
    idx = np.flatnonzero(ok)
    if len(idx) < k:
        return g, H
    _, nb = cKDTree(q[idx]).query(q, k=k)
    d = q[idx][nb] - q[:, None, :]  # (n, k, 3)
    iu = np.triu_indices(3)
    quad = d[..., iu[0]] * d[..., iu[1]] * np.where(iu[0] == iu[1], 0.5, 1.0)
    X = np.concatenate([np.ones((n, k, 1)), d, quad], axis=-1)  # (n, k, 10)
    y = logf[idx][nb]
    scale = np.maximum(np.abs(d).max(axis=(1, 2)), 1e-6)  # per point: condition the solve
    s = np.concatenate(
        [np.ones((n, 1)), np.repeat(scale[:, None], 3, 1), np.repeat(scale[:, None] ** 2, 6, 1)],
        axis=1,
    )
    Xs = X / s[:, None, :]
    A = np.einsum("nki,nkj->nij", Xs, Xs) + ridge * np.eye(10)
    b = np.einsum("nki,nk->ni", Xs, y)
    c = np.linalg.solve(A, b[..., None])[..., 0] / s
    g = c[:, 1:4]
    h = c[:, 4:]
    H = np.zeros((n, 3, 3))
    H[:, iu[0], iu[1]] = h
    H[:, iu[1], iu[0]] = h
    if not steepest:
        return g, H
    # A quadratic over a coarse grid flattens a steep lobe: the gradient is taken at least
    # as steep as the steepest change to the nearest neighbours (its direction kept).
    near = min(STEEPEST_OF, k - 1)
    dist = np.linalg.norm(d[:, 1 : near + 1], axis=-1)
    # Neighbours of (nearly) the same configuration measure the noise, not a slope.
    secant = np.abs(y[:, 1 : near + 1] - logf[:, None]) / np.maximum(dist, SECANT_MIN_Q)
    steep = np.nan_to_num(np.max(secant, axis=1), nan=0.0)
    norm = np.linalg.norm(g, axis=1)
    g = g * np.where(norm > 0, np.maximum(1.0, steep / np.maximum(norm, 1e-300)), 1.0)[:, None]
    return g, H


def _irradiance_height(bulb) -> np.ndarray:
    """The derivative of ln(cos_i / r^2) by the surface point's height, (n,), per mm."""
    z = np.array([0.0, 0.0, STEP_MM])

    def ln_e(x):
        v = bulb - x
        r2 = np.sum(v * v, axis=-1)
        return np.log(v[..., 2] / np.sqrt(r2) / r2)

    with np.errstate(invalid="ignore", divide="ignore"):  # a bulb at the horizon: no term
        return (ln_e(z) - ln_e(np.zeros(3))) / STEP_MM


def slope_across(G, w) -> np.ndarray:
    """The slope (n,) across the direction ``w`` (n, 3) that a slope ``G`` (n, 2) per mm
    of the surface shows: the surface's x and y, seen from ``w``, are foreshortened to
    ``T = (I - w w')[:, :2]``, so a slope along them is ``T (T'T)^-1 G`` across ``w``
    (``1 / cos`` larger along the tilt).
    """
    T = (np.eye(3)[None] - w[:, :, None] * w[:, None, :])[:, :, :2]
    TtT = np.einsum("nki,nkj->nij", T, T)
    x = np.linalg.solve(TtT + 1e-9 * np.eye(2), G[..., None])[..., 0]
    return np.linalg.norm(np.einsum("nki,ni->nk", T, x), axis=1)


def _camera_share(inp: BudgetInputs) -> np.ndarray:
    """The camera's share (n,) of a surface point's slope: ``(1 / r_c) / (1 / r_b + 1 / r_c)``.
    A point of the surface moved by ``dx`` turns the light direction by ``dx / r_b`` and the
    view by ``dx / r_c`` (each over its own distance): the region's slope is the sum of the
    two, and the images cannot tell them apart. With the BRDF about as steep in either
    direction (as it is where it is steep: a lobe about the half vector), each one's share
    is its inverse distance's.
    """
    inv_b = 1 / np.linalg.norm(inp.bulb, axis=1)
    inv_c = 1 / np.linalg.norm(inp.cam, axis=1)
    return inv_c / (inv_b + inv_c)


def _from_the_images(terms, c: int, inp: BudgetInputs, levels, corrections, bulb_extent):
    """Channel ``c``'s bulb and averaging terms from the region's own slope: a bulb position
    error of ``sigma`` per axis changes ``ln f`` by ``sigma`` times the bulb's share of the
    gradient per mm (``_camera_share``), taken across its direction (``slope_across``),
    which floors the bulb's term. The region's mean departs from the value at its centre by
    ``tr((H + G G') R^2 / 4) / 2``: where the images give ``H``, that bias goes into
    ``corrections`` (n, C) and the averaging term is ``ROI_RESIDUAL`` of it, with
    ``bulb_extent`` (n,), the bulb's extent's part.
    """
    G = np.nan_to_num(inp.roi_gradient[:, c], nan=0.0)
    H = np.full((len(G), 2, 2), np.nan) if inp.roi_hessian is None else inp.roi_hessian[:, c]
    share = 1 - _camera_share(inp)
    floor = inp.bulb_sigma(levels) * share * slope_across(G, inp.wi)
    terms["bulb_direction"][:, c] = np.fmax(terms["bulb_direction"][:, c], floor)
    have = np.isfinite(H).all(axis=(1, 2))
    curv = np.nan_to_num(H) + G[:, :, None] * G[:, None, :]
    bias = np.where(have, 0.5 * np.trace(curv, axis1=1, axis2=2) * levels.roi_radius_mm**2 / 4, 0)
    # A second-order bias beyond ROI_BIAS_MAX is no small curvature across the region (a
    # quadratic fitted to a few grazing pixels): it is not removed, and the neighbours' term
    # stays.
    have &= np.abs(bias) <= ROI_BIAS_MAX
    bias = np.where(have, bias, 0.0)
    corrections[:, c] = bias
    own = np.hypot(ROI_RESIDUAL * bias, bulb_extent)
    terms["roi_average"][:, c] = np.where(have, own, terms["roi_average"][:, c])


def _height_slopes(c: int, inp: BudgetInputs, g, Jx, dlne) -> tuple[np.ndarray, np.ndarray]:
    """How ``ln f`` changes (n,) per mm of the material's and of the reference's height. A
    surface raised by ``h`` is met by the camera's ray through the centre's pixels at
    ``h (c_x / c_z, c_y / c_z, 1)`` (toward the camera, ``tan theta_o`` along the view):
    the material's BRDF changes by its slope along that move (the images' across the
    surface where they give one, the neighbours' through the point), and each surface's
    irradiance ``cos_i / r^2`` by its own (``dlne`` up, ``3 b_xy / r^2`` across).
    """
    t = inp.cam[:, :2] / inp.cam[:, 2:]
    across = np.einsum("nij,ni->nj", Jx, g)[:, :2]
    if inp.roi_gradient is not None:
        G = inp.roi_gradient[:, c]
        across = np.where(np.isfinite(G).all(axis=1)[:, None], G, across)
    e_xy = 3 * inp.bulb[:, :2] / np.sum(inp.bulb**2, axis=1)[:, None]
    irradiance = dlne + np.sum(e_xy * t, axis=1)
    own = np.sum(across * t, axis=1) + np.einsum("ni,ni->n", g, Jx[:, :, 2]) + irradiance
    return own, irradiance


def _sqrt_psd(cov) -> np.ndarray:
    """A square root ``S`` (..., k, k) of positive semi-definite ``cov`` (..., k, k):
    ``S S' = cov``.
    """
    cov = np.asarray(cov, float)
    w, V = np.linalg.eigh(0.5 * (cov + np.swapaxes(cov, -1, -2)))
    return V * np.sqrt(np.clip(w, 0, None))[..., None, :]


def _camera_terms(terms, c: int, inp: BudgetInputs, g, J, pose, loadings) -> np.ndarray:
    """Channel ``c``'s ``camera_pose`` and ``camera_calibration`` terms from the pose's
    covariances (``BudgetInputs.pose_covs``) through the reduction's chain: a pose error
    ``delta`` changes ``ln f`` by ``L delta``, ``L = grad_x Dx + grad_c Dc``
    (``pose_jacobians``), with ``grad_x`` the slope across the surface (the images', where
    they give one, else the neighbours' gradient through the point) and ``grad_c`` the
    neighbours' gradient through the camera's centre; each term is ``sqrt(L cov L')``. The
    centre's part is taken at least as steep as the camera's share of the images' slope
    (a coarse grid's quadratic flattens a steep lobe). Returns the samples (n,) whose terms
    could not be computed, or only from the neighbours where the images gave no slope (a
    region fit that failed), which the fallback then raises.
    """
    Dx, Dc, cov_stop, cov_common = pose
    gc = np.einsum("nij,ni->nj", J["cam"], g)
    gx = np.einsum("nij,ni->nj", J["point"], g)
    floor, have = np.zeros(len(gc)), np.ones(len(gc), bool)
    if inp.roi_gradient is not None:
        G = inp.roi_gradient[:, c]
        have = np.isfinite(G).all(axis=1)
        img = np.concatenate([np.nan_to_num(G), np.zeros((len(G), 1))], axis=1)
        gx = np.where(have[:, None], img, gx)
        floor = _camera_share(inp) * slope_across(np.nan_to_num(G), inp.wo)
    L = np.einsum("ni,nij->nj", gx, Dx) + np.einsum("ni,nij->nj", gc, Dc)
    centre = np.sqrt(np.trace(cov_stop[:, 3:, 3:], axis1=1, axis2=2) / 3)
    own = np.einsum("ni,nij->nj", L, _sqrt_psd(cov_stop))
    loadings.setdefault("camera_pose", np.zeros((len(L), len(terms["noise"][0]), 6)))
    loadings["camera_pose"][:, c] = own
    terms["camera_pose"][:, c] = np.fmax(np.linalg.norm(own, axis=1), centre * floor)
    load = L @ _sqrt_psd(cov_common)
    loadings.setdefault("camera_calibration", np.zeros((len(L), len(terms["noise"][0]), 6)))
    loadings["camera_calibration"][:, c] = load
    common = np.linalg.norm(load, axis=1)
    c_common = np.sqrt(np.trace(cov_common[3:, 3:]) / 3)
    terms["camera_calibration"][:, c] = np.fmax(common, c_common * floor)
    return ~np.isfinite(L).all(axis=1) | ~have


def budget(inp: BudgetInputs, levels: UncertaintyLevels) -> Budget:
    """The budget of every sample and channel (see the module's description)."""
    n = len(inp.wi)
    J = direction_jacobians(inp.cam, inp.bulb)
    q = isotropic_q(inp.wi, inp.wo)
    ci = np.clip(inp.wi[:, 2], 1e-3, 1)
    channels = np.shape(inp.rgb)[1]
    terms = {t: np.full((n, channels), np.nan) for t in TERMS}
    missing = {t: np.zeros((n, channels), bool) for t in _FITTED}
    loadings: dict = {}
    terms["noise"] = np.asarray(inp.noise, float)
    ref = reference_rel_unc(inp.wi, inp.wo, levels.reference_rel_unc, levels.reference_grazing)
    model = np.abs(inp.f_ref / np.where(inp.ptfe > 0, inp.ptfe, np.nan) - 1)
    terms["reference"] = np.sqrt(ref[:, None] ** 2 + model**2)
    dlne = _irradiance_height(inp.bulb)
    # The region of interest: a disc of radius R on the surface has a per-axis variance
    # R^2 / 4; a bulb's disc r^2 / 4 across its direction.
    cov_x = np.diag([1.0, 1.0, 0.0]) * levels.roi_radius_mm**2 / 4
    rb = _unit(inp.bulb)
    cov_b = (np.eye(3)[None] - rb[:, :, None] * rb[:, None, :]) * levels.bulb_radius_mm**2 / 4
    Jx, Jb = J["point"], J["bulb"]
    pose = (*pose_jacobians(inp.cam), *inp.pose_covs(levels))
    cov_qx = Jx @ cov_x @ Jx.transpose(0, 2, 1)
    cov_qb = Jb @ cov_b @ Jb.transpose(0, 2, 1)
    corrections = np.zeros((n, channels))
    with np.errstate(divide="ignore", invalid="ignore"):
        logf = np.log(np.where(inp.valid & (inp.rgb > 0), inp.rgb, np.nan))
    for c in range(channels):
        g, H = local_log_quadratic(q, logf[:, c], inp.valid[:, c] & np.isfinite(logf[:, c]))
        no_pose = _camera_terms(terms, c, inp, g, J, pose, loadings)
        bulb = np.reshape(inp.bulb_sigma(levels), (-1, 1)) * np.einsum("nij,ni->nj", Jb, g)
        loadings.setdefault("bulb_direction", np.zeros((n, channels, 3)))
        loadings["bulb_direction"][:, c] = bulb
        terms["bulb_direction"][:, c] = np.linalg.norm(bulb, axis=1)
        dq_h = Jx[:, :, 2]  # a surface raised by h moves the point up: q(x + h z)
        own = np.einsum("ni,ni->n", g, dq_h) + dlne
        terms["sample_height"][:, c] = levels.sample_height_mm * np.sqrt(own**2 + dlne**2)
        loadings.setdefault("sample_height", np.zeros((n, channels, 2)))
        loadings["sample_height"][:, c] = levels.sample_height_mm * np.stack([own, dlne], -1)
        curv = H + g[:, :, None] * g[:, None, :]
        extent = 0.5 * np.einsum("nij,nji->n", curv, cov_qb)
        terms["roi_average"][:, c] = np.abs(0.5 * np.einsum("nij,nji->n", curv, cov_qx) + extent)
        missing["bulb_direction"][:, c] = ~np.isfinite(g).all(axis=1)
        missing["sample_height"][:, c] = missing["bulb_direction"][:, c]
        missing["camera_pose"][:, c] = no_pose
        missing["camera_calibration"][:, c] = no_pose & bool(np.any(pose[3]))
        missing["roi_average"][:, c] = ~np.isfinite(H).all(axis=(1, 2))
        if inp.roi_gradient is not None:
            _from_the_images(terms, c, inp, levels, corrections, np.abs(extent))
    with np.errstate(divide="ignore", invalid="ignore"):
        stray = levels.stray_fraction / (np.pi * ci[:, None]) * (1 / inp.rgb - 1 / inp.f_ref)
        if inp.stray is not None:
            stray = inp.stray.loading(inp.rgb, inp.f_ref, ci)
        terms["stray_light"] = np.abs(stray)
        # One fraction for every sample: a sample lit at 75 deg carries four times the share
        # of one lit at 15 deg, so a reciprocal pair differs by it.
        loadings["stray_light"] = stray[..., None]
        span = inp.level_m - inp.level_r
        fitted = inp.linearity
        level_nl = levels.nonlinearity if fitted is None else fitted.std
        terms["nonlinearity"] = level_nl * np.abs(span)
        loadings["nonlinearity"] = (level_nl * span)[..., None]  # one error, each span its own
        bl = levels.black_level_dn / inp.range_dn
        terms["black_level"] = bl * np.sqrt(1 / inp.level_m**2 + 1 / inp.level_r**2)
    ok = np.asarray(inp.valid, bool)
    for t in TERMS:
        terms[t] = np.where(ok, np.nan_to_num(terms[t], nan=0.0, posinf=0.0), np.nan)
    fallback = _fall_back(terms, missing, ok, J, levels, inp.bulb_sigma(levels), pose)
    stack = np.stack([terms[t] for t in TERMS])
    combined = np.sqrt(np.sum(stack**2, axis=0))
    dominant = np.where(ok, np.argmax(np.nan_to_num(stack, nan=-1.0), axis=0), -1)
    corrections = {"roi_average": np.where(ok, np.nan_to_num(corrections), np.nan)}
    if inp.linearity is not None:
        corrections["nonlinearity"] = np.where(ok, np.nan_to_num(inp.linearity.correction(
            inp.level_m, inp.level_r)), np.nan)  # fmt: skip
    if inp.stray is not None:
        corrections["stray_light"] = np.where(ok, np.nan_to_num(inp.stray.correction(
            inp.rgb, inp.f_ref, ci)), np.nan)  # fmt: skip
    return Budget(terms=terms, combined=combined, dominant=dominant, fallback=fallback,
                  loadings=loadings, corrections=corrections)  # fmt: skip


#: The terms that rest on a fit (the neighbours' or the region's) and can fail to.
_FITTED = ("camera_pose", "camera_calibration", "bulb_direction", "sample_height", "roi_average")


def _fall_back(terms, missing, ok, J, levels, bulb_sigma, pose) -> dict:
    """Give every valid sample whose fitted term could not be computed a conservative value:
    the ``FALLBACK_PERCENTILE`` of the term where it was computed in the same channel (else
    in any channel), or, with none, the positions' change of q times ``FALLBACK_SLOPE``.
    Returns the flags.
    """
    Dx, _, cov_stop, cov_common = pose
    # A unit log-slope along q through every path the pose moves it by.
    reach = np.linalg.norm(np.einsum("nij,njk->nik", J["point"], Dx), axis=1)  # (n, 6)
    slope = {
        "camera_pose": np.sqrt(np.einsum("ni,nij,nj->n", reach, cov_stop, reach)),
        "camera_calibration": np.sqrt(np.einsum("ni,ij,nj->n", reach, cov_common, reach)),
        "bulb_direction": bulb_sigma * np.linalg.norm(J["bulb"], axis=(1, 2)),
        "sample_height": levels.sample_height_mm * np.linalg.norm(J["point"][:, :, 2], axis=1),
        "roi_average": levels.roi_radius_mm**2 / 8 * np.linalg.norm(J["point"], axis=(1, 2)) ** 2,
    }
    out = {}
    for t, miss in missing.items():
        flag = miss & ok
        if not flag.any():
            continue
        anywhere = ok & ~miss
        for c in range(ok.shape[1]):
            good = ok[:, c] & ~miss[:, c]
            if good.any():
                value = np.percentile(terms[t][good, c], FALLBACK_PERCENTILE)
            elif anywhere.any():  # the same geometry in the other channels
                value = np.percentile(terms[t][anywhere], FALLBACK_PERCENTILE)
            else:
                value = FALLBACK_SLOPE * slope[t][flag[:, c]]
            terms[t][flag[:, c], c] = np.fmax(terms[t][flag[:, c], c], value)
        out[t] = flag
    return out


def mean_uncertainty(b: Budget, groups: dict, select=None) -> dict:
    """The relative standard uncertainty of the samples' mean (a cube's mean albedo, say),
    per term and channel, with each term's errors correlated as ``COMMON_TO`` says: fully
    within a group and independent across groups. ``groups`` maps a group name
    (``"stop"``, ``"bulb"``, ``"capture"``, ``"configuration"``) to each sample's label (n,);
    ``"every sample"`` is one group. Returns ``{term: [r, g, b], "combined": [...],
    "random": [...], "systematic": [...]}``.
    """
    n = len(b.combined)
    labels = {"every sample": np.zeros(n, int), **{k: np.asarray(v) for k, v in groups.items()}}
    out = {}
    for t in TERMS:
        lab = labels[COMMON_TO[t]]
        vals = []
        for c in range(b.combined.shape[1]):
            m = np.isfinite(b.terms[t][:, c]) & (True if select is None else select)
            if not m.any():
                vals.append(None)
                continue
            # Var of the mean of relative errors: sum over groups of (sum of u in group)^2 / N^2.
            _, inv = np.unique(lab[m], return_inverse=True)
            s = np.bincount(inv, weights=b.terms[t][m, c])
            vals.append(float(np.sqrt(np.sum(s**2)) / m.sum()))
        out[t] = vals

    def quad(names):
        return [
            None
            if any(out[t][c] is None for t in names)
            else float(np.sqrt(sum(out[t][c] ** 2 for t in names)))
            for c in range(b.combined.shape[1])
        ]

    out["random"] = quad(RANDOM)
    out["systematic"] = quad([t for t in TERMS if t not in RANDOM])
    out["combined"] = quad(TERMS)
    return out


def regions(wi, wo) -> dict:
    """Masks (n,) of the ``highlight``, ``grazing`` and ``diffuse`` regions of pairs."""
    wi, wo = np.asarray(wi, float), np.asarray(wo, float)
    h = _unit(wi + wo)
    th = np.degrees(np.arccos(np.clip(h[:, 2], -1, 1)))
    graze = np.degrees(np.arccos(np.clip(np.minimum(wi[:, 2], wo[:, 2]), -1, 1)))
    hi = th < HIGHLIGHT_DEG
    gr = ~hi & (graze > GRAZING_DEG)
    return {"diffuse": ~hi & ~gr, "highlight": hi, "grazing": gr}


def budget_summary(wi, wo, b: Budget, levels: UncertaintyLevels) -> dict:
    """JSON-ready: each term's median per region and channel, how often each term dominates,
    the median combined and expanded (k = 2) uncertainty, and the levels assumed.
    """
    from dataclasses import asdict

    out = {"levels": asdict(levels), "regions": {}}
    for name, m in regions(wi, wo).items():
        med = b.medians(m[:, None])
        out["regions"][name] = {
            "samples": int(m.sum()),
            "median": {
                k: [None if v is None else round(v, 6) for v in vs] for k, vs in med.items()
            },
        }
    dom = b.dominant[b.dominant >= 0]
    out["dominant"] = {t: int(np.sum(dom == i)) for i, t in enumerate(TERMS) if np.any(dom == i)}
    out["common_to"] = dict(COMMON_TO)
    out["fallback"] = {t: int(m.sum()) for t, m in b.fallback.items()}
    fin = b.combined[np.isfinite(b.combined)]
    out["median_combined"] = round(float(np.median(fin)), 6) if fin.size else None
    out["median_expanded_k2"] = round(2 * float(np.median(fin)), 6) if fin.size else None
    return out
