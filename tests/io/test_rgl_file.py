"""The RGL file: its tensor container read and written as Mitsuba 3 does, and the file itself
loaded in Mitsuba 3's ``measured`` material, evaluated against the source cube, sampled
as its density says, and in a spectral variant for a filter wheel's bands.
"""

import numpy as np
import pytest
from scipy import stats

from robogonio.brdf.merl import MerlBRDF
from robogonio.channels import filter_wheel
from robogonio.io.materials import load_material
from robogonio.io.rgl import RGLBRDF, read_rgl, write_rgl
from robogonio.io.tensor_file import read_tensor_file, write_tensor_file
from robogonio.rig.sim.spectra import band_mix
from robogonio.workflows.score import true_cube

#: Mitsuba's evaluation of the file against the source cube, at 4,096 random pairs with
#: both elevations under 80 deg: median and 95th percentile of the relative error.
MEDIAN_REL, P95_REL = 0.05, 0.15
#: A sampling check passes at this p-value or above (Pearson chi-square over the sphere): 1 %
#: over the three incidences (Bonferroni).
P_MIN = 0.01 / 3
MATERIALS = ["lambertian:0.5", "plastic", "merl/gold-metallic-paint"]  # diffuse, glossy, metal

pytestmark = pytest.mark.xdist_group("test_rgl_file")


def _mitsuba(variant="scalar_rgb"):
    import mitsuba as mi

    mi.set_variant(variant)
    return mi


def _pairs(n=4096, seed=1):
    rng = np.random.default_rng(seed)
    th = np.arccos(rng.uniform(np.cos(np.radians(80)), 1, (2, n)))
    ph = rng.uniform(0, 2 * np.pi, (2, n))
    w = np.stack([np.sin(th) * np.cos(ph), np.sin(th) * np.sin(ph), np.cos(th)], -1)
    return w[0], w[1]


def _eval(mi, bsdf, wi, wo):
    """Mitsuba's BRDF (its eval over cos theta_o) at direction pairs."""
    ctx, out = mi.BSDFContext(), []
    for a, b in zip(wi, wo, strict=True):
        si = mi.SurfaceInteraction3f()
        si.wi = mi.Vector3f(*a)
        out.append(np.array(bsdf.eval(ctx, si, mi.Vector3f(*b))) / b[2])
    return np.array(out)


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    root = tmp_path_factory.mktemp("rgl")
    out = {}
    for name in MATERIALS:
        cube = true_cube(load_material(name))
        out[name] = (write_rgl(root / f"{name.replace('/', '_')}.bsdf", MerlBRDF(cube)), cube)
    return out


def test_the_tensor_file_is_mitsubas(tmp_path):
    _mitsuba()
    from mitsuba import tensor_io

    a = np.arange(12, dtype=np.float32).reshape(3, 4)
    ours = write_tensor_file(
        tmp_path / "a.bsdf", {"a": a, "description": "x", "j": np.ones(1, np.uint8)}
    )
    back = tensor_io.read(str(ours))
    np.testing.assert_array_equal(back["a"], a)
    assert bytes(back["description"]) == b"x"
    tensor_io.write(str(tmp_path / "b.bsdf"), a=a, b=np.zeros(2))
    got = read_tensor_file(tmp_path / "b.bsdf")
    np.testing.assert_array_equal(got["a"], a)
    (tmp_path / "c.bsdf").write_bytes(ours.read_bytes()[:60])
    with pytest.raises(ValueError, match=r"runs past the file's end|damaged"):
        read_tensor_file(tmp_path / "c.bsdf")
    (tmp_path / "d.bsdf").write_bytes(b"not a tensor")
    with pytest.raises(ValueError, match="not a tensor file"):
        read_tensor_file(tmp_path / "d.bsdf")


@pytest.mark.parametrize("name", MATERIALS)
def test_mitsuba_loads_the_file_and_evaluates_the_source_cube(files, name):
    mi = _mitsuba()
    path, cube = files[name]
    bsdf = mi.load_dict({"type": "measured", "filename": str(path)})
    wi, wo = _pairs()
    got = _eval(mi, bsdf, wi, wo)
    ref = MerlBRDF(cube)(wi, wo)
    ok = (ref > 0).all(axis=1)
    rel = np.abs(got[ok] / ref[ok] - 1)
    assert np.median(rel) <= MEDIAN_REL and np.percentile(rel, 95) <= P95_REL, (
        np.median(rel), np.percentile(rel, 95))  # fmt: skip
    # The project's own reader of the file is Mitsuba's.
    np.testing.assert_allclose(RGLBRDF(path)(wi, wo), got, rtol=1e-3, atol=1e-6)


def _chi2_p(mi, bsdf, theta_i_deg, n=100_000, res=(16, 32), seed=0, sub=8):
    """Pearson's chi-square of ``n`` of the material's own samples against its pdf, over
    cells of the hemisphere (equal in cos theta and phi); cells expecting under 5 are
    pooled. The p-value.
    """
    t = np.radians(theta_i_deg)
    si = mi.SurfaceInteraction3f()
    si.wi = mi.Vector3f(np.sin(t), 0.0, np.cos(t))
    ctx, rng = mi.BSDFContext(), np.random.default_rng(seed)
    u = rng.uniform(0, 1, (n, 3))
    wo = []
    for a, b, c in u:
        bs, w = bsdf.sample(ctx, si, a, mi.Point2f(b, c))
        if np.any(np.array(w) > 0):
            wo.append(list(bs.wo))
    wo = np.array(wo)
    nt, npf = res
    ct = np.clip((1 - wo[:, 2]) * nt, 0, nt - 1).astype(int)
    cp = (np.mod(np.arctan2(wo[:, 1], wo[:, 0]), 2 * np.pi) / (2 * np.pi) * npf).astype(int) % npf
    observed = np.bincount(ct * npf + cp, minlength=nt * npf).astype(float)
    # The pdf integrated over each cell by a sub x sub midpoint rule (solid angle is uniform
    # in cos theta and phi).
    k = (np.arange(sub) + 0.5) / sub
    cz = 1 - (np.arange(nt)[:, None] + k[None]) / nt
    ph = (np.arange(npf)[:, None] + k[None]) / npf * 2 * np.pi
    z = np.repeat(cz.reshape(nt, 1, sub, 1), npf, 1).repeat(sub, 3)
    p = np.repeat(ph.reshape(1, npf, 1, sub), nt, 0).repeat(sub, 2)
    s = np.sqrt(1 - z**2)
    dirs = np.stack([s * np.cos(p), s * np.sin(p), z], -1).reshape(-1, 3)
    pdf = np.array([bsdf.pdf(ctx, si, mi.Vector3f(*d)) for d in dirs]).reshape(nt, npf, -1)
    expected = pdf.mean(axis=2).ravel() * (2 * np.pi / (nt * npf)) * n
    order = np.argsort(expected)
    low = np.cumsum(expected[order]) < 5 * 4
    pool = order[low]
    keep = order[~low]
    obs = np.append(observed[keep], observed[pool].sum())
    exp = np.append(expected[keep], expected[pool].sum())
    chi2 = np.sum((obs - exp) ** 2 / np.where(exp > 0, exp, np.inf))
    return float(stats.chi2.sf(chi2, len(obs) - 1))


@pytest.mark.parametrize("theta_i_deg", [0, 30, 60])
def test_the_files_sampling_follows_its_density(files, theta_i_deg):
    mi = _mitsuba()
    bsdf = mi.load_dict({"type": "measured", "filename": str(files["plastic"][0])})
    assert _chi2_p(mi, bsdf, theta_i_deg) >= P_MIN


def test_a_filter_wheels_bands_are_a_spectral_file(tmp_path):
    mi = _mitsuba("scalar_spectral")
    bands = (450.0, 500.0, 550.0, 600.0)
    mix = band_mix(bands)
    f = load_material("plastic")

    def banded(wi, wo):
        return np.asarray(f(wi, wo)) @ mix.T

    path = write_rgl(tmp_path / "w.bsdf", banded, filter_wheel(bands))
    t = read_rgl(path)
    assert t.channels == filter_wheel(bands) and t.values.shape[2] == 4
    bsdf = mi.load_dict({"type": "measured", "filename": str(path)})
    wi, wo = _pairs(200, seed=5)
    ctx, got = mi.BSDFContext(), []
    for a, b in zip(wi, wo, strict=True):
        si = mi.SurfaceInteraction3f()
        si.wi = mi.Vector3f(*a)
        si.wavelengths = mi.Spectrum(bands)
        got.append(np.array(bsdf.eval(ctx, si, mi.Vector3f(*b))) / b[2])
    got = np.array(got)
    np.testing.assert_allclose(RGLBRDF(path)(wi, wo), got, rtol=1e-3, atol=1e-6)
    rel = np.abs(got / banded(wi, wo) - 1)
    assert np.median(rel) < 0.02


def test_what_is_not_an_isotropic_rgl_file_is_refused(files, tmp_path):
    fields = read_tensor_file(files["plastic"][0])
    aniso = {**fields, "phi_i": np.zeros(4, np.float32)}
    write_tensor_file(tmp_path / "a.bsdf", aniso)
    with pytest.raises(ValueError, match="anisotropic"):
        read_rgl(tmp_path / "a.bsdf")
    write_tensor_file(tmp_path / "b.bsdf", {k: v for k, v in fields.items() if k != "vndf"})
    with pytest.raises(ValueError, match="is not an RGL file: it has no vndf"):
        read_rgl(tmp_path / "b.bsdf")
    with pytest.raises(ValueError, match="name no wavelengths"):
        from robogonio.channels import Channels

        write_rgl(tmp_path / "c.bsdf", load_material("plastic"), Channels(("x", "y", "z")))


def test_export_writes_a_file_the_twin_and_mitsuba_read(tmp_path, capsys):
    from robogonio.cli import main

    out = tmp_path / "plastic.bsdf"
    assert main(["export", "plastic", "--out", str(out)]) == 0
    assert "-> " + str(out) + " (rgl" in capsys.readouterr().out
    brdf = load_material(str(out))  # an RGL file as the twin's material
    wi, wo = _pairs(500, seed=7)
    rel = np.abs(brdf(wi, wo) / load_material("plastic")(wi, wo) - 1)
    assert np.median(rel) < MEDIAN_REL
    assert main(["export", "no-such-material", "--out", str(tmp_path / "x.bsdf")]) == 2
    assert "unknown material 'no-such-material'" in capsys.readouterr().err
    assert not (tmp_path / "x.bsdf").exists()


def test_a_filter_wheels_samples_export_as_spectra(tmp_path, capsys):
    from robogonio.brdf.samples import Samples
    from robogonio.cli import main
    from robogonio.io import write_samples

    rng = np.random.default_rng(2)
    wi, wo = _pairs(400, seed=2)
    bands = (450.0, 550.0, 650.0)
    values = load_material("lambertian:0.5")(wi, wo) * rng.uniform(0.9, 1.1, (400, 3))
    s = Samples.from_arrays(wi, wo, values, channels=filter_wheel(bands))
    csv = write_samples(tmp_path / "bands.csv", s)
    out = tmp_path / "bands.bsdf"
    assert main(["fill", str(csv), "--out", str(out)]) == 0  # by the suffix
    t = read_rgl(out)
    assert t.channels == filter_wheel(bands)
    capsys.readouterr()
    with pytest.raises(ValueError, match="holds spectra"):
        load_material(str(out))
