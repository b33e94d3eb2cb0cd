"""Renderings of a BRDF on simple objects (paper Fig. 9), vectorised numpy.

An orthographic camera looks down -z at an object centred at the origin; each
visible point has a normal, and the BRDF is evaluated in the point's local
frame (normal as z; any tangent, the BRDFs being isotropic). Two lightings:

- ``point``: one distant light of unit irradiance from ``light_dir``;
- ``environment``: a sky of ``n_env`` fixed directions over the upper
  hemisphere (a blue zenith fading to a warm horizon) plus a ground bounce,
  summed with their solid-angle weights.

Objects: ``sphere`` (analytic) and ``torus`` (sphere tracing of its distance
function). ``brdf`` is any callable ``f(wi, wo) -> rgb`` on (n, 3) arrays,
a ``MerlBRDF`` of a filled cube included.
"""

from __future__ import annotations

import functools

import numpy as np

__all__ = ["KEY_LIGHT", "environment_lights", "render", "surface", "tonemap"]


@functools.lru_cache(maxsize=8)
def surface(obj: str, size: int):
    """Normals (n, 3) of the visible points and their pixel mask (size, size), read-only
    (each object and size is traced once).
    """
    n, mask = _surface(obj, size)
    n.setflags(write=False)
    mask.setflags(write=False)
    return n, mask


def _surface(obj: str, size: int):
    v, u = np.mgrid[0:size, 0:size].astype(float)
    x = (u + 0.5) / size * 2 - 1
    y = 1 - (v + 0.5) / size * 2
    if obj == "sphere":
        r2 = x * x + y * y
        mask = r2 < 1.0
        n = np.stack([x[mask], y[mask], np.sqrt(1 - r2[mask])], -1)
        return n, mask
    if obj == "torus":
        # Torus of radii (R, r) about an axis tilted toward the viewer, by sphere tracing.
        R, r = 0.62, 0.3
        tilt = np.radians(55.0)
        rot = np.array(
            [[1, 0, 0], [0, np.cos(tilt), -np.sin(tilt)], [0, np.sin(tilt), np.cos(tilt)]]
        )
        o = np.stack([x.ravel(), y.ravel(), np.full(x.size, 2.0)], -1)
        d = np.array([0.0, 0.0, -1.0])
        t = np.zeros(len(o))
        alive = np.ones(len(o), bool)

        def sdf(p):
            q = p @ rot  # into the torus frame (axis z)
            a = np.hypot(q[:, 0], q[:, 1]) - R
            return np.hypot(a, q[:, 2]) - r

        for _ in range(96):
            p = o[alive] + t[alive, None] * d
            s = sdf(p)
            t[alive] += s
            done = s < 1e-5
            far = t[alive] > 4.0
            idx = np.flatnonzero(alive)
            alive[idx[done | far]] = False
        p = o + t[:, None] * d
        hit = (np.abs(sdf(p)) < 1e-3) & (t < 4.0)
        q = p[hit] @ rot
        rho = np.hypot(q[:, 0], q[:, 1])
        c = np.stack([q[:, 0] / rho * R, q[:, 1] / rho * R, np.zeros(len(q))], -1)
        nrm = (q - c) / np.linalg.norm(q - c, axis=1, keepdims=True)
        return nrm @ rot.T, hit.reshape(size, size)
    raise ValueError(f"object must be 'sphere' or 'torus', got {obj!r}")


def _frames(n):
    """A tangent, a bitangent and the normal (each (m, 3)) of normals ``n`` (m, 3)."""
    a = np.where(np.abs(n[:, :1]) < 0.9, [[1.0, 0, 0]], [[0.0, 1, 0]])
    t = np.cross(a, n)
    t /= np.linalg.norm(t, axis=1, keepdims=True)
    return t, np.cross(n, t), n


def _in_frames(frames, w):
    """``w`` (3,) or (m, 3) in the local ``frames`` (``_frames``)."""
    t, b, n = frames
    w = np.broadcast_to(w, n.shape)
    return np.stack([np.sum(w * t, 1), np.sum(w * b, 1), np.sum(w * n, 1)], -1)


def environment_lights(n_env: int = 48):
    """Directions (m, 3) and RGB radiance times solid angle (m, 3) of the sky and ground."""
    g = np.random.default_rng(7)
    z = g.uniform(0, 1, n_env)
    phi = g.uniform(0, 2 * np.pi, n_env)
    s = np.sqrt(1 - z * z)
    up = np.stack([s * np.cos(phi), s * np.sin(phi), z], -1)
    sky = z[:, None] * np.array([0.45, 0.6, 1.0]) + (1 - z[:, None]) * np.array([1.0, 0.85, 0.65])
    w = 2 * np.pi / n_env
    down = up * [1, 1, -1]
    ground = np.full((n_env, 3), 0.25) * [0.6, 0.55, 0.5]
    dirs = np.concatenate([up, down]) @ _view_tilt().T
    return dirs, np.concatenate([sky, ground]) * w


def _view_tilt():
    """The environment's up axis as seen by the camera (looking down -z): tilted by 60 deg."""
    a = np.radians(-60.0)
    return np.array([[1, 0, 0], [0, np.cos(a), -np.sin(a)], [0, np.sin(a), np.cos(a)]])


#: The point lighting's key light (toward the light, camera frame: upper left, in front).
KEY_LIGHT = (-0.5, 0.6, 0.62)


def render(
    brdf, obj: str = "sphere", size: int = 512, light: str = "point", light_dir=None, fill=0.0
):
    """Linear RGB image (size, size, 3) of ``obj`` shaded with ``brdf`` (0 outside).

    ``fill``: with the point light, a second one from the opposite side (mirrored through the
    view axis) at that fraction of the key's irradiance, so that the unlit side reads.
    """
    n, mask = surface(obj, size)
    frames = _frames(n)
    wo = _in_frames(frames, np.array([0.0, 0.0, 1.0]))
    img = np.zeros((size, size, 3))
    acc = np.zeros((len(n), 3))
    if light == "point":
        ld = np.asarray(light_dir if light_dir is not None else KEY_LIGHT, float)
        ld = ld / np.linalg.norm(ld)
        dirs, rad = ld[None], np.ones((1, 3))
        if fill > 0:
            dirs = np.stack([ld, ld * [-1.0, -1.0, 1.0]])
            rad = np.array([[1.0] * 3, [fill] * 3])
    elif light == "environment":
        dirs, rad = environment_lights()
    else:
        raise ValueError(f"light must be 'point' or 'environment', got {light!r}")
    for d, L in zip(dirs, rad, strict=True):
        wi = _in_frames(frames, d)
        lit = (wi[:, 2] > 0) & (wo[:, 2] > 0)
        if lit.any():
            f = np.nan_to_num(np.asarray(brdf(wi[lit], wo[lit]), float), nan=0.0)
            acc[lit] += np.clip(f, 0, None) * wi[lit, 2:3] * L
    img[mask] = acc
    return img


def tonemap(img, white: float | None = None) -> np.ndarray:
    """8-bit sRGB-like image: exposure to ``white`` (default the 99th percentile), Reinhard,
    gamma 2.2.
    """
    x = np.asarray(img, float)
    if white is None:
        lit = x[x.max(axis=-1) > 0]
        white = float(np.percentile(lit, 99)) if len(lit) else 1.0
    y = x / max(white, 1e-12)
    y = y * (1 + y / 4.0) / (1 + y)
    return (np.clip(y, 0, 1) ** (1 / 2.2) * 255 + 0.5).astype(np.uint8)
