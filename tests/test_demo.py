"""End to end on the twin at a coarse step: every stage, scored against the truth."""

import json

import numpy as np
import pytest

from robogonio.brdf import FILL_METHODS, FillMethod, FillParameter, register_fill
from robogonio.io.merl import read_merl
from robogonio.io.samples import read_samples
from robogonio.io.writers import CUBE_WRITERS
from robogonio.render.text import demo_text
from robogonio.rig.sim.twin import TwinParams
from robogonio.workflows.demo import DemoScans, run_demo

#: One worker runs this module: its module fixtures are built once.
pytestmark = [pytest.mark.xdist_group("test_demo"), pytest.mark.slow]

#: A 30 deg grid on 270 x 216 px images (scale 0.08, against the demo's 0.125) and the
#: suite's small prior: what this coarse run reaches (the full-density run is in the demo's
#: note); each bound is several times the error seen.
SCALE = 0.08
SAMPLE_REL_ERR = 0.10  # median relative error of the valid samples, per channel
POSE_DEG, POSE_MM = 0.2, 1.0
HANDEYE_DEG = 0.3


def _flat(samples, prior, level):
    """Each channel's median valid sample times ``level``, in every cell."""
    v = np.nanmedian(np.where(samples.valid, samples.values, np.nan), axis=0) * level
    return np.broadcast_to(v, (90, 90, 180, 3)).copy()


@pytest.fixture(scope="module")
def flat_fill():
    """A fill registered for this module only: the registry must carry it everywhere."""
    level = {"level": FillParameter(float, 1.0, "a scale of the median")}
    yield register_fill(FillMethod("flat", "flat", "the median sample", _flat, parameters=level))
    del FILL_METHODS["flat"]


def _write_npy(path, cube, channels):
    np.save(path, np.asarray(cube, np.float32), allow_pickle=False)
    return path


@pytest.fixture(scope="module")
def npy_writer():
    """A cube writer registered for this module only: fill and the demo must reach it."""
    from robogonio.io.writers import CUBE_WRITERS, CubeWriter, register_writer

    yield register_writer(CubeWriter("npy", ".npy", _write_npy, lambda ch: None, "NumPy array"))
    del CUBE_WRITERS["npy"]


@pytest.fixture(scope="module")
def run(tmp_path_factory, prior, flat_fill, npy_writer):
    out = tmp_path_factory.mktemp("demo") / "d"
    s = run_demo(
        out,
        material="lambertian:0.5",
        # The Spectralon scan on a 45 deg grid of its own, interpolated as the day's
        # reference (the plan's own reference is the few-capture demo's and the reduction's).
        scans=DemoScans(
            step_deg=30.0, calibration_poses=14, axis_evaluations=2, reference_step_deg=45.0
        ),
        log=lambda m: None,
        params=TwinParams(scale=SCALE),
        prior=prior,
    )
    return out, s


def test_demo_writes_every_output(run):
    out, s = run
    for f in (
        "samples.csv",
        "brdf_nearest.binary",
        "brdf_pca.binary",
        "brdf_flat.binary",
        "summary.json",
        "calibration.json",
    ):
        assert (out / f).exists(), f
    for k in ("checkerboard", "artifact", "mirror", "spectralon", "material"):
        assert (out / "sessions" / k / "journal.sqlite").exists()
    from robogonio.io.summary import read_summary

    written = json.loads((out / "summary.json").read_text())
    assert written == s.to_dict() == read_summary(out / "summary.json").to_dict()
    assert all(r.compute_s >= 0 for r in s.steps)
    assert s.totals["robot_s"] > 60
    assert any("45 deg, the day's reference" in r.step for r in s.steps)
    # ... through the camera poses of an artifact scan on its own grid.
    assert any("artifact captures (45 deg" in r.step for r in s.steps)
    assert s.reduction["reference_of_another_plan"]["camera_poses"] == "measured on its plan"
    # The day's reference has no image at the material's captures: the budget models its
    # region instead, and every term is computed (no sample at the fallback's cap of 500 %).
    cov = s.errors.coverage
    assert max(cov.median_expanded) < 0.3 and 0.3 < cov.median_abs_z < 1.5, cov
    assert all(r.software_s is not None and 0 <= r.software_s < r.robot_s
               for r in s.steps if r.robot_s and "scan" in r.step)  # fmt: skip
    text = demo_text(s)
    assert "against the twin's truth" in text and "log-RMSE" in text and "to notice:" in text
    with pytest.raises(ValueError, match="already holds"):
        run_demo(out)


def test_every_registered_fill_reaches_the_demo_the_report_and_the_command_line(run, capsys):
    from robogonio.cli import main

    out, s = run
    names = [r.step for r in s.steps]
    assert len(names) == len(set(names))
    html = (out / "report.html").read_text()
    for name, m in FILL_METHODS.items():
        if not m.in_demo:
            continue
        assert f"{m.label} fill" in names and (out / f"brdf_{name}.binary").exists()
        assert (out / f"brdf_{name}.npy").exists()  # every registered writer, every fill
        assert s.errors.fills[name].label == m.label
        assert f"{m.label} fill: log-RMSE" in html and f"{m.label} fill: log-RMSE" in demo_text(s)
    flat = read_merl(out / "brdf_flat.binary")
    assert np.ptp(flat[..., 1]) == 0  # the registered function made it, nothing else
    capsys.readouterr()
    assert main(["fill", "--help"]) == 0
    text = capsys.readouterr().out
    assert "{" + ",".join(FILL_METHODS) + "}" in text and "--level" in text
    assert "{" + ",".join(CUBE_WRITERS) + "}" in text and "npy" in CUBE_WRITERS  # --to offers them
    csv, cube = out / "samples.csv", out / "cli_flat.binary"
    assert main(["fill", str(csv), "--method", "flat", "--level", "2", "--out", str(cube)]) == 0
    np.testing.assert_allclose(read_merl(cube)[0, 0, 0], 2 * flat[0, 0, 0], rtol=1e-6)
    arr = out / "cli_flat.npy"  # by its suffix
    assert main(["fill", str(csv), "--method", "flat", "--out", str(arr)]) == 0
    np.testing.assert_allclose(np.load(arr)[0, 0, 0], flat[0, 0, 0], rtol=1e-6)
    capsys.readouterr()
    assert main(["fill", str(csv), "--method", "nearest", "--level", "2"]) == 2
    assert "takes no parameters, not level" in capsys.readouterr().err


def test_demo_errors_against_the_truth(run):
    out, s = run
    e = s.errors
    assert e.handeye.rotation_deg < HANDEYE_DEG
    assert e.camera_poses.angle_median_deg < POSE_DEG
    assert e.camera_poses.position_median_mm < POSE_MM
    assert max(e.samples.rel_err_median) < SAMPLE_REL_ERR
    # Independent check: a Lambertian of albedo 0.5 is 0.5 / pi everywhere.
    samples = read_samples(out / "samples.csv")
    ok = samples.valid[:, 1]
    rel = np.abs(samples.values[ok, 1] * np.pi / 0.5 - 1)
    assert abs(np.median(rel) - e.samples.rel_err_median[1]) < 0.01
    cube = read_merl(out / "brdf_nearest.binary")
    filled = cube[np.isfinite(cube).all(axis=-1)]
    assert abs(np.median(filled[:, 1]) * np.pi / 0.5 - 1) < SAMPLE_REL_ERR
    # The bulbs kept at their nominal positions that light samples are the ones whose
    # samples the reduction reports with the drawing's tolerance.
    # The sensor's response, fitted from the day's reference's linearity frames.
    lin = s.reduction.get("linearity")
    truth = json.loads((out / "sessions" / "spectralon" / "truth" / "truth.json").read_text())
    assert lin is not None and lin["pairs"] >= 8
    assert abs(lin["coefficient"] - truth["nonlinearity"]) < 3 * lin["std"] + 1e-4, lin
    # The cell's stray light, through the light trap taken after the reference.
    stray = s.reduction["stray_light"]
    trap = json.loads((out / "sessions" / "light_trap" / "truth" / "truth.json").read_text())
    assert stray["source"].endswith("stray.json")
    err = np.abs(np.array(stray["stray_fraction"]) - trap["stray_fraction"])
    assert np.all(err < 3 * np.array(stray["stray_std"])), (stray, trap["stray_fraction"])
    # The mirror's bulbs: each measured bulb's direction is known better than the drawing
    # says, and what it states covers its error; a bulb seen once is measured too.
    bulbs = json.loads((out / "sessions" / "mirror" / "calibration" / "bulbs.json").read_text())
    tb = np.array(json.loads((out / "sessions" / "mirror" / "truth" / "truth.json").read_text())[
        "bulbs_sample_mm"])  # fmt: skip
    drawing_deg = np.degrees(bulbs["prior_sigma_mm"] * np.sqrt(2) / np.linalg.norm(tb, axis=1))
    for b in (b for b in bulbs["bulbs"] if b["ok"]):
        p, q = np.array(b["position_mm"]), tb[b["bulb"]]
        err = np.degrees(np.arccos(p @ q / np.linalg.norm(p) / np.linalg.norm(q)))
        assert b["direction_std_deg"] < 0.8 * drawing_deg[b["bulb"]], b
        assert err < 3 * b["direction_std_deg"], (b, err)
    assert all(b["ok"] for b in bulbs["bulbs"] if len(b["views"]) == 1), bulbs["bulbs"]
    kept = set(s.calibration.bulbs_nominal_kept) & set(s.calibration.bulbs_used)
    cost = s.reduction["uncertainty"]["nominal_bulbs"]
    assert (cost is None) if not kept else (set(cost["bulbs"]) == kept and cost["samples"] > 0)


def _chromium():
    import shutil

    exe = shutil.which("chromium") or shutil.which("chromium-browser")
    if exe is None:
        raise AssertionError(
            "the report test needs Debian's chromium; scripts/test installs it (apt-get)"
        )
    return exe


def test_report_renders_in_headless_chromium(run, tmp_path):
    import re
    import subprocess

    out, _ = run
    html = (out / "report.html").read_text()
    assert html.count("<img") >= 9 and "data:image/png;base64," in html
    assert "<h2>BRDF viewer</h2>" in html  # the truth, the fills and the samples
    assert "principled fit: " in html  # and a fit of the PCA fill, as a renderer takes it
    assert "The sensor's response, fitted on the scan's bracketed frames" in html
    assert "The cell's stray light, measured through a light trap" in html
    assert re.search(r"fit against the measured: sphere \d+\.\d dB, torus \d+\.\d dB", html)
    probe = html.replace(
        "</body>",
        "<script>window.addEventListener('load', () => {const im = [...document.images];"
        "document.body.setAttribute('data-images', im.filter(i => i.complete && "
        "i.naturalWidth > 0).length + '/' + im.length);});</script></body>",
    )
    page = tmp_path / "probe.html"
    page.write_text(probe)
    flags = [
        "--headless",
        "--no-sandbox",
        "--disable-gpu",
        "--disable-quic",
        "--no-first-run",
        "--disable-background-networking",
        "--disable-component-update",
        "--disable-sync",
        f"--user-data-dir={tmp_path / 'profile'}",
        "--virtual-time-budget=10000",
        "--dump-dom",
    ]
    r = subprocess.run(
        [_chromium(), *flags, page.as_uri()], capture_output=True, text=True, timeout=120
    )
    m = re.search(r'data-images="(\d+)/(\d+)"', r.stdout)
    assert m, f"chromium did not render the report: {r.stderr[-500:]}"
    assert m.group(1) == m.group(2) and int(m.group(2)) >= 9


def test_the_error_image_of_a_render_is_quiet_where_the_truth_is_black():
    """A pixel black in the truth: off the scale if the fill lit it, none if dark too (the
    fresh-clone demo once warned of an overflow there).
    """
    from robogonio.render.figures import ERROR_FULL_SCALE, error_heat

    truth = np.array([[[0.0, 0.0, 0.0], [0.0, 0.0, 0.0], [1.0, 1.0, 1.0], [1.0, 1.0, 1.0]]])
    top = 1 + ERROR_FULL_SCALE
    img = np.array([[[0.0, 0.0, 0.0], [0.5, 0.5, 0.5], [1.0, 1.0, 1.0], [top, top, top]]])
    heat = error_heat(img, truth)
    assert heat.shape == (1, 4, 3) and heat.dtype == np.uint8
    np.testing.assert_array_equal(heat[0, 0], heat[0, 2])  # no error: the scale's black
    np.testing.assert_array_equal(heat[0, 1], heat[0, 3])  # off the scale: its top
    assert heat[0, 3].sum() > heat[0, 0].sum()


def test_a_demo_into_an_unfinished_demos_folder_is_refused_before_it_writes(tmp_path, capsys):
    from robogonio.cli import main

    out = tmp_path / "d"
    (out / "sessions" / "checkerboard").mkdir(parents=True)
    before = sorted(p.relative_to(out) for p in out.rglob("*"))
    assert main(["demo", "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert "did not finish, or one still running (sessions/ is there" in err
    assert "--resume" not in err and len(err.strip().splitlines()) == 1
    assert sorted(p.relative_to(out) for p in out.rglob("*")) == before  # nothing written
