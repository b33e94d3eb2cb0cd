"""Acquisition on the real cell's drivers, with the twin behind their protocol boundaries:
ABB motion programs and RWS reads, a Numato-style relay board, a GenICam Bayer camera.
"""

import dataclasses
from pathlib import Path

import numpy as np
import pytest
from fake_devices import (
    FakeHarvester,
    TwinAcquirer,
    TwinBoard,
    TwinController,
    TwinModuleController,
)

from robogonio.acquire import (
    AcquireOptions,
    AcquisitionError,
    Session,
    acquire_real,
    acquire_twin,
    dry_run,
    kind_visits,
)
from robogonio.acquire.session import read_image
from robogonio.rig.sim.twin import Faults, TwinParams, make_twin

#: One worker runs this module: its module fixtures are built once.
pytestmark = pytest.mark.xdist_group("test_acquire_real")

pytest.importorskip("abb_motion_program_exec")

PARAMS = TwinParams(scale=0.02)
SEED = 3
#: ROI means of the real-driver path against the twin path: only the frame noise differs
#: (the camera driver discards the first frame after an exposure change).
ROI_MEAN_RTOL = 0.02
#: Optical axis after the photometric refinement through the drivers (0.1 scale, one frame
#: per image, two energy evaluations) against the twin's true camera mounting.
AXIS_TOL_DEG, OFFSET_TOL_MM = 0.1, 0.5


def _cell(cfg, plan, kind, offline=False, faults=None, first_visit=0, channels=None, params=PARAMS):
    from robogonio.rig.abb_robot import ABBRobot, HandshakeRobot
    from robogonio.rig.genicam_camera import GenICamCamera
    from robogonio.rig.serial_lights import SerialLights

    twin = make_twin(cfg, kind, "lambertian", SEED, params, faults)
    visits = plan.ik.joints[kind_visits(plan, kind)]
    if offline:
        ctl = TwinModuleController(twin, visits, first=first_visit)
        robot = HandshakeRobot(cfg, ctl, poll_s=0.0, timeout_s=1.0, visits=visits)
    else:
        twin.robot.move_to_joints(visits[0])  # the operator left the robot at a clear start
        ctl = TwinController(twin)
        robot = ABBRobot(cfg, allowed=plan.ik.joints, client=ctl, rws=ctl, poll_s=0.0)
    camera = GenICamCamera(
        "twin.cti",
        bits=params.sensor.bits,
        black_level_dn=params.sensor.black_level_dn,
        harvester=FakeHarvester(TwinAcquirer(twin.camera)),
    )
    board = TwinBoard(twin.lights, channels)
    lights = SerialLights(board, cfg.lights.count, channels=channels)
    return twin, ctl, board, (robot, camera, lights)


def _twin_data_sheet(plan, params=PARAMS):
    """``plan`` with the camera's data sheet of the twin behind the drivers: its pixel is the
    mean of ``1 / scale**2`` sensor pixels, so its gain and read noise are the binned ones.
    """
    sensor = params.sensor_model()
    hw = dataclasses.replace(
        plan.config.hardware,
        camera_gain_dn_per_e=sensor.gain_dn_per_e,
        camera_read_noise_dn=sensor.read_noise_dn,
    )
    return dataclasses.replace(plan, config=plan.config.replace(hardware=hw))


def _journal(root):
    with Session.open(root) as s:
        return s.info, s.captures()


@pytest.fixture(scope="module")
def reference(coarse_plan, tmp_path_factory):
    root = tmp_path_factory.mktemp("twin") / "s"
    acquire_twin(
        coarse_plan,
        "spectralon",
        root,
        seed=SEED,
        params=PARAMS,
        options=AcquireOptions(progress=False),
    )
    return root


def _compare(ref_root, root):
    _, ref = _journal(ref_root)
    info, got = _journal(root)
    assert info["device"]["rig"] == "real"
    assert [(r.stop, r.light) for r in got] == [(r.stop, r.light) for r in ref]
    for a, b in zip(got, ref, strict=True):
        np.testing.assert_allclose(a.flange2base, b.flange2base, atol=1e-6)
        np.testing.assert_allclose(a.joints, b.joints, atol=1e-9)
        # The exposure search may settle a step apart; the signal rate must agree.
        assert a.exposures_s[0] == pytest.approx(b.exposures_s[0], rel=0.5)
        ia = read_image(Path(root) / a.images[0])
        assert ia.shape == read_image(Path(ref_root) / b.images[0]).shape
        assert ia.dtype == np.uint16
        np.testing.assert_allclose(
            np.array(a.roi_mean_dn[0]) / a.exposures_s[0],
            np.array(b.roi_mean_dn[0]) / b.exposures_s[0],
            rtol=ROI_MEAN_RTOL,
            atol=2.0 / a.exposures_s[0],
        )


def test_online_scan_through_the_drivers_matches_the_twin(cfg, coarse_plan, reference, tmp_path):
    channels = [12, *range(1, 12), 0]  # two bulbs swapped on the relay board
    twin, ctl, board, devices = _cell(cfg, coarse_plan, "spectralon", channels=channels)
    s = acquire_real(
        _twin_data_sheet(coarse_plan),
        "spectralon",
        tmp_path / "s",
        devices=devices,
        options=AcquireOptions(progress=False),
    )
    assert s["acquired"] == s["captures"]
    _compare(reference, tmp_path / "s")
    assert len(ctl.programs) == len(kind_visits(coarse_plan, "spectralon"))
    assert board.mask == 0 and twin.lights.state() is None  # all off at the end
    assert board.log[-1] == "relay readall"


def test_offline_scan_follows_the_module_and_resumes(cfg, coarse_plan, reference, tmp_path):
    root = tmp_path / "s"
    # The camera drops every frame from the 120th on (a few stops in): the scan stops, the
    # module waits.
    faults = Faults(dropped_frame=set(range(120, 10_000)))
    _, ctl, board, devices = _cell(cfg, coarse_plan, "spectralon", offline=True, faults=faults)
    with pytest.raises(AcquisitionError, match="capture"):
        acquire_real(
            _twin_data_sheet(coarse_plan),
            "spectralon",
            root,
            offline=True,
            devices=devices,
            options=AcquireOptions(progress=False, sleep=lambda s: None),
        )
    assert (root / "plan" / "scan_spectralon.mod").read_text().startswith("MODULE")
    assert board.mask == 0  # all off after the failure
    assert ctl.do == 1  # the module still waits at the stop where the scan stopped
    _, done = _journal(root)
    assert 0 < len(done) < len(reference_captures(reference))
    # The operator restarts the module from its first visit; the captured ones are passed.
    _, ctl, board, devices = _cell(cfg, coarse_plan, "spectralon", offline=True)
    s = acquire_real(
        _twin_data_sheet(coarse_plan),
        "spectralon",
        root,
        offline=True,
        devices=devices,
        options=AcquireOptions(resume=True, progress=False),
    )
    assert s["already_done"] == len(done) and s["acquired"] == s["captures"] - len(done)
    assert devices[0].skipped > 0 and ctl.k == len(ctl.visits)  # released after the last stop
    _compare(reference, root)


def reference_captures(root):
    return _journal(root)[1]


def test_dry_run_lists_every_command_and_sends_none(cfg, coarse_plan, tmp_path):
    out = tmp_path / "dry.txt"
    r = dry_run(coarse_plan, "mirror", out)
    text = out.read_text().splitlines()
    assert r["moves"] == len(kind_visits(coarse_plan, "mirror"))
    assert sum("MoveAbsJ" in line for line in text) == r["moves"]
    assert text[-1].endswith("relay writeall 0000")


def test_calibration_through_the_drivers(cfg, tmp_path):
    """Checkerboard captures, hand-eye and the photometric refinement, which drives the
    robot to targets of its own (each one checked and then allowed to the driver).
    """
    from robogonio.calib.photometric import axis_error
    from robogonio.plan.calibration import calibration_plan
    from robogonio.workflows.calibration import calibrate_checkerboard_session, refine_axis_session

    params = TwinParams(scale=0.1)
    plan = calibration_plan(cfg, 10, seed=0)
    root = tmp_path / "board"
    twin, _, _, devices = _cell(cfg, plan, "checkerboard", params=params)
    acquire_real(
        _twin_data_sheet(plan, params),
        "checkerboard",
        root,
        devices=devices,
        options=AcquireOptions(progress=False),
    )
    calibrate_checkerboard_session(root)
    twin, _, _, devices = _cell(cfg, plan, "checkerboard", params=params)
    n_allowed = len(devices[0].allowed)
    r, out = refine_axis_session(root, frames=1, max_evaluations=2, devices=devices)
    assert out["moves"] > 0 and len(devices[0].allowed) >= n_allowed + out["moves"]
    assert "truth" not in out  # a real session has none; the test knows the twin's
    after = axis_error(r.cam2flange, twin.true_cam2flange)
    assert after[0] < AXIS_TOL_DEG and after[1] < OFFSET_TOL_MM


def test_cell_check_finds_a_dead_bulb_and_a_robot_to_jog(cfg, coarse_plan):
    from robogonio.rig.check import check_cell

    twin, _, _, devices = _cell(cfg, coarse_plan, "spectralon")
    report = check_cell(cfg, *devices, plan=coarse_plan)
    assert report.ok, report.lines()
    assert len(report.values["bulb_signal_dn"]) == cfg.lights.count
    assert min(report.values["bulb_signal_dn"]) > 0
    assert abs(report.values["dark_median_dn"] - PARAMS.sensor.black_level_dn) < 5
    assert twin.lights.state() is None
    # Bulb 4 dead and the robot left at the zero pose (the move from there crosses the arch).
    twin, ctl, _, devices = _cell(cfg, coarse_plan, "spectralon", faults=Faults(dead_bulbs={4}))
    ctl.q_deg = np.zeros(6)
    report = check_cell(cfg, *devices, plan=coarse_plan)
    faults = [f["text"] for f in report.findings if f["level"] == "fault"]
    assert not report.ok and len(faults) == 2
    assert "bulbs [4] do not brighten" in faults[1] and "jog the robot" in faults[0]
    assert not ctl.programs  # the check moves nothing


def test_a_ur_scan_stops_at_a_protective_stop_and_resumes(tmp_path):
    """A UR5e's scan through its RTDE driver: a protective stop mid-scan ends it as a stopped
    scan with the journal intact; cleared, the scan resumes where it stopped.
    """
    import sys

    sys.path.insert(0, str(Path(__file__).parents[1] / "rig"))
    from rtde_fake import TwinRTDE

    from robogonio.config import default_config
    from robogonio.plan import make_plan
    from robogonio.plan.arms import config_for_arm
    from robogonio.rig.genicam_camera import GenICamCamera
    from robogonio.rig.serial_lights import SerialLights
    from robogonio.rig.ur_robot import URRobot

    plan = _twin_data_sheet(make_plan(config_for_arm(default_config(), "ur5e"), step_deg=45))
    cfg, root = plan.config, tmp_path / "s"

    def cell(**faults):
        twin = make_twin(cfg, "spectralon", "lambertian", SEED, PARAMS)
        twin.robot.move_to_joints(plan.ik.joints[kind_visits(plan, "spectralon")[0]])
        ctl = TwinRTDE(twin, **faults)
        robot = URRobot(cfg, allowed=plan.ik.joints, control=ctl.control, receive=ctl.receive,
                        poll_s=0.0)  # fmt: skip
        camera = GenICamCamera("twin.cti", bits=PARAMS.sensor.bits,
                               black_level_dn=PARAMS.sensor.black_level_dn,
                               harvester=FakeHarvester(TwinAcquirer(twin.camera)))  # fmt: skip
        board = TwinBoard(twin.lights)
        return ctl, board, (robot, camera, SerialLights(board, cfg.lights.count))

    ctl, board, devices = cell(protective_at=2)
    options = AcquireOptions(progress=False, sleep=lambda s: None)
    with pytest.raises(AcquisitionError, match="protective stop"):
        acquire_real(plan, "spectralon", root, devices=devices, options=options)
    assert board.mask == 0 and ctl.named("stopJ")  # lights off, the arm told to stop
    _, done = _journal(root)
    assert len(done) > 0
    ctl, _, devices = cell()  # cleared on the pendant
    s = acquire_real(plan, "spectralon", root, devices=devices,
                     options=AcquireOptions(resume=True, progress=False))  # fmt: skip
    assert s["already_done"] == len(done) and s["acquired"] == s["captures"] - len(done)
    info, got = _journal(root)
    assert len(got) == s["captures"] and info["device"]["rig"] == "real"
