"""Fitted analytic models: each model's lobe against its known normalisation, each fit
recovering its own model's parameters, and the files of a fit read back by the tools of
their formats.
"""

import json

import numpy as np
import pytest

from robogonio.brdf.fit import FIT_MODELS, fit_brdf, fit_cells, fit_error
from robogonio.brdf.nearest import tabulate

#: A fit recovers its own model's roughness-like parameter and colours within these.
ROUGHNESS_TOL, COLOUR_TOL = 0.01, 0.01
CELLS = 4000  # the cells a test fits at (the command fits at 20,000)

TRUTH = {
    "lambert_ggx": {"kd_r": .4, "kd_g": .2, "kd_b": .1, "ks_r": .04, "ks_g": .05, "ks_b": .06,
                    "alpha": .15},
    "cook_torrance": {"kd_r": .4, "kd_g": .2, "kd_b": .1, "ks_r": .04, "ks_g": .05, "ks_b": .06,
                      "m": .2},
    "ashikhmin_shirley": {"rd_r": .4, "rd_g": .2, "rd_b": .1, "rs_r": .05, "rs_g": .05,
                          "rs_b": .05, "n": 100.0},
    "principled": {"base_color_r": .6, "base_color_g": .3, "base_color_b": .1, "metallic": .3,
                   "roughness": .35, "specular": .5},
    "gltf": {"base_color_r": .6, "base_color_g": .3, "base_color_b": .1, "metallic": .8,
             "roughness": .3},
}  # fmt: skip
ROUGH = {"lambert_ggx": "alpha", "cook_torrance": "m", "ashikhmin_shirley": "n",
         "principled": "roughness", "gltf": "roughness"}  # fmt: skip


def _albedo_at_normal_incidence(model, p, n=200_000, seed=0):
    """``integral f cos theta_o d omega`` at theta_i = 0, by Monte Carlo (cosine sampling)."""
    rng = np.random.default_rng(seed)
    u1, u2 = rng.uniform(size=(2, n))
    r, phi = np.sqrt(u1), 2 * np.pi * u2
    wo = np.stack([r * np.cos(phi), r * np.sin(phi), np.sqrt(1 - u1)], -1)
    wi = np.broadcast_to([0.0, 0.0, 1.0], wo.shape)
    return np.mean(model(p, wi, wo), axis=0) * np.pi  # pdf = cos / pi


@pytest.mark.parametrize(
    "name, params",
    [
        ("lambert_ggx", {**{f"kd_{c}": 0.0 for c in "rgb"}, **{f"ks_{c}": 1.0 for c in "rgb"},
                         "alpha": 0.05}),
        ("cook_torrance", {**{f"kd_{c}": 0.0 for c in "rgb"}, **{f"ks_{c}": 1.0 for c in "rgb"},
                           "m": 0.05}),
        ("gltf", {**{f"base_color_{c}": 1.0 for c in "rgb"}, "metallic": 1.0,
                  "roughness": 0.2}),
    ],
)  # fmt: skip
def test_a_mirror_like_lobe_reflects_all_the_light(name, params):
    # A smooth lobe of unit Fresnel loses little to masking: its albedo is near 1.
    a = _albedo_at_normal_incidence(FIT_MODELS[name], params)
    assert np.all((a > 0.93) & (a < 1.03)), a


def test_a_diffuse_model_reflects_its_albedo():
    p = {**{f"kd_{c}": v for c, v in zip("rgb", (0.2, 0.5, 0.8), strict=True)},
         **{f"ks_{c}": 0.0 for c in "rgb"}, "alpha": 0.3}  # fmt: skip
    np.testing.assert_allclose(_albedo_at_normal_incidence(FIT_MODELS["lambert_ggx"], p),
                               [0.2, 0.5, 0.8], rtol=0.01)  # fmt: skip


@pytest.mark.parametrize("name", list(TRUTH))
def test_a_fit_recovers_its_own_model(name):
    m, p = FIT_MODELS[name], TRUTH[name]
    f = fit_brdf(tabulate(lambda wi, wo: m(p, wi, wo)), name, cells=CELLS)
    k = ROUGH[name]
    tol = ROUGHNESS_TOL * (1000 if k == "n" else 1)  # a Phong exponent, not a roughness
    assert abs(f.parameters[k] - p[k]) < tol, (f.parameters[k], p[k])
    colours = [v for v in p if v.endswith(("_r", "_g", "_b"))]
    assert max(abs(f.parameters[v] - p[v]) for v in colours) < COLOUR_TOL
    assert max(f.log_error) < 1e-3


def test_the_log_error_is_the_cube_log_rmse(tmp_path):
    from robogonio.io.materials import load_material
    from robogonio.workflows.score import cube_errors

    m = FIT_MODELS["gltf"]
    p = dict(TRUTH["gltf"], roughness=0.5)
    cube = tabulate(load_material("plastic"))
    wi, wo, meas = fit_cells(cube, 200_000)
    err = fit_error(m, p, wi, wo, meas)
    ref = cube_errors(tabulate(lambda a, b: m(p, a, b)), cube)["log_rmse"]
    np.testing.assert_allclose(err, ref, rtol=0.15)  # over the cells under 80 deg
    with pytest.raises(ValueError, match="fit model"):
        fit_brdf(cube, "phong")


def test_the_files_of_a_fit_read_back_in_their_tools(tmp_path, capsys):
    import MaterialX as mx
    import pygltflib

    from robogonio.cli import main
    from robogonio.io.fits import mitsuba_dict, write_fit_files

    fits = {n: fit_brdf(tabulate(lambda a, b, n=n: FIT_MODELS[n](TRUTH[n], a, b)), n, cells=CELLS)
            for n in ("gltf", "principled")}  # fmt: skip
    files = write_fit_files(tmp_path / "fit.json", fits, "a test")
    assert [p.name for p in files] == ["fit.json", "fit.gltf", "fit.mtlx", "fit_mitsuba.json",
                                       "fit_blender.json"]  # fmt: skip
    pbr = pygltflib.GLTF2().load(str(tmp_path / "fit.gltf")).materials[0].pbrMetallicRoughness
    assert abs(pbr.roughnessFactor - 0.3) < ROUGHNESS_TOL and abs(pbr.metallicFactor - 0.8) < 0.01
    doc = mx.createDocument()
    mx.readFromXmlFile(doc, str(tmp_path / "fit.mtlx"))
    lib = mx.createDocument()
    mx.loadLibraries(mx.getDefaultDataLibraryFolders(), mx.getDefaultDataSearchPath(), lib)
    doc.importLibrary(lib)
    assert doc.validate()[0] and doc.getNode("SR_open_pbr") is not None
    import mitsuba as mi

    mi.set_variant("scalar_rgb")
    bsdf = mi.load_dict(mitsuba_dict(fits["principled"]))
    si = mi.SurfaceInteraction3f()
    si.wi = mi.Vector3f(0, 0, 1)
    assert np.all(np.array(bsdf.eval(mi.BSDFContext(), si, mi.Vector3f(0.3, 0, 0.95))) > 0)
    assert json.loads((tmp_path / "fit_blender.json").read_text())["Roughness"] == pytest.approx(
        0.35, abs=0.01
    )
    out = tmp_path / "cli.json"
    assert main(["fit", "lambertian:0.5", "--model", "gltf", "--out", str(out)]) == 0
    assert "gltf" in capsys.readouterr().out and (tmp_path / "cli.gltf").exists()


def test_without_the_extra_the_json_is_written_and_the_extra_named(tmp_path, monkeypatch):
    import sys

    from robogonio.io.fits import write_fit_files

    monkeypatch.setitem(sys.modules, "pygltflib", None)
    monkeypatch.setitem(sys.modules, "MaterialX", None)
    fits = {n: fit_brdf(tabulate(lambda a, b, n=n: FIT_MODELS[n](TRUTH[n], a, b)), n, cells=CELLS)
            for n in ("gltf", "principled")}  # fmt: skip
    skipped = []
    files = write_fit_files(tmp_path / "fit.json", fits, "a test", skipped)
    assert "fit.gltf" not in [p.name for p in files] and (tmp_path / "fit_mitsuba.json").exists()
    assert len(skipped) == 2 and "'.[render]'" in skipped[0]


#: The principled model against Mitsuba 3's ``principled`` BSDF (float32): relative, at
#: pairs with both elevations under 85 deg (measured: 4e-6 at most).
MITSUBA_REL_TOL = 1e-4


@pytest.mark.xdist_group("test_rgl_file")  # Mitsuba's set-up, once
@pytest.mark.parametrize("p", [TRUTH["principled"],
                               {"base_color_r": .9, "base_color_g": .8, "base_color_b": .5,
                                "metallic": 1.0, "roughness": .1, "specular": .2},
                               {"base_color_r": .2, "base_color_g": .5, "base_color_b": .7,
                                "metallic": 0.0, "roughness": .8, "specular": .9}])  # fmt: skip
def test_the_principled_model_is_mitsubas(p):
    import mitsuba as mi

    from robogonio.brdf.fit import Fit
    from robogonio.io.fits import mitsuba_dict

    mi.set_variant("scalar_rgb")
    rng = np.random.default_rng(3)
    w = rng.normal(size=(2, 300, 3))
    w[..., 2] = np.abs(w[..., 2])
    w /= np.linalg.norm(w, axis=-1, keepdims=True)
    keep = (w[..., 2] > np.cos(np.radians(85))).all(axis=0)
    wi, wo = w[0, keep], w[1, keep]
    bsdf = mi.load_dict(mitsuba_dict(Fit("principled", p, [0, 0, 0], 0.0)))
    theirs = []
    for a, b in zip(wi, wo, strict=True):
        si = mi.SurfaceInteraction3f()
        si.wi = mi.Vector3f(*a)
        theirs.append(np.array(bsdf.eval(mi.BSDFContext(), si, mi.Vector3f(*b))) / b[2])
    ours = FIT_MODELS["principled"](p, wi, wo)
    assert np.max(np.abs(ours / np.array(theirs) - 1)) < MITSUBA_REL_TOL
