"""The PCA fill held to the samples: it takes them where they are, stays the prior's far
from them, and is never worse than the prior alone on a dense scan.
"""

import numpy as np
import pytest

from robogonio.brdf.blend import LENGTH_RANGE, fill_pca, sample_spacing
from robogonio.brdf.merl import MERL_SHAPE, lookup
from robogonio.brdf.nearest import _half_cells
from robogonio.brdf.pca import reconstruct
from robogonio.io.materials import load_material
from robogonio.plan import make_plan
from robogonio.score import cube_errors, plan_samples, true_cube

#: At its own samples the fill of a dense scan reproduces them to this (relative, median).
AT_SAMPLES = 0.03


@pytest.fixture(scope="module")
def dense(cfg):
    f = load_material("merl/red-plastic")  # not in the training set
    return f, plan_samples(make_plan(cfg, step_deg=15.0), f), true_cube(f)


def test_a_dense_scan_is_held_to_its_samples(prior, dense):
    _, s, truth = dense
    held, alone = fill_pca(prior, s), reconstruct(prior, s)
    rel = np.abs(lookup(held, s.wi, s.wo) / s.rgb - 1)
    rel_alone = np.abs(lookup(alone, s.wi, s.wo) / s.rgb - 1)
    assert np.median(rel) < AT_SAMPLES < np.median(rel_alone)
    e_held, e_alone = cube_errors(held, truth)["log_rmse"], cube_errors(alone, truth)["log_rmse"]
    assert all(a <= b for a, b in zip(e_held, e_alone, strict=True)), (e_held, e_alone)


def test_partner_cells_hold_one_value_and_length_zero_is_the_prior(prior, dense):
    _, s, _ = dense
    held = fill_pca(prior, s).reshape(-1, 3)
    flat, partner, _ = _half_cells()
    np.testing.assert_array_equal(held[flat], held[partner])
    np.testing.assert_array_equal(fill_pca(prior, s, length=0), reconstruct(prior, s))
    with pytest.raises(ValueError, match="length"):
        fill_pca(prior, s, length=-1.0)


def test_far_from_every_sample_the_prior_stands(prior, cfg):
    f = load_material("merl/red-plastic")
    s = plan_samples(make_plan(cfg, step_deg=30.0), f)
    length = float(np.clip(sample_spacing(s), *LENGTH_RANGE))
    held, alone = fill_pca(prior, s), reconstruct(prior, s)
    flat, partner, x5 = _half_cells()
    from scipy.spatial import cKDTree

    from robogonio.brdf.blend import _points

    far = cKDTree(_points(s)).query(x5)[0] > 3 * length
    assert far.mean() > 0.01  # the cells no 30 deg plan comes near
    sym = 0.5 * (alone.reshape(-1, 3)[flat] + alone.reshape(-1, 3)[partner])
    np.testing.assert_allclose(held.reshape(-1, 3)[flat][far], sym[far], rtol=1e-6)
    assert held.shape == (*MERL_SHAPE, 3)
