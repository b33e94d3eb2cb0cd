"""The uncertainty budget's parts against independent constructions."""

import numpy as np
import pytest

from robogonio.brdf import budget as B
from robogonio.brdf.reduction import log_ratio_slope, surface_fit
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
    np.testing.assert_allclose(B._across(G, w), 0.2 / np.cos(theta), rtol=1e-6)
    Gy = np.tile([[0.0, 0.2]], (3, 1))  # across the tilt: not foreshortened
    np.testing.assert_allclose(B._across(Gy, w), 0.2, rtol=1e-6)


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


def test_jacobians_match_a_direct_construction():
    cam = np.array([[100.0, -50.0, 320.0]])
    bulb = np.array([[0.0, 300.0, 350.0]])
    J = B._jacobians(cam, bulb)
    # The surface point x raised by h: theta_i from the normal to the bulb seen from x.
    h = 1e-3
    x = np.array([0.0, 0.0, h])
    ti = lambda x: np.arccos((bulb - x)[0, 2] / np.linalg.norm(bulb - x))  # noqa: E731
    dti = (ti(x) - ti(-x)) / (2 * h)  # central difference, independent of the budget's
    assert J["point"][0, 0, 2] == pytest.approx(dti, rel=1e-2)
    # Moving the point is moving camera and bulb the other way.
    np.testing.assert_allclose(J["point"], -(J["cam"] + J["bulb"]), atol=1e-5)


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
    base = B.budget(inp, B.UncertaintyLevels())
    assert set(base.terms) == set(B.TERMS)
    assert np.all(base.combined >= base.terms["noise"])
    np.testing.assert_allclose(
        base.combined**2, sum(base.terms[t] ** 2 for t in B.TERMS), rtol=1e-12
    )
    double = B.budget(inp, B.UncertaintyLevels(camera_position_mm=0.6))
    np.testing.assert_allclose(
        double.terms["camera_direction"], 2 * base.terms["camera_direction"], rtol=1e-9
    )
    ref = B.reference_rel_unc(wi, wo, 0.01, 1.0)
    np.testing.assert_allclose(base.terms["reference"][:, 1], ref)
    assert ref.min() >= 0.01 and ref.max() > 0.012  # rises toward grazing
    # A Lambertian reference's departure from the PTFE model is part of its term.
    lam = B.budget(
        B.BudgetInputs(**{**inp.__dict__, "ptfe": np.full((n, 3), 0.9 / np.pi)}),
        B.UncertaintyLevels(),
    )
    assert np.all(lam.terms["reference"] > base.terms["reference"])
    summary = B.budget_summary(wi, wo, base, B.UncertaintyLevels())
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
