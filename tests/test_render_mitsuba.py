"""Renders in Mitsuba 3 beside the project's own: the same scene (a Lambertian agrees), and a
measured material through its RGL file within the PSNR the renderers must reach.
"""

import json

import numpy as np
import pytest

from robogonio.io.materials import load_material
from robogonio.render.mitsuba_render import psnr, render_mitsuba
from robogonio.render.shading import render

#: Mitsuba's render of an exported BRDF against the project's of its source cube, under the
#: point light (51.8 to 55.5 dB measured at 128 px), and its Monte Carlo floor under the
#: environment's 96 lights at 16 samples per pixel and light (31.6 to 36.5 dB at 128 px).
PSNR_POINT_DB, PSNR_ENVIRONMENT_DB = 30.0, 25.0
#: The scenes agree: Mitsuba's own diffuse material against the project's Lambertian.
PSNR_SAME_SCENE_DB = 50.0

pytestmark = pytest.mark.xdist_group("test_rgl_file")  # Mitsuba's set-up, once


def test_the_scenes_are_the_same():
    diffuse = {"type": "diffuse", "reflectance": {"type": "rgb", "value": [0.5, 0.5, 0.5]}}
    light = np.array([[0.7, -0.2, 0.68]])  # off every axis: a flip or a swap shows
    ours = render(load_material("lambertian:0.5"), "sphere", 64, light_dir=light[0])
    theirs = render_mitsuba(diffuse, 64, 16, lights=(light, np.ones((1, 3))))
    assert psnr(theirs, ours) > PSNR_SAME_SCENE_DB
    flipped = render(load_material("lambertian:0.5"), "sphere", 64, light_dir=light[0] * [-1, 1, 1])
    assert psnr(theirs, flipped) < 20  # the comparison sees a mirrored light


def test_a_measured_material_and_its_fit_render_as_their_source(tmp_path, capsys):
    from robogonio.cli import main

    out, fit = tmp_path / "r", tmp_path / "fit.json"
    src = "merl/gold-metallic-paint"
    assert main(["fit", src, "--model", "principled", "--out", str(fit)]) == 0
    args = ["--fit", str(fit), "--out", str(out), "--size", "32", "--objects", "sphere"]
    assert main(["render", src, *args]) == 0
    said = capsys.readouterr().out
    db = {k: float(said.split(f"sphere {k}: PSNR ")[1].split(" dB")[0])
          for k in ("point", "environment")}  # fmt: skip
    assert db["point"] >= PSNR_POINT_DB and db["environment"] >= PSNR_ENVIRONMENT_DB, db
    assert "fit principled (mitsuba's render): sphere point " in said
    assert (out / "brdf.bsdf").exists() and (out / "sphere_point.png").exists()
    assert (out / "fit_principled_sphere_environment.png").exists()
    record = json.loads((out / "render.json").read_text())
    assert record["fits"]["principled"]["renderer"] == "mitsuba"
    assert main(["render", str(fit), "--fit", str(fit), "--out", str(out)]) == 2  # two fits


def test_without_mitsuba_the_command_names_the_extra(tmp_path, capsys, monkeypatch):
    import sys

    from robogonio.cli import main

    monkeypatch.setitem(sys.modules, "mitsuba", None)  # as if it were not installed
    assert main(["render", "plastic", "--out", str(tmp_path / "r"), "--size", "16"]) == 2
    assert "pip install -e '.[render]'" in capsys.readouterr().err


#: A fit of a cube made from the principled model, rendered in Mitsuba through its
#: ``principled`` material, against the project's render of that cube: the issue's 40 dB
#: (measured 54 dB at 128 px; the cube's cells and Mitsuba's pixel sampling limit it).
PSNR_FIT_DB = 40.0
#: The torus in Mitsuba (a mesh, shadows traced) against the project's with its shadows
#: (measured 52.7 dB at 128 px under the key light, 50.3 dB at 96 px), and without them (10 dB).
PSNR_TORUS_DB, PSNR_NO_SHADOWS_DB = 45.0, 35.0


def test_a_fit_renders_in_mitsuba_as_its_source():
    from robogonio.brdf.fit import FIT_MODELS, fit_brdf
    from robogonio.brdf.merl import MerlBRDF
    from robogonio.brdf.nearest import tabulate
    from robogonio.io.fits import mitsuba_dict

    p = {"base_color_r": .6, "base_color_g": .3, "base_color_b": .1, "metallic": .3,
         "roughness": .35, "specular": .5}  # fmt: skip
    cube = tabulate(lambda wi, wo: FIT_MODELS["principled"](p, wi, wo))
    fit = fit_brdf(cube, "principled", cells=3000)
    theirs = render_mitsuba(mitsuba_dict(fit), 96, 32)
    assert psnr(theirs, render(MerlBRDF(cube), "sphere", 96)) >= PSNR_FIT_DB


def test_the_torus_and_its_shadows_are_mitsubas():
    diffuse = {"type": "diffuse", "reflectance": {"type": "rgb", "value": [0.5, 0.5, 0.5]}}
    light = np.array([[-0.5, 0.6, 0.62]])  # the key light: the torus shadows its inner ring
    theirs = render_mitsuba(diffuse, 96, 16, lights=(light, np.ones((1, 3))), obj="torus")
    lamb = load_material("lambertian:0.5")
    ours = render(lamb, "torus", 96, light_dir=light[0], shadows=True)
    assert psnr(theirs, ours) >= PSNR_TORUS_DB
    assert psnr(theirs, render(lamb, "torus", 96, light_dir=light[0])) < PSNR_NO_SHADOWS_DB
