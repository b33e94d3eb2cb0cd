"""The report's BRDF viewer in headless Chromium: it runs without errors, its sliders change
the polar plot, and it shows the cubes and the samples it was given.
"""

import shutil
import subprocess

import cv2
import numpy as np
import pytest

from robogonio.brdf import fill_cube
from robogonio.io.materials import load_material
from robogonio.render.viewer import PHI_D_DEG, THETA_I_DEG, viewer_section
from robogonio.workflows.score import plan_samples

#: Before the viewer's script: an error anywhere marks the page's root.
PROBE = ("<script>window.addEventListener('error', e => document.documentElement"
         ".setAttribute('data-error', e.message));</script>")  # fmt: skip


def _chromium() -> str:
    exe = shutil.which("chromium") or shutil.which("chromium-browser")
    if exe is None:
        raise AssertionError("the viewer test needs Debian's chromium; scripts/test installs it")
    return exe


def _run(args, tmp_path, timeout=120):
    profile = f"--user-data-dir={tmp_path / 'profile'}"
    flags = ["--headless", "--no-sandbox", "--disable-gpu", "--no-first-run",
             "--disable-background-networking", profile]  # fmt: skip
    return subprocess.run([_chromium(), *flags, *args], capture_output=True, text=True,
                          timeout=timeout)  # fmt: skip


@pytest.fixture(scope="module")
def page(coarse_plan, tmp_path_factory):
    f = load_material("plastic")
    s = plan_samples(coarse_plan, f)
    body = viewer_section({"truth": f, "nearest": fill_cube(s, "nearest")}, s)
    path = tmp_path_factory.mktemp("viewer") / "v.html"
    path.write_text(f"<!DOCTYPE html><html><head><meta charset='utf-8'>{PROBE}</head>"
                    f"<body>{body}</body></html>")  # fmt: skip
    return path


def test_the_viewer_runs_and_its_sliders_change_the_plot(page, tmp_path):
    dom = _run(["--virtual-time-budget=5000", "--dump-dom", page.as_uri() + "#ti=30&phi=0"],
               tmp_path).stdout  # fmt: skip
    assert "<html data-error" not in dom, dom[:300]
    assert "light elevation 30 deg; view plane at 0 deg" in dom
    shots = []
    for n, frag in enumerate(("#ti=30&phi=0", "#ti=60&phi=90")):
        png = tmp_path / f"s{n}.png"
        _run([f"--screenshot={png}", "--window-size=900,700", page.as_uri() + frag], tmp_path)
        img = cv2.imread(str(png))
        assert img is not None, f"no screenshot at {frag}"
        shots.append(img[200:460, 0:490].astype(int))  # the polar plot's canvas
    assert np.abs(shots[0] - shots[1]).mean() > 1.0  # two views, two plots


def test_the_viewer_holds_every_light_and_its_samples(page):
    text = page.read_text()
    # A sphere per light and a (theta_h, theta_d) image per difference azimuth, each cube.
    assert text.count("data:image/png;base64,") == 2 * (len(THETA_I_DEG) + len(PHI_D_DEG))
    assert '"samples": [[' in text and "bv-polar" in text


def _images(section: str, cube: int) -> list:
    import base64
    import json

    data = json.loads(section.split("id='bv-data'>")[1].split("</script>")[0])
    pngs = data["cubes"][cube]["half_diff"]
    raw = [np.frombuffer(base64.b64decode(p.split(",")[1]), np.uint8) for p in pngs]
    return [cv2.imdecode(r, cv2.IMREAD_COLOR)[..., ::-1].astype(int) for r in raw]


def test_the_half_diff_images_place_the_horizon_and_the_highlight():
    # In-plane (phi_d = 0) a pair is below the horizon where theta_h + theta_d > 90 deg
    # (wi at theta_h + theta_d from the normal): the lower right triangle is black.
    section = viewer_section({"diffuse": load_material("lambertian:0.5")})
    flat, across = _images(section, 0)[0], _images(section, 0)[PHI_D_DEG.index(90)]
    t = (np.arange(flat.shape[0]) + 0.5) * 90 / flat.shape[0]
    below = t[:, None] + t[None, :] > 90  # rows theta_d, columns theta_h
    dark = flat.max(axis=-1) == 0
    assert np.mean(dark == below) > 0.99
    assert not (across.max(axis=-1) == 0).any()  # across the plane, always above it
    assert np.ptp(flat[~below & (t[:, None] + t[None, :] < 88)]) <= 1  # Lambertian: one grey
    glossy = _images(viewer_section({"plastic": load_material("plastic")}), 0)
    glossy = glossy[PHI_D_DEG.index(90)].sum(axis=-1)
    assert glossy[:, :3].mean() > glossy[:, 30:].mean() + 50  # the highlight at theta_h = 0
