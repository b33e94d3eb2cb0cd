"""The adaptive parameterisation of an isotropic BRDF (Dupuy and Jakob 2018), on the CPU:
the tables an RGL ``.bsdf`` file holds, and their evaluation as a renderer reads them.

Coordinates, as the file's readers use them: an elevation ``theta`` is ``u = sqrt(theta /
(pi / 2))``, an azimuth ``phi`` is ``v = (phi + pi) / (2 pi)``; a microfacet normal's
azimuth is taken from the incident direction's (isotropy). For ``N`` incident elevations
(``theta_i``, radians):

- ``ndf`` (2, n): the microfacet distribution ``D(theta_m)`` at ``u = k / (n - 1)`` (both
  rows alike: it does not depend on the azimuth), from the retro-reflection ``f(h, h)`` by
  the power iteration ``D <- 4 f(h, h) cos(theta_h) sigma(h)`` (Dupuy, Heitz, Iehl, Poulin
  and Ostromoukhov 2015), normalised so that ``integral D cos = 1``;
- ``sigma`` (2, n): the projected area ``sigma(w) = integral max(0, w . m) D(m) dm``;
- ``vndf`` (1, N, ny, nx): per ``theta_i`` the density over ``(u_m, v_m)`` of the visible
  normals ``max(0, wi . m) D(m) / sigma(wi)``, times the Jacobian ``2 pi^2 u sin(theta_m)``;
- ``values`` (1, N, C, ny, nx): on the grid of the VNDF warp's sample space (the unit square
  that the warp of ``Warp`` maps to ``(u_m, v_m)``), the BRDF times ``cos(theta_o)`` over the
  VNDF's density ``D(m) / (4 sigma(wi))``, per channel (the file's ``jacobian`` flag);
- ``luminance`` (1, N, ny, nx): the values' luminance, the density the sample space is
  sampled by.

``Warp`` is the continuous marginal-conditional inversion of a bilinearly interpolated
density, with its inverse: where a direction pair lies in the values' grid.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = [
    "RGLTables",
    "Warp",
    "bilinear",
    "build_tables",
    "evaluate",
    "ndf_from_retroreflection",
    "projected_area",
]

#: Rec. 709 luminance of R, G, B; other channels are weighed alike.
LUMA_RGB = (0.2126, 0.7152, 0.0722)
#: Points of the quadrature over the normals' elevation (in u) of ``projected_area``.
QUADRATURE = 1024
#: The NDF's floor, relative to its peak: where the retro-reflection is black, sampling
#: still reaches (and the values stay finite).
NDF_FLOOR = 1e-4


def theta2u(theta):
    return np.sqrt(np.clip(theta, 0, None) / (np.pi / 2))


def u2theta(u):
    return np.square(u) * (np.pi / 2)


def phi2u(phi):
    return (phi + np.pi) / (2 * np.pi)


def u2phi(u):
    return (2 * u - 1) * np.pi


def bilinear(table, pos) -> np.ndarray:
    """A table (h, w) on the unit square's grid, interpolated at ``pos`` (n, 2) = (x, y)."""
    t = np.asarray(table, float)
    h, w = t.shape
    p = np.clip(np.asarray(pos, float), 0, 1) * [w - 1, h - 1]
    i = np.minimum(p.astype(int), [w - 2, h - 2])
    fx, fy = (p - i).T
    v00, v10 = t[i[:, 1], i[:, 0]], t[i[:, 1], i[:, 0] + 1]
    v01, v11 = t[i[:, 1] + 1, i[:, 0]], t[i[:, 1] + 1, i[:, 0] + 1]
    return (v00 * (1 - fx) + v10 * fx) * (1 - fy) + (v01 * (1 - fx) + v11 * fx) * fy


def _segment_sample(s, inv_width, v0, v1):
    """The position in a segment of a linear density ``v0 -> v1`` where its integral is s."""
    non_const = np.abs(v0 - v1) > 1e-4 * (v0 + v1)
    div = np.where(non_const, v0 - v1, v0 + v1)
    s = s * 2 * inv_width
    s = np.where(non_const, v0 - np.sqrt(np.clip(v0 * v0 + s * (v1 - v0), 0, None)), s)
    return np.where(div != 0, s / np.where(div != 0, div, 1), s)


def _segment_invert(x, width, v0, v1):
    return x * (v0 + (v1 - v0) * 0.5 * x) * width


class Warp:
    """The marginal-conditional warp of densities (S, h, w) on the unit square's grid, one
    per slice, bilinearly interpolated in (x, y) and linearly between neighbouring slices:
    ``sample`` maps the unit square to the density's domain, ``invert`` back.
    """

    def __init__(self, data):
        d = np.asarray(data, float)
        self.slices, self.h, self.w = d.shape
        cond = np.cumsum(0.5 / (self.w - 1) * (d[..., :-1] + d[..., 1:]), axis=-1)
        tot = cond[..., -1]
        marg = np.cumsum(0.5 / (self.h - 1) * (tot[:, :-1] + tot[:, 1:]), axis=-1)
        norm = 1.0 / marg[:, -1]
        self.data = d * norm[:, None, None]
        self.cond = cond * norm[:, None, None]
        self.marg = marg * norm[:, None]

    def _at(self, table, k, t, *index):
        """``table`` at ``index`` interpolated between slices ``k`` and ``k + 1`` by ``t``."""
        k1 = np.minimum(k + 1, self.slices - 1)
        return table[(k, *index)] * (1 - t) + table[(k1, *index)] * t

    def sample(self, s, k=None, t=None):
        """Points (n, 2) of the domain, and the density there, of unit-square points s."""
        s = np.clip(np.asarray(s, float), np.finfo(np.float32).eps, 1 - 1e-7)
        n = len(s)
        k = np.zeros(n, int) if k is None else np.asarray(k)
        t = np.zeros(n) if t is None else np.asarray(t, float)
        marg = self._at(self.marg, k[:, None], t[:, None], np.arange(self.h - 1)[None])
        row = np.minimum((marg < s[:, 1:2]).sum(axis=1), self.h - 2)
        y = s[:, 1] - np.where(row > 0, marg[np.arange(n), np.maximum(row - 1, 0)], 0.0)
        r0 = self._at(self.cond, k, t, row, self.w - 2)
        r1 = self._at(self.cond, k, t, row + 1, self.w - 2)
        y = _segment_sample(y, self.h - 1, r0, r1)
        x = s[:, 0] * (r0 + (r1 - r0) * y)
        cols = np.arange(self.w - 1)[None]
        c0 = self._at(self.cond, k[:, None], t[:, None], row[:, None], cols)
        c1 = self._at(self.cond, k[:, None], t[:, None], row[:, None] + 1, cols)
        cond = c0 + (c1 - c0) * y[:, None]
        col = np.minimum((cond < x[:, None]).sum(axis=1), self.w - 2)
        x = x - np.where(col > 0, cond[np.arange(n), np.maximum(col - 1, 0)], 0.0)
        d0 = (
            self._at(self.data, k, t, row, col) * (1 - y)
            + self._at(self.data, k, t, row + 1, col) * y
        )
        d1 = (self._at(self.data, k, t, row, col + 1) * (1 - y)
              + self._at(self.data, k, t, row + 1, col + 1) * y)  # fmt: skip
        x = _segment_sample(x, self.w - 1, d0, d1)
        out = np.stack([(col + x) / (self.w - 1), (row + y) / (self.h - 1)], -1)
        return out, d0 + (d1 - d0) * x

    def invert(self, p, k=None, t=None):
        """Unit-square points (n, 2), and the density, of domain points p: ``sample``'s
        inverse.
        """
        p = np.clip(np.asarray(p, float), 0, 1)
        n = len(p)
        k = np.zeros(n, int) if k is None else np.asarray(k)
        t = np.zeros(n) if t is None else np.asarray(t, float)
        q = p * [self.w - 1, self.h - 1]
        pos = np.minimum(q.astype(int), [self.w - 2, self.h - 2])
        fx, fy = (q - pos).T
        col, row = pos.T
        c0 = (
            self._at(self.data, k, t, row, col) * (1 - fy)
            + self._at(self.data, k, t, row + 1, col) * fy
        )
        c1 = (self._at(self.data, k, t, row, col + 1) * (1 - fy)
              + self._at(self.data, k, t, row + 1, col + 1) * fy)  # fmt: skip
        pdf = c0 + (c1 - c0) * fx
        x = _segment_invert(fx, 1.0 / (self.w - 1), c0, c1)
        prev = np.maximum(col - 1, 0)
        before = (
            self._at(self.cond, k, t, row, prev) * (1 - fy)
            + self._at(self.cond, k, t, row + 1, prev) * fy
        )
        x = x + np.where(col > 0, before, 0.0)
        r0 = self._at(self.cond, k, t, row, self.w - 2)
        r1 = self._at(self.cond, k, t, row + 1, self.w - 2)
        x = x / (r0 + (r1 - r0) * fy)
        y = _segment_invert(fy, 1.0 / (self.h - 1), r0, r1)
        y = y + np.where(row > 0, self._at(self.marg, k, t, np.maximum(row - 1, 0)), 0.0)
        return np.stack([x, y], -1), pdf


def projected_area(ndf, theta) -> np.ndarray:
    """``sigma(theta)`` (m,): the projected area ``integral max(0, w . m) D(m) dm`` of the
    normals of ``D`` (n,) at ``u = k / (n - 1)`` seen from elevations ``theta`` (m,).
    The azimuth is integrated in closed form, the elevation by the trapezoid rule in u.
    """
    u = np.linspace(0, 1, QUADRATURE)
    tm = u2theta(u)
    d = np.interp(u, np.linspace(0, 1, len(ndf)), ndf)
    tw = np.asarray(theta, float)[:, None]
    a = np.sin(tw) * np.sin(tm)
    b = np.cos(tw) * np.cos(tm)
    with np.errstate(divide="ignore", invalid="ignore"):
        phi0 = np.where(a > 0, np.arccos(np.clip(-b / a, -1, 1)), np.where(b > 0, np.pi, 0.0))
    g = 2 * (a * np.sin(phi0) + b * phi0)  # integral over the azimuth of max(0, w . m)
    integrand = g * d * np.sin(tm) * np.pi * u  # d theta = pi u du
    return np.trapezoid(integrand, u, axis=1)


def _normalised(ndf) -> np.ndarray:
    """``D`` scaled so that ``2 pi integral D cos sin d theta = 1``."""
    u = np.linspace(0, 1, QUADRATURE)
    tm = u2theta(u)
    d = np.interp(u, np.linspace(0, 1, len(ndf)), ndf)
    return ndf / np.trapezoid(2 * np.pi * d * np.cos(tm) * np.sin(tm) * np.pi * u, u)


def ndf_from_retroreflection(retro, iterations: int = 8) -> np.ndarray:
    """``D`` (n,) at ``u = k / (n - 1)`` from the retro-reflection ``f(h, h)`` (n,) at those
    elevations, by the power iteration ``D <- 4 f(h, h) cos(theta_h) sigma(h)``, normalised;
    floored at ``NDF_FLOOR`` of its peak.
    """
    retro = np.asarray(retro, float)
    if not (np.all(np.isfinite(retro)) and np.any(retro > 0)):
        raise ValueError("the BRDF is black (or not finite) in retro-reflection: no NDF")
    theta = u2theta(np.linspace(0, 1, len(retro)))
    d = _normalised(np.ones_like(retro))
    for _ in range(int(iterations)):
        d = _normalised(4 * retro * np.cos(theta) * projected_area(d, theta))
    return _normalised(np.maximum(d, NDF_FLOOR * d.max()))


@dataclass(frozen=True)
class RGLTables:
    """The tables of an isotropic RGL file (module docstring), with its channels."""

    theta_i: np.ndarray  # (N,) radians
    ndf: np.ndarray  # (2, n)
    sigma: np.ndarray  # (2, n)
    vndf: np.ndarray  # (1, N, ny, nx)
    values: np.ndarray  # (1, N, C, ny, nx)
    luminance: np.ndarray  # (1, N, ny, nx)
    channels: object  # robogonio.channels.Channels


def _luma(channels) -> np.ndarray:
    c = len(channels)
    return np.array(LUMA_RGB) if channels.is_rgb else np.full(c, 1.0 / c)


def _unit(theta, phi) -> np.ndarray:
    st = np.sin(theta)
    return np.stack([st * np.cos(phi), st * np.sin(phi), np.cos(theta)], -1)


def _vndf_slice(ndf, sigma, theta_i, nx: int, ny: int) -> np.ndarray:
    """The visible normals' density (ny, nx) over (u_m, v_m) seen from ``theta_i``."""
    ux, vy = np.meshgrid(np.linspace(0, 1, nx), np.linspace(0, 1, ny))
    tm = u2theta(ux)
    m = _unit(tm, u2phi(vy))
    wi = _unit(np.float64(theta_i), 0.0)
    d = np.interp(ux, np.linspace(0, 1, ndf.shape[1]), ndf[0])
    return np.clip(m @ wi, 0, None) * d / sigma * 2 * np.pi**2 * ux * np.sin(tm)


def build_tables(brdf, channels, theta_i, n_ndf: int = 64, grid: tuple = (96, 96)) -> RGLTables:
    """The tables of ``brdf`` (``f(wi, wo) -> (n, C)``, 1/sr, isotropic) at the incident
    elevations ``theta_i`` (radians): NDF and projected area on ``n_ndf`` elevations, VNDF
    and values on ``grid`` (ny, nx) per elevation.
    """
    c, (ny, nx) = len(channels), grid
    th = u2theta(np.linspace(0, 1, n_ndf))
    h = _unit(th, 0.0)
    retro = np.asarray(brdf(h, h), float) @ _luma(channels)
    d = ndf_from_retroreflection(retro)
    ndf = np.stack([d, d]).astype(np.float32)
    sig = projected_area(d, th)
    sigma = np.stack([sig, sig]).astype(np.float32)
    theta_i = np.asarray(theta_i, float)
    vndf = np.zeros((1, len(theta_i), ny, nx))
    values = np.zeros((1, len(theta_i), c, ny, nx))
    sx, sy = np.meshgrid(np.linspace(0, 1, nx), np.linspace(0, 1, ny))
    s = np.column_stack([sx.ravel(), sy.ravel()])
    for n, ti in enumerate(theta_i):
        sig_i = float(bilinear(sigma, [[theta2u(ti), 0.5]])[0])
        vndf[0, n] = _vndf_slice(ndf, sig_i, ti, nx, ny)
        um, _ = Warp(vndf[0, n][None]).sample(s)
        m = _unit(u2theta(um[:, 0]), u2phi(um[:, 1]))
        wi = np.broadcast_to(_unit(np.float64(ti), 0.0), m.shape)
        wo = 2 * np.sum(wi * m, axis=1, keepdims=True) * m - wi
        f = np.where(wo[:, 2:] > 0, np.asarray(brdf(wi, wo), float), 0.0)
        pdf = bilinear(ndf, um) / (4 * sig_i)
        v = f * np.clip(wo[:, 2:], 0, None) / pdf[:, None]
        values[0, n] = v.T.reshape(c, ny, nx)
    lum = np.einsum("aicyx,c->aiyx", values, _luma(channels))
    return RGLTables(theta_i.astype(np.float32), ndf, sigma, vndf.astype(np.float32),
                     values.astype(np.float32), np.clip(lum, 0, None).astype(np.float32),
                     channels)  # fmt: skip


def _elevation(w) -> np.ndarray:
    """The elevation of unit vectors, stably near the pole (as the file's readers take it)."""
    dist = np.sqrt(w[:, 0] ** 2 + w[:, 1] ** 2 + (w[:, 2] - 1) ** 2)
    return 2 * np.arcsin(np.clip(0.5 * dist, -1, 1))


def evaluate(t: RGLTables, wi, wo) -> np.ndarray:
    """The BRDF (n, C), 1/sr, that the tables give at direction pairs (n, 3): the reader's
    path (the VNDF warp inverted to the values' grid, interpolated, times the VNDF's
    density); 0 where either direction is below the horizon.
    """
    wi, wo = np.atleast_2d(np.asarray(wi, float)), np.atleast_2d(np.asarray(wo, float))
    ok = (wi[:, 2] > 0) & (wo[:, 2] > 0)
    m = wi + wo
    m = m / np.linalg.norm(m, axis=1, keepdims=True)
    ti, pi_ = _elevation(wi), np.arctan2(wi[:, 1], wi[:, 0])
    tm, pm = _elevation(m), np.arctan2(m[:, 1], m[:, 0])
    v = phi2u(pm - pi_)
    um = np.stack([theta2u(tm), v - np.floor(v)], -1)
    nodes = np.asarray(t.theta_i, float)
    k = np.clip(np.searchsorted(nodes, ti, side="right") - 1, 0, max(len(nodes) - 2, 0))
    w = np.clip((ti - nodes[k]) / (nodes[np.minimum(k + 1, len(nodes) - 1)] - nodes[k] + 1e-30),
                0, 1) if len(nodes) > 1 else np.zeros(len(ti))  # fmt: skip
    s, _ = Warp(t.vndf[0]).invert(um, k, w)
    out = np.empty((len(wi), len(t.channels)))
    k1 = np.minimum(k + 1, len(nodes) - 1)
    for c in range(len(t.channels)):
        a = _bilinear_slices(t.values[0, :, c], s, k)
        b = _bilinear_slices(t.values[0, :, c], s, k1)
        out[:, c] = a * (1 - w) + b * w
    pdf = bilinear(t.ndf, um) / (4 * bilinear(t.sigma, np.stack([theta2u(ti), phi2u(pi_)], -1)))
    with np.errstate(divide="ignore", invalid="ignore"):
        f = out * (pdf / wo[:, 2])[:, None]
    return np.where(ok[:, None], np.nan_to_num(f), 0.0)


def _bilinear_slices(tables, pos, k) -> np.ndarray:
    """``bilinear`` of ``tables[k[j]]`` at ``pos[j]``, for each j."""
    out = np.empty(len(pos))
    for kk in np.unique(k):
        sel = k == kk
        out[sel] = bilinear(tables[kk], pos[sel])
    return out
