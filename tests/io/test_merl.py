import struct

import numpy as np
import pytest

from robogonio.brdf.coords import in_out_from_half_diff
from robogonio.brdf.merl import MerlBRDF, angles_from_index, index_from_angles, lookup
from robogonio.io.materials import load_material
from robogonio.io.merl import FILE_BYTES, MERL_SCALES, read_merl, write_merl

#: One worker runs this module: its module fixtures are built once.
pytestmark = pytest.mark.xdist_group("test_merl")


def independent_writer(path, stored):
    """A MERL file written with struct, as the original C code does (stored values)."""
    with open(path, "wb") as f:
        f.write(struct.pack("<3i", 90, 90, 180))
        for c in range(3):
            f.write(struct.pack(f"<{90 * 90 * 180}d", *stored[c].ravel()))


@pytest.fixture(scope="module")
def cube():
    rng = np.random.default_rng(4)
    c = rng.uniform(0, 2.0, (90, 90, 180, 3))
    c[0, :, :5] = np.nan
    return c


def test_round_trip_is_exact(cube, tmp_path):
    p = write_merl(tmp_path / "a.binary", cube)
    assert p.stat().st_size == FILE_BYTES == 34_992_012
    back = read_merl(p)
    np.testing.assert_array_equal(np.isnan(back), np.isnan(cube))
    ok = ~np.isnan(cube)
    np.testing.assert_allclose(back[ok], cube[ok], rtol=1e-15)


def test_reads_an_independently_written_file(tmp_path):
    stored = np.zeros((3, 90, 90, 180))
    # Hand-computed cells: ind = phi_d + 180 * (theta_d + 90 * theta_h).
    stored[0, 10, 20, 30] = 1500.0  # red 1500 * (1/1500) = 1
    stored[1, 0, 0, 0] = 1500.0 / 1.15  # green scale 1.15 / 1500 -> 1
    stored[2, 89, 89, 179] = -1.0  # no data
    independent_writer(tmp_path / "m.binary", stored)
    flat = np.fromfile(tmp_path / "m.binary", dtype="<f8", offset=12)
    assert flat[30 + 180 * (20 + 90 * 10)] == 1500.0
    c = read_merl(tmp_path / "m.binary")
    assert c[10, 20, 30, 0] == pytest.approx(1.0)
    assert c[0, 0, 0, 1] == pytest.approx(1.0)
    assert np.isnan(c[89, 89, 179, 2])
    assert c[5, 5, 5, 0] == 0.0
    np.testing.assert_allclose(MERL_SCALES, [1 / 1500, 1.15 / 1500, 1.66 / 1500])


def test_bad_files(tmp_path, cube):
    p = write_merl(tmp_path / "a.binary", cube)
    data = p.read_bytes()
    (tmp_path / "t.binary").write_bytes(data[:1000])
    with pytest.raises(ValueError, match="truncated"):
        read_merl(tmp_path / "t.binary")
    (tmp_path / "h.binary").write_bytes(struct.pack("<3i", 90, 90, 360) + data[12:])
    with pytest.raises(ValueError, match="header"):
        read_merl(tmp_path / "h.binary")
    (tmp_path / "e.binary").write_bytes(b"")
    with pytest.raises(ValueError, match="truncated"):
        read_merl(tmp_path / "e.binary")
    with pytest.raises(ValueError, match="shape"):
        write_merl(tmp_path / "x.binary", np.zeros((90, 90, 90, 3)))
    with pytest.raises(ValueError, match="negative"):
        write_merl(tmp_path / "x.binary", -cube)


def test_index_angle_round_trip():
    i, j, k = np.meshgrid(np.arange(90), np.arange(90), np.arange(0, 180, 7), indexing="ij")
    th, td, pd = angles_from_index(i, j, k)
    i2, j2, k2 = index_from_angles(th, td, pd)
    np.testing.assert_array_equal(i2, i)
    np.testing.assert_array_equal(j2, j)
    np.testing.assert_array_equal(k2, k)


def test_reference_bins_by_hand():
    # theta_h = 45 deg: floor(90 sqrt(0.5)) = 63; theta_d = 45 deg: 45; phi_d = -90 deg folds
    # to 90 deg: 90.
    i, j, k = index_from_angles(np.pi / 4, np.pi / 4, -np.pi / 2)
    assert (int(i), int(j), int(k)) == (63, 45, 90)
    assert index_from_angles(np.pi, np.pi, 3.2)[0] == 89  # clamped
    th, td, pd = angles_from_index(0, 0, 0)
    assert td == pytest.approx(0.5 / 90 * np.pi / 2)
    assert th == pytest.approx((0.5 / 90) ** 2 * np.pi / 2)
    assert pd == pytest.approx(np.pi / 360)


def test_lookup_and_binary_material(cube, tmp_path):
    i, j, k = 40, 30, 100
    th, td, pd = angles_from_index(i, j, k)
    wi, wo = in_out_from_half_diff(th, 0.7, td, pd)
    np.testing.assert_array_equal(lookup(cube, wi, wo), cube[i, j, k])
    p = write_merl(tmp_path / "c.binary", np.nan_to_num(cube))
    f = load_material(str(p))
    assert isinstance(f, MerlBRDF)
    np.testing.assert_allclose(f(wi[None], wo[None])[0], cube[i, j, k])
