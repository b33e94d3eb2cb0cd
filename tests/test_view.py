"""``robogonio view``: the figures and report of a cube and a samples table from elsewhere."""

import numpy as np
import pytest

from robogonio.cli import main
from robogonio.io import write_merl, write_samples
from robogonio.io.materials import load_material
from robogonio.workflows.score import plan_samples, true_cube

#: The cube is the truth times this: its log-RMSE against the truth is near ln(it).
SCALE = 1.05


@pytest.fixture(scope="module")
def inputs(tmp_path_factory, coarse_plan):
    d = tmp_path_factory.mktemp("view")
    truth = load_material("plastic")
    write_merl(d / "plastic_fit.binary", true_cube(truth) * SCALE)
    write_samples(d / "samples.csv", plan_samples(coarse_plan, truth, noise=0.0))
    return d


def test_a_cube_and_samples_are_viewed_against_the_truth(inputs, tmp_path, capsys):
    out = tmp_path / "v"
    argv = ["view", str(inputs / "plastic_fit.binary"), str(inputs / "samples.csv")]
    assert main([*argv, "--truth", "plastic", "--out", str(out)]) == 0
    text = capsys.readouterr().out
    names = {p.name for p in (out / "figures").iterdir()}
    assert {"render_sphere_point.png", "polar.png", "half_diff.png", "albedo.png",
            "coverage.png", "ratio_to_truth.png"} <= names  # fmt: skip
    html = (out / "report.html").read_text()
    viewer = html.count("<img id='bv-")  # the viewer's: a lit sphere and an image each cube
    assert html.count("<img") - viewer == len(names) and "plastic_fit" in html
    assert html.count("<img id='bv-sphere-") == 2 and "<h2>BRDF viewer</h2>" in html
    # The cube scored against the truth: the log-RMSE of a uniform 5 % is about ln(1.05).
    lr = [float(v) for v in text.split("R / G / B: ")[1].split(",")[0].split(" / ")]
    np.testing.assert_allclose(lr, np.log(SCALE), rtol=0.15)
    # The samples are the truth at their directions: no error.
    assert "median relative error: 0.00 % / 0.00 % / 0.00 %" in text


@pytest.mark.parametrize(
    ("args", "says"),
    [
        (["notes.txt"], "a MERL .binary or a samples .csv"),
        (["samples.csv", "samples.csv"], "one samples table at a time"),
        (["samples.csv", "--truth", "no-such-material"], "material"),
    ],
)
def test_bad_view_inputs_are_refused_before_writing(inputs, tmp_path, capsys, args, says):
    (inputs / "notes.txt").write_text("x")
    argv = [str(inputs / a) if a.endswith((".txt", ".csv")) else a for a in args]
    out = tmp_path / "v"
    assert main(["view", *argv, "--out", str(out)]) == 2
    assert says in capsys.readouterr().err
    assert not out.exists()
