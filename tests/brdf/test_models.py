import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from robogonio.brdf.coords import half_diff_from_in_out, in_out_from_half_diff
from robogonio.brdf.models import (
    Lambertian,
    RoughConductor,
    RoughPlastic,
    spectralon,
)
from robogonio.frames import cartesian_from_spherical
from robogonio.io.materials import available_materials, load_material

SPECTRALON_FIT_RMS = 0.015  # 1/sr, against the PTFE measurements


def hemisphere(rng, n):
    th = np.arccos(rng.uniform(0.05, 1.0, n))
    return cartesian_from_spherical(1.0, th, rng.uniform(-np.pi, np.pi, n))


def test_half_diff_against_rotations(rng):
    wi, wo = hemisphere(rng, 200), hemisphere(rng, 200)
    th, ph, td, pd = half_diff_from_in_out(wi, wo)
    for k in range(0, 200, 17):
        h = (wi[k] + wo[k]) / np.linalg.norm(wi[k] + wo[k])
        assert np.arccos(h[2]) == pytest.approx(th[k])
        # d is wi seen in a frame whose pole is h: rotate h back onto +z.
        R = (
            Rotation.from_euler("y", -th[k]).as_matrix()
            @ Rotation.from_euler("z", -ph[k]).as_matrix()
        )
        d = R @ wi[k]
        np.testing.assert_allclose(R @ h, [0, 0, 1], atol=1e-9)
        assert np.arccos(np.clip(d[2], -1, 1)) == pytest.approx(td[k])
        assert np.arctan2(d[1], d[0]) == pytest.approx(pd[k])
    wi2, wo2 = in_out_from_half_diff(th, ph, td, pd)
    np.testing.assert_allclose(wi2, wi, atol=1e-9)
    np.testing.assert_allclose(wo2, wo, atol=1e-9)


@pytest.mark.parametrize(
    "name",
    [
        "lambertian",
        "plastic",
        "conductor",
        "spectralon",
        "merl/gold-metallic-paint",
        "rgl/paper_white_rgb",
    ],
)
def test_materials_are_reciprocal_positive_and_zero_below_horizon(name, rng):
    f = load_material(name)
    wi, wo = hemisphere(rng, 300), hemisphere(rng, 300)
    a, b = f(wi, wo), f(wo, wi)
    assert a.shape == (300, 3) and np.all(a >= 0)
    np.testing.assert_allclose(a, b, rtol=1e-6, atol=1e-9)
    below = wo * np.array([1, 1, -1.0])
    assert np.all(f(wi, below) == 0)


def test_lambertian_value():
    f = Lambertian((0.5, 0.5, 0.5))
    np.testing.assert_allclose(
        f(np.array([[0, 0, 1.0]]), np.array([[0.6, 0, 0.8]])), [[0.5 / np.pi] * 3]
    )


def test_energy_of_analytic_models(rng):
    """Directional albedo <= 1 by Monte Carlo (cosine-weighted sampling)."""
    n = 20000
    u = rng.uniform(size=(n, 2))
    wo = cartesian_from_spherical(1.0, np.arcsin(np.sqrt(u[:, 0])), 2 * np.pi * u[:, 1])
    wi = np.broadcast_to(cartesian_from_spherical(1.0, 0.6, 0.0), wo.shape)
    for f in (RoughPlastic(), RoughConductor(), spectralon()):
        albedo = np.pi * f(wi, wo).mean(axis=0)
        assert np.all(albedo < 1.05), (f, albedo)


def test_spectralon_fits_ptfe_and_is_near_lambertian():
    s = spectralon()
    assert np.all(s.rms < SPECTRALON_FIT_RMS)
    n = np.array([[0.0, 0.0, 1.0]])
    v = s(n, cartesian_from_spherical(1.0, np.radians(8), 0.0)[None])
    np.testing.assert_allclose(v, 1 / np.pi, rtol=0.05)
    graze = s(n, cartesian_from_spherical(1.0, np.radians(80), 0.0)[None])
    assert np.all(graze < v)  # falls off toward grazing viewing


def test_material_names_and_errors():
    names = available_materials()
    assert "merl/gold-metallic-paint" in names and "rgl/spectralon_rgb" in names
    assert len([n for n in names if "/" in n]) == 151
    with pytest.raises(ValueError, match="unknown material"):
        load_material("merl/unobtainium")
    with pytest.raises(ValueError, match="albedo"):
        load_material("lambertian:2")


def _fits_own(fit, wi, wo):
    """A neural fit evaluated in its training's convention, built here from rotations (the
    difference vector: wi turned by -phi_h about z, then by -theta_h about y; the network's
    input (sin th, 0, cos th, d)), unfolded, and averaged with light and view swapped.
    """
    out = []
    for a, b in ((wi, wo), (wo, wi)):
        h = (a + b) / np.linalg.norm(a + b, axis=1, keepdims=True)
        th, ph = np.arccos(h[:, 2]), np.arctan2(h[:, 1], h[:, 0])
        turn = Rotation.from_euler("y", -th[:, None]) * Rotation.from_euler("z", -ph[:, None])
        d = turn.apply(a)
        x = np.column_stack([np.sin(th), np.zeros_like(th), np.cos(th), d])
        out.append(fit.network(x))
    return 0.5 * (out[0] + out[1])


def test_a_neural_fit_is_its_training_convention_continuous_and_reciprocal(rng):
    fit = load_material("rgl/paper_blue_rgb")
    t = np.radians(rng.uniform(0, 80, (2, 500)))
    p = rng.uniform(0, 2 * np.pi, (2, 500))
    wi, wo = cartesian_from_spherical(1.0, t[0], p[0]), cartesian_from_spherical(1.0, t[1], p[1])
    np.testing.assert_allclose(fit(wi, wo), _fits_own(fit, wi, wo), rtol=1e-9)
    np.testing.assert_allclose(fit(wi, wo), fit(wo, wi), rtol=1e-12)
    # In-plane configurations (phi_d at 0 = pi) and the zenith: no jump under a tiny turn.
    r = np.radians
    pairs = [((30, 0), (50, 0)), ((30, 0), (50, 180)), ((0, 0), (30, 0)), ((60, 90), (20, 270))]
    for (ti, pi_), (to, po) in pairs:
        a = fit(cartesian_from_spherical(1.0, r(ti), r(pi_))[None],
                cartesian_from_spherical(1.0, r(to), r(po))[None])  # fmt: skip
        for d in ((0.001, 0.0), (0.0, 0.001), (-0.001, 0.0)):
            wi_ = cartesian_from_spherical(1.0, r(ti + abs(d[1])), r(pi_ + d[0] + 90 * d[1]))
            b = fit(wi_[None], cartesian_from_spherical(1.0, r(to), r(po))[None])
            np.testing.assert_allclose(a, b, rtol=2e-3)
