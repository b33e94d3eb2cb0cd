"""The GenICam camera: against the simulated GenTL producer of the genicam wheel, and a fake
node map for the features that producer lacks (exposure, gain, trigger, Bayer 16 bit).
"""

import os

import numpy as np
import pytest
from fake_devices import FakeAcquirer, FakeHarvester, bayer_frame

from robogonio.rig.genicam_camera import EXPOSURE_END_MARGIN_S, GenICamCamera, bin_bayer
from robogonio.rig.protocols import Camera, DeviceTimeout, DroppedFrame


def test_bayer_binning_against_an_independent_construction(rng):
    raw = rng.integers(0, 4000, (6, 8))
    rgb = bin_bayer(raw, "RG")
    assert rgb.shape == (3, 4, 3)
    for i in range(3):
        for j in range(4):
            cell = raw[2 * i : 2 * i + 2, 2 * j : 2 * j + 2]
            np.testing.assert_allclose(
                rgb[i, j], [cell[0, 0], (cell[0, 1] + cell[1, 0]) / 2, cell[1, 1]]
            )
    bg = bin_bayer(raw, "BG")
    np.testing.assert_allclose(bg[..., 0], raw[1::2, 1::2])
    with pytest.raises(ValueError, match="pattern"):
        bin_bayer(raw, "XY")


def test_simulated_gentl_producer():
    genicam = pytest.importorskip("genicam")
    pytest.importorskip("harvesters")
    cti = os.path.join(os.path.dirname(genicam.__file__), "viky.cti")
    if not os.path.exists(cti):
        pytest.skip("this genicam wheel ships no simulated producer")
    with GenICamCamera(cti, bits=14, black_level_dn=0.0) as cam:
        assert isinstance(cam, Camera)
        assert cam.pixel_format in ("RGBa8", "Mono8") and cam.saturation == 255
        assert "ExposureTime" not in cam.missing_features  # only set on demand
        assert {"ExposureAuto", "TriggerMode"} <= set(cam.missing_features)
        cam.set_exposure(0.01)
        f = cam.capture()
        assert f.image.shape == (*cam.shape, 3) and f.image.dtype == np.uint16
        assert f.image.max() > 0 and f.exposure_s == 0.01


def test_features_exposure_and_discarded_firstbayer_frame():
    ia = FakeAcquirer([bayer_frame(100), bayer_frame(200), bayer_frame(300)])
    cam = GenICamCamera("x.cti", bits=14, harvester=FakeHarvester(ia))
    nm = ia.remote_device.node_map
    assert nm.ExposureAuto.value == "Off" and nm.GainAuto.value == "Off" and nm.Gain.value == 0
    assert nm.GammaEnable.value is False and nm.PixelFormat.value == "BayerRG16"
    assert nm.TriggerMode.value == "On" and nm.TriggerSource.value == "Software"
    assert cam.shape == (3, 4) and cam.saturation == 2**14 - 1 and not cam.missing_features
    cam.set_exposure(0.02)
    assert nm.ExposureTime.value == pytest.approx(20000.0)
    f = cam.capture()  # the first frame after the change is dropped
    assert ia.fetched == 2 and np.all(f.image == 200) and f.image.shape == (3, 4, 3)
    cam.set_exposure(0.02)  # unchanged: no frame discarded
    assert np.all(cam.capture().image == 300) and ia.fetched == 3
    assert nm.TriggerSoftware.executed == 3
    with pytest.raises(ValueError, match="exposure"):
        cam.set_exposure(0.0)


def test_timeouts_and_incomplete_frames():
    cam = GenICamCamera("x.cti", harvester=FakeHarvester(FakeAcquirer([], fail="timeout")))
    with pytest.raises(DeviceTimeout):
        cam.capture()
    cam = GenICamCamera(
        "x.cti", harvester=FakeHarvester(FakeAcquirer([bayer_frame(1)] * 2, fail="short"))
    )
    with pytest.raises(DroppedFrame, match="incomplete"):
        cam.capture()
    empty = FakeHarvester(FakeAcquirer([]))
    empty.add_file = lambda p: None
    with pytest.raises(DeviceTimeout, match="no camera"):
        GenICamCamera("x.cti", harvester=empty)


def test_connect_real_in_dry_run_with_the_simulated_producer(cfg, coarse_plan):
    import dataclasses

    genicam = pytest.importorskip("genicam")
    from robogonio.rig.connect import connect_real
    from robogonio.rig.protocols import Lights, Robot

    cti = os.path.join(os.path.dirname(genicam.__file__), "viky.cti")
    if not os.path.exists(cti):
        pytest.skip("this genicam wheel ships no simulated producer")
    hw = dataclasses.replace(cfg.hardware, camera_cti=cti, camera_black_level_dn=0.0)
    rig = dataclasses.replace(cfg, hardware=hw)
    robot, camera, lights = connect_real(rig, coarse_plan.ik.joints, dry_run=True)
    try:
        assert isinstance(robot, Robot) and isinstance(camera, Camera)
        assert isinstance(lights, Lights)
        robot.move_to_joints(coarse_plan.ik.joints[0])
        lights.on(3)
        assert robot.sent and lights.sent[-1] == "relay writeall 0008"
        assert camera.capture().image.ndim == 3
    finally:
        camera.close()
    with pytest.raises(ValueError, match="camera_cti"):
        connect_real(cfg, coarse_plan.ik.joints)


def test_exposure_range_of_the_camera_and_long_exposures():
    ia = FakeAcquirer([bayer_frame(v) for v in (1, 2, 3)])
    nm = ia.remote_device.node_map
    nm.ExposureTime.min, nm.ExposureTime.max = 20.0, 30e6  # us, as GenICam reports them
    slept = []
    cam = GenICamCamera(
        "x.cti", bits=14, harvester=FakeHarvester(ia), timeout_s=5.0, sleep=slept.append
    )
    with pytest.raises(ValueError, match="outside the camera's range"):
        cam.set_exposure(1e-5)
    with pytest.raises(ValueError, match="outside the camera's range"):
        cam.set_exposure(40.0)
    cam.set_exposure(12.0)  # a dark material: longer than the fetch timeout alone
    cam.capture()
    assert ia.timeouts == [17.0, 17.0]
    assert slept == [12.0 + EXPOSURE_END_MARGIN_S]  # the kept frame's trigger waits it out


def test_trigger_returns_when_the_exposure_has_ended_and_fetch_reads_it():
    ia = FakeAcquirer([bayer_frame(v) for v in (1, 2, 3)])
    nm = ia.remote_device.node_map
    slept = []
    cam = GenICamCamera("x.cti", bits=14, harvester=FakeHarvester(ia), sleep=slept.append)
    assert cam.triggered
    cam.set_exposure(0.05)
    cam.trigger()  # the frame exposed with the old setting is dropped, then one triggered
    assert nm.TriggerSoftware.executed == 2 and ia.fetched == 1
    assert slept == [0.05 + EXPOSURE_END_MARGIN_S]
    assert np.all(cam.fetch().image == 2) and ia.fetched == 2
    # A camera without a software trigger runs free: a frame may be exposed any time.
    free = FakeAcquirer([bayer_frame(1)])
    del free.remote_device.node_map.TriggerMode
    cam = GenICamCamera("x.cti", bits=14, harvester=FakeHarvester(free), sleep=slept.append)
    assert not cam.triggered and "TriggerMode" in cam.missing_features
