"""Scene of the simulated cell and its ray-cast radiometry.

Everything is given in the sample frame (origin at the sample surface centre,
+z the surface normal), in a black enclosure. Scene kinds:

- ``material`` / ``spectralon`` / ``light_trap``: a square sample of the material (or of
  Spectralon, or the aperture of a light trap: a black cavity of residual reflectance
  ``trap``) of ``sample_size_mm`` on a black stand top (albedo 0.02).
- ``checkerboard``: a checkerboard target on the sample plane, squares of
  ``square_mm``, ``board_cols x board_rows`` squares (inner corners one fewer
  each way; 154 x 121 mm by default, most of the field of view at 350 mm),
  white 0.8 and black 0.05 Lambertian.
- ``artifact``: matte white spheres (albedo 0.7) of known radii standing on a
  black base plate in the sample plane; geometry in ``ARTIFACT_SPHERES``.
- ``mirror``: a flat front-surface mirror (reflectance 0.9) on the sample
  plane; the lit bulb, a small emitting sphere, is seen in it.

Radiance along a camera ray hitting a surface point x lit by bulb k at b_k:
``L = f_r(wi, wo) I_k cos(theta_i) / |b_k - x|^2`` with ``wi`` toward the bulb
and ``wo`` toward the camera, in the surface's local frame. The bulb may be given per
ray (points spread over its extent), and a uniform veiling radiance (``stray``, stray
light of the enclosure) adds to every ray while a bulb is lit. The material's or the
Spectralon's surface stands ``surface_z_mm`` above the sample plane (its mechanical
alignment on the stand).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from robogonio.targets import ARTIFACT_SPHERES, Board, Kind, Mirror, kind_spec

__all__ = ["ARTIFACT_SPHERES", "Scene", "lambertian"]  # ARTIFACT_SPHERES: from robogonio.targets


BLACK_ALBEDO = 0.02


def _dot(a, b) -> np.ndarray:
    """Row-wise dot products (n,) of (n, 3) arrays (``np.sum(a * b, axis=1)``, quicker)."""
    return np.einsum("ij,ij->i", a, b)


@dataclass
class Scene:
    """Objects of one scene kind and their materials.

    Parameters
    ----------
    kind : str
        A ``robogonio.targets.Kind`` (or its name).
    material : callable
        ``f(wi, wo) -> rgb`` of the sample (used by kind ``material``).
    reference : callable
        BRDF of the white reference (used by kind ``spectralon``).
    trap : callable, optional
        ``f(wi, wo) -> rgb`` of the light trap's aperture (used by kind ``light_trap``;
        default a Lambertian of reflectance 1e-5).
    sample_size_mm : float
        Edge of the square sample.
    mix : ndarray, shape (C, 3), optional
        How the R, G, B of the material and the reference are seen in the camera's C
        channels (a filter wheel's bands: ``robogonio.rig.sim.spectra``); None: the
        camera's channels are R, G, B. The bulbs' intensity is given in the camera's
        channels.
    """

    kind: str
    material: object = None
    reference: object = None
    trap: object = None
    sample_size_mm: float = 100.0
    square_mm: float = Board.square_mm
    board_cols: int = Board.cols + 1  # squares: one more than inner corners
    board_rows: int = Board.rows + 1
    board_border_mm: float = 10.0
    mirror_size_mm: float = Mirror.size_mm
    mirror_reflectance: float = 0.9
    bulb_radius_mm: float = 4.0
    bulb_radiance: float = 2.0e3
    spheres: np.ndarray = field(default_factory=lambda: ARTIFACT_SPHERES.copy())
    surface_z_mm: float = 0.0
    mix: np.ndarray | None = None

    def __post_init__(self):
        kind_spec(self.kind)  # a known kind, or the kinds are named
        self.kind = Kind(self.kind)
        if self.kind == Kind.MATERIAL and self.material is None:
            raise ValueError("scene kind 'material' needs a material")
        if self.kind == Kind.SPECTRALON and self.reference is None:
            raise ValueError("scene kind 'spectralon' needs the reference BRDF")
        if self.trap is None:
            self.trap = lambertian(1e-5)

    def radiance(self, origin, rays, bulb, intensity, stray=0.0, key=None):
        """Radiance along rays, shape (n, C): one column per channel of ``intensity``.

        Parameters
        ----------
        origin : ndarray, shape (3,)
            Camera optical centre, sample frame, mm.
        rays : ndarray, shape (n, 3)
            Unit ray directions, sample frame.
        bulb : ndarray, shape (3,) or (n, 3), or None
            Position of the lit bulb (or the point of it each ray sees lit), sample frame,
            mm; None when all are off.
        intensity : ndarray, shape (C,)
            Radiant intensity of the lit bulb in the camera's channels (arbitrary units).
        stray : float or ndarray (C,)
            Uniform veiling radiance added to every ray while the bulb is lit.
        key : hashable, optional
            Names the camera's pose: the rays' hits, kept for the next call of the same key
            (each bulb of a stop sees the same surface points).
        """
        n = len(rays)
        intensity = np.asarray(intensity, float)
        out = np.zeros((n, len(intensity)))
        if bulb is None:
            return out
        if kind_spec(self.kind).on_stand:
            return self._stand(self._hits(origin, rays, key), bulb, intensity, out) + stray
        bulb = np.broadcast_to(np.asarray(bulb, float), (n, 3))
        if self.kind == Kind.ARTIFACT:
            t_sph, centre, _ = self._hit_spheres(origin, rays)
        else:
            t_sph = np.full(n, np.inf)
        with np.errstate(divide="ignore", invalid="ignore"):
            t_pl = np.where(rays[:, 2] < 0, -origin[2] / rays[:, 2], np.inf)  # the targets' plane
        plane = np.isfinite(t_pl) & (t_pl < t_sph)
        sph = np.isfinite(t_sph) & ~plane
        if plane.any():
            x = origin + t_pl[plane, None] * rays[plane]
            out[plane] = self._plane_radiance(x, origin, rays[plane], bulb[plane], intensity)
        if sph.any():
            x = origin + t_sph[sph, None] * rays[sph]
            r = x - centre[sph]
            nrm = r / np.sqrt(_dot(r, r))[:, None]
            out[sph] = _lambert(0.7, x, nrm, origin, bulb[sph], intensity)
        return out + stray

    def small_features(self, origin, rays, bulb, pixel_rad: float) -> np.ndarray:
        """Rays (n,) whose pixel may hold a feature smaller than a pixel, which the ray
        through its centre can miss: the lit bulb's image in the mirror, the bulb mirrored
        in the mirror's plane, within its angular radius and a pixel's width (``pixel_rad``,
        radians) of the ray, wherever the ray meets the plane.
        """
        need = np.zeros(len(rays), bool)
        if self.kind != Kind.MIRROR or bulb is None:
            return need
        to_img = np.asarray(bulb, float) * np.array([1.0, 1.0, -1.0]) - origin
        dist = np.sqrt(np.sum(to_img * to_img, axis=-1))
        u = to_img / np.expand_dims(dist, -1)
        along = rays @ u if u.ndim == 1 else _dot(rays, u)
        across = np.sqrt(np.clip(1.0 - along * along, 0.0, None))
        return (along > 0) & (across <= self.bulb_radius_mm / dist + 1.5 * pixel_rad)

    def _hits(self, origin, rays, key) -> dict:
        """Where the rays meet the stand's plane: the sample's points (``idx_in``, ``x_in``
        and their unit view directions ``wo_in``) and the stand's (``idx_out``, ``x_out``,
        ``seen_out``: those facing the camera); kept for the last ``key``.
        """
        if key is not None and getattr(self, "_hits_key", None) == key:
            return self._hits_value
        with np.errstate(divide="ignore", invalid="ignore"):
            t = np.where(rays[:, 2] < 0, (self.surface_z_mm - origin[2]) / rays[:, 2], np.inf)
        idx = np.flatnonzero(np.isfinite(t))
        x = origin + t[idx, None] * rays[idx]
        half = self.sample_size_mm / 2
        inside = (np.abs(x[:, 0]) <= half) & (np.abs(x[:, 1]) <= half)
        to_c = origin - x[inside]
        hits = {
            "idx_in": idx[inside], "x_in": x[inside],
            "wo_in": to_c / np.sqrt(_dot(to_c, to_c))[:, None],
            "idx_out": idx[~inside], "x_out": x[~inside],
            "seen_out": (origin[2] - x[~inside, 2]) > 0,
        }  # fmt: skip
        if key is not None:
            self._hits_key, self._hits_value = key, hits
        return hits

    def _stand(self, hits, bulb, intensity, out):
        """The sample's BRDF and the black stand around it, lit by ``bulb``, into ``out``."""
        bulb = np.asarray(bulb, float)
        per_ray = bulb.ndim == 2
        brdf = {Kind.MATERIAL: self.material, Kind.LIGHT_TRAP: self.trap}.get(
            self.kind, self.reference
        )
        if len(hits["idx_in"]):
            b = np.take(bulb, hits["idx_in"], axis=0) if per_ray else bulb  # take: 3x [idx]
            out[hits["idx_in"]] = _shade_at(brdf, hits["x_in"], hits["wo_in"], b, intensity,
                                            self.mix)  # fmt: skip
        if len(hits["idx_out"]):
            b = np.take(bulb, hits["idx_out"], axis=0) if per_ray else bulb
            to_b = b - hits["x_out"]
            d2 = _dot(to_b, to_b)
            cos_i = np.clip(to_b[:, 2] / np.sqrt(d2), 0.0, None)
            lit = np.where(hits["seen_out"], BLACK_ALBEDO / np.pi * cos_i / d2, 0.0)
            out[hits["idx_out"]] = lit[:, None] * intensity
        return out

    def _hit_spheres(self, origin, rays):
        c = np.column_stack([self.spheres[:, 0], self.spheres[:, 1], self.spheres[:, 2]])
        r = self.spheres[:, 3]
        oc = origin - c  # (m, 3)
        b = rays @ oc.T  # (n, m)
        cc = _dot(oc, oc) - r * r
        disc = b * b - cc
        with np.errstate(invalid="ignore"):
            t = -b - np.sqrt(disc)
        t = np.where((disc >= 0) & (t > 0), t, np.inf)
        k = np.argmin(t, axis=1)
        tk = t[np.arange(len(rays)), k]
        return tk, c[k], k

    def _plane_radiance(self, x, origin, rays, bulb, intensity):
        nrm = np.broadcast_to([0.0, 0.0, 1.0], x.shape)
        out = np.zeros((len(x), len(intensity)))
        if self.kind == Kind.CHECKERBOARD:
            w, h = self.board_cols * self.square_mm, self.board_rows * self.square_mm
            on = (np.abs(x[:, 0]) <= w / 2) & (np.abs(x[:, 1]) <= h / 2)
            i = np.floor((x[:, 0] + w / 2) / self.square_mm).astype(int)
            j = np.floor((x[:, 1] + h / 2) / self.square_mm).astype(int)
            white = on & ((i + j) % 2 == 0)
            e = self.board_border_mm
            paper = (np.abs(x[:, 0]) <= w / 2 + e) & (np.abs(x[:, 1]) <= h / 2 + e)
            white |= paper & ~on
            albedo = np.where(white, 0.8, np.where(on, 0.05, BLACK_ALBEDO))
            out[:] = _lambert(albedo[:, None], x, nrm, origin, bulb, intensity)
        elif self.kind == Kind.ARTIFACT:
            out[:] = _lambert(0.05, x, nrm, origin, bulb, intensity)
        elif self.kind == Kind.MIRROR:
            m = (np.abs(x[:, 0]) <= self.mirror_size_mm / 2) & (
                np.abs(x[:, 1]) <= self.mirror_size_mm / 2
            )
            out[~m] = _lambert(BLACK_ALBEDO, x[~m], nrm[~m], origin, bulb[~m], intensity)
            if m.any():
                refl = rays[m] * np.array([1.0, 1.0, -1.0])
                # Closest approach of the reflected ray to the bulb centre.
                v = bulb[m] - x[m]
                t = _dot(v, refl)
                d2 = _dot(v, v) - t * t
                seen = (t > 0) & (d2 <= self.bulb_radius_mm**2)
                glow = np.zeros((int(m.sum()), len(intensity)))
                glow[seen] = (
                    self.mirror_reflectance
                    * self.bulb_radiance
                    * intensity
                    / (np.max(intensity) + 1e-300)
                )
                out[m] = glow
        return out


def _lambert(albedo, x, nrm, origin, bulb, intensity):
    """Radiance of Lambertian points (n, 3) of normals ``nrm`` (n, 3)."""
    to_b = bulb - x
    d2 = _dot(to_b, to_b)
    wi = to_b / np.sqrt(d2)[:, None]
    cos_i = np.clip(_dot(wi, nrm), 0.0, None)
    to_c = origin - x
    visible = _dot(to_c, nrm) > 0
    a = np.asarray(albedo, float)
    return np.where(visible[:, None], a / np.pi * (cos_i / d2)[:, None] * intensity, 0.0)


def lambertian(reflectance: float):
    """``f(wi, wo) -> rgb`` of a grey Lambertian surface of ``reflectance``."""
    value = float(reflectance) / np.pi

    def f(wi, wo):
        return np.full((*np.shape(wi)[:-1], 3), value)

    return f


def _shade_at(brdf, x, wo, bulb, intensity, mix=None):
    """Radiance of points ``x`` on the sample plane seen along ``wo`` (unit, toward the
    camera) with a BRDF (R, G, B; seen through ``mix``), lit from ``bulb``.
    """
    to_b = bulb - x
    d2 = _dot(to_b, to_b)
    wi = to_b / np.sqrt(d2)[:, None]
    f = brdf(wi, wo)
    if mix is not None:
        f = f @ mix.T
    return f * (np.clip(wi[:, 2], 0.0, None) / d2)[:, None] * intensity
