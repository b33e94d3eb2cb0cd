"""Renders in Mitsuba 3 beside the project's own: the same scene (a Lambertian agrees), and a
measured material through its RGL file within the PSNR the renderers must reach.
"""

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


def test_a_measured_material_renders_as_its_source(tmp_path, capsys):
    from robogonio.cli import main

    out = tmp_path / "r"
    assert main(["render", "merl/gold-metallic-paint", "--out", str(out), "--size", "64"]) == 0
    said = capsys.readouterr().out
    db = {k: float(said.split(f"{k}: PSNR ")[1].split(" dB")[0]) for k in ("point", "environment")}
    assert db["point"] >= PSNR_POINT_DB and db["environment"] >= PSNR_ENVIRONMENT_DB, db
    assert (out / "brdf.bsdf").exists() and (out / "point.png").exists()


def test_without_mitsuba_the_command_names_the_extra(tmp_path, capsys, monkeypatch):
    import sys

    from robogonio.cli import main

    monkeypatch.setitem(sys.modules, "mitsuba", None)  # as if it were not installed
    assert main(["render", "plastic", "--out", str(tmp_path / "r"), "--size", "16"]) == 2
    assert "pip install -e '.[render]'" in capsys.readouterr().err
