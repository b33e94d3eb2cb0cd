"""The uncertainty budget's parts against independent constructions."""

import dataclasses

import numpy as np
import pytest

from robogonio.brdf import budget as B
from robogonio.brdf.reduction import SurfaceBasis, log_ratio_slope, surface_fit
from robogonio.frames import cartesian_from_spherical


def test_local_quadratic_recovers_a_known_log_brdf():
    g = np.random.default_rng(1)
    q = g.uniform(-1, 1, (400, 3))
    grad, hess = (
        np.array([0.5, -1.0, 2.0]),
        np.array([[1.0, 0.2, 0], [0.2, -0.5, 0.1], [0, 0.1, 0.3]]),
    )
    logf = 0.3 + q @ grad + 0.5 * np.einsum("ni,ij,nj->n", q, hess, q)
    G, H = B.local_log_quadratic(q, logf, np.ones(len(q), bool))
    inner = np.all(np.abs(q) < 0.7, axis=1)  # neighbours on every side
    np.testing.assert_allclose(G[inner], grad + q[inner] @ hess, atol=1e-4)  # a small ridge
    np.testing.assert_allclose(H[inner], np.broadcast_to(hess, H[inner].shape), atol=1e-3)
    G2, _ = B.local_log_quadratic(q[:5], logf[:5], np.ones(5, bool))
    assert np.isnan(G2).all()  # too few points for a fit


def test_the_slope_across_a_direction_undoes_the_foreshortening():
    # A surface slope G per mm along x, seen from a view tilted by theta about y: along the
    # view's tangent the same change happens over cos(theta) as much angle-space distance.
    theta = np.radians([0.0, 40.0, 75.0])
    w = cartesian_from_spherical(1.0, theta, np.zeros(3))
    G = np.tile([[0.2, 0.0]], (3, 1))
    np.testing.assert_allclose(B.slope_across(G, w), 0.2 / np.cos(theta), rtol=1e-6)
    Gy = np.tile([[0.0, 0.2]], (3, 1))  # across the tilt: not foreshortened
    np.testing.assert_allclose(B.slope_across(Gy, w), 0.2, rtol=1e-6)


def test_the_images_slope_is_the_ratio_of_their_fits():
    g = np.random.default_rng(2)
    xy = g.uniform(-15, 15, (3000, 2))
    slope = np.array([0.01, -0.02])  # f = 1 + slope . x: ln f has gradient slope at 0
    irradiance = 1 + 0.004 * xy[:, 0] - 0.002 * xy[:, 1]  # common to both images
    mat = ((1 + xy @ slope) * irradiance)[:, None] * [1.0, 2.0, 3.0]  # quadratic: exact
    ref = irradiance[:, None] * np.ones(3)
    G, H = log_ratio_slope(surface_fit(mat, xy), surface_fit(ref, xy))
    np.testing.assert_allclose(G, np.tile(slope, (3, 1)), atol=1e-9)
    np.testing.assert_allclose(H, np.tile(-np.outer(slope, slope), (3, 1, 1)), atol=1e-9)
    assert np.isnan(surface_fit(mat[:5], xy[:5])).all()


def test_a_regions_basis_fits_as_least_squares_does():
    # One operator for every bulb of a pose: the same coefficients as a least-squares solve
    # of the quadratic's terms, built here from SURFACE_TERMS' own order.
    g = np.random.default_rng(4)
    xy = g.uniform(-12, 12, (700, 2))
    x, y = xy.T
    A = np.column_stack([np.ones_like(x), x, y, x * x / 2, x * y, y * y / 2])
    values = g.normal(size=(700, 3)) + A @ g.normal(size=(6, 3))
    expected = np.linalg.lstsq(A, values, rcond=None)[0].T
    basis = SurfaceBasis(xy)
    np.testing.assert_allclose(basis(values), expected, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(surface_fit(values, basis), expected, rtol=1e-9, atol=1e-12)
    assert np.isnan(SurfaceBasis(xy[:11])(values[:11])).all()
    with pytest.raises(ValueError, match=r"\(m, 2\)"):
        SurfaceBasis(xy[:, :1])


def test_jacobians_match_a_direct_construction():
    cam = np.array([[100.0, -50.0, 320.0]])
    bulb = np.array([[0.0, 300.0, 350.0]])
    J = B.direction_jacobians(cam, bulb)

    def q(c, b, x):  # cos_i, cos_o, wi . wo from a point x, written out
        wi, wo = (b - x) / np.linalg.norm(b - x), (c - x) / np.linalg.norm(c - x)
        return np.array([wi[2], wo[2], wi @ wo])

    h = 1e-3
    for a in range(3):
        d = np.eye(3)[a] * h
        c, b, o = cam[0], bulb[0], np.zeros(3)
        np.testing.assert_allclose(J["cam"][0, :, a], (q(c + d, b, o) - q(c - d, b, o)) / (2 * h),
                                   atol=1e-9)  # fmt: skip
        np.testing.assert_allclose(J["bulb"][0, :, a], (q(c, b + d, o) - q(c, b - d, o)) / (2 * h),
                                   atol=1e-9)  # fmt: skip
        np.testing.assert_allclose(J["point"][0, :, a], (q(c, b, d) - q(c, b, -d)) / (2 * h),
                                   atol=1e-9)  # fmt: skip
    # The surface raised by h: cos theta_i from the normal to the bulb seen from x.
    ti = lambda x: (bulb - x)[0, 2] / np.linalg.norm(bulb - x)  # noqa: E731
    x = np.array([0.0, 0.0, h])
    assert J["point"][0, 0, 2] == pytest.approx((ti(x) - ti(-x)) / (2 * h), rel=1e-6)


def _grid_inputs(material: str, step_deg: float = 15.0):
    """Budget inputs of a nominal plan's captures, valued by the truth, and a direct
    construction of the position terms.
    """
    from robogonio.brdf.reduction import directions
    from robogonio.config import default_config
    from robogonio.io.materials import load_material
    from robogonio.plan import make_plan
    from robogonio.workflows.score import plan_budget_inputs

    truth = load_material(material)
    inp, bi = plan_budget_inputs(make_plan(default_config(), step_deg=step_deg), truth)
    ok, cam, bulb, n = inp.valid[:, 0], inp.cam, inp.bulb, len(inp.wi)

    def direct(which, sigma, h=0.05, vector=False):
        """The term sigma |d ln f / d position| by central differences of the truth (with
        ``vector``, sigma d ln f / d position itself, (n, C, 3)).
        """
        g = np.zeros((n, 3, 3))
        for a in range(3):
            d = np.eye(3)[a] * h
            p, m = ((cam + d, bulb), (cam - d, bulb)) if which == "cam" else (
                (cam, bulb + d), (cam, bulb - d))  # fmt: skip
            with np.errstate(divide="ignore", invalid="ignore"):
                lp, lm = np.log(truth(*directions(*p))), np.log(truth(*directions(*m)))
            g[:, :, a] = (lp - lm) / (2 * h)
        return sigma * (g if vector else np.linalg.norm(g, axis=2))

    return inp, ok, bi, direct


def _true_view(cam, delta):
    """The camera of a pose error ``delta`` (n, 6) (POSE_COV_ORDER) from one at ``cam`` that
    looks at the sample centre, and where its ray through the centre's pixels meets the
    plane: built from the rotation and the ray, not from the budget's linear chain.
    """
    from scipy.spatial.transform import Rotation

    u = -cam / np.linalg.norm(cam, axis=1, keepdims=True)
    c = cam + delta[:, 3:]
    ray = Rotation.from_rotvec(delta[:, :3]).apply(u)
    return c, c + (-c[:, 2] / ray[:, 2])[:, None] * ray


def _direct_pose_term(lnf, cam, cov, h=(1e-5, 1e-3)):
    """sqrt(L cov L') with L the change of ``lnf(camera, point)`` (n,) by each component of
    the pose error, by central differences through ``_true_view``.
    """
    n = len(cam)
    L = np.zeros((n, 6))
    for k in range(6):
        d = np.zeros((n, 6))
        d[:, k] = h[k >= 3]
        L[:, k] = (lnf(*_true_view(cam, d)) - lnf(*_true_view(cam, -d))) / (2 * h[k >= 3])
    return np.sqrt(np.einsum("ni,nij,nj->n", L, np.broadcast_to(cov, (n, 6, 6)), L))


def _stated_cov(lv):
    return np.diag([np.radians(lv.camera_angle_deg) ** 2] * 3 + [lv.camera_position_mm**2] * 3)


def test_the_pose_chain_is_where_the_true_cameras_ray_meets_the_sample():
    g = np.random.default_rng(11)
    t, p = np.radians(g.uniform(0, 80, 50)), g.uniform(0, 2 * np.pi, 50)
    cam = cartesian_from_spherical(350.0, t, p)
    Dx, Dc = B.pose_jacobians(cam)
    delta = np.concatenate([g.normal(0, 2e-6, (50, 3)), g.normal(0, 2e-4, (50, 3))], axis=1)
    c, x = _true_view(cam, delta)
    np.testing.assert_allclose(np.einsum("nij,nj->ni", Dx, delta), x, rtol=1e-3, atol=1e-8)
    np.testing.assert_allclose(np.einsum("nij,nj->ni", Dc, delta), c - cam, atol=1e-12)
    assert np.all(np.abs(x[:, 2]) < 1e-9)
    # A camera moved with its pointing kept moves the region by as much (it changes the
    # light's direction, not the view's); one turned about its own centre moves it |c| far.
    move = np.zeros((50, 6))
    move[:, 3] = 1.0
    np.testing.assert_allclose(np.einsum("nij,nj->ni", Dx, move)[:, 0], 1.0, rtol=1e-9)


#: The zenith bulb's direction terms against their direct construction (the truth's own
#: gradient through the positions): within this factor for every sample of a smooth lobe.
ZENITH_FACTOR = {"bulb_direction": 2.0, "camera_pose": 4.0}


def test_the_zenith_bulb_gets_the_uncertainty_of_its_neighbours():
    inp, ok, bulb, direct = _grid_inputs("conductor")
    lv = B.UncertaintyLevels.stated()
    b = B.budget(inp, lv)
    zen, next_ = ok & (bulb == bulb.max()), ok & (bulb == bulb.max() - 1)
    assert zen.sum() > 30
    # Where a frame built on the azimuths swung, every zenith sample was 10^2 to 10^4 over.
    assert np.median(b.combined[zen, 0]) < 1.5 * np.median(b.combined[next_, 0])
    from robogonio.brdf.reduction import directions
    from robogonio.io.materials import load_material

    truth = load_material("conductor")

    def lnf(c, x):
        with np.errstate(divide="ignore", invalid="ignore"):
            return np.log(truth(*directions(c, inp.bulb[zen], x))[:, 0])

    pose = _direct_pose_term(lnf, inp.cam[zen], _stated_cov(lv))
    for term, want in (("bulb_direction", direct("bulb", lv.bulb_position_mm)[zen, 0]),
                       ("camera_pose", pose)):  # fmt: skip
        est = b.terms[term][zen, 0]
        flat = want < 1e-9  # camera and bulb both at the zenith: no slope, by symmetry
        assert np.all(est[flat] < 1e-6)
        ratio = est[~flat] / want[~flat]
        k = ZENITH_FACTOR[term]
        assert np.all((ratio > 1 / k) & (ratio < k)), (term, ratio.min(), ratio.max())


def test_a_bulbs_loadings_are_its_errors_own_effect_on_each_view():
    # One bulb's position error, common to its samples, moves each view its own way: two
    # zenith samples seen from opposite azimuths change in opposite senses. The loadings
    # (the check's yardstick for pairs of one bulb) are that change per unit of each axis.
    inp, ok, bulb, direct = _grid_inputs("conductor")
    lv = B.UncertaintyLevels.stated()
    b = B.budget(inp, lv)
    zen = ok & (bulb == bulb.max())
    load = b.loadings["bulb_direction"][zen, 0]
    want = direct("bulb", lv.bulb_position_mm, vector=True)[zen, 0]
    np.testing.assert_allclose(np.linalg.norm(load, axis=1), b.terms["bulb_direction"][zen, 0])
    big = np.linalg.norm(want, axis=1) > 0.2 * np.linalg.norm(want, axis=1).max()
    cos = np.sum(load * want, axis=1) / np.linalg.norm(load, axis=1) / np.linalg.norm(want, axis=1)
    assert big.sum() > 20 and np.median(cos[big]) > 0.95, np.percentile(cos[big], [5, 50])
    # What the check compares: the difference of two views' loadings.
    i, j = np.flatnonzero(big)[:-1], np.flatnonzero(big)[1:]
    ratio = np.linalg.norm(load[i] - load[j], axis=1) / np.linalg.norm(want[i] - want[j], axis=1)
    assert 0.5 < np.median(ratio) < 2, np.percentile(ratio, [10, 50, 90])


def test_the_image_slope_is_shared_by_camera_and_bulb_by_their_distances():
    # One sample, a steep slope across the region and no neighbours' gradient: the floors
    # are the slope's shares, (1 / r) / (1 / r_b + 1 / r_c) of it each.
    n = 30
    g = np.random.default_rng(5)
    t = np.radians(g.uniform(5, 60, (2, n)))
    p = g.uniform(0, 2 * np.pi, (2, n))
    wi, wo = cartesian_from_spherical(1.0, t[0], p[0]), cartesian_from_spherical(1.0, t[1], p[1])
    rb, rc = 1000.0, 350.0
    slope = np.zeros((n, 3, 2))
    slope[:, :, 1] = 0.05  # per mm along y: across the tilt, so not foreshortened...
    wi[:, 1], wo[:, 1] = 0.0, 0.0  # ...when both directions lie in the x-z plane
    wi, wo = wi / np.linalg.norm(wi, axis=1)[:, None], wo / np.linalg.norm(wo, axis=1)[:, None]
    inp = B.BudgetInputs(
        wi, wo, rc * wo, rb * wi, np.full((n, 3), 0.1), np.ones((n, 3), bool),
        np.full((n, 3), 1e-3), np.full((n, 3), 0.3), np.full((n, 3), 0.5), 16000.0,
        np.full((n, 3), 1 / np.pi), np.full((n, 3), 1 / np.pi), slope, np.zeros((n, 3, 2, 2)),
    )  # fmt: skip
    lv = B.UncertaintyLevels.stated()
    b = B.budget(inp, lv)
    share_b = (1 / rb) / (1 / rb + 1 / rc)
    np.testing.assert_allclose(b.terms["bulb_direction"], lv.bulb_position_mm * 0.05 * share_b)
    # The camera's pose moves the region across y by its pointing error over 350 mm and by
    # its centre's move (the view in the x-z plane): 0.05 per mm times both in quadrature.
    pointing = rc * np.radians(lv.camera_angle_deg)
    np.testing.assert_allclose(b.terms["camera_pose"],
                               0.05 * np.hypot(pointing, lv.camera_position_mm))  # fmt: skip
    assert not b.terms["camera_calibration"].any()


def test_budget_terms_respond_to_their_levels():
    g = np.random.default_rng(3)
    n = 300
    t = np.radians(g.uniform(0, 70, (2, n)))
    p = g.uniform(0, 2 * np.pi, (2, n))
    wi, wo = cartesian_from_spherical(1.0, t[0], p[0]), cartesian_from_spherical(1.0, t[1], p[1])
    rgb = np.exp(2 * wo[:, :1] * wi[:, 2:3]) * [0.05, 0.1, 0.2]  # a smooth lobe
    inp = B.BudgetInputs(
        wi, wo, 350 * wo, 450 * wi, rgb, np.ones((n, 3), bool), np.full((n, 3), 1e-3),
        np.full((n, 3), 0.3), np.full((n, 3), 0.5), 16000.0, np.full((n, 3), 1 / np.pi),
        np.full((n, 3), 1 / np.pi),
    )  # fmt: skip
    base = B.budget(inp, B.UncertaintyLevels.stated())
    assert set(base.terms) == set(B.TERMS)
    assert np.all(base.combined >= base.terms["noise"])
    np.testing.assert_allclose(
        base.combined**2, sum(base.terms[t] ** 2 for t in B.TERMS), rtol=1e-12
    )
    lv = B.UncertaintyLevels.stated()
    twice = dataclasses.replace(
        lv, camera_position_mm=2 * lv.camera_position_mm, camera_angle_deg=2 * lv.camera_angle_deg
    )
    double = B.budget(inp, twice)
    np.testing.assert_allclose(
        double.terms["camera_pose"], 2 * base.terms["camera_pose"], rtol=1e-9
    )
    ref = B.reference_rel_unc(wi, wo, 0.01, 1.0)
    np.testing.assert_allclose(base.terms["reference"][:, 1], ref)
    assert ref.min() >= 0.01 and ref.max() > 0.012  # rises toward grazing
    # A Lambertian reference's departure from the PTFE model is part of its term.
    lam = B.budget(
        B.BudgetInputs(**{**inp.__dict__, "ptfe": np.full((n, 3), 0.9 / np.pi)}),
        B.UncertaintyLevels.stated(),
    )
    assert np.all(lam.terms["reference"] > base.terms["reference"])
    summary = B.budget_summary(wi, wo, base, B.UncertaintyLevels.stated())
    assert set(summary["regions"]) == {"diffuse", "highlight", "grazing"}
    assert sum(summary["dominant"].values()) == 3 * n


@pytest.mark.parametrize("level", [0.0, 0.01])
def test_regions_split_every_pair_once(level):
    g = np.random.default_rng(4)
    t = np.radians(g.uniform(0, 89, (2, 500)))
    wi = cartesian_from_spherical(1.0, t[0], 0.0 * t[0] + level)
    wo = cartesian_from_spherical(1.0, t[1], np.pi + 0.0 * t[1])
    r = B.regions(wi, wo)
    total = r["diffuse"].astype(int) + r["highlight"] + r["grazing"]
    assert np.all(total == 1)


def _smooth_inputs(n=300, seed=3):
    g = np.random.default_rng(seed)
    t = np.radians(g.uniform(0, 70, (2, n)))
    p = g.uniform(0, 2 * np.pi, (2, n))
    wi, wo = cartesian_from_spherical(1.0, t[0], p[0]), cartesian_from_spherical(1.0, t[1], p[1])
    rgb = np.exp(2 * wo[:, :1] * wi[:, 2:3]) * [0.05, 0.1, 0.2]
    return B.BudgetInputs(
        wi, wo, 350 * wo, 450 * wi, rgb, np.ones((n, 3), bool), np.full((n, 3), 1e-3),
        np.full((n, 3), 0.3), np.full((n, 3), 0.5), 16000.0, np.full((n, 3), 1 / np.pi),
        np.full((n, 3), 1 / np.pi),
    )  # fmt: skip


def test_a_term_that_cannot_be_computed_is_conservative_and_flagged():
    inp = _smooth_inputs()
    full = B.budget(inp, B.UncertaintyLevels.stated())
    assert not full.flagged().any()
    # Green has too few valid neighbours for a local fit: its position terms fall back.
    valid = inp.valid.copy()
    valid[12:, 1] = False
    few = B.budget(B.BudgetInputs(**{**inp.__dict__, "valid": valid}), B.UncertaintyLevels.stated())
    flagged = few.flagged()
    assert flagged[:12, 1].all() and not flagged[:, [0, 2]].any()
    for t in ("camera_pose", "bulb_direction", "sample_height", "roi_average"):
        assert t in few.fallback
        # Not zero, as it was: at least what a steep slope gives, over the computed value.
        assert np.all(few.terms[t][:12, 1] > 0)
        assert np.median(few.terms[t][:12, 1]) >= np.median(full.terms[t][:, 1])
    # A region fit that failed for one sample takes the other samples' 95th percentile.
    n = len(inp.wi)
    G = np.random.default_rng(1).normal(0, 0.01, (n, 3, 2))
    G[5, 0] = np.nan
    img = B.budget(B.BudgetInputs(**{**inp.__dict__, "roi_gradient": G,
                                     "roi_hessian": np.zeros((n, 3, 2, 2))}),
                   B.UncertaintyLevels.stated())  # fmt: skip
    pos = img.terms["camera_pose"]
    assert img.fallback["camera_pose"][5, 0] and img.fallback["camera_pose"].sum() == 1
    own = full.terms["camera_pose"][5, 0]  # from the neighbours alone
    assert pos[5, 0] == pytest.approx(max(own, np.percentile(np.delete(pos[:, 0], 5), 95)))


def test_the_mean_of_correlated_terms_does_not_average_down():
    inp = _smooth_inputs()
    b = B.budget(inp, B.UncertaintyLevels.stated())
    n = len(inp.wi)
    stop, bulb = np.arange(n) // 10, np.arange(n) % 13
    m = B.mean_uncertainty(b, {"stop": stop, "bulb": bulb, "capture": np.arange(n),
                               "configuration": np.arange(n)})  # fmt: skip
    # A term common to every sample: the mean keeps its mean level.
    ref = b.terms["reference"][:, 0]
    assert m["reference"][0] == pytest.approx(ref.mean())
    # A random term averages down by sqrt(n).
    assert m["noise"][0] == pytest.approx(np.sqrt(np.sum(b.terms["noise"][:, 0] ** 2)) / n)
    # Per stop: the sum within each stop, independent across stops.
    cam = b.terms["camera_pose"][:, 0]
    want = np.sqrt(np.sum(np.bincount(stop, cam) ** 2)) / n
    assert m["camera_pose"][0] == pytest.approx(want)
    assert m["systematic"][0] > 10 * m["random"][0]
    assert set(B.COMMON_TO) == set(B.TERMS)


#: A term against its direct construction (a simulation of its cause): within this factor,
#: so that a term set to zero or scaled by ten fails.
DIRECT_FACTOR = 1.3


def _one_sided(inp, lv):
    """The budget of ``inp`` and a mask of its valid, finite samples (channel 0)."""
    b = B.budget(inp, lv)
    return b, inp.valid[:, 0]


def _close(est, want):
    ratio = est / want
    return bool(np.all((ratio > 1 / DIRECT_FACTOR) & (ratio < DIRECT_FACTOR))), ratio


def test_the_radiometric_terms_are_what_their_causes_do_to_the_ratio():
    inp = _smooth_inputs()
    lv = dataclasses.replace(
        B.UncertaintyLevels.stated(), stray_fraction=1e-3, nonlinearity=5e-3, black_level_dn=0.5
    )
    b, _ = _one_sided(inp, lv)
    f, fr, wi = inp.rgb, inp.f_ref, inp.wi
    # Stray light: both images gain the same veiling radiance s over the reference's white;
    # the ratio times f_ref is then (f + s) / (fr + s) fr, and its relative error is the term.
    s = lv.stray_fraction / np.pi / np.clip(wi[:, 2:], 1e-3, 1)
    ok, r = _close(b.terms["stray_light"], np.abs((f + s) / (fr + s) * fr / f - 1))
    assert ok, r.min()
    # Its one fraction moves each sample its own way, with its sign: two samples lit from
    # two heights (a reciprocal pair) differ by the difference of their loadings.
    ok, r = _close(b.loadings["stray_light"][..., 0], (f + s) / (fr + s) * fr / f - 1)
    assert ok, r.min()
    # Non-linearity: each image's level L read as L (1 + a (L - 1/2)).
    a, lm, lr = lv.nonlinearity, inp.level_m, inp.level_r
    ok, r = _close(b.terms["nonlinearity"], np.abs((1 + a * (lm - 0.5)) / (1 + a * (lr - 0.5)) - 1))
    assert ok, r
    # Black level: a drift d DN of each frame's black against its dark, independent.
    g = np.random.default_rng(7)
    d = g.normal(0, lv.black_level_dn, (2, 4000)) / inp.range_dn
    sim = np.std(np.log((lm[0, 0] + d[0]) / (lr[0, 0] + d[1])) - np.log(lm[0, 0] / lr[0, 0]))
    ok, r = _close(b.terms["black_level"][0, 0], sim)
    assert ok, r
    # The certificate: its stated level where view and light are normal, rising toward grazing.
    np.testing.assert_allclose(b.terms["reference"][:, 0], B.reference_rel_unc(wi, inp.wo, 0.01))
    np.testing.assert_array_equal(b.terms["noise"], inp.noise)


def test_the_region_and_height_terms_are_what_their_causes_do():
    from robogonio.brdf.reduction import directions

    inp, ok, _, _ = _grid_inputs("conductor", 7.5)
    lv = B.UncertaintyLevels.stated()
    n = len(inp.wi)
    G = np.zeros((n, 3, 2))
    G[:, :, 0] = 0.02  # per mm along x
    b = B.budget(B.BudgetInputs(**{**inp.__dict__, "roi_gradient": G,
                                   "roi_hessian": np.zeros((n, 3, 2, 2))}), lv)  # fmt: skip
    # The camera's pose: in a world whose ln f is G . x across the surface and flat in the
    # camera's centre, the term is what the true camera's ray (``_true_view``) does to it,
    # for the stated levels and for a fit's covariance that turns the camera about the
    # point it looks at (a move along x with a turn about y that keeps the centre in view).
    Gx = G[:, 0]
    lnf = lambda c, x: x[:, :2] @ Gx[0]  # noqa: E731
    flat = B.BudgetInputs(**{**inp.__dict__, "roi_gradient": G,
                             "roi_hessian": np.zeros((n, 3, 2, 2)),
                             "rgb": np.full((n, 3), 0.1)})  # fmt: skip
    # The centre's part is floored at the camera's share of the slope across the view (the
    # BRDF taken as steep in the view as across the surface): x is foreshortened by cos
    # along the view's tilt.
    wo = inp.wo
    T = (np.eye(3)[None] - wo[:, :, None] * wo[:, None, :])[:, :, :2]
    along_x = np.linalg.norm(np.linalg.pinv(T)[:, 0, :], axis=1)  # sample mm per view mm
    d, rb = np.linalg.norm(inp.cam, axis=1), np.linalg.norm(inp.bulb, axis=1)
    floor = lv.camera_position_mm * (1 / d) / (1 / d + 1 / rb) * 0.02 * along_x
    want = np.fmax(_direct_pose_term(lnf, inp.cam, _stated_cov(lv)), floor)
    good, r = _close(B.budget(flat, lv).terms["camera_pose"][ok, 0], want[ok])
    assert good, (r.min(), r.max())
    a = np.zeros((n, 6))
    a[:, 3], a[:, 1] = 1.0, -1.0 / d  # 1 mm along x, turned back toward the centre
    a[:, 1] *= inp.cam[:, 2] / d  # (about y by the tilt's part)
    cov = 0.04 * a[:, :, None] * a[:, None, :] + np.eye(6) * 1e-12
    fitted = B.budget(dataclasses.replace(flat, pose_cov=cov), lv)
    centre = np.sqrt(0.04 / 3)  # the fit's centre, per axis (its trace over 3)
    # The fit's covariance gains each view's unseen pointing error.
    view = cov + np.diag([np.radians(lv.camera_view_deg) ** 2] * 3 + [0.0] * 3)
    want = np.fmax(_direct_pose_term(lnf, inp.cam, view), centre * floor / lv.camera_position_mm)
    good, r = _close(fitted.terms["camera_pose"][ok, 0], want[ok])
    assert good, (r.min(), r.max())
    # With the stated levels the common part, independent of it.
    want = np.fmax(_direct_pose_term(lnf, inp.cam, _stated_cov(lv)), floor)
    good, r = _close(fitted.terms["camera_calibration"][ok, 0], want[ok])
    assert good, (r.min(), r.max())
    # A stop the artifact did not measure (its fit failed, or disagreed with the robot)
    # has the robot's pose: its samples take the nominal rig's levels, not the fits'.
    half = cov.copy()
    half[: n // 2] = np.nan
    part = B.budget(dataclasses.replace(flat, pose_cov=half), lv)
    mm = lv.camera_position_robot_mm
    robot = np.diag([np.radians(lv.camera_angle_robot_deg) ** 2] * 3 + [mm**2] * 3)
    want = np.fmax(_direct_pose_term(lnf, inp.cam, robot), floor * mm / lv.camera_position_mm)
    unfit = ok & (np.arange(n) < n // 2)
    good, r = _close(part.terms["camera_pose"][unfit, 0], want[unfit])
    assert good and unfit.sum() > 20, (r.min(), r.max())
    np.testing.assert_allclose(part.terms["camera_pose"][ok & ~unfit],
                               fitted.terms["camera_pose"][ok & ~unfit])  # fmt: skip
    # The surface height: the material raised by h is met by the camera's ray through the
    # centre's pixels at cam h / cam_z (higher, and toward the camera by h tan theta_o); there
    # its irradiance (cos / r^2) and its directions differ; the reference raised by an
    # independent h, its irradiance alone. The budget without images takes the BRDF's slope
    # from the neighbours.
    truth = load_material_for_test("conductor")
    h = 0.05
    x = inp.cam * (h / inp.cam[:, 2:])
    b = B.budget(inp, lv)

    def ln_e(p):
        v = inp.bulb - p
        return np.log(v[:, 2] / np.linalg.norm(v, axis=1) ** 3)

    with np.errstate(invalid="ignore", divide="ignore"):
        lf = lambda p: np.log(truth(*directions(inp.cam, inp.bulb, p))[:, 0]) + ln_e(p)  # noqa: E731
        dm = (lf(x) - lf(-x)) / (2 * h)
        dr = (ln_e(x) - ln_e(-x)) / (2 * h)
    want = lv.sample_height_mm * np.sqrt(dm**2 + dr**2)
    good, r = _close(b.terms["sample_height"][ok, 0], want[ok])
    # The material's part rests on the neighbours' gradient: each sample within 2x is not to
    # be had on a 7.5 deg grid (p5 0.25, p50 1.09, p95 4.4; 58 % within 2x, with the move
    # toward the camera); the median is the term's own.
    assert np.mean((r > 1 / 2) & (r < 2)) > 0.55, np.percentile(r, [5, 50, 95])
    assert 1 / DIRECT_FACTOR < np.median(r) < DIRECT_FACTOR


def load_material_for_test(name):
    from robogonio.io.materials import load_material

    return load_material(name)


def test_the_region_average_is_the_mean_over_the_disc_against_its_centre():
    inp = _smooth_inputs()
    n, lv = len(inp.wi), B.UncertaintyLevels.stated()
    H = np.zeros((n, 3, 2, 2))
    H[:, :, 0, 0], H[:, :, 1, 1] = 4e-3, 2e-3  # per mm^2: a curved ratio across the region
    b = B.budget(B.BudgetInputs(**{**inp.__dict__, "roi_gradient": np.zeros((n, 3, 2)),
                                   "roi_hessian": H}), lv)  # fmt: skip
    # The disc's mean of exp(x'Hx / 2) against its centre's value (1), by sampling.
    g = np.random.default_rng(2)
    r, a = lv.roi_radius_mm * np.sqrt(g.uniform(0, 1, 200_000)), g.uniform(0, 2 * np.pi, 200_000)
    x, y = r * np.cos(a), r * np.sin(a)
    want = np.log(np.mean(np.exp(0.5 * (4e-3 * x**2 + 2e-3 * y**2))))
    # The images determine the bias, signed: the reduction removes it from the value.
    ok, ratio = _close(b.corrections["roi_average"][:, 0], want)
    assert ok, (ratio.min(), ratio.max())
    # What stays in the term is its residual share, with the bulb's extent's part (small
    # against the disc's where the neighbours' curvature is small).
    own = B.budget(inp, lv).terms["roi_average"][:, 0] < 0.1 * want
    assert own.mean() > 0.5
    ok, ratio = _close(b.terms["roi_average"][own, 0], B.ROI_RESIDUAL * want)
    assert ok, (ratio.min(), ratio.max())
    # A peak (the mean below the centre) is removed with its sign.
    flip = B.budget(B.BudgetInputs(**{**inp.__dict__, "roi_gradient": np.zeros((n, 3, 2)),
                                      "roi_hessian": -H}), lv)  # fmt: skip
    assert np.all(flip.corrections["roi_average"][:, 0] < 0)
    # Without the images' curvature nothing is removed.
    assert not B.budget(inp, lv).corrections["roi_average"].any()
    # A curvature no region can have (a quadratic fitted to a few grazing pixels' noise)
    # is not removed: the neighbours' term stays, and the value stays finite.
    wild = H.copy()
    wild[:5] *= 1e5
    w = B.budget(B.BudgetInputs(**{**inp.__dict__, "roi_gradient": np.zeros((n, 3, 2)),
                                   "roi_hessian": wild}), lv)  # fmt: skip
    assert not w.corrections["roi_average"][:5].any()
    np.testing.assert_allclose(
        w.terms["roi_average"][:5], B.budget(inp, lv).terms["roi_average"][:5]
    )
    np.testing.assert_allclose(w.corrections["roi_average"][5:], b.corrections["roi_average"][5:])


def test_a_bulb_kept_nominal_keeps_the_drawings_tolerance():
    # The bulb-position term is linear in the bulb's uncertainty, sample by sample: a bulb
    # the mirror did not triangulate (5 x the calibrated level) gives its samples 5 x.
    inp = _smooth_inputs()
    levels = B.UncertaintyLevels.stated()
    n = len(inp.wi)
    sigma = np.full(n, levels.bulb_position_mm)
    sigma[::3] *= 5.0
    one = B.budget(inp, levels).terms["bulb_direction"]
    each = B.budget(B.BudgetInputs(**{**inp.__dict__, "bulb_sigma_mm": sigma}), levels)
    ratio = each.terms["bulb_direction"] / one
    np.testing.assert_allclose(ratio[::3], 5.0, rtol=1e-9)
    np.testing.assert_allclose(np.delete(ratio, np.s_[::3], axis=0), 1.0, rtol=1e-9)
    assert np.all(each.combined[::3] > B.budget(inp, levels).combined[::3])


def test_the_calibrations_nominal_bulbs_set_their_samples_level():
    from robogonio.config import UncertaintyConfig
    from robogonio.io.calibration import CellCalibration
    from robogonio.workflows.reduce import bulb_sigmas

    u = UncertaintyConfig()
    bulbs = np.tile([0.0, 0.0, 1000.0], (13, 1))
    cal = CellCalibration(bulbs_sample_mm=bulbs, nominal_bulbs=(1, 12))
    back = CellCalibration.from_dict(cal.to_dict())
    assert back.nominal_bulbs == (1, 12)
    sigma = bulb_sigmas(u, back, 13)
    assert sigma[1] == sigma[12] == u.bulb_position_nominal_mm
    assert np.all(np.delete(sigma, [1, 12]) == u.bulb_position_mm)
    assert np.all(bulb_sigmas(u, None, 13) == u.bulb_position_nominal_mm)  # no mirror: all
    with pytest.raises(ValueError, match="nominal_bulbs"):
        CellCalibration.from_dict({**cal.to_dict(), "nominal_bulbs": [13]})
    with pytest.raises(ValueError, match="nominal_bulbs"):
        CellCalibration.from_dict({**cal.to_dict(), "nominal_bulbs": ["one"]})


def test_a_bulb_whose_fit_states_more_than_the_level_keeps_its_own(tmp_path):
    """A bulb one mirror view fixes states a wider position error than the level for
    triangulated bulbs: the budget takes the larger of the two, bulb by bulb.
    """
    import json

    from robogonio.config import UncertaintyConfig
    from robogonio.io.calibration import CellCalibration, read_bulb_stds
    from robogonio.workflows.reduce import bulb_sigmas

    u = UncertaintyConfig()
    bulbs = np.tile([0.0, 0.0, 1000.0], (13, 1))
    tangential = np.full(13, 0.2)
    tangential[12] = 1.2  # seen once: its fit's std across its direction, both axes
    path = tmp_path / "bulbs.json"
    path.write_text(json.dumps({
        "bulbs_sample_mm": bulbs.tolist(),
        "bulbs": [{"bulb": k, "tangential_std_mm": float(t)} for k, t in enumerate(tangential)],
    }))  # fmt: skip
    stds = read_bulb_stds(path)
    np.testing.assert_allclose(stds, tangential / np.sqrt(2))
    cal = CellCalibration.from_dict(
        CellCalibration(bulbs_sample_mm=bulbs, nominal_bulbs=(1,), bulb_std_mm=stds).to_dict()
    )
    sigma = bulb_sigmas(u, cal, 13)
    assert sigma[12] == pytest.approx(1.2 / np.sqrt(2)) and sigma[12] > u.bulb_position_mm
    assert sigma[1] == u.bulb_position_nominal_mm
    assert np.all(np.delete(sigma, [1, 12]) == u.bulb_position_mm)
    with pytest.raises(ValueError, match="bulb_std_mm"):
        CellCalibration.from_dict({**cal.to_dict(), "bulb_std_mm": [0.1] * 12})
    with pytest.raises(ValueError, match="bulb_std_mm"):
        CellCalibration.from_dict({**cal.to_dict(), "bulb_std_mm": [-0.1] * 13})
