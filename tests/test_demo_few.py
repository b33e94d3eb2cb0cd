"""The demo on a few-capture plan: the whole workflow, its fills set beside a dense scan's."""

import json

import pytest

from robogonio.io.summary import read_summary
from robogonio.render.text import demo_text
from robogonio.rig.sim.twin import TwinParams
from robogonio.workflows.demo import DemoScans, run_demo

#: Smaller images than the twin's default: this test reads samples and fills, which hold
#: at this size (a 30 deg demo at 0.08 reaches 0.8 to 1.1 % median sample error).
SCALE = 0.08
SAMPLE_REL_ERR = 0.10  # median relative error of the valid samples, per channel


@pytest.mark.slow
def test_a_few_capture_demo(tmp_path, prior):
    """The whole workflow on a few-capture plan, its fills set beside a dense scan's."""
    out = tmp_path / "few"
    s = run_demo(
        out,
        material="lambertian:0.5",
        scans=DemoScans(captures=12, calibration_poses=12, axis_evaluations=2),
        log=lambda m: None,
        params=TwinParams(scale=SCALE),
        prior=prior,
        report=False,  # the figures and the report are the demo test's (test_demo.py)
    )
    assert s.captures == 12 and s.plan.captures == 12
    assert (out / "plan" / "stops.json").exists() and not (out / "report.html").exists()
    assert s.plan.modeled_s < 60
    sl = s.errors.sample_level
    assert sl.this_plan.captures == 12 and sl.dense.captures > 3000
    assert max(s.errors.samples.rel_err_median) < SAMPLE_REL_ERR
    # The image chain adds little to what the plan's directions allow (the sample-level
    # figure the few-capture benchmark rests on).
    measured = s.errors.fills["pca"].log_rmse
    directions = sl.this_plan.fills["pca"].log_rmse
    assert max(measured) < 1.25 * max(directions) + 0.03, (measured, directions)
    assert "12 captures" in demo_text(s) and "dense 7.5 deg scan" in demo_text(s)
    # The records read back as written, in the layout summary.json has always had.
    written = json.loads((out / "summary.json").read_text())
    assert "dense_7.5deg" in written["errors"]["sample_level"]
    assert read_summary(out / "summary.json").to_dict() == written
