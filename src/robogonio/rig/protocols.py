"""The hardware interfaces: what a robot, a camera and a light arch must do.

The digital twin (``robogonio.rig.sim``) and the real drivers implement these
Protocols; the acquisition talks to nothing else. Units: mm and radians, 4x4
``flange2base`` transforms, exposure in seconds, images as linear digital
numbers (DN) on the sensor's native bit depth.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import NamedTuple, Protocol, runtime_checkable

import numpy as np

__all__ = [
    "Camera",
    "DeviceTimeout",
    "Devices",
    "DroppedFrame",
    "Frame",
    "HardwareFault",
    "Lights",
    "Robot",
]


class HardwareFault(RuntimeError):
    """A device did not do what it was asked; the acquisition may retry."""


class DeviceTimeout(HardwareFault):
    """A device did not answer within its timeout."""


class DroppedFrame(HardwareFault):
    """The camera returned no frame or an incomplete one."""


@dataclass(frozen=True)
class Frame:
    """One linear raw capture.

    Attributes
    ----------
    image : ndarray, shape (h, w, 3), uint16
        Linear RGB digital numbers including the black level.
    exposure_s : float
    black_level_dn : float
        DN added by the sensor to every pixel.
    saturation : float
        DN at and above which a pixel is clipped.
    meta : dict
        Anything the device reports (timestamps, temperature, frame id).
    """

    image: np.ndarray
    exposure_s: float
    black_level_dn: float
    saturation: float
    meta: dict = field(default_factory=dict)


@runtime_checkable
class Robot(Protocol):
    """A six-axis robot that moves the camera's flange."""

    def move_to_joints(self, joints) -> None:
        """Move to joints (6,), radians, and wait until in position.

        Raises ``DeviceTimeout`` when the move does not complete in time.
        """

    def joints(self) -> np.ndarray:
        """The joints the controller reports, (6,), radians."""

    def flange_pose(self) -> np.ndarray:
        """``flange2base`` as the controller reports it (its nominal model), (4, 4), mm."""


@runtime_checkable
class Camera(Protocol):
    """A linear machine-vision camera."""

    #: True when an exposure starts at ``trigger`` and nowhere else (a software-triggered
    #: global shutter): the cell may then change between ``trigger`` and ``fetch``.
    triggered: bool

    @property
    def shape(self) -> tuple[int, int]:
        """Image height and width, px."""

    @property
    def black_level_dn(self) -> float:
        """DN the sensor adds to every pixel."""

    @property
    def saturation(self) -> float:
        """DN at and above which a pixel is clipped."""

    def set_exposure(self, exposure_s: float) -> None:
        """Set the exposure time; the next frame uses it."""

    def trigger(self) -> None:
        """Start one exposure and return when it has ended: the scene may change while the
        frame reads out (``fetch``).
        """

    def fetch(self) -> Frame:
        """The frame of the last ``trigger``; ``DroppedFrame`` or ``DeviceTimeout`` on
        failure.
        """

    def capture(self) -> Frame:
        """``trigger`` then ``fetch``: one frame."""


@runtime_checkable
class Lights(Protocol):
    """An arch of point lights of which at most one is on."""

    @property
    def count(self) -> int:
        """The number of bulbs."""

    def on(self, index: int) -> None:
        """Switch bulb ``index`` on and every other bulb off."""

    def all_off(self) -> None:
        """Switch every bulb off."""

    def state(self) -> int | None:
        """The bulb that is on, or None."""


class Devices(NamedTuple):
    """The cell's three devices, as the acquisition and the calibration drive them."""

    robot: Robot
    camera: Camera | None
    lights: Lights
