"""Shared fixtures: the default rig, a coarse plan and the default plan."""

import os
import sys
from pathlib import Path

# One thread per test process: the suite runs a process per core (pytest-xdist), and
# BLAS's or OpenCV's own threads on top of it spin against each other (half the machine's
# time went to the kernel). Set before NumPy loads; the workers inherit it.
for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import cv2  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402

cv2.setNumThreads(1)

# The device stand-ins (tests/rig/fake_devices.py, rws_replay.py, interface_checks.py) are
# shared by the driver and the acquisition tests.
sys.path.insert(0, str(Path(__file__).parent / "rig"))

from robogonio.config import default_config  # noqa: E402
from robogonio.plan import make_plan  # noqa: E402


@pytest.fixture(scope="session")
def cfg():
    return default_config()


@pytest.fixture(scope="session")
def coarse_plan(cfg):
    """A 30 deg grid: 15 stops, fast."""
    return make_plan(cfg, step_deg=30.0)


@pytest.fixture(scope="session")
def default_plan(cfg):
    return make_plan(cfg)


#: The small PCA prior the tests share: four MERL fits of different kinds.
TRAIN = ["merl/gold-metallic-paint", "merl/blue-acrylic", "merl/alum-bronze", "merl/delrin"]


@pytest.fixture(scope="session")
def prior():
    """A PCA prior of the four ``TRAIN`` fits (a module may define its own)."""
    from robogonio.brdf.pca import build_prior, training_from_fits
    from robogonio.io.materials import load_material

    return build_prior(training_from_fits([load_material(n) for n in TRAIN]), TRAIN)


@pytest.fixture
def rng():
    return np.random.default_rng(20261212)


def pytest_addoption(parser):
    parser.addoption(
        "--hardware",
        action="store_true",
        help="also run the tests that need real equipment (see docs/hardware.md)",
    )


def pytest_configure(config):
    config.addinivalue_line("markers", "hardware: needs real equipment; run with --hardware")


def pytest_collection_modifyitems(config, items):
    # The slow tests start first, so that the workers end together rather than one of them
    # finishing a demo alone (the order is the same in every worker: a stable sort).
    items.sort(key=lambda item: "slow" not in item.keywords)
    if config.getoption("--hardware"):
        return
    skip = pytest.mark.skip(reason="needs real equipment: run with --hardware")
    for item in items:
        if "hardware" in item.keywords:
            item.add_marker(skip)
