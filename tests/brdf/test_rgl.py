"""The adaptive parameterisation's pieces against independent constructions: the warp
against Mitsuba's own, the projected area against GGX's closed form, the NDF of a
microfacet BRDF recovered from its retro-reflection, and the tables read back.
"""

import numpy as np
import pytest

from robogonio.brdf.rgl import (
    Warp,
    build_tables,
    evaluate,
    ndf_from_retroreflection,
    projected_area,
)
from robogonio.channels import RGB
from robogonio.io.materials import load_material

ALPHA = 0.3  # a GGX roughness


def _ggx(theta):
    c2 = np.cos(theta) ** 2
    return ALPHA**2 / (np.pi * (c2 * (ALPHA**2 - 1) + 1) ** 2)


def _ggx_lambda(theta):
    return (-1 + np.sqrt(1 + ALPHA**2 * np.tan(theta) ** 2)) / 2


def _u2theta(u):
    return np.square(u) * np.pi / 2


def test_the_warp_is_mitsubas_and_inverts_itself():
    import mitsuba as mi

    mi.set_variant("scalar_rgb")
    rng = np.random.default_rng(0)
    d = rng.uniform(0.1, 2, (9, 7)).astype(np.float32)
    s = rng.uniform(0, 1, (300, 2))
    mine, pdf = Warp(d[None]).sample(s)
    ref = mi.MarginalContinuous2D0(d)
    theirs = np.array([list(ref.sample(mi.Point2f(*x))[0]) for x in s])
    np.testing.assert_allclose(mine, theirs, atol=2e-5)
    back, pdf2 = Warp(d[None]).invert(mine)
    np.testing.assert_allclose(back, np.clip(s, 1.2e-7, 1 - 1e-7), atol=1e-5)
    np.testing.assert_allclose(pdf, pdf2, rtol=1e-9)
    # Between two slices: the inverse of the interpolated warp, too.
    w2 = Warp(rng.uniform(0.1, 2, (3, 9, 7)))
    k, t = rng.integers(0, 2, 300), rng.uniform(0, 1, 300)
    p, _ = w2.sample(s, k, t)
    np.testing.assert_allclose(w2.invert(p, k, t)[0], np.clip(s, 1.2e-7, 1 - 1e-7), atol=1e-5)


def test_the_projected_area_is_ggxs_closed_form():
    theta = _u2theta(np.linspace(0, 1, 256))
    tw = np.radians([0.0, 30.0, 60.0, 80.0])
    sigma = projected_area(_ggx(theta), tw)
    np.testing.assert_allclose(sigma, (1 + _ggx_lambda(tw)) * np.cos(tw), rtol=2e-3)


def test_the_ndf_of_a_microfacet_brdf_comes_back_from_its_retroreflection():
    # Retro-reflection of a GGX microfacet BRDF with height-correlated Smith masking:
    # f(h, h) = D(h) G1(h) / (4 cos^2), G1 = 1 / (1 + Lambda).
    theta = _u2theta(np.linspace(0, 1, 128))
    retro = _ggx(theta) / (1 + _ggx_lambda(theta)) / (4 * np.cos(theta) ** 2 + 1e-300)
    d = ndf_from_retroreflection(retro)
    near = theta < np.radians(70)
    np.testing.assert_allclose(d[near], _ggx(theta[near]), rtol=0.02)
    with pytest.raises(ValueError, match="black"):
        ndf_from_retroreflection(np.zeros(16))


@pytest.mark.parametrize("name", ["plastic", "merl/gold-metallic-paint"])
def test_the_tables_give_back_the_brdf(name):
    f = load_material(name)
    t = build_tables(f, RGB, np.radians(np.linspace(0, 87.5, 16)))
    rng = np.random.default_rng(3)
    th = np.arccos(rng.uniform(np.cos(np.radians(80)), 1, (2, 2000)))
    ph = rng.uniform(0, 2 * np.pi, (2, 2000))
    w = np.stack([np.sin(th) * np.cos(ph), np.sin(th) * np.sin(ph), np.cos(th)], -1)
    rel = np.abs(evaluate(t, w[0], w[1]) / f(w[0], w[1]) - 1)
    med, p95 = np.median(rel), np.percentile(rel, 95)
    assert med < 0.02 and p95 < 0.12, (med, p95)
