import numpy as np
import pytest

from robogonio.brdf.checks import coverage, directional_albedo, reciprocity_residual
from robogonio.brdf.merl import lookup
from robogonio.brdf.models import Lambertian
from robogonio.brdf.nearest import cell_directions, fill_nearest
from robogonio.brdf.pca import build_prior, reconstruct, select_directions, training_from_fits
from robogonio.brdf.samples import Samples
from robogonio.frames import cartesian_from_spherical
from robogonio.io.materials import load_material
from robogonio.io.prior import load_or_build_prior, read_prior, shipped_source, write_prior

#: The fits of the shared ``prior`` fixture (tests/conftest.py).
TRAIN = ["merl/gold-metallic-paint", "merl/blue-acrylic", "merl/alum-bronze", "merl/delrin"]


def training_from_nbrdf(names):
    return training_from_fits([load_material(n) for n in names])


#: log-RMSE of cosine-weighted values for a training material from dense samples.
PCA_TRAINING_LOGRMSE = 0.005
ALBEDO_TOL = 0.02


def pairs(rng, n, lo=0.1):
    wi = cartesian_from_spherical(
        1, np.arccos(rng.uniform(lo, 1, n)), rng.uniform(-np.pi, np.pi, n)
    )
    wo = cartesian_from_spherical(
        1, np.arccos(rng.uniform(lo, 1, n)), rng.uniform(-np.pi, np.pi, n)
    )
    return wi, wo


def log_rmse(cube, f, rng):
    wi, wo = pairs(rng, 5000)
    cw = (wi[:, 2] * wo[:, 2])[:, None]
    est, tr = lookup(cube, wi, wo), f(wi, wo)
    return float(np.sqrt(np.nanmean((np.log1p(est * cw) - np.log1p(tr * cw)) ** 2)))


def test_prior_shape(prior):
    flat, _ = cell_directions()
    assert prior.pcs.shape == (len(TRAIN) * 3 - 1, len(flat))  # mean removed: rank n - 1
    assert np.all(np.diff(prior.singular) <= 1e-9)


def test_training_material_reconstructs_from_dense_samples(prior):
    rng = np.random.default_rng(3)
    wi, wo = pairs(rng, 20000)
    f = load_material(TRAIN[1])
    cube = reconstruct(prior, Samples.from_arrays(wi, wo, f(wi, wo)))
    assert log_rmse(cube, f, rng) < PCA_TRAINING_LOGRMSE
    assert np.isnan(cube[89, 80]).all()


def test_few_samples_and_bad_input(prior):
    rng = np.random.default_rng(4)
    wi, wo = pairs(rng, 5)
    f = load_material(TRAIN[0])
    cube = reconstruct(prior, Samples.from_arrays(wi, wo, f(wi, wo)))
    assert np.isfinite(cube[0, 0]).all()
    with pytest.raises(ValueError, match="eta"):
        reconstruct(prior, Samples.from_arrays(wi, wo, f(wi, wo)), eta=0)
    with pytest.raises(ValueError, match="no valid sample"):
        reconstruct(prior, Samples.from_arrays(wi, wo, f(wi, wo), valid=np.zeros((5, 3), bool)))


def test_greedy_selection(prior):
    wi, wo, cond = select_directions(prior, 6, candidates=500)
    assert wi.shape == wo.shape == (6, 3)
    assert np.all(wi[:, 2] > 0) and np.all(wo[:, 2] > 0)
    assert len({tuple(np.round(np.hstack([a, b]), 9)) for a, b in zip(wi, wo, strict=True)}) == 6
    assert cond[0] == pytest.approx(1.0) and np.all(np.isfinite(cond))
    with pytest.raises(ValueError, match="n must be"):
        select_directions(prior, 100)


def test_prior_cache_is_keyed_and_reused(tmp_path):
    a = load_or_build_prior(names=TRAIN[:2], cache=tmp_path)
    b = load_or_build_prior(names=TRAIN[:2], cache=tmp_path)
    np.testing.assert_array_equal(a.pcs, b.pcs)
    assert len(list(tmp_path.iterdir())) == 1
    load_or_build_prior(names=TRAIN[1:3], cache=tmp_path)
    assert len(list(tmp_path.iterdir())) == 2


def test_a_damaged_cache_entry_is_built_again_and_a_killed_builds_remains_go(tmp_path):
    import os

    from robogonio.io.prior import STALE_SCRATCH_S

    good = load_or_build_prior(names=TRAIN[:2], cache=tmp_path)
    (entry,) = tmp_path.iterdir()
    np.save(entry / "mean.npy", np.full(len(good.mean), np.nan))  # as a bad disk leaves it
    old, young = tmp_path / ".prior-scratch-old", tmp_path / ".prior-stage-young"
    for d in (old, young):
        d.mkdir()
    t = os.path.getmtime(old) - STALE_SCRATCH_S - 60
    os.utime(old, (t, t))
    again = load_or_build_prior(names=TRAIN[:2], cache=tmp_path)
    np.testing.assert_allclose(again.mean, good.mean)
    assert not old.exists() and young.exists()  # a running build's folder is kept


def test_directional_albedo_of_lambertian():
    rng = np.random.default_rng(5)
    wi, wo = pairs(rng, 3000, lo=0.02)
    cube = fill_nearest(Samples.from_arrays(wi, wo, Lambertian((0.5, 0.5, 0.5))(wi, wo)))
    a = directional_albedo(cube, np.radians([0, 30, 60]))
    np.testing.assert_allclose(a, 0.5, rtol=ALBEDO_TOL)
    exact = directional_albedo(Lambertian((0.5, 0.5, 0.5)), np.radians([45]))
    np.testing.assert_allclose(exact, 0.5, rtol=1e-3)


def test_reciprocity_pairs_and_coverage():
    rng = np.random.default_rng(6)
    wi, wo = pairs(rng, 300)
    f = load_material("plastic")
    s = Samples.from_arrays(
        np.vstack([wi, wo]), np.vstack([wo, wi]), np.vstack([f(wi, wo), f(wo, wi)])
    )
    res, pr = reciprocity_residual(s)
    assert len(pr) == 300
    assert np.nanmax(res) < 1e-9
    cov = coverage(s)
    assert 0 < cov["fraction"] < 0.01 and cov["theta_h_theta_d"].shape == (90, 90)


def test_build_leaves_the_training_matrix_alone():
    X = training_from_nbrdf(TRAIN[:2])
    before = X.copy()
    build_prior(X, TRAIN[:2])
    np.testing.assert_array_equal(X, before)


def test_training_values_are_the_fits_at_each_cells_own_centre():
    from robogonio.brdf.coords import in_out_from_half_diff
    from robogonio.brdf.merl import angles_from_index

    flat, _ = cell_directions()
    X = training_from_nbrdf(TRAIN[:1])
    pick = np.random.default_rng(0).choice(len(flat), 500, replace=False)
    th, td, pd = angles_from_index(*np.unravel_index(flat[pick], (90, 90, 180)))
    wi, wo = in_out_from_half_diff(th, 0.3, td, pd)  # any phi_h: the fit is isotropic
    np.testing.assert_allclose(X[pick], load_material(TRAIN[0])(wi, wo), rtol=1e-5, atol=1e-7)


def test_streamed_build_matches_the_build_in_memory(prior, tmp_path):
    from robogonio.io.prior import PriorFolderSink

    out = tmp_path / "p"
    streamed = build_prior(shipped_source(TRAIN), TRAIN, sink=PriorFolderSink(out))
    assert isinstance(streamed.pcs, np.memmap) and (out / "names.json").exists()
    assert [p.name for p in tmp_path.iterdir()] == ["p"]  # no scratch left behind
    np.testing.assert_allclose(streamed.singular, prior.singular, rtol=1e-5)
    # Components are defined up to sign.
    sign = np.sign(np.sum(streamed.pcs * prior.pcs, axis=1))
    np.testing.assert_allclose(
        streamed.pcs * sign[:, None], prior.pcs, atol=1e-3 * prior.singular[0]
    )
    np.testing.assert_allclose(streamed.median, prior.median)


def test_prior_from_a_folder_of_merl_files(tmp_path):
    from robogonio.io.merl import write_merl

    flat, _ = cell_directions()
    X = training_from_nbrdf(TRAIN[:3])
    (tmp_path / "m").mkdir()
    for n, name in enumerate(TRAIN[:3]):
        cube = np.full((90 * 90 * 180, 3), np.nan)
        cube[flat] = X[:, 3 * n : 3 * n + 3]
        write_merl(tmp_path / "m" / f"{name.split('/')[1]}.binary", cube.reshape(90, 90, 180, 3))
    p = load_or_build_prior(merl_dir=tmp_path / "m", cache=tmp_path / "cache")
    ref = build_prior(X, TRAIN[:3])
    np.testing.assert_allclose(p.singular, ref.singular, rtol=1e-4)
    assert p.names == tuple(sorted(n.split("/")[1] for n in TRAIN[:3]))
    assert len(list((tmp_path / "cache").iterdir())) == 1


def test_a_written_prior_reads_back_and_a_foreign_folder_is_refused(prior, tmp_path):
    back = read_prior(write_prior(prior, tmp_path / "p"), mmap=True)
    assert isinstance(back.pcs, np.memmap) and back.names == prior.names
    np.testing.assert_array_equal(back.pcs, prior.pcs)
    (tmp_path / "q").mkdir()
    with pytest.raises(ValueError, match="not a prior folder"):
        read_prior(tmp_path / "q")
    (tmp_path / "p" / "pcs.npy").write_bytes(b"not an array")
    with pytest.raises(ValueError, match="not a readable prior folder"):
        read_prior(tmp_path / "p")


def test_a_failed_build_leaves_no_folder(tmp_path):
    from robogonio.io.prior import PriorFolderSink

    flat, _ = cell_directions()
    X = np.full((len(flat), 3), np.nan, np.float32)
    with pytest.raises(ValueError, match="non-finite"):
        build_prior(X, ["x"], sink=PriorFolderSink(tmp_path / "p"))
    assert list(tmp_path.iterdir()) == []
