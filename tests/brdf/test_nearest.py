import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from robogonio.brdf.coords import half_diff_from_in_out
from robogonio.brdf.merl import index_from_angles, lookup
from robogonio.brdf.nearest import fill_nearest
from robogonio.brdf.samples import Samples, canonical
from robogonio.frames import cartesian_from_spherical
from robogonio.io.materials import load_material
from robogonio.io.samples import read_samples, write_samples

#: One worker runs this module: its module fixtures are built once.
pytestmark = pytest.mark.xdist_group("test_nearest")


def random_pairs(rng, n):
    wi = cartesian_from_spherical(
        1, np.arccos(rng.uniform(0.05, 1, n)), rng.uniform(-np.pi, np.pi, n)
    )
    wo = cartesian_from_spherical(
        1, np.arccos(rng.uniform(0.05, 1, n)), rng.uniform(-np.pi, np.pi, n)
    )
    return wi, wo


def test_canonical_keeps_isotropic_brdf_and_lands_on_the_measured_half(rng):
    wi, wo = random_pairs(rng, 500)
    wi_c, wo_c = canonical(wi, wo)
    np.testing.assert_allclose(np.arctan2(wi_c[:, 1], wi_c[:, 0]), np.pi / 2, atol=1e-12)
    assert np.all(wo_c[:, 0] >= 0)
    np.testing.assert_allclose(wi_c[:, 2], wi[:, 2])
    np.testing.assert_allclose(wo_c[:, 2], wo[:, 2])
    np.testing.assert_allclose(np.sum(wi_c * wo_c, axis=1), np.sum(wi * wo, axis=1), atol=1e-12)
    f = load_material("plastic")
    np.testing.assert_allclose(f(wi_c, wo_c), f(wi, wo), rtol=1e-9)


@pytest.fixture(scope="module")
def samples():
    rng = np.random.default_rng(7)
    wi, wo = random_pairs(rng, 800)
    v = load_material("merl/blue-metallic-paint")(wi, wo)
    valid = np.ones((800, 3), bool)
    valid[::7, 2] = False
    return Samples.from_arrays(wi, wo, v, valid=valid)


def test_fill_reproduces_samples_at_their_cells(samples):
    cube = fill_nearest(samples)
    got = lookup(cube, samples.wi, samples.wo)
    th, _, td, pd = half_diff_from_in_out(samples.wi, samples.wo)
    cells = np.ravel_multi_index(index_from_angles(th, td, pd), (90, 90, 180))
    for c in range(3):
        ok = samples.valid[:, c]
        alone = np.bincount(cells[ok], minlength=90 * 90 * 180)[cells[ok]] == 1
        np.testing.assert_array_equal(got[ok][alone, c], samples.values[ok][alone, c])


def test_fill_below_horizon_is_nan_and_above_is_filled(samples):
    cube = fill_nearest(samples)
    # theta_h = 89 deg bin with theta_d = 80 deg puts a direction below the horizon.
    assert np.isnan(cube[89, 80]).all()
    assert np.isfinite(cube[0, 0]).all()


def _config(wi, wo):
    """An isotropic configuration as ``(sin ti, cos ti, sin to sin dphi, sin to cos dphi,
    cos to)``: the five coordinates of the canonical point, built from the spherical angles
    of the pair (``dphi`` the azimuth difference folded into [0, pi]).
    """
    ti, to = np.arccos(np.clip(wi[..., 2], -1, 1)), np.arccos(np.clip(wo[..., 2], -1, 1))
    dphi = np.abs(
        np.angle(
            np.exp(1j * (np.arctan2(wo[..., 1], wo[..., 0]) - np.arctan2(wi[..., 1], wi[..., 0])))
        )
    )
    return np.stack(
        [np.sin(ti), np.cos(ti), np.sin(to) * np.sin(dphi), np.sin(to) * np.cos(dphi), np.cos(to)],
        -1,
    )


def _cell_pair(i, j, k):
    """Directions of a MERL bin centre from the definitions (``phi_h = 0``): the difference
    vector rotated by theta_h about y, the camera its mirror image about the half vector.
    """
    th = ((i + 0.5) / 90) ** 2 * np.pi / 2
    td, pd = (j + 0.5) / 90 * np.pi / 2, (k + 0.5) / 180 * np.pi
    d = np.array([np.sin(td) * np.cos(pd), np.sin(td) * np.sin(pd), np.cos(td)])
    wi = Rotation.from_euler("y", th).apply(d)
    h = np.array([np.sin(th), 0.0, np.cos(th)])
    return wi, 2 * (wi @ h) * h - wi


def test_fill_takes_the_nearest_of_each_sample_and_its_reciprocal(samples):
    """Independent construction: brute force over every sample as taken and swapped."""
    cube = fill_nearest(samples)
    th, _, td, pd = half_diff_from_in_out(samples.wi, samples.wo)
    i, j, k = index_from_angles(th, td, pd)
    occupied = set(zip(i, j, np.minimum(k, 179 - k), strict=True))
    ok = samples.valid[:, 2]
    pts = np.concatenate([_config(samples.wi, samples.wo), _config(samples.wo, samples.wi)])
    vals = np.concatenate([samples.values[:, 2], samples.values[:, 2]])
    keep = np.concatenate([ok, ok])
    pts, vals = pts[keep], vals[keep]
    rng = np.random.default_rng(1)
    checked = 0
    while checked < 200:
        ci, cj, ck = rng.integers(0, 90, 3)  # a cell with phi_d < 90 deg ...
        wi, wo = _cell_pair(ci, cj, ck)
        if wi[2] <= 0 or wo[2] <= 0 or (ci, cj, ck) in occupied:
            continue
        d = np.sum((pts - _config(wi, wo)) ** 2, axis=1)
        if np.partition(d, 1)[1] - d.min() < 1e-9:
            continue  # a tie: either sample is right
        want = vals[np.argmin(d)]
        assert cube[ci, cj, ck, 2] == want
        assert cube[ci, cj, 179 - ck, 2] == want  # ... and its mirrored partner
        checked += 1


def test_partner_cells_hold_one_value(samples):
    """(theta_h, theta_d, phi_d) and (theta_h, theta_d, pi - phi_d) are one configuration."""
    cube = fill_nearest(samples)
    np.testing.assert_array_equal(cube, cube[:, :, ::-1])


def test_own_cell_choice_does_not_depend_on_sample_order(samples):
    perm = np.random.default_rng(3).permutation(len(samples))
    shuffled = Samples.from_arrays(
        samples.wi[perm], samples.wo[perm], samples.values[perm], valid=samples.valid[perm]
    )
    np.testing.assert_array_equal(fill_nearest(shuffled), fill_nearest(samples))


#: Mean relative error of the 1-NN cube over the cells above the horizon, Blinn-Phong
#: (kd = 0.2, ks = 0.3, n = 40) from 300 random camera directions under the arch's 13 bulbs
#: (3,900 pairs). Measured 0.086; the search without the reciprocal pairs gave 0.115.
NN_BLINN_PHONG_MEAN_REL = 0.10


def _blinn_phong(wi, wo, n=40.0):
    h = wi + wo
    h /= np.linalg.norm(h, axis=-1, keepdims=True)
    v = 0.2 / np.pi + 0.3 * (n + 2) / (2 * np.pi) * np.clip(h[..., 2], 0, None) ** n
    return np.repeat(v[..., None], 3, -1)


def test_reciprocity_lowers_the_fill_error_under_the_arch(cfg):
    from robogonio.brdf.reduction import directions
    from robogonio.plan.lights import light_positions

    bulbs = light_positions(cfg.lights)  # sample frame
    rng = np.random.default_rng(0)
    cam = cartesian_from_spherical(
        350, np.arccos(rng.uniform(0.05, 1, 300)), rng.uniform(-np.pi, np.pi, 300)
    )
    ci, li = np.meshgrid(np.arange(300), np.arange(len(bulbs)), indexing="ij")
    wi, wo = directions(cam[ci.ravel()], bulbs[li.ravel()])
    up = (wi[:, 2] > 0) & (wo[:, 2] > 0)
    cube = fill_nearest(Samples.from_arrays(wi[up], wo[up], _blinn_phong(wi[up], wo[up])))
    i, j, k = np.nonzero(np.isfinite(cube[..., 0]))
    pick = np.random.default_rng(2).choice(len(i), 20000, replace=False)
    pairs = [_cell_pair(*c) for c in zip(i[pick], j[pick], k[pick], strict=True)]
    cwi, cwo = np.array([p[0] for p in pairs]), np.array([p[1] for p in pairs])
    truth = _blinn_phong(cwi, cwo)[:, 0]
    err = np.mean(np.abs(cube[i[pick], j[pick], k[pick], 0] - truth) / truth)
    assert err < NN_BLINN_PHONG_MEAN_REL


def test_channel_without_samples_is_an_error(samples):
    bad = Samples.from_arrays(
        samples.wi, samples.wo, samples.values, valid=np.zeros((len(samples), 3), bool)
    )
    with pytest.raises(ValueError, match="no valid sample"):
        fill_nearest(bad)


def test_samples_csv_round_trip(samples, tmp_path):
    p = write_samples(tmp_path / "s.csv", samples)
    back = read_samples(p)
    np.testing.assert_allclose(back.wi, samples.wi, atol=1e-12)
    np.testing.assert_allclose(back.wo, samples.wo, atol=1e-12)
    np.testing.assert_array_equal(back.values, samples.values)
    np.testing.assert_array_equal(back.valid, samples.valid)
    (tmp_path / "bad.csv").write_text("capture,stop\n1,2\n")
    with pytest.raises(ValueError, match="missing column"):
        read_samples(tmp_path / "bad.csv")
