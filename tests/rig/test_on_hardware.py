"""Opt-in checks on real equipment (``pytest --hardware``), configured by the environment:
``ROBOGONIO_LIGHTS_PORT`` (and ``ROBOGONIO_LIGHTS_COUNT``), ``ROBOGONIO_CTI``.
"""

import os

import numpy as np
import pytest
from interface_checks import check_camera, check_lights

pytestmark = pytest.mark.hardware


def _env(name):
    value = os.environ.get(name)
    if not value:
        pytest.fail(f"set {name} for the hardware tests (docs/hardware.md)")
    return value


def test_relay_board():
    from robogonio.rig.serial_lights import SerialLights

    count = int(os.environ.get("ROBOGONIO_LIGHTS_COUNT", "13"))
    with SerialLights(_env("ROBOGONIO_LIGHTS_PORT"), count) as lights:
        check_lights(lights)


def test_camera_is_linear_and_exposes():
    from robogonio.rig.genicam_camera import GenICamCamera

    with GenICamCamera(_env("ROBOGONIO_CTI")) as cam:
        assert not cam.missing_features, cam.missing_features
        check_camera(cam, exposure_s=0.002)
        cam.set_exposure(0.001)
        a = cam.capture().image.astype(float).mean()
        cam.set_exposure(0.004)
        b = cam.capture().image.astype(float).mean()
        assert b > a and np.isfinite(b)
