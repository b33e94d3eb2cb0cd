"""The calibration record's camera pose covariances: kept, read back, and refused when wrong."""

import numpy as np
import pytest

from robogonio.frames import check_pose_cov
from robogonio.io.calibration import CellCalibration, read_calibration, write_calibration


def _record(**kw):
    pose = np.eye(4)
    pose[:3, 3] = [0.0, 0.0, 350.0]
    pose[:3, :3] = np.diag([1.0, -1.0, -1.0])
    return {"stop_cam2sample": {"3": pose.tolist()}, **kw}


def _cov(seed=0):
    a = np.random.default_rng(seed).normal(size=(6, 6)) * np.r_[[1e-4] * 3, [0.1] * 3][:, None]
    return a @ a.T


def test_the_stops_covariances_travel_with_the_record(tmp_path):
    cal = CellCalibration.from_dict(_record(stop_pose_cov={"3": _cov().tolist()}))
    np.testing.assert_allclose(cal.stop_pose_cov[3], _cov())
    path = write_calibration(tmp_path / "c.json", cal)
    again = read_calibration(path)
    np.testing.assert_allclose(again.stop_pose_cov[3], _cov())
    assert CellCalibration.from_dict(_record()).stop_pose_cov is None


@pytest.mark.parametrize(
    ("cov", "match"),
    [
        (np.eye(5), "6 x 6"),
        (np.eye(6) * np.nan, "6 x 6"),
        (np.triu(np.ones((6, 6))), "not symmetric"),
        (np.diag([1.0, 1, 1, 1, 1, -1]), "negative variance"),
    ],
)
def test_a_covariance_that_is_not_one_is_refused(cov, match):
    with pytest.raises(ValueError, match=match):
        check_pose_cov(cov)
    with pytest.raises(ValueError, match=r"stop_pose_cov\[3\]"):
        CellCalibration.from_dict(_record(stop_pose_cov={"3": cov.tolist()}))


def test_a_covariance_of_a_stop_without_a_pose_is_refused():
    with pytest.raises(ValueError, match=r"stops \[4\] that stop_cam2sample lacks"):
        CellCalibration.from_dict(_record(stop_pose_cov={"4": _cov().tolist()}))


def test_each_sample_takes_its_stops_covariance():
    from robogonio.workflows.reduce import pose_covs

    cal = CellCalibration.from_dict(_record(stop_pose_cov={"3": _cov().tolist()}))
    out = pose_covs(cal, np.array([3, 5, 3]))
    np.testing.assert_allclose(out[[0, 2]], [_cov(), _cov()])
    assert np.isnan(out[1]).all()
    assert pose_covs(CellCalibration.from_dict(_record()), np.array([3])) is None
    assert pose_covs(None, np.array([3])) is None
