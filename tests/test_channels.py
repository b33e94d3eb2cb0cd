"""The channel axis: RGB by default and byte-identical, a filter wheel's bands from the
samples table through the nearest fill, and what RGB-only formats and priors refuse.
"""

import numpy as np
import pytest

from robogonio.brdf import fill_cube
from robogonio.brdf.samples import Samples
from robogonio.channels import RGB, Channels, channels_from_columns, filter_wheel
from robogonio.cli import main
from robogonio.io import read_samples, write_merl, write_samples
from robogonio.io.materials import load_material
from robogonio.workflows.score import plan_samples

#: A six-filter wheel, 450 to 700 nm.
BANDS = (450, 500, 550, 600, 650, 700)


def band_mix(bands=BANDS) -> np.ndarray:
    """(bands, 3): each band a smooth mix of R, G and B."""
    centres = np.array([610.0, 550.0, 465.0])  # R, G, B
    mix = np.stack([np.clip(1 - np.abs(b - centres) / 100, 0, None) for b in bands])
    return mix / mix.sum(axis=1, keepdims=True)


def banded(samples, bands=BANDS):
    """A filter wheel's samples from RGB ones (``band_mix``)."""
    mix = band_mix(bands)
    values = samples.values @ mix.T
    ch = filter_wheel(bands)
    return Samples.from_arrays(samples.wi, samples.wo, values, rel_unc=np.full(values.shape, 0.01),
                               ids=(samples.capture, samples.stop, samples.light),
                               channels=ch)  # fmt: skip


@pytest.fixture(scope="module")
def rgb_samples(coarse_plan):
    return plan_samples(coarse_plan, load_material("plastic"), noise=0.0)


def test_the_default_channels_are_rgb_and_their_table_is_unchanged(rgb_samples, tmp_path):
    assert rgb_samples.channels == RGB and RGB.is_rgb and len(RGB) == 3
    path = write_samples(tmp_path / "s.csv", rgb_samples)
    head = path.read_text().splitlines()[0]
    assert head == (
        "capture,stop,light,theta_i_deg,phi_i_deg,theta_o_deg,phi_o_deg,r,g,b,valid_r,"
        "valid_g,valid_b,rel_unc_r,rel_unc_g,rel_unc_b"
    )
    assert read_samples(path).channels == RGB


def test_a_filter_wheel_runs_from_its_table_to_a_nearest_fill(rgb_samples, tmp_path):
    s = banded(rgb_samples)
    path = write_samples(tmp_path / "bands.csv", s)
    head = path.read_text().splitlines()[0].split(",")
    assert head[7:13] == [f"nm{b}" for b in BANDS] and "rel_unc_nm700" in head
    back = read_samples(path)
    assert back.channels == s.channels and back.channels.wavelengths_nm == tuple(map(float, BANDS))
    np.testing.assert_allclose(back.values, s.values, rtol=1e-12)
    cube = fill_cube(back, "nearest")
    assert cube.shape == (90, 90, 180, 6)
    # Each band's cube holds that band's samples: the same mix of the RGB fill's channels.
    rgb_cube = fill_cube(rgb_samples, "nearest")
    np.testing.assert_allclose(cube, rgb_cube @ band_mix().T, rtol=1e-12)


def test_what_holds_rgb_only_refuses_other_channels(rgb_samples, tmp_path, capsys):
    s = banded(rgb_samples)
    with pytest.raises(ValueError, match="prior is of RGB measurements"):
        fill_cube(s, "pca", prior=object())
    with pytest.raises(ValueError, match="MERL holds R, G and B: a cube of 6 channels"):
        write_merl(tmp_path / "x.binary", fill_cube(s, "nearest"))
    path = write_samples(tmp_path / "bands.csv", s)
    out = tmp_path / "b.binary"
    assert main(["fill", str(path), "--out", str(out)]) == 2
    assert "MERL holds R, G and B: a measurement of nm450" in capsys.readouterr().err
    assert not out.exists()


def test_channels_are_checked_and_found_in_a_header():
    assert channels_from_columns(["theta_i_deg", "nm450", "valid_nm450", "nm500.5"]).names == (
        "nm450", "nm500.5")  # fmt: skip
    assert channels_from_columns(["theta_i_deg", "x"]) is None
    assert filter_wheel([450]).label(0) == "450 nm" and RGB.label(1) == "G"
    assert Channels.from_dict(filter_wheel(BANDS).to_dict()) == filter_wheel(BANDS)
    for bad, match in ((("r", "r"), "differ"), (("R",), "lower-case"), ((), "at least one")):
        with pytest.raises(ValueError, match=match):
            Channels(bad)
    with pytest.raises(ValueError, match="one positive value"):
        Channels(("a", "b"), (450.0,))
    with pytest.raises(ValueError, match="for 6 channels"):
        Samples.from_arrays(np.eye(3)[[2]], np.eye(3)[[2]], np.ones((1, 3)),
                            channels=filter_wheel(BANDS))  # fmt: skip


def test_a_filter_wheel_table_is_viewed_alone(rgb_samples, tmp_path, capsys):
    path = write_samples(tmp_path / "bands.csv", banded(rgb_samples))
    assert main(["view", str(path), "--out", str(tmp_path / "v")]) == 0
    assert "valid, 450 nm / 500 nm" in capsys.readouterr().out
    assert main(["view", str(path), "--truth", "plastic", "--out", str(tmp_path / "w")]) == 2
    assert "are R, G, B (view them alone)" in capsys.readouterr().err


def test_a_session_names_its_channels_and_the_reduction_reads_them(cfg, tmp_path):
    import json

    from robogonio.acquire import AcquireOptions, acquire_twin, session_channels
    from robogonio.plan import make_plan
    from robogonio.rig.sim.twin import TwinParams
    from robogonio.workflows.reduce import reduce_sessions

    plan = make_plan(cfg, step_deg=45.0)  # a few stops: this test reads descriptions
    opts, params = AcquireOptions(progress=False), TwinParams(scale=0.02)
    ref, mat = tmp_path / "ref", tmp_path / "mat"
    acquire_twin(plan, "spectralon", ref, params=params, options=opts)
    acquire_twin(plan, "material", mat, material="plastic", params=params, options=opts)
    info = json.loads((mat / "session.json").read_text())
    assert "channels" not in info["device"] and session_channels(info) == RGB  # as it was
    samples, _ = reduce_sessions(mat, ref)
    assert samples.channels == RGB
    info["device"]["channels"] = filter_wheel(BANDS).to_dict()
    (mat / "session.json").write_text(json.dumps(info))
    with pytest.raises(ValueError, match=r"another device \(channels differ\)"):
        reduce_sessions(mat, ref)
    ref_info = json.loads((ref / "session.json").read_text())
    ref_info["device"]["channels"] = filter_wheel(BANDS).to_dict()
    (ref / "session.json").write_text(json.dumps(ref_info))
    with pytest.raises(ValueError, match=r"its frames hold 3 planes where session\.json names 6"):
        reduce_sessions(mat, ref)
