"""Keep-out volumes and the collision check of targets and moves.

The checked parts are the camera body (a capsule from the lens front back to
the flange, of the housing's radius), the flange with the wrist (spheres at
the flange and at the wrist centre) and the arm (capsules along the lower arm
and the upper arm). Zones:

- the light arch: a tube of ``arch_clearance_mm`` around the arc of bulbs;
- the sample stand: a vertical cylinder under the sample plane, of
  ``sample_plane_radius_mm`` about the centre, down to the floor (the sample,
  its stand and the table top under it);
- keep-out boxes from the configuration (the table, fixtures);
- the workspace: a keep-in box (the cell's fence).

A target or a move that brings a part into a zone is a ``SafetyError`` naming
the stops, the parts and the zones. Moves are checked at joint-space points no
further apart than ``path_step_deg`` on any axis, which is how the controller
interpolates a MoveJ.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np

from robogonio.config import RigConfig
from robogonio.frames import transform_points
from robogonio.plan.lights import light_elevations

__all__ = [
    "ArcZone",
    "BoxZone",
    "SafetyError",
    "StandZone",
    "Violation",
    "Workspace",
    "Zone",
    "check_moves",
    "check_poses",
    "part_spheres",
    "tool_spheres",
    "zone_depths",
    "zones_from_config",
]


class SafetyError(ValueError):
    """A target or a move enters a keep-out volume."""

    def __init__(self, message: str, violations: list[Violation]):
        super().__init__(message)
        self.violations = violations


@dataclass(frozen=True)
class Violation:
    """One part of the robot inside one zone at one stop or move.

    ``stop`` is the stop index; for a move, ``to_stop`` is the stop the move
    goes to. ``depth_mm`` is how far the part's surface is inside the zone.
    """

    stop: int
    zone: str
    part: str
    depth_mm: float
    to_stop: int | None = None

    def describe(self, labels=None) -> str:
        """The violation in one line, stops named by ``labels`` when given."""
        name = labels[self.stop] if labels is not None else f"stop {self.stop}"
        if self.to_stop is not None:
            to = labels[self.to_stop] if labels is not None else f"stop {self.to_stop}"
            name = f"move {name} -> {to}"
        return f"{name}: {self.part} {self.depth_mm:.1f} mm inside {self.zone}"


class Zone(Protocol):
    """A keep-out volume in the base frame: its name, and the signed distance (mm) of points
    (..., 3) to its forbidden region, negative inside it. ``BoxZone``, ``Workspace``,
    ``StandZone`` and ``ArcZone`` are the rig's; any object with these two serves.
    """

    name: str

    def clearance(self, p) -> np.ndarray:
        """Signed distance (mm) of points (..., 3) to the forbidden region, < 0 inside."""
        ...


@dataclass(frozen=True)
class BoxZone:
    """Keep out of an axis-aligned box ``lo`` .. ``hi`` (3,), mm."""

    name: str
    lo: np.ndarray
    hi: np.ndarray

    def clearance(self, p) -> np.ndarray:
        """Distance (mm) from points (..., 3) to the box; negative inside it."""
        return _box_sdf(np.asarray(p, float), np.asarray(self.lo), np.asarray(self.hi))


@dataclass(frozen=True)
class Workspace:
    """Keep inside an axis-aligned box ``lo`` .. ``hi`` (3,), mm."""

    name: str
    lo: np.ndarray
    hi: np.ndarray

    def clearance(self, p) -> np.ndarray:
        """Distance (mm) from points (..., 3) to the box's outside; negative out of it."""
        return -_box_sdf(np.asarray(p, float), np.asarray(self.lo), np.asarray(self.hi))


@dataclass(frozen=True)
class StandZone:
    """Keep out of the vertical cylinder of ``radius`` about ``centre`` (3,) below
    ``z = level``, mm (the sample stand and what holds it).
    """

    name: str
    centre: np.ndarray
    radius: float
    level: float

    def clearance(self, p) -> np.ndarray:
        """Distance (mm) from points (..., 3) to the cylinder; negative inside it."""
        p = np.asarray(p, float)
        rho = np.linalg.norm(p[..., :2] - np.asarray(self.centre)[:2], axis=-1) - self.radius
        q = np.stack([rho, p[..., 2] - self.level], axis=-1)
        return np.linalg.norm(np.maximum(q, 0.0), axis=-1) + np.minimum(q.max(axis=-1), 0.0)


@dataclass(frozen=True)
class ArcZone:
    """Keep ``tube`` mm away from an arc: about ``centre`` (3,) in the vertical plane of the
    unit vector ``u`` (3,), of ``radius``, over the elevations ``el_range`` (rad).
    """

    name: str
    centre: np.ndarray
    u: np.ndarray
    radius: float
    el_range: tuple[float, float]
    tube: float

    def clearance(self, p) -> np.ndarray:
        """Distance (mm) from points (..., 3) to the tube about the arc; negative inside."""
        d = np.asarray(p, float) - self.centre
        a = np.clip(np.arctan2(d[..., 2], d @ self.u), *self.el_range)
        near = self.centre + self.radius * (
            np.cos(a)[..., None] * self.u + np.sin(a)[..., None] * np.array([0, 0, 1.0])
        )
        return np.linalg.norm(np.asarray(p, float) - near, axis=-1) - self.tube


def _box_sdf(p, lo, hi):
    c, h = (lo + hi) / 2, (hi - lo) / 2
    q = np.abs(p - c) - h
    outside = np.linalg.norm(np.maximum(q, 0.0), axis=-1)
    inside = np.minimum(q.max(axis=-1), 0.0)
    return outside + inside


def zones_from_config(cfg: RigConfig) -> list[Zone]:
    """All zones of a rig, in the base frame."""
    s = cfg.safety
    centre = cfg.hemisphere.centre
    az = np.radians(cfg.lights.azimuth_deg)
    el = light_elevations(cfg.lights)
    zones: list[Zone] = [
        ArcZone(
            "light arch",
            centre=centre,
            u=np.array([np.cos(az), np.sin(az), 0.0]),
            radius=cfg.lights.radius_mm,
            el_range=(float(el.min()), float(el.max())),
            tube=s.arch_clearance_mm,
        ),
        StandZone(
            "sample stand",
            centre=centre,
            radius=s.sample_plane_radius_mm,
            level=float(centre[2]) + s.sample_plane_clearance_mm,
        ),
        Workspace("workspace", np.array(s.workspace_min_mm), np.array(s.workspace_max_mm)),
    ]
    for name, lo, hi in zip(s.box_names, s.box_min_mm, s.box_max_mm, strict=True):
        zones.append(BoxZone(name, np.array(lo), np.array(hi)))
    return zones


def _capsule(a, b, radius: float):
    """Sphere centres (m, 3) along a segment, no further apart than half the radius."""
    n = max(2, int(np.ceil(np.linalg.norm(np.asarray(b) - a) / (radius / 2))) + 1)
    t = np.linspace(0.0, 1.0, n)[:, None]
    return a + t * (np.asarray(b) - a)


def tool_spheres(cfg: RigConfig, cam2flange=None, wrist_mm: float | None = None):
    """Checked spheres fixed to the flange: centres (m, 3) in the flange frame, radii, parts.

    The camera capsule runs from the lens front back to the flange face; the
    flange part is a sphere at the flange and one at the wrist point ``wrist_mm`` behind
    it (the arm's ``Kinematics.wrist_mm``; default the IRB 1600's ``c4``). Sphere
    centres along a capsule are no further apart than half its radius, so the
    spheres cover its surface to within 3 % of the radius.
    """
    cam = cfg.camera
    cam2flange = cfg.camera.cam2flange if cam2flange is None else cam2flange
    c4 = cfg.robot.c4_mm if wrist_mm is None else wrist_mm
    front = transform_points(cam2flange, [0.0, 0.0, cam.lens_front_mm])
    cam_pts = _capsule(np.zeros(3), front, cam.housing_radius_mm)
    wrist = np.array([[0.0, 0.0, 0.0], [0.0, 0.0, -c4]])
    centres = np.vstack([cam_pts, wrist])
    radii = np.concatenate(
        [np.full(len(cam_pts), cam.housing_radius_mm), np.full(2, cfg.robot.flange_radius_mm)]
    )
    return centres, radii, ["camera"] * len(cam_pts) + ["flange"] * 2


def part_spheres(kin, joints, cfg: RigConfig, cam2flange=None):
    """All checked spheres of the robot at joints (n, 6), base frame.

    Parts: the camera and the flange (``tool_spheres``) and the arm: its checked links
    (``Kinematics.link_segments``: the IRB 1600's lower arm from the J2 axis to the J3 axis
    and upper arm from J3 to the wrist centre; a UR arm's upper arm, forearm and wrist
    links) as capsules of ``robot.link_radius_mm`` (a wrist link: ``flange_radius_mm``).

    Returns
    -------
    centres : ndarray, shape (n, m, 3)
    radii : ndarray, shape (m,)
    parts : list of str, length m
    """
    q = np.asarray(joints, dtype=float).reshape(-1, 6)
    tc, tr, tp = tool_spheres(cfg, cam2flange, kin.wrist_mm)
    tool = transform_points(kin.forward(q)[:, None], tc[None])
    seg = kin.link_segments(q)  # (n, links, 2, 3)
    centres, radii = [tool], [tr]
    for k, (length, kind) in enumerate(zip(kin.link_lengths, kin.link_kinds, strict=True)):
        r = cfg.robot.link_radius_mm if kind == "link" else cfg.robot.flange_radius_mm
        m = len(_capsule(np.zeros(3), np.array([0.0, 0.0, length]), r))
        t = np.linspace(0, 1, m)[None, :, None]
        a, b = seg[:, k, 0][:, None], seg[:, k, 1][:, None]
        centres.append(a + t * (b - a))
        radii.append(np.full(m, r))
    n_arm = sum(len(x) for x in radii[1:])
    return np.concatenate(centres, axis=1), np.concatenate(radii), tp + ["arm"] * n_arm


def zone_depths(kin, joints, cfg, zones, cam2flange=None):
    """Worst depth (n, zones, parts) of the checked spheres inside each zone; > 0 collides."""
    p, radii, parts = part_spheres(kin, joints, cfg, cam2flange)
    names = sorted(set(parts), key=parts.index)
    part_idx = np.array([names.index(x) for x in parts])
    depth = np.zeros((len(p), len(zones), len(names)))
    for z, zone in enumerate(zones):
        d = radii - zone.clearance(p)
        for k in range(len(names)):
            depth[:, z, k] = d[:, part_idx == k].max(axis=1)
    return depth, names


def check_poses(kin, joints, cfg: RigConfig, zones=None, cam2flange=None) -> list[Violation]:
    """Violations at the stops with joints (n, 6): every (stop, zone, part) inside a zone."""
    zones = zones_from_config(cfg) if zones is None else zones
    depth, names = zone_depths(kin, joints, cfg, zones, cam2flange)
    return [
        Violation(int(i), zones[z].name, names[k], float(depth[i, z, k]))
        for i, z, k in zip(*np.nonzero(depth > 0), strict=True)
    ]


def interpolate_moves(joints, step: float):
    """Joint-space points of the moves between consecutive rows of ``joints`` (n, 6).

    Returns the points (m, 6) and, for each, the index of the stop the move goes to.
    """
    q = np.asarray(joints, dtype=float)
    d = np.abs(np.diff(q, axis=0)).max(axis=1)
    counts = np.maximum(1, np.ceil(d / step).astype(int))
    pts, dest = [], []
    for i, c in enumerate(counts):
        t = (np.arange(1, c) / c)[:, None]
        pts.append(q[i] + t * (q[i + 1] - q[i]))
        dest.append(np.full(c - 1, i + 1))
    if not pts:
        return np.zeros((0, 6)), np.zeros(0, int)
    return np.vstack(pts), np.concatenate(dest)


def check_moves(kin, joints, cfg: RigConfig, zones=None, cam2flange=None) -> list[Violation]:
    """Violations along the joint-space moves between consecutive stops (n, 6).

    Each (move, zone, part) is reported once with its deepest point.
    """
    zones = zones_from_config(cfg) if zones is None else zones
    pts, dest = interpolate_moves(joints, np.radians(cfg.safety.path_step_deg))
    if len(pts) == 0:
        return []
    depth, names = zone_depths(kin, pts, cfg, zones, cam2flange)
    worst = {}
    for i, z, k in zip(*np.nonzero(depth > 0), strict=True):
        key = (int(dest[i]), z, k)
        worst[key] = max(worst.get(key, 0.0), float(depth[i, z, k]))
    return [
        Violation(to - 1, zones[z].name, names[k], d, to_stop=to)
        for (to, z, k), d in sorted(worst.items())
    ]
