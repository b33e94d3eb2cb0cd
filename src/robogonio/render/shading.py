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

__all__ = [
    "KEY_LIGHT",
    "TORUS",
    "environment_lights",
    "lit_from",
    "render",
    "surface",
    "tonemap",
    "torus_rotation",
]

#: The torus: its radii (R, r) and its axis's tilt toward the viewer, deg.
TORUS = (0.62, 0.3, 55.0)


def torus_rotation() -> np.ndarray:
    """The rotation (3, 3) from the torus's own frame (axis z) to the camera's:
    ``p_camera = rotation @ p_torus``.
    """
    tilt = np.radians(TORUS[2])
    c, s = np.cos(tilt), np.sin(tilt)
    return np.array([[1, 0, 0], [0, c, -s], [0, s, c]])


def surface(obj: str, size: int):
    """Normals (n, 3) of the visible points and their pixel mask (size, size), read-only
    (each object and size is traced once).
    """
    return _traced(obj, size)[:2]


@functools.lru_cache(maxsize=8)
def _traced(obj: str, size: int):
    """Normals, pixel mask and points (n, 3) of an object, read-only."""
    out = _surface(obj, size)
    for a in out:
        a.setflags(write=False)
    return out


def _torus_sdf(p):
    """The torus's signed distance at points ``p`` (n, 3), camera frame."""
    q = p @ torus_rotation()  # into the torus frame (axis z)
    a = np.hypot(q[:, 0], q[:, 1]) - TORUS[0]
    return np.hypot(a, q[:, 2]) - TORUS[1]


def _march(o, d, steps: int = 96, far: float = 4.0):
    """Sphere tracing of the torus from points ``o`` (n, 3) along ``d`` ((3,) or (n, 3)):
    the distance travelled (n,) and whether the ray hit.
    """
    d = np.broadcast_to(d, o.shape)
    t = np.zeros(len(o))
    alive = np.ones(len(o), bool)
    for _ in range(steps):
        idx = np.flatnonzero(alive)
        if not len(idx):
            break
        s = _torus_sdf(o[idx] + t[idx, None] * d[idx])
        t[idx] += s
        alive[idx[(s < 1e-5) | (t[idx] > far)]] = False
    return t, (np.abs(_torus_sdf(o + t[:, None] * d)) < 1e-3) & (t < far)


def lit_from(obj: str, size: int, d) -> np.ndarray:
    """Whether each visible point of ``obj`` (``surface``'s order) sees a distant light
    toward ``d`` (3,), camera frame: its normal faces it and nothing of the object is in
    the way (the sphere is convex; the torus shadows itself).
    """
    n, _, p = _traced(obj, size)
    d = np.asarray(d, float) / np.linalg.norm(d)
    lit = n @ d > 0
    if obj == "torus" and lit.any():
        # Leave the surface along the normal first, so the ray does not hit its own point.
        o = p[lit] + 2e-3 * n[lit]
        lit[np.flatnonzero(lit)[_march(o, d)[1]]] = False
    return lit


def _surface(obj: str, size: int):
    v, u = np.mgrid[0:size, 0:size].astype(float)
    x = (u + 0.5) / size * 2 - 1
    y = 1 - (v + 0.5) / size * 2
    if obj == "sphere":
        r2 = x * x + y * y
        mask = r2 < 1.0
        n = np.stack([x[mask], y[mask], np.sqrt(1 - r2[mask])], -1)
        return n, mask, n.copy()
    if obj == "torus":
        # The torus (``TORUS``) by sphere tracing from the view plane.
        o = np.stack([x.ravel(), y.ravel(), np.full(x.size, 2.0)], -1)
        d = np.array([0.0, 0.0, -1.0])
        t, hit = _march(o, d)
        p = o[hit] + t[hit, None] * d
        rot = torus_rotation()
        q = p @ rot
        rho = np.hypot(q[:, 0], q[:, 1])
        c = np.stack([q[:, 0] / rho * TORUS[0], q[:, 1] / rho * TORUS[0], np.zeros(len(q))], -1)
        nrm = (q - c) / np.linalg.norm(q - c, axis=1, keepdims=True)
        return nrm @ rot.T, hit.reshape(size, size), p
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
    brdf,
    obj: str = "sphere",
    size: int = 512,
    light: str = "point",
    light_dir=None,
    fill=0.0,
    shadows: bool = False,
):
    """Linear RGB image (size, size, 3) of ``obj`` shaded with ``brdf`` (0 outside).

    ``fill``: with the point light, a second one from the opposite side (mirrored through the
    view axis) at that fraction of the key's irradiance, so that the unlit side reads.
    ``shadows``: the torus shadows itself (``lit_from``), as in a renderer that traces
    shadow rays; off, each point sees every light its normal faces.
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
        if shadows:
            lit &= lit_from(obj, size, d)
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
