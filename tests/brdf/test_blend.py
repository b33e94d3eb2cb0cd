"""The PCA fill held to the samples: it takes them where they are, stays the prior's far
from them, is never worse than the prior alone on a dense scan, and a smooth material
comes out smooth.
"""

import numpy as np
import pytest

from robogonio.brdf.blend import LENGTH_RANGE, fill_pca, sample_spacing
from robogonio.brdf.merl import MERL_SHAPE, lookup
from robogonio.brdf.nearest import fill_nearest, half_cells
from robogonio.brdf.pca import reconstruct
from robogonio.io.materials import load_material
from robogonio.plan import make_plan
from robogonio.workflows.score import cube_errors, plan_samples, true_cube

#: One worker runs this module: its module fixtures are built once.
pytestmark = pytest.mark.xdist_group("test_blend")

#: At its own samples the fill of a dense scan reproduces them to this (relative, median).
AT_SAMPLES = 0.03


@pytest.fixture(scope="module")
def dense(cfg):
    f = load_material("merl/red-plastic")  # not in the training set
    return f, plan_samples(make_plan(cfg, step_deg=15.0), f), true_cube(f)


def test_a_dense_scan_is_held_to_its_samples(prior, dense):
    _, s, truth = dense
    held, alone = fill_pca(prior, s), reconstruct(prior, s)
    rel = np.abs(lookup(held, s.wi, s.wo) / s.values - 1)
    rel_alone = np.abs(lookup(alone, s.wi, s.wo) / s.values - 1)
    assert np.median(rel) < AT_SAMPLES < np.median(rel_alone)
    e_held, e_alone = cube_errors(held, truth)["log_rmse"], cube_errors(alone, truth)["log_rmse"]
    assert all(a <= b for a, b in zip(e_held, e_alone, strict=True)), (e_held, e_alone)


def test_partner_cells_hold_one_value_and_length_zero_is_the_prior(prior, dense):
    _, s, _ = dense
    held = fill_pca(prior, s).reshape(-1, 3)
    flat, partner, _ = half_cells()
    np.testing.assert_array_equal(held[flat], held[partner])
    np.testing.assert_array_equal(fill_pca(prior, s, length=0), reconstruct(prior, s))
    with pytest.raises(ValueError, match="length"):
        fill_pca(prior, s, length=-1.0)


def test_far_from_every_sample_the_prior_stands(prior, cfg):
    f = load_material("merl/red-plastic")
    s = plan_samples(make_plan(cfg, step_deg=30.0), f)
    length = float(np.clip(sample_spacing(s), *LENGTH_RANGE))
    held, alone = fill_pca(prior, s), reconstruct(prior, s)
    flat, partner, x5 = half_cells()
    from scipy.spatial import cKDTree

    from robogonio.brdf.blend import reciprocal_points

    far = cKDTree(reciprocal_points(s)).query(x5)[0] > 3 * length
    assert far.mean() > 0.01  # the cells no 30 deg plan comes near
    sym = 0.5 * (alone.reshape(-1, 3)[flat] + alone.reshape(-1, 3)[partner])
    np.testing.assert_allclose(held.reshape(-1, 3)[flat][far], sym[far], rtol=1e-6)
    assert held.shape == (*MERL_SHAPE, 3)


#: A smooth material's in-plane slice at theta_i = 30 deg, filled from a 15 deg scan: the
#: largest relative error, and the rms second difference of ln(fill / truth) over 5 deg
#: steps (the wiggle). The fill held only to the prior's residuals gave 29 % and 17 % with
#: the tests' four-material prior; the nearest fill gives 9.2 % and 4.6 %.
SMOOTH_MAX, SMOOTH_WIGGLE = 0.08, 0.03


def _in_plane(cube, theta_i_deg):
    ti, to = np.radians(theta_i_deg), np.radians(np.arange(-85.0, 85.5, 1.0))
    wi = np.broadcast_to([-np.sin(ti), 0.0, np.cos(ti)], (len(to), 3))
    wo = np.stack([np.sin(to), np.zeros_like(to), np.cos(to)], axis=-1)
    return lookup(cube, wi, wo)


def test_a_smooth_material_comes_out_smooth(prior, cfg):
    f = load_material("rgl/paper_white_rgb")  # diffuse, far from the training set
    s = plan_samples(make_plan(cfg, step_deg=15.0), f)
    truth = true_cube(f)
    held = fill_pca(prior, s)
    ratio = _in_plane(held, 30.0) / _in_plane(truth, 30.0)
    lr = np.log(ratio[::5])
    wiggle = np.sqrt(np.mean((lr[2:] - 2 * lr[1:-1] + lr[:-2]) ** 2, axis=0))
    assert np.max(np.abs(ratio - 1)) < SMOOTH_MAX, np.max(np.abs(ratio - 1), axis=0)
    assert np.all(wiggle < SMOOTH_WIGGLE), wiggle
    # and it is the better fill of the cube than the nearest and the prior alone
    e = cube_errors(held, truth)["log_rmse"]
    for other in (fill_nearest(s), reconstruct(prior, s)):
        assert all(a < b for a, b in zip(e, cube_errors(other, truth)["log_rmse"], strict=True))


def _turned(v, deg: float, rng):
    """Unit vectors ``v`` turned by ``deg`` about random axes across them."""
    t = np.cross(v, rng.standard_normal(v.shape))
    t /= np.linalg.norm(t, axis=1, keepdims=True)
    a = np.radians(deg)
    return v * np.cos(a) + t * np.sin(a)


#: The spacing of a grid whose directions a calibration moved by tenths of a degree keeps
#: to this of the nominal grid's (a pair measured in both configurations is one point).
SPACING_KEPT = 0.15


def test_calibrated_directions_keep_the_grid_spacing(prior, cfg):
    """Through a calibrated geometry a pair measured in both configurations is two points a
    few tenths of a degree apart: the kernel must still span the grid's spacing, or the
    fill falls back to the prior between samples (seen in a 7.5 deg demo: log-RMSE 0.355
    against the nearest fill's 0.312 in red).
    """
    from robogonio.brdf.samples import Samples

    f = load_material("rgl/paper_blue_rgb")
    nominal = plan_samples(make_plan(cfg, step_deg=7.5), f)
    rng = np.random.default_rng(3)
    wi, wo = _turned(nominal.wi, 0.2, rng), _turned(nominal.wo, 0.2, rng)
    moved = Samples.from_arrays(wi, wo, f(wi, wo))
    a, b = sample_spacing(nominal), sample_spacing(moved)
    assert abs(b / a - 1) < SPACING_KEPT, (a, b)


#: On a glossy material's dense scan the local estimate alone blurs the highlight: the fill's
#: cube log-RMSE must stay under this fraction of the local estimate's (0.64 measured).
GLOSSY_VS_LOCAL = 0.8


def test_the_weighting_keeps_a_glossy_highlight_from_the_local_blur(prior, cfg):
    f = load_material("rgl/satin_gold_rgb")  # not in the training set
    s = plan_samples(make_plan(cfg, step_deg=15.0), f)
    truth = true_cube(f)
    err = {w: cube_errors(fill_pca(prior, s, weights=w), truth)["log_rmse"][0]
           for w in ("covariance", "local", "held")}  # fmt: skip
    assert err["covariance"] < GLOSSY_VS_LOCAL * err["local"], err
    assert err["covariance"] <= err["held"], err
    with pytest.raises(ValueError, match="weights"):
        fill_pca(prior, s, weights="median")
