"""A reference for the day: a few-capture material scan reduced against a Spectralon scan
of another plan, against the same scan reduced with its own plan's reference.
"""

import dataclasses

import numpy as np
import pytest

from robogonio.acquire import AcquireOptions, acquire_twin
from robogonio.cli import main
from robogonio.plan import make_plan
from robogonio.plan.captures import plan_captures
from robogonio.rig.sim.twin import TwinParams
from robogonio.workflows.reduce import DayReference, reduce_sessions

#: One worker runs this module: its module fixtures are built once.
pytestmark = pytest.mark.xdist_group("test_day_reference")

TINY, QUIET = TwinParams(scale=0.04), AcquireOptions(progress=False)
#: The day's reference (a 22.5 deg grid) against the same plan's, median over the samples: the
#: fit interpolates the panel's own departure from the PTFE model (1 % rms, smooth) between
#: the day's views.
AGREEMENT = 0.02


@pytest.fixture(scope="module")
def day(cfg, prior, tmp_path_factory):
    d = tmp_path_factory.mktemp("day")
    few, _ = plan_captures(cfg, 12, prior)
    for plan, kind, name in ((few, "material", "m"), (few, "spectralon", "s")):
        acquire_twin(plan, kind, d / name, material="lambertian:0.5", seed=2, params=TINY,
                     options=QUIET)  # fmt: skip
    dense = make_plan(cfg, step_deg=22.5)
    acquire_twin(dense, "spectralon", d / "day", seed=2, params=TINY, options=QUIET)
    return d


def test_the_days_reference_agrees_with_the_plans_own(day):
    own, _ = reduce_sessions(day / "m", day / "s", corrected_reference=True)
    ref, report = reduce_sessions(day / "m", DayReference(day / "day"), corrected_reference=True)
    assert len(ref) == len(own) == 12
    diff = np.abs(ref.values / own.values - 1)
    assert np.nanmedian(diff) < AGREEMENT, np.nanmedian(diff, axis=0)
    fit = report["reference_of_another_plan"]
    assert 0 < fit["leave_one_out_rel_rms_median"] < 0.05
    # The interpolation's error is in the samples' uncertainty.
    assert np.nanmedian(ref.rel_unc) > np.nanmedian(own.rel_unc)
    with pytest.raises(ValueError, match=r"different plans.*reference-of-day"):
        reduce_sessions(day / "m", day / "day")


def test_a_reference_of_another_cell_is_refused(day, tmp_path):
    import shutil

    from robogonio.config import load_config, render_toml

    other = tmp_path / "other"
    shutil.copytree(day / "day", other)
    cfg = load_config(other / "plan" / "rig.toml")
    moved = dataclasses.replace(cfg.camera, focal_length_mm=cfg.camera.focal_length_mm + 1)
    (other / "plan" / "rig.toml").write_text(render_toml(cfg.replace(camera=moved)))
    with pytest.raises(ValueError, match=r"another cell: camera\.focal_length_mm"):
        reduce_sessions(day / "m", DayReference(other))


def test_the_command(day, tmp_path, capsys):
    out = tmp_path / "x.csv"
    argv = ["reduce", str(day / "m"), "--out", str(out), "--corrected-reference"]
    assert main([*argv, "--reference-of-day", str(day / "day")]) == 0
    assert "reference of another plan" in capsys.readouterr().out
    assert main(argv) == 2
    assert "--reference SESSION" in capsys.readouterr().err
    # The day reference's measured poses must be of its own plan.
    import json

    poses = tmp_path / "poses.json"
    one = {"stop": 0, "ok": True, "cam2sample": np.eye(4).tolist()}
    poses.write_text(json.dumps({"method": "sphere-artifact", "plan_digest": "x", "poses": [one]}))
    day_argv = [*argv, "--reference-of-day", str(day / "day"), "--reference-poses", str(poses)]
    assert main(day_argv) == 2
    assert "another plan" in capsys.readouterr().err
    assert main([*argv, "--reference", str(day / "s"), "--reference-poses", str(poses)]) == 2
    assert "goes with --reference-of-day" in capsys.readouterr().err


def test_the_measured_reference_is_the_default(day, tmp_path, capsys):
    import json

    out = tmp_path / "x.csv"
    argv = ["reduce", str(day / "m"), "--reference", str(day / "s"), "--out", str(out), "--json"]
    assert main(argv) == 0
    rep = json.loads(capsys.readouterr().out)
    assert rep["corrected_reference"] is True
    assert (tmp_path / "x_budget.csv").read_text().startswith("capture,stop,light,noise_r")
    assert main([*argv, "--lambertian-reference"]) == 0
    lam = json.loads(capsys.readouterr().out)
    assert lam["corrected_reference"] is False
    # The ideal diffuser's departure from the panel is in the Lambertian samples' budget.
    assert lam["uncertainty"]["median_combined"] > rep["uncertainty"]["median_combined"]


def test_the_days_reference_takes_its_own_plans_measured_poses(day):
    from robogonio.acquire import Session
    from robogonio.frames import invert_transform
    from robogonio.io.truth import read_capture_truth, read_truth

    root = day / "day"
    base2sample = invert_transform(np.array(read_truth(root)["sample2base"]))
    with Session.open(root) as s:
        stop_of = {int(r.capture): int(r.stop) for r in s.captures()}
    poses = {stop_of[c]: base2sample @ np.array(v["cam2base"])
             for c, v in read_capture_truth(root).items()}  # fmt: skip
    robot, _ = reduce_sessions(day / "m", DayReference(root), corrected_reference=True)
    measured, _ = reduce_sessions(day / "m", DayReference(root, poses=poses),
                                  corrected_reference=True)  # fmt: skip
    # The regions move to where the poses put them: the values move with them, a little.
    change = np.nanmedian(np.abs(measured.values / robot.values - 1))
    assert 1e-5 < change < 0.02
    # One stop's pose gone wrong (a bad fit) takes the robot's pose: its values are the
    # robot run's, the others' the measured run's.
    one = {k: v.copy() for k, v in poses.items()}
    first = next(iter(one))
    one[first][:3, 3] += 50.0
    mixed, _ = reduce_sessions(day / "m", DayReference(root, poses=one), corrected_reference=True)
    np.testing.assert_allclose(mixed.values, measured.values, rtol=0.05)
    assert np.nanmax(np.abs(mixed.values / measured.values - 1)) < 0.05
    # Poses of another plan or frame (every stop off) are refused, as the material's are.
    far = {k: v.copy() for k, v in poses.items()}
    for v in far.values():
        v[:3, 3] += 50.0
    with pytest.raises(ValueError, match="from where the robot put the camera"):
        reduce_sessions(day / "m", DayReference(root, poses=far), corrected_reference=True)
