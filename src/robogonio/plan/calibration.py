"""Camera poses for calibration captures.

Zhang's method needs the board seen at several distances, tilts and image
positions; the measurement hemisphere alone puts it at one distance in the
middle of the image. ``calibration_stops`` draws poses (seeded) with the
optical centre at distances ``distance_mm`` from the sample centre, at
elevations and azimuths within the ranges given, aimed at points up to
``aim_offset_mm`` away from the centre in the sample plane, so that the board
lands across the image. The planner then picks the roll about the optical axis
(which turns the board in the image) and checks reachability and safety as for
any plan.
"""

from __future__ import annotations

import numpy as np

from robogonio.config import RigConfig
from robogonio.frames import look_at, spherical_basis, spherical_from_cartesian
from robogonio.plan.trajectory import Stops

__all__ = ["calibration_stops", "roll_views"]


#: The most calibration poses planned: beyond, views repeat, and the plan's memory grows
#: with them (a billion asked for 23.5 GB before this limit).
MAX_CALIBRATION_POSES = 1000


def calibration_stops(
    cfg: RigConfig,
    n: int = 30,
    seed: int = 0,
    distance_mm=(380.0, 500.0),
    elevation_deg=(45.0, 85.0),
    azimuth_deg=(-70.0, 70.0),
    aim_offset_mm: float = 15.0,
) -> Stops:
    """``n`` seeded camera poses for checkerboard or artifact captures, in the sample frame."""
    if n < 3 or n > MAX_CALIBRATION_POSES:
        raise ValueError(
            f"calibration takes 3 to {MAX_CALIBRATION_POSES} poses, got {n} (a few dozen "
            "are enough)"
        )
    rng = np.random.default_rng([seed, 7])
    # Stratify the distances so near and far views are always both present.
    r = np.linspace(*distance_mm, n)[rng.permutation(n)]
    el = np.radians(rng.uniform(*elevation_deg, n))
    az = np.radians(rng.uniform(*azimuth_deg, n))
    e_r, e_t, _ = spherical_basis(np.pi / 2 - el, az)
    eye = r[:, None] * e_r
    aim = np.column_stack([rng.uniform(-aim_offset_mm, aim_offset_mm, (n, 2)), np.zeros(n)])
    cam2sample = look_at(eye, aim, down=e_t)
    order = np.lexsort((az, np.round(np.degrees(el) / 10)))  # a tidy path: ring by ring
    cam2sample = cam2sample[order]
    _, inc, phi = spherical_from_cartesian(cam2sample[:, :3, 3])
    return Stops(elevation=np.pi / 2 - inc, azimuth=phi, cam2sample=cam2sample)


def roll_views(
    cfg: RigConfig,
    distances_mm=(400.0, 650.0),
    elevation_deg: float = 60.0,
    azimuth_deg: float = 0.0,
) -> np.ndarray:
    """Camera poses (n, 4, 4) in the sample frame for the photometric axis refinement: aimed at
    the sample centre from ``distances_mm`` along one direction, so that a tilt of the axis and
    an offset of it can be told apart. The default direction stays clear of the light arch (a
    view from the zenith at 650 mm would bring the wrist under the top bulb).
    """
    d = np.asarray(distances_mm, float)
    if d.ndim != 1 or len(d) < 2 or np.ptp(d) < 0.2 * d.min():
        raise ValueError(
            f"roll views need two or more distances at least 20 % apart, got {d.tolist()} mm"
        )
    inc, az = np.radians(90.0 - elevation_deg), np.radians(azimuth_deg)
    _, e_t, _ = spherical_basis(inc, az)
    from robogonio.frames import cartesian_from_spherical

    eye = cartesian_from_spherical(d, np.full(len(d), inc), np.full(len(d), az))
    return look_at(eye, np.zeros(3), down=np.broadcast_to(e_t, eye.shape))
