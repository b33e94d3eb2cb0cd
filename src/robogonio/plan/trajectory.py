"""Camera stops on a hemisphere around the sample (paper sec. 4.1).

Stop ``(t_i, p_j)`` puts the camera's optical centre at
``x_ij = x0 + r (sin t_i cos p_j, sin t_i sin p_j, cos t_i)`` with inclination
``t_i`` and azimuth ``p_j`` in the sample frame, its optical axis through the
centre ``x0``. At roll 0 the image's "down" (camera +y) points down the meridian
(``e_theta``) and its "right" (camera +x) toward increasing azimuth (``e_phi``);
this is the paper's orientation (pitch ``pi/2 + t_i``, yaw ``p_j``) expressed
for an OpenCV camera. Stops are numbered along the serpentine path the robot
takes: ring by ring from the lowest, alternating the azimuth direction, the
zenith last.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from robogonio.config import HemisphereConfig
from robogonio.frames import spherical_basis, transform_from_rotation, translation

__all__ = ["Stops", "hemisphere_stops", "sample2base_from_centre"]


@dataclass(frozen=True)
class Stops:
    """Camera stops in path order.

    Attributes
    ----------
    elevation : ndarray, shape (n,)
        Elevation above the sample plane, radians (``pi/2 - inclination``).
    azimuth : ndarray, shape (n,)
        Azimuth in the sample frame, radians; 0 along base +x.
    cam2sample : ndarray, shape (n, 4, 4)
        Camera poses at roll 0 (OpenCV camera frame), mm.
    """

    elevation: np.ndarray
    azimuth: np.ndarray
    cam2sample: np.ndarray

    def __len__(self) -> int:
        return len(self.elevation)

    def take(self, index) -> Stops:
        """The stops at ``index`` (an index array or a boolean mask), in that order."""
        return Stops(self.elevation[index], self.azimuth[index], self.cam2sample[index])

    @property
    def inclination(self) -> np.ndarray:
        """Inclination from the sample normal, radians, shape (n,)."""
        return np.pi / 2 - self.elevation

    @property
    def wo(self) -> np.ndarray:
        """Unit vectors from the centre toward each camera, sample frame, shape (n, 3)."""
        return -self.cam2sample[:, :3, 2]


def sample2base_from_centre(centre_mm) -> np.ndarray:
    """Sample frame in the base frame: origin at the centre, axes parallel to the base's
    (``HemisphereConfig.sample2base`` of a rig).
    """
    return translation(np.asarray(centre_mm, dtype=float))


def _grid(first: float, last: float, step: float) -> np.ndarray:
    n = round((last - first) / step)
    return first + step * np.arange(n + 1)


def hemisphere_stops(hemi: HemisphereConfig) -> Stops:
    """All camera stops of a hemisphere configuration, in path order.

    Elevations run from ``first_elevation_deg`` below 90 deg in
    ``elevation_step_deg``; azimuths from ``azimuth_min_deg`` to
    ``azimuth_max_deg`` inclusive (the duplicate end is dropped on a full
    circle); one stop at the zenith when ``zenith`` is set.
    """
    el_deg = _grid(hemi.first_elevation_deg, 90.0, hemi.elevation_step_deg)
    el_deg = el_deg[el_deg < 90.0 - 1e-9]
    az_deg = _grid(hemi.azimuth_min_deg, hemi.azimuth_max_deg, hemi.azimuth_step_deg)
    if hemi.azimuth_max_deg - hemi.azimuth_min_deg >= 360.0 - 1e-9:
        az_deg = az_deg[:-1]
    rows = []
    for ring, el in enumerate(el_deg):
        for az in az_deg if ring % 2 == 0 else az_deg[::-1]:
            rows.append((el, az))
    if hemi.zenith:
        rows.append((90.0, 0.0))
    if not rows:
        raise ValueError("hemisphere configuration gives no stops")
    el, az = np.radians(np.array(rows)).T
    inc = np.pi / 2 - el
    e_r, e_theta, e_phi = spherical_basis(inc, az)
    R = np.stack([e_phi, e_theta, -e_r], axis=-1)
    cam2sample = transform_from_rotation(R, hemi.radius_mm * e_r)
    return Stops(elevation=el, azimuth=az, cam2sample=cam2sample)
