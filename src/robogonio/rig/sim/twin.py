"""The digital twin: a simulated robot, camera and light arch that know the truth.

``make_twin(cfg, kind, material, seed=..., scale=...)`` builds a ``Twin`` whose
``robot``, ``camera`` and ``lights`` implement the rig Protocols. What the
pipeline must estimate differs from the nominal rig in ``rig.toml`` the way a
real cell does, drawn from the seed:

- robot: link lengths perturbed by ``link_sigma_mm`` and joint offsets by
  ``offset_sigma_deg`` (a systematic error of about a millimetre), plus a
  repeatability error of 3 sigma = 50 um per visit; it reports the nominal
  pose of the commanded joints, as a controller does;
- camera: a true camera-to-flange transform millimetres and tenths of a degree
  away from the nominal one, true intrinsics with lens distortion, shot and
  read noise (one Gaussian of the Poisson-plus-read variance), dark current,
  output of ``bits`` (14) with black level and saturation (``TwinParams.sensor``),
  vignetting. A twin pixel at ``scale`` < 1 stands for the ``1 / scale**2`` sensor
  pixels it covers and holds their mean, so a region of the sample averages as many
  electrons as on the full sensor (its noise is the real camera's, not ``1 / scale``
  times larger);
- lights: bulbs displaced by millimetres, with unknown, unequal intensities, each a
  sphere of ``bulb_radius_mm`` (on the sample and the Spectralon every pixel sees a point
  of it lit, so a region's mean averages over its extent);
- the error sources the reduction does not model, each at a stated level
  (``TwinParams``): the Spectralon panel's true BRDF departs from the PTFE model the
  reduction divides by (``PanelDeviation``, a smooth seeded field of relative rms
  ``reference_rel_unc``, rising toward grazing); each surface stands a seeded height
  off the sample plane (``sample_height_sigma_mm``); the artifact's spheres and the
  printed board depart from their nominal geometry by a machining and printing
  tolerance; a uniform stray light stays while a bulb is lit; the sensor's response is
  slightly non-linear and its black level drifts from frame to frame.

Noise is drawn from a generator keyed by the physical state (pose, bulb,
exposure, the number of frames taken in that state and, for a state entered again,
the number of times it was entered), so the same acquisition gives the same frames
whether or not it was interrupted, and a procedure that returns to a pose sees new noise.
"""

from __future__ import annotations

import dataclasses
import hashlib
from dataclasses import dataclass, field
from functools import cached_property

import numpy as np

from robogonio.config import RigConfig
from robogonio.frames import invert_transform, transform_from_rotation, transform_points
from robogonio.plan.arms import kinematics_for
from robogonio.plan.lights import light_positions
from robogonio.rig.protocols import DeviceTimeout, DroppedFrame, Frame
from robogonio.rig.sim.scene import Scene, lambertian
from robogonio.rig.sim.spectra import band_mix
from robogonio.rig.sim.world import DITHER_DN, TwinParams
from robogonio.targets import Kind, kind_spec

__all__ = ["DITHER_DN", "Faults", "Twin", "TwinParams", "make_twin"]


#: The panel fields' tables, by (seed, features, correlation length): built once a process.
_PANEL_TABLES: dict = {}


class PanelDeviation:
    """The Spectralon panel's true BRDF: the PTFE model times ``1 + u(wi, wo) z(wi, wo)``.

    ``u`` is the panel's departure rms (``level`` at normal incidence and view, rising
    toward grazing by ``grazing``: ``panel_rms``), ``z`` a smooth, reciprocal, isotropic
    random field of unit rms over the hemisphere, one per channel (a certificate's
    wavelengths), drawn from ``seed``: a sum of random Fourier features of
    ``cos_i + cos_o``, ``cos_i cos_o`` and ``wi . wo``. ``offset`` scales the whole panel
    (a certificate's error common to every sample).
    """

    FEATURES = 64
    LENGTH = 0.4  # correlation length of z in those coordinates
    CHUNK = 4096  # rays evaluated at once
    #: The coordinates' box and the field's table over it: (low, high, nodes) per axis.
    TABLE = ((0.0, 2.0, 41), (0.0, 1.0, 21), (-1.0, 1.0, 41))

    def __init__(self, base, level: float, grazing: float, seed: int, offset: float = 0.0):
        self.base, self.level, self.grazing, self.seed = base, float(level), float(grazing), seed
        self.offset = float(offset)
        self.name = getattr(base, "name", "spectralon")
        rng = np.random.default_rng([int(seed), 4])
        self._w = rng.normal(0, 1 / self.LENGTH, (3, self.FEATURES, 3))
        self._phase = rng.uniform(0, 2 * np.pi, (3, self.FEATURES))
        self._scale = np.ones(3)
        t = np.radians(rng.uniform(0, 80, (2, 4000)))
        p = rng.uniform(0, 2 * np.pi, (2, 4000))
        wi = np.stack([np.sin(t[0]) * np.cos(p[0]), np.sin(t[0]) * np.sin(p[0]), np.cos(t[0])], -1)
        wo = np.stack([np.sin(t[1]) * np.cos(p[1]), np.sin(t[1]) * np.sin(p[1]), np.cos(t[1])], -1)
        ci, co = wi[..., 2], wo[..., 2]
        v = np.stack([ci + co, ci * co, np.sum(wi * wo, axis=-1)], -1)
        self._scale = 1.0 / np.sqrt(np.mean((np.sqrt(2.0 / self.FEATURES) *
                                             self.features(v)) ** 2, axis=0))  # fmt: skip

    def features(self, v) -> np.ndarray:
        """The field's random Fourier features summed, unscaled, at coordinates ``v``
        (n, 3) = (cos_i + cos_o, cos_i cos_o, wi . wo): (n, 3), one column per channel.
        """
        # Every channel's features at once, in float32 and in chunks of points (one array of
        # all points' features costs more to allocate than to compute).
        w = self._w.reshape(-1, 3).T.astype(np.float32)  # (3, channels * features)
        phase = self._phase.reshape(-1).astype(np.float32)
        flat = np.asarray(v, np.float32).reshape(-1, 3)
        z = np.empty((len(flat), 3))
        for a in range(0, len(flat), self.CHUNK):
            part = flat[a : a + self.CHUNK]
            arg = phase + part[:, :1] * w[0]
            arg += part[:, 1:2] * w[1]
            arg += part[:, 2:3] * w[2]
            z[a : a + len(part)] = np.cos(arg).reshape(len(part), 3, -1).sum(-1)
        return z

    def _table(self) -> np.ndarray:
        """``features`` on the grid ``TABLE`` of the coordinates' box, (3, n0, n1, n2):
        built once per seed (the twin renders every ray of every Spectralon frame through
        it, by trilinear interpolation: at the field's correlation length of 0.4 the
        interpolation's error is 0.6 % of the field's rms, 2.4 % at most: 6e-5 of the BRDF
        at the panel's 1 % level).
        """
        if getattr(self, "_grid", None) is None:
            axes = [np.linspace(lo, hi, n) for lo, hi, n in self.TABLE]
            g = np.stack(np.meshgrid(*axes, indexing="ij"), -1).reshape(-1, 3)
            key = (self.seed, self.FEATURES, self.LENGTH)
            if key not in _PANEL_TABLES:
                shape = tuple(n for _, _, n in self.TABLE)
                _PANEL_TABLES[key] = np.moveaxis(self.features(g).reshape(*shape, 3), -1, 0)
            self._grid = _PANEL_TABLES[key]
        return self._grid

    def field(self, wi, wo) -> np.ndarray:
        """The unit-rms deviation field ``z`` per channel at pairs (..., 3) -> (..., 3)."""
        from scipy.ndimage import map_coordinates

        wi, wo = np.asarray(wi, float), np.asarray(wo, float)
        ci, co = wi[..., 2], wo[..., 2]
        v = np.stack([ci + co, ci * co, np.sum(wi * wo, axis=-1)], -1).reshape(-1, 3)
        lo = np.array([t[0] for t in self.TABLE])
        step = np.array([(t[1] - t[0]) / (t[2] - 1) for t in self.TABLE])
        idx = ((v - lo) / step).T
        table = self._table()
        z = np.stack([map_coordinates(table[c], idx, order=1, mode="nearest")
                      for c in range(3)], -1)  # fmt: skip
        z = z.reshape(*wi.shape[:-1], 3)
        return self._scale * np.sqrt(2.0 / self.FEATURES) * z

    def panel_rms(self, wi, wo) -> np.ndarray:
        """The departure's rms (...,) at pairs (..., 3): the twin's own law of the panel."""
        ci = np.clip(np.asarray(wi, float)[..., 2], 0, 1)
        co = np.clip(np.asarray(wo, float)[..., 2], 0, 1)
        return self.level * (1 + self.grazing * ((1 - ci) ** 2 + (1 - co) ** 2))

    def __call__(self, wi, wo):
        """The panel's true BRDF (..., 3), 1/sr."""
        u = self.panel_rms(wi, wo)
        dev = 1 + u[..., None] * self.field(wi, wo)
        return np.asarray(self.base(wi, wo)) * dev * (1 + self.offset)


@dataclass
class Faults:
    """Faults to inject, each a set of 0-based event counters that fail.

    ``robot_timeout``: moves; ``dropped_frame``: frames; ``dead_bulbs``: bulbs
    that never light (detected from the image by the acquisition).
    """

    robot_timeout: set = field(default_factory=set)
    dropped_frame: set = field(default_factory=set)
    dead_bulbs: set = field(default_factory=set)
    moves: int = 0
    frames: int = 0


#: Neighbouring pixels whose radiance differs by more than this fraction of the larger
#: are at an edge of the image (the twin antialiases them). A smooth scene changes by
#: well under 1 % from one pixel to the next; the targets' edges change by 60 % or more.
EDGE_REL = 0.02


def _edge_pixels(L: np.ndarray) -> np.ndarray:
    """Pixels (h, w) of an image (h, w, C) that differ from one of their 8 neighbours by
    more than ``EDGE_REL``: every pixel that a straight edge crosses has a neighbour whose
    centre lies across it. The border's pixels are all counted.
    """
    s = L.sum(axis=-1)
    h, w = s.shape
    p = np.pad(s, 1, mode="edge")
    out = np.zeros((h, w), bool)
    out[[0, -1], :] = out[:, [0, -1]] = True  # an edge along the border has no neighbour
    for dv in (0, 1, 2):
        for du in (0, 1, 2):
            if dv == du == 1:
                continue
            q = p[dv : dv + h, du : du + w]
            out |= np.abs(s - q) > EDGE_REL * np.maximum(np.abs(s), np.abs(q)) + 1e-300
    return out


def _key(*parts) -> np.random.Generator:
    h = hashlib.sha256()
    for p in parts:
        h.update(
            np.ascontiguousarray(p).tobytes() if isinstance(p, np.ndarray) else repr(p).encode()
        )
    return np.random.default_rng(int.from_bytes(h.digest()[:16], "little"))


class SimRobot:
    """The rig's arm with perturbed kinematic parameters (each length of its family by a
    length error, each joint offset by an angle error): reports the nominal pose, lands at
    the true one.
    """

    def __init__(self, cfg: RigConfig, params: TwinParams, rng, faults: Faults, seed: int):
        self.nominal = kinematics_for(cfg.robot)
        p = self.nominal.params
        true = dict(p)
        for k in self.nominal.length_keys:
            true[k] = p[k] + params.draw(rng, params.robot.link_sigma_mm)
        true["offsets"] = tuple(
            np.asarray(p["offsets"])
            + np.radians(params.draw(rng, params.robot.offset_sigma_deg, 6))
        )
        self.true_params = true
        self.true = self.nominal.with_parameters(true)
        self.params = params
        self.faults = faults
        self.seed = seed
        self._q = np.zeros(6)
        self._q_true = np.zeros(6)

    def move_to_joints(self, joints) -> None:
        q = np.asarray(joints, dtype=float)
        if q.shape != (6,):
            raise ValueError(f"joints must have shape (6,), got {q.shape}")
        lim = self.nominal.limits
        if np.any(q < lim[:, 0]) or np.any(q > lim[:, 1]):
            raise ValueError(f"joints outside the limits: {np.degrees(q).round(2)} deg")
        n = self.faults.moves
        self.faults.moves += 1
        if n in self.faults.robot_timeout:
            raise DeviceTimeout(f"robot did not report in position (move {n})")
        self._q = q
        # Repeatability: a small joint error, the same for the same target.
        g = _key(self.seed, "repeat", np.round(q, 9))
        sigma = self.params.robot.repeat_sigma_mm / 1300.0
        self._q_true = q + g.normal(0, sigma, 6)

    def joints(self) -> np.ndarray:
        return self._q.copy()

    def flange_pose(self) -> np.ndarray:
        return self.nominal.forward(self._q)

    def true_flange_pose(self) -> np.ndarray:
        return self.true.forward(self._q_true)


class SimLights:
    def __init__(self, count: int, faults: Faults):
        self._count = count
        self._on = None
        self.faults = faults

    @property
    def count(self) -> int:
        return self._count

    def on(self, index: int) -> None:
        if not 0 <= index < self._count:
            raise ValueError(f"bulb index must be in [0, {self._count}), got {index}")
        self._on = int(index)

    def all_off(self) -> None:
        self._on = None

    def state(self):
        return self._on

    def emitting(self):
        """The bulb that actually emits (a dead bulb is switched on but dark)."""
        return None if self._on in self.faults.dead_bulbs else self._on


class SimCamera:
    """Pinhole camera with distortion and a linear 14-bit sensor, on the robot's flange."""

    #: An exposure starts at ``trigger`` and has ended when it returns.
    triggered = True

    def __init__(self, twin: Twin):
        self.twin = twin
        self.exposure_s = 0.01
        self._state = None
        self._count_in_state = 0
        self._visits = {}
        self._pending = None

    @property
    def shape(self):
        return self.twin.image_shape

    @property
    def black_level_dn(self) -> float:
        return self.twin.sensor.black_level_dn

    @property
    def saturation(self) -> float:
        return self.twin.sensor.saturation_dn

    def set_exposure(self, exposure_s: float) -> None:
        if not 1e-6 <= exposure_s <= 60.0:
            raise ValueError(f"exposure must be in [1 us, 60 s], got {exposure_s}")
        self.exposure_s = float(exposure_s)

    def trigger(self) -> None:
        """Expose a frame of the scene as it is now (the cell may change before ``fetch``)."""
        t = self.twin
        f = t.faults
        n = f.frames
        f.frames += 1
        if n in f.dropped_frame:
            self._pending = DroppedFrame(f"frame {n} incomplete")
            return
        self._pending = self._expose(n)

    def fetch(self) -> Frame:
        """The frame of the last ``trigger``."""
        frame, self._pending = self._pending, None
        if frame is None:
            raise DeviceTimeout("camera: no frame was triggered")
        if isinstance(frame, DroppedFrame):
            raise frame
        return frame

    def capture(self) -> Frame:
        """``trigger``, then ``fetch``."""
        self.trigger()
        return self.fetch()

    def _expose(self, n: int) -> Frame:
        t = self.twin
        cam2base = t.true_cam2base()
        bulb = t.lights.emitting()
        state = (np.round(cam2base, 6).tobytes(), bulb, round(self.exposure_s, 9))
        if state != self._state:
            self._state, self._count_in_state = state, 0
            # A state entered again later (a procedure that returns to a pose) gets new
            # noise, as a camera's would; a scan enters each state once (visit 0).
            self._visits[state] = self._visits.get(state, -1) + 1
        else:
            self._count_in_state += 1
        visit = self._visits[state]
        extra = (visit,) if visit else ()
        g = _key(t.seed, "frame", *state, self._count_in_state, *extra)
        img = t.render_electrons(cam2base, bulb, self.exposure_s, g)
        return Frame(
            image=img,
            exposure_s=self.exposure_s,
            black_level_dn=self.black_level_dn,
            saturation=self.saturation,
            meta={"frame": n, "bulb_state": t.lights.state()},
        )


class Twin:
    """A simulated cell: robot, camera, lights, scene and the truth about them."""

    def __init__(
        self,
        cfg: RigConfig,
        scene: Scene,
        seed: int,
        params: TwinParams,
        faults: Faults | None = None,
    ):
        from scipy.spatial.transform import Rotation

        self.cfg, self.scene, self.seed, self.params = cfg, scene, int(seed), params
        self.sensor = params.sensor_model()
        #: What each plane of the camera's frames holds (the rig's [hardware] camera).
        self.channels = cfg.hardware.channels
        self.faults = faults or Faults()
        rng = np.random.default_rng([self.seed, 1])
        self.robot = SimRobot(cfg, params, rng, self.faults, self.seed)
        dR = Rotation.from_rotvec(
            np.radians(params.draw(rng, params.camera.cam_rotation_sigma_deg, 3))
        )
        dT = transform_from_rotation(dR, params.draw(rng, params.camera.cam_offset_sigma_mm, 3))
        self.true_cam2flange = cfg.camera.cam2flange @ dT
        self.sample2base = cfg.hemisphere.sample2base
        lp = light_positions(cfg.lights)
        self.true_bulbs_sample = lp + params.draw(rng, params.bulbs.bulb_sigma_mm, lp.shape)
        lo, hi = params.bulbs.bulb_intensity_range
        self.bulb_intensity = rng.uniform(lo, hi, cfg.lights.count)
        cam = cfg.camera
        s = params.scale
        self.image_shape = (max(8, round(cam.height_px * s)), max(8, round(cam.width_px * s)))
        f = cam.fx_px * (1 + rng.normal(0, params.camera.focal_sigma))
        pp = rng.normal(0, params.camera.principal_sigma_px, 2)
        h, w = self.image_shape
        self.true_K = np.array(
            [[f * s, 0, (w - 1) / 2 + pp[0] * s], [0, f * s, (h - 1) / 2 + pp[1] * s], [0, 0, 1.0]]
        )
        self.true_distortion = np.array(params.camera.distortion, float)
        self.lights = SimLights(cfg.lights.count, self.faults)
        self.camera = SimCamera(self)
        self._draw_error_sources()

    def _draw_error_sources(self) -> None:
        """The departures of the scene and the sensor that the reduction does not model."""
        p, sc = self.params, self.scene
        rng = np.random.default_rng([self.seed, 2])
        sc.spheres = np.array(sc.spheres, float)
        sc.spheres[:, :3] += p.draw(rng, p.targets.sphere_sigma_mm, (len(sc.spheres), 3))
        sc.spheres[:, 3] += p.draw(rng, p.targets.sphere_sigma_mm, len(sc.spheres))
        sc.square_mm = sc.square_mm * (1 + p.draw(rng, p.targets.board_scale_sigma))
        self.stray = p.bulbs.stray_fraction * rng.uniform(0.5, 1.5)
        self.nonlinearity = p.sensor.nonlinearity * rng.uniform(-1, 1)
        # Each piece on the stand sits at its own height: a generator per scene kind.
        g = np.random.default_rng([self.seed, 3, list(Kind).index(sc.kind)])
        sc.surface_z_mm = float(
            p.draw(g, p.sample.sample_height_sigma_mm) + p.sample.sample_height_bias_mm
        )
        # The sources common to a whole twin, each from a generator of its own (so that a
        # world without them draws what it always drew).
        shift = p.draw(np.random.default_rng([self.seed, 6]), p.bulbs.arch_shift_mm, 3)
        self.true_bulbs_sample = self.true_bulbs_sample + shift
        offset = p.draw(np.random.default_rng([self.seed, 7]), p.references.certificate_offset_rel)
        sc.reference.offset = float(offset)

    @cached_property
    def bulb_points(self) -> np.ndarray:
        """Each ray's offset (n, 2) in a lit bulb's disc, in bulb radii: a fixed pattern."""
        rng = np.random.default_rng([self.seed, 5])
        n = len(self.rays_cam)
        r, a = np.sqrt(rng.uniform(0, 1, n)), rng.uniform(0, 2 * np.pi, n)
        return np.column_stack([r * np.cos(a), r * np.sin(a)])

    def _pixel_rays(self, ss: int) -> np.ndarray:
        """Unit rays (h * w * ss^2, 3) of an ``ss`` x ``ss`` grid in every pixel, camera
        frame, through the true lens (pixel by pixel, sub-rays of a pixel together).
        """
        import cv2

        h, w = self.image_shape
        off = (np.arange(ss) + 0.5) / ss - 0.5
        v, u = np.mgrid[0:h, 0:w].astype(float)
        uu = (u[..., None, None] + off[None, None, None, :]).repeat(ss, axis=2)
        vv = (v[..., None, None] + off[None, None, :, None]).repeat(ss, axis=3)
        pts = np.stack([uu.ravel(), vv.ravel()], -1).reshape(-1, 1, 2)
        xy = cv2.undistortPoints(pts, self.true_K, self.true_distortion).reshape(-1, 2)
        r = np.column_stack([xy, np.ones(len(xy))])
        return r / np.linalg.norm(r, axis=1, keepdims=True)

    @cached_property
    def rays_cam(self) -> np.ndarray:
        """Unit ray of every (sub-)pixel in the camera frame, (h * w * ss^2, 3)."""
        return self._pixel_rays(self.params.supersample)

    @cached_property
    def rays_centre(self) -> np.ndarray:
        """Unit ray of every pixel's centre in the camera frame, (h * w, 3)."""
        return self._pixel_rays(1)

    @cached_property
    def vignette(self) -> np.ndarray:
        """The lens's fall-off (h, w): 1 at the centre, ``1 - vignetting`` in the corners."""
        h, w = self.image_shape
        v, u = np.mgrid[0:h, 0:w].astype(float)
        r2 = ((u - (w - 1) / 2) ** 2 + (v - (h - 1) / 2) ** 2) / (
            ((w - 1) / 2) ** 2 + ((h - 1) / 2) ** 2
        )
        return 1.0 - self.params.camera.vignetting * r2

    def true_cam2base(self) -> np.ndarray:
        """The camera's true pose now (the robot's true flange and the true mounting)."""
        return self.robot.true_flange_pose() @ self.true_cam2flange

    def _light(self, bulb):
        """The lit bulb's position (3,) or (n, 3) per sub-ray (its extent, in the scans'
        scenes), its intensity (C,) and the stray light (C,); None and zeros when all are off.
        """
        if bulb is None:
            return None, np.zeros(len(self.channels)), 0.0
        b = self.true_bulbs_sample[bulb]
        tint = np.array(self.params.bulbs.bulb_tint)
        inten = (
            self.params.bulbs.intensity
            * self.bulb_intensity[bulb]
            * (tint if self.scene.mix is None else self.scene.mix @ tint)
        )
        # Stray light: a fraction of a white diffuser's radiance at normal incidence.
        stray = self.stray / np.pi * inten / float(b @ b)
        # The bulb's extent matters where the region of interest is measured.
        if kind_spec(self.scene.kind).scan and self.params.bulbs.bulb_radius_mm > 0:
            d = b / np.linalg.norm(b)
            e1 = np.cross(d, [0.0, 0.0, 1.0] if abs(d[2]) < 0.9 else [1.0, 0.0, 0.0])
            e1 /= np.linalg.norm(e1)
            e2 = np.cross(d, e1)
            b = self.bulb_points @ (self.params.bulbs.bulb_radius_mm * np.stack([e1, e2])) + b
        return b, inten, stray

    def _rotated(self, name: str, key: bytes, rot: np.ndarray) -> np.ndarray:
        """The camera-frame rays ``name`` turned into the sample frame, kept per pose (every
        bulb of a stop is seen from one pose).
        """
        cache = self.__dict__.setdefault("_rays_by_pose", {})
        if cache.get(name, (None,))[0] != key:
            cache[name] = (key, getattr(self, name) @ rot.T)
        return cache[name][1]

    def radiance_image(self, cam2base, bulb, adaptive: bool = True) -> np.ndarray:
        """Noise-free radiance (h, w, C) seen from ``cam2base`` with bulb ``bulb`` lit.

        With ``supersample`` ss > 1 the image is antialiased where it needs it: every pixel
        is rendered at its centre, and the pixels at an edge of the image (a neighbour
        differs by more than ``EDGE_REL``) or holding a feature smaller than a pixel
        (``Scene.small_features``: the bulb seen in the mirror) are rendered again as the
        mean of ss x ss sub-rays. Elsewhere the scene is smooth across a pixel, and its
        centre is its mean. ``adaptive=False`` renders every pixel from its sub-rays.
        """
        h, w = self.image_shape
        ss = self.params.supersample
        cam2sample = invert_transform(self.sample2base) @ cam2base
        key = cam2sample.tobytes()
        origin, rot = cam2sample[:3, 3], cam2sample[:3, :3]
        b, inten, stray = self._light(bulb)
        if ss == 1 or not adaptive:
            rays = self._rotated("rays_cam", key, rot)
            L = self.scene.radiance(origin, rays, b, inten, stray, key=key)
            return L.reshape(h, w, ss * ss, -1).mean(axis=2) if ss > 1 else L.reshape(h, w, -1)
        n_sub = ss * ss
        per_ray = b is not None and np.ndim(b) == 2
        rays = self._rotated("rays_centre", key, rot)
        b0 = b[::n_sub] if per_ray else b
        L = self.scene.radiance(origin, rays, b0, inten, stray, key=(key, "centre"))
        pixel_rad = 1.0 / self.true_K[0, 0]
        need = _edge_pixels(L.reshape(h, w, -1)).ravel()
        need |= self.scene.small_features(origin, rays, b0, pixel_rad)
        idx = np.flatnonzero(need)
        if len(idx):
            sub = self.rays_cam.reshape(h * w, n_sub, 3)[idx].reshape(-1, 3) @ rot.T
            bs = b.reshape(h * w, n_sub, 3)[idx].reshape(-1, 3) if per_ray else b
            Ls = self.scene.radiance(origin, sub, bs, inten, stray)
            L[idx] = Ls.reshape(len(idx), n_sub, -1).mean(axis=1)
        return L.reshape(h, w, -1)

    def _radiance_cached(self, cam2base, bulb) -> np.ndarray:
        """``radiance_image`` remembered for the last state (exposure trials, brackets)."""
        key = (np.asarray(cam2base).tobytes(), bulb)
        if getattr(self, "_last_key", None) != key:
            if bulb is None:
                self._last = np.zeros((*self.image_shape, len(self.channels)))
            else:
                self._last = self.radiance_image(cam2base, bulb) * self.vignette[..., None]
            self._last_key = key
        return self._last

    def render_electrons(self, cam2base, bulb, exposure_s, g) -> np.ndarray:
        """A noisy 14-bit frame (h, w, C), uint16, DN (computed in float32, in place)."""
        p = self.params
        sn = self.sensor
        e = self._radiance_cached(cam2base, bulb).astype(np.float32)
        e *= p.sensor.electrons_per_unit * exposure_s
        e += p.sensor.dark_current_e_s * exposure_s
        # Shot noise (variance = mean electrons) plus read noise of the mean of the `binned`
        # sensor pixels, and the dither of DITHER_DN before the rounding, drawn as one Gaussian
        # of the same mean and variance: the Poisson law is indistinguishable from it at the
        # counts that matter, and the response's slope on the dither (1 + 1e-3) is not seen.
        gain_dn = p.pixel_gain_dn_per_e
        sd = np.maximum(e, 0.0)
        sd += p.sensor.read_noise_e**2
        sd /= p.binned
        sd += (DITHER_DN / gain_dn) ** 2
        np.sqrt(sd, out=sd)
        sd *= g.standard_normal(e.shape, dtype=np.float32)
        e += sd
        np.minimum(e, p.sensor.full_well_e, out=e)
        e *= gain_dn  # the signal, DN
        # The response's non-linearity: sig * (1 + nl * (sig / full range - 0.5)).
        gain = e * (self.nonlinearity / sn.full_range_dn)
        gain += 1 - 0.5 * self.nonlinearity
        e *= gain
        e += sn.black_level_dn + g.normal(0, p.sensor.black_drift_dn)
        np.rint(e, out=e)
        np.clip(e, 0, sn.saturation_dn, out=e)
        return e.astype(np.uint16)

    def project_sample(self, p_sample, cam2base=None):
        """True pixel coordinates (n, 2) of sample-frame points seen from a camera pose."""
        import cv2

        cam2base = self.true_cam2base() if cam2base is None else cam2base
        base2cam = invert_transform(cam2base)
        p_cam = transform_points(base2cam @ self.sample2base, p_sample)
        uv, _ = cv2.projectPoints(
            p_cam.reshape(-1, 1, 3), np.zeros(3), np.zeros(3), self.true_K, self.true_distortion
        )
        return uv.reshape(-1, 2)

    def truth(self) -> dict:
        """The ground truth of the simulated cell, JSON-ready."""
        return {
            "seed": self.seed,
            "scene": self.scene.kind,
            "material": getattr(self.scene.material, "name", None),
            "params": self.params.to_dict(),
            "cam2flange": self.true_cam2flange.tolist(),
            "K": self.true_K.tolist(),
            "distortion": self.true_distortion.tolist(),
            "image_shape": list(self.image_shape),
            "robot_params": {
                k: (list(v) if isinstance(v, tuple) else v)
                for k, v in self.robot.true_params.items()
            },
            "bulbs_sample_mm": self.true_bulbs_sample.tolist(),
            "bulb_intensity": self.bulb_intensity.tolist(),
            "sample2base": self.sample2base.tolist(),
            "spheres": np.asarray(self.scene.spheres).tolist(),
            "square_mm": float(self.scene.square_mm),
            "surface_z_mm": float(self.scene.surface_z_mm),
            "stray_fraction": self.stray,
            "nonlinearity": self.nonlinearity,
            "certificate_offset": float(self.scene.reference.offset),
        }


def make_twin(
    cfg: RigConfig,
    kind: str = "material",
    material: str | object = "lambertian",
    seed: int = 0,
    params: TwinParams | None = None,
    faults: Faults | None = None,
) -> Twin:
    """Build the simulated cell for one scene kind.

    ``material`` is a name for ``robogonio.io.materials.load_material`` or a BRDF
    callable; the white reference is the PTFE-based Spectralon model with the panel's own
    seeded departure from it (``PanelDeviation``).
    """
    from robogonio.brdf.models import spectralon
    from robogonio.io.materials import load_material

    params = params or TwinParams()
    if params.supersample == 0:
        # Antialiasing where edges carry the measurement: corners, sphere contours, bulbs.
        ss = 3 if kind_spec(kind).edges else 1
        params = dataclasses.replace(params, supersample=ss)
    brdf = load_material(material) if isinstance(material, str) else material
    channels = cfg.hardware.channels
    board = {}
    if kind == Kind.CHECKERBOARD:
        if cfg.board.kind != "checkerboard":
            raise ValueError(
                "the simulated rig renders checkerboards only: [calibration.board] kind = "
                f"{cfg.board.kind!r} needs the real cell"
            )
        b = cfg.board  # the printed board has one square more than inner corners
        board = {"square_mm": b.square_mm, "board_cols": b.cols + 1, "board_rows": b.rows + 1}
    scene = Scene(
        kind=kind,
        material=brdf,
        reference=PanelDeviation(
            spectralon(),
            params.references.reference_rel_unc,
            params.references.reference_grazing,
            seed,
        ),
        trap=lambertian(params.targets.trap_reflectance),
        sample_size_mm=params.sample.sample_size_mm,
        mix=None if channels.is_rgb else band_mix(channels.wavelengths_nm),
        **board,
    )
    return Twin(cfg, scene, seed, params, faults)
