"""Camera poses for calibration captures.

Zhang's method needs the board seen at several distances, tilts and image
positions; the measurement hemisphere alone puts it at one distance in the
middle of the image. ``calibration_stops`` draws poses (seeded) with the
optical centre at distances ``distance_mm`` from the sample centre, at
elevations and azimuths within the ranges given, aimed at points up to
``aim_offset_mm`` away from the centre in the sample plane, so that the board
lands across the image. The planner then picks the roll about the optical axis
(which turns the board in the image) and checks reachability and safety as for
any plan. ``calibration_plan`` keeps only the stops that see the whole board at the
roll the planner chose (``board_in_view``, through the rig's nominal camera): a
near view rolled a quarter turn puts the board's long side across the image's
short one, and such a capture costs robot time and finds no board.
"""

from __future__ import annotations

import numpy as np

from robogonio.config import RigConfig
from robogonio.frames import look_at, spherical_basis, spherical_from_cartesian
from robogonio.plan.kinematics import UnreachableError, roll_about_z
from robogonio.plan.safety import SafetyError
from robogonio.plan.trajectory import Stops

__all__ = ["board_in_view", "calibration_plan", "calibration_stops", "roll_views"]


#: The most calibration poses planned: beyond, views repeat, and the plan's memory grows
#: with them (a billion asked for 23.5 GB before this limit).
MAX_CALIBRATION_POSES = 1000

#: The room kept between the board's edge and the image's, as a fraction of the image's
#: short side: for the robot's and the mounting's errors and the lens's distortion (at
#: 380 mm, 3 % of the short side is 4.5 mm on the board).
VIEW_MARGIN = 0.03

#: Candidate poses drawn per pose asked, and the re-plans tried, by ``calibration_plan``.
OVERSAMPLE, REPLANS = 3, 6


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
    drawn = _drawn(n, seed, distance_mm, elevation_deg, azimuth_deg, aim_offset_mm)
    return _ring_by_ring(drawn)[0]


def _drawn(n, seed, distance_mm, elevation_deg, azimuth_deg, aim_offset_mm) -> np.ndarray:
    """``n`` seeded camera poses (n, 4, 4), in the order drawn."""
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
    return look_at(eye, aim, down=e_t)


def _ring_by_ring(cam2sample) -> tuple[Stops, np.ndarray]:
    """Poses as stops on a tidy path (ring by ring of elevation, then by azimuth), and the
    order taken of the poses given.
    """
    _, inc, phi = spherical_from_cartesian(cam2sample[:, :3, 3])
    el = np.pi / 2 - inc
    order = np.lexsort((phi, np.round(np.degrees(el) / 10)))
    return Stops(elevation=el[order], azimuth=phi[order], cam2sample=cam2sample[order]), order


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


def sees_board(camera, cam2sample, board, margin: float = VIEW_MARGIN) -> np.ndarray:
    """Whether cameras at ``cam2sample`` (..., 4, 4) see all of ``board``'s corners, (...)
    bool.

    What must be seen is the corners' grid and half a square around it (the detector finds
    the corners from the squares that meet at them), the board centred on the sample origin
    in the sample plane. That outline is projected through ``camera``'s nominal pinhole
    (a ``[camera]`` section) and must lie ``margin`` of the image's short side inside the
    image.
    """
    from robogonio.frames import invert_transform, transform_points

    w, h = np.ptp(board.points[:, :2], axis=0) + board.square_mm
    outline = np.array([[-w, -h, 0], [w, -h, 0], [w, h, 0], [-w, h, 0]]) / 2
    sample2cam = invert_transform(np.asarray(cam2sample, float))
    p = transform_points(sample2cam[..., None, :, :], outline)  # (..., 4, 3)
    K = camera.K
    with np.errstate(divide="ignore", invalid="ignore"):
        u = K[0, 0] * p[..., 0] / p[..., 2] + K[0, 2]
        v = K[1, 1] * p[..., 1] / p[..., 2] + K[1, 2]
    m = margin * min(camera.width_px, camera.height_px)
    W, H = camera.width_px - 1 - m, camera.height_px - 1 - m
    inside = (u >= m) & (u <= W) & (v >= m) & (v <= H) & (p[..., 2] > 0)
    return np.all(inside, axis=-1)


def board_in_view(plan, board, margin: float = VIEW_MARGIN) -> np.ndarray:
    """Whether each stop of ``plan``, at the roll chosen for it, sees all of ``board``'s
    corners (``sees_board``), (n,) bool.
    """
    from robogonio.frames import invert_transform

    cam2sample = invert_transform(plan.sample2base) @ plan.ik.cam2base
    return sees_board(plan.config.camera, cam2sample, board, margin)


def calibration_plan(
    cfg: RigConfig,
    n: int,
    seed: int = 0,
    board=None,
    distance_mm=(380.0, 500.0),
    elevation_deg=(45.0, 85.0),
    azimuth_deg=(-70.0, 70.0),
    aim_offset_mm: float = 15.0,
):
    """A checked plan of ``n`` calibration poses (as ``calibration_stops`` draws them) that
    each see all of ``board``'s corners (default the rig's ``[calibration.board]``).

    The planner takes for each stop only the rolls that see the board (``sees_board``);
    a drawn pose that sees it at no reachable roll is replaced by the next one drawn.
    """
    from robogonio.plan import make_plan

    board = board if board is not None else cfg.board.board
    cam = cfg.camera

    def usable(cam2sample):
        return sees_board(cam, cam2sample, board)

    ranges = (distance_mm, elevation_deg, azimuth_deg, aim_offset_mm)
    _drawn(n, seed, *ranges)  # the count is checked as asked
    drawn = _drawn(min(OVERSAMPLE * n, MAX_CALIBRATION_POSES), seed, *ranges)
    rolls = np.arange(0.0, 2 * np.pi - 1e-9, np.radians(cfg.robot.roll_step_deg))
    good = np.flatnonzero(usable(drawn[:, None] @ roll_about_z(rolls)).any(axis=1))
    for _ in range(REPLANS):
        if len(good) < n:
            break
        stops, order = _ring_by_ring(drawn[good[:n]])
        try:
            return make_plan(cfg, stops=stops, usable=usable)
        except UnreachableError as exc:
            bad = exc.stops
        except SafetyError as exc:  # a stop or the move to it enters a keep-out volume
            bad = np.unique([v.stop if v.to_stop is None else v.to_stop for v in exc.violations])
        good = np.delete(good, order[bad])
    raise ValueError(
        f"only {len(good)} of {len(drawn)} calibration poses drawn see all of the board's "
        f"corners from a reachable pose; ask for fewer than {n}, or give a smaller board"
    )
