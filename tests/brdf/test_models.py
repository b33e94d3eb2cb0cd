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
