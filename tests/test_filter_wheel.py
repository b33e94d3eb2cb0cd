"""A monochrome camera behind a six-filter wheel, on the twin: scanned, reduced and filled
end to end, each band against the twin's own truth in that band; what RGB-only formats and
fills say to it.
"""

import dataclasses
import json

import numpy as np
import pytest

from robogonio.brdf.models import RGB_WAVELENGTHS_NM, spectralon
from robogonio.channels import filter_wheel
from robogonio.cli import main
from robogonio.io import read_samples
from robogonio.io.cube import read_cube, write_cube
from robogonio.io.materials import load_material
from robogonio.rig.sim.spectra import band_mix

#: The wheel's filters, nm.
BANDS = (450, 500, 550, 600, 650, 700)
#: The samples' median relative error per band against the twin's truth (0.5 to 0.8 % seen
#: at this size) and the share of them within twice their stated uncertainty.
SAMPLE_REL_ERR = 0.03
WITHIN_2U = 0.8

pytestmark = pytest.mark.xdist_group("test_filter_wheel")


@pytest.fixture(scope="module")
def sessions(cfg, tmp_path_factory):
    from robogonio.acquire import AcquireOptions, acquire_twin
    from robogonio.plan import make_plan
    from robogonio.rig.sim.twin import TwinParams

    hw = dataclasses.replace(cfg.hardware, camera_filter_wheel_nm=BANDS)
    plan = make_plan(dataclasses.replace(cfg, hardware=hw), step_deg=45.0)
    root = tmp_path_factory.mktemp("wheel")
    opts, params = AcquireOptions(progress=False), TwinParams(scale=0.05)
    acquire_twin(plan, "spectralon", root / "ref", params=params, options=opts)
    acquire_twin(plan, "material", root / "mat", material="plastic", params=params, options=opts)
    return root


def test_a_filter_wheel_is_scanned_reduced_and_filled(sessions, capsys):
    root = sessions
    info = json.loads((root / "mat" / "session.json").read_text())
    assert info["device"]["channels"] == filter_wheel(BANDS).to_dict()
    csv = root / "samples.csv"
    argv = ["reduce", str(root / "mat"), "--reference", str(root / "ref"), "--out", str(csv)]
    assert main(argv) == 0
    assert "450 nm 0.0 %" in capsys.readouterr().out  # the bands by name, none masked
    s = read_samples(csv)
    assert s.channels == filter_wheel(BANDS) and s.values.shape[1] == len(BANDS)
    # The twin's own truth in each band: its law of spectra over the material's R, G, B.
    truth = load_material("plastic")(s.wi, s.wo) @ band_mix(BANDS).T
    rel = np.where(s.valid, np.abs(s.values / truth - 1), np.nan)
    assert s.valid.mean() > 0.9
    assert np.all(np.nanmedian(rel, axis=0) < SAMPLE_REL_ERR), np.nanmedian(rel, axis=0)
    assert np.nanmean(rel <= 2 * s.rel_unc) > WITHIN_2U
    cube_path = root / "brdf.h5"
    assert main(["fill", str(csv), "--out", str(cube_path)]) == 0
    cube, channels = read_cube(cube_path)
    assert channels == s.channels and cube.shape == (90, 90, 180, len(BANDS))
    filled = np.isfinite(cube)
    assert filled.all(axis=-1).sum() == filled.any(axis=-1).sum() > 1_000_000  # above the horizon
    for c in range(len(BANDS)):  # each band's cells hold that band's samples
        v = cube[..., c][filled[..., c]]
        ok = s.values[s.valid[:, c], c]
        assert ok.min() * (1 - 1e-6) <= v.min() and v.max() <= ok.max() * (1 + 1e-6)  # float32


def test_rgb_only_formats_and_fills_refuse_the_bands_and_say_what_they_get(sessions, capsys):
    root = sessions
    csv = root / "refused.csv"
    argv = ["reduce", str(root / "mat"), "--reference", str(root / "ref"), "--out", str(csv)]
    assert main(argv) == 0
    capsys.readouterr()
    out = root / "x.binary"
    assert main(["fill", str(csv), "--out", str(out)]) == 2
    assert "MERL holds R, G and B" in capsys.readouterr().err and not out.exists()
    argv = ["fill", str(csv), "--method", "pca", "--out", str(root / "x.h5"), "--prior", "nowhere"]
    assert main(argv) == 2  # refused before the prior is looked for
    assert "filled channel by channel with the nearest fill" in capsys.readouterr().err


def test_the_reference_model_follows_the_bands():
    rgb = spectralon()
    np.testing.assert_array_equal(spectralon(RGB_WAVELENGTHS_NM).coef, rgb.coef)
    bands = spectralon((532.0, 582.5, 633.0))
    np.testing.assert_allclose(bands.coef[:, 0], rgb.coef[:, 1])  # 532 nm: green's fit
    np.testing.assert_allclose(bands.coef[:, 2], rgb.coef[:, 0])  # 633 nm: red's fit
    np.testing.assert_allclose(bands.coef[:, 1], (rgb.coef[:, 0] + rgb.coef[:, 1]) / 2)
    with pytest.raises(ValueError, match=r"span 351 to 1064 nm: no model at \[300\.0\] nm"):
        spectralon((300.0,))


def test_a_cube_file_keeps_its_channels_and_refuses_what_is_not_one(tmp_path):
    ch = filter_wheel(BANDS)
    cube = np.random.default_rng(0).uniform(0, 2, (90, 90, 180, len(BANDS)))
    back, got = read_cube(write_cube(tmp_path / "c.h5", cube, ch))
    assert got == ch
    np.testing.assert_allclose(back, cube, rtol=1e-6)
    with pytest.raises(ValueError, match="has shape"):
        write_cube(tmp_path / "d.h5", cube[..., :3], ch)
    (tmp_path / "e.h5").write_bytes(b"not hdf5")
    with pytest.raises(ValueError, match="is not an HDF5 file"):
        read_cube(tmp_path / "e.h5")
    import h5py

    with h5py.File(tmp_path / "f.h5", "w") as h:
        h["other"] = np.zeros(3)
    with pytest.raises(ValueError, match="not a robogonio-cube file"):
        read_cube(tmp_path / "f.h5")
