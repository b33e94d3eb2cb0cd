"""Calibration from a twin checkerboard session, against the twin's truth."""

import dataclasses
import json

import numpy as np
import pytest

from robogonio.acquire import AcquireOptions, acquire_twin
from robogonio.frames import rotation_angle_between
from robogonio.plan import make_plan
from robogonio.plan.calibration import calibration_plan, calibration_stops
from robogonio.rig.sim.twin import TwinParams, make_twin
from robogonio.targets import Board
from robogonio.workflows.calibration import calibrate_checkerboard_session

#: One worker runs this module: its module fixtures are built once.
pytestmark = pytest.mark.xdist_group("test_calibration_session")

#: What this first step reaches on small (338 x 270 px) twin images; the issue's goals are
#: tighter and come with the calibration benchmark.
FX_REL_TOL = 0.01
PP_TOL_PX = 6.0
HANDEYE_DEG, HANDEYE_MM = 0.5, 4.0
#: The focal lengths' and principal point's true errors over their stated std (the
#: jackknife's over the views). Over 20 twins at this scale (``bench_intrinsics.py``) their
#: rms is 0.75 to 1.15 and the largest 2.5; over the fit's own std, 1.1 to 1.8 (the corner
#: detector's bias on these small images, which the residuals do not show).
INTRINSICS_Z_MAX = 3.0


def test_calibration_poses_are_planned_and_varied(cfg):
    stops = calibration_stops(cfg, 20, seed=1)
    plan = make_plan(cfg, stops=stops)
    assert plan.checked and len(plan.stops) == 20
    d = np.linalg.norm(stops.cam2sample[:, :3, 3], axis=1)
    assert d.max() - d.min() > 80
    with pytest.raises(ValueError, match="calibration takes 3 to"):
        calibration_stops(cfg, 2)


@pytest.fixture(scope="module")
def session(cfg, tmp_path_factory):
    plan = calibration_plan(cfg, 16, seed=2)
    out = tmp_path_factory.mktemp("cb") / "s"
    acquire_twin(
        plan,
        "checkerboard",
        out,
        seed=6,
        params=TwinParams(scale=0.1),
        options=AcquireOptions(progress=False),
    )
    return out


@pytest.mark.parametrize("method", ["liang-mao", "reprojection"])
def test_intrinsics_and_hand_eye_against_the_truth(session, method):
    r = calibrate_checkerboard_session(session, method=method)
    truth = json.loads((session / "truth" / "truth.json").read_text())
    K, Kt = r["intrinsics"].K, np.array(truth["K"])
    assert abs(K[0, 0] / Kt[0, 0] - 1) < FX_REL_TOL
    assert np.abs(K[:2, 2] - Kt[:2, 2]).max() < PP_TOL_PX
    err = np.r_[np.diag(K)[:2] - np.diag(Kt)[:2], K[:2, 2] - Kt[:2, 2]]
    std = np.array([r["intrinsics"].std[p] for p in ("fx", "fy", "cx", "cy")])
    assert np.all(np.abs(err) < INTRINSICS_Z_MAX * std), err / std
    X, Xt = r["cam2flange"], np.array(truth["cam2flange"])
    assert np.degrees(rotation_angle_between(X, Xt)) < HANDEYE_DEG
    assert np.linalg.norm(X[:3, 3] - Xt[:3, 3]) < HANDEYE_MM
    assert len(r["intrinsics"].used) == 16  # every planned view sees the board
    saved = json.loads((session / "calibration" / "handeye.json").read_text())
    assert saved["method"] == method
    np.testing.assert_allclose(saved["cam2flange"], X)


def test_the_board_comes_from_the_sessions_rig(cfg, tmp_path):
    """A lab's own board in rig.toml: the twin prints it and the calibration reads it there."""
    rig = cfg.replace(board=dataclasses.replace(cfg.board, cols=9, rows=7, square_mm=14.0))
    plan = calibration_plan(rig, 10, seed=3)
    out = tmp_path / "s"
    options = AcquireOptions(progress=False)
    acquire_twin(plan, "checkerboard", out, seed=2, params=TwinParams(scale=0.1), options=options)
    r = calibrate_checkerboard_session(out)
    truth = json.loads((out / "truth" / "truth.json").read_text())
    assert len(r["intrinsics"].used) == 10
    assert abs(r["intrinsics"].K[0, 0] / truth["K"][0][0] - 1) < 2 * FX_REL_TOL
    with pytest.raises(ValueError, match=r"not found|at least"):
        calibrate_checkerboard_session(out, Board(13, 10, 11.0))
    charuco = rig.replace(board=dataclasses.replace(rig.board, kind="charuco"))
    with pytest.raises(ValueError, match="checkerboards only"):
        make_twin(charuco, "checkerboard")


def test_wrong_session_kind_is_refused(tmp_path, coarse_plan):
    out = tmp_path / "s"
    acquire_twin(
        coarse_plan,
        "spectralon",
        out,
        params=TwinParams(scale=0.03),
        options=AcquireOptions(progress=False),
    )
    with pytest.raises(ValueError, match="not a checkerboard"):
        calibrate_checkerboard_session(out)


def test_a_wrong_board_is_refused_and_a_new_calibration_keeps_the_old(session):
    """A board of the wrong size fits the corners it finds badly: refused, and the session's
    calibration left as it was. A new calibration moves the previous files aside.
    """
    cal = session / "calibration"
    calibrate_checkerboard_session(session)
    before = {n: (cal / n).read_bytes() for n in ("intrinsics.json", "handeye.json")}
    (cal / "photometric.json").write_text("{}")  # a refined axis of the old hand-eye
    with pytest.raises(ValueError, match=r"px rms .* is the board the printed one"):
        calibrate_checkerboard_session(session, Board(5, 5, 11.0))
    assert {n: (cal / n).read_bytes() for n in before} == before
    r = calibrate_checkerboard_session(session)
    kept = r["previous"]
    assert kept is not None and kept.parent == cal
    assert {n: (kept / n).read_bytes() for n in before} == before
    assert (kept / "photometric.json").exists() and not (cal / "photometric.json").exists()


def test_a_frame_changed_since_it_was_taken_stops_the_calibration(session, tmp_path):
    import shutil

    from robogonio.acquire.session import Session, SessionDamaged

    copy = tmp_path / "s"
    shutil.copytree(session, copy, ignore=shutil.ignore_patterns("calibration", "*.lock"))
    with Session.open(copy) as s:
        rel = s.captures()[3].images[0]
    data = bytearray((copy / rel).read_bytes())
    data[len(data) // 2] ^= 0xFF  # a byte of a tile in the middle of the frame
    (copy / rel).write_bytes(bytes(data))
    with pytest.raises(SessionDamaged, match=r"fails its checksum"):
        calibrate_checkerboard_session(copy)
