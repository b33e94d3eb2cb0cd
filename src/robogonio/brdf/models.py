"""Ground-truth materials as BRDF callables ``f(wi, wo) -> rgb`` in 1/sr.

Every material takes unit directions ``wi``, ``wo`` of shape (..., 3) in the
local frame (z the surface normal) and returns (..., 3) RGB values, zero where
either direction is at or below the horizon.

- ``Lambertian(albedo)``: ``albedo / pi``.
- ``RoughPlastic``: Lambertian base under a GGX dielectric coat.
- ``RoughConductor``: GGX microfacets with a Schlick Fresnel of RGB F0.
- ``NeuralBRDF``: a neural fit of a real measured BRDF (the shipped
  ``merl/*`` and ``rgl/*`` materials), evaluated with numpy.
- ``spectralon()``: a smooth fit of real PTFE measurements (near-Lambertian,
  falling off at grazing angles), the white reference's truth.

The files behind them (the shipped neural fits, a lab's own ``.h5`` fits and MERL
``.binary`` files) are read by ``robogonio.io.materials``, whose ``load_material(spec)``
resolves a material's name or path.
"""

from __future__ import annotations

import functools
import gzip
from dataclasses import dataclass, field
from importlib import resources

import numpy as np

from robogonio.frames import cartesian_from_spherical

__all__ = [
    "Lambertian",
    "NeuralBRDF",
    "PolynomialBRDF",
    "RoughConductor",
    "RoughPlastic",
    "spectralon",
]


def _cos(w):
    return np.asarray(w, float)[..., 2]


def _above(wi, wo):
    return (_cos(wi) > 0) & (_cos(wo) > 0)


@dataclass(frozen=True)
class Lambertian:
    """Ideal diffuse reflector, ``f = albedo / pi``."""

    albedo: tuple = (0.8, 0.8, 0.8)
    name: str = "lambertian"

    def __call__(self, wi, wo):
        """Lambertian: ``albedo / pi``."""
        m = _above(wi, wo)[..., None]
        return np.where(m, np.asarray(self.albedo) / np.pi, 0.0)


def _ggx_d(cos_h, alpha):
    a2 = alpha * alpha
    c2 = cos_h * cos_h
    return a2 / (np.pi * (c2 * (a2 - 1.0) + 1.0) ** 2)


def _smith_g1(cos_v, alpha):
    c2 = np.clip(cos_v * cos_v, 1e-12, 1.0)
    return 2.0 / (1.0 + np.sqrt(1.0 + alpha * alpha * (1.0 - c2) / c2))


def _microfacet(wi, wo, alpha):
    """GGX D * G / (4 cos_i cos_o) and the cosine of wi to the half vector."""
    wi, wo = np.asarray(wi, float), np.asarray(wo, float)
    h = wi + wo
    h = h / np.maximum(np.linalg.norm(h, axis=-1, keepdims=True), 1e-12)
    ci, co = np.maximum(_cos(wi), 1e-9), np.maximum(_cos(wo), 1e-9)
    d = _ggx_d(h[..., 2], alpha)
    g = _smith_g1(ci, alpha) * _smith_g1(co, alpha)
    cd = np.clip(np.sum(wi * h, axis=-1), 0.0, 1.0)
    return d * g / (4.0 * ci * co), cd


@dataclass(frozen=True)
class RoughConductor:
    """GGX conductor; ``f0`` is the RGB reflectance at normal incidence (gold by default)."""

    f0: tuple = (1.0, 0.71, 0.29)
    alpha: float = 0.15
    name: str = "conductor"

    def __call__(self, wi, wo):
        """Rough conductor: GGX microfacets, Schlick Fresnel."""
        spec, cd = _microfacet(wi, wo, self.alpha)
        f0 = np.asarray(self.f0)
        fres = f0 + (1.0 - f0) * (1.0 - cd[..., None]) ** 5
        return np.where(_above(wi, wo)[..., None], spec[..., None] * fres, 0.0)


@dataclass(frozen=True)
class RoughPlastic:
    """Lambertian base (``albedo``) under a GGX dielectric coat (index ``ior``)."""

    albedo: tuple = (0.6, 0.1, 0.08)
    alpha: float = 0.1
    ior: float = 1.5
    name: str = "plastic"

    def __call__(self, wi, wo):
        """Rough plastic: a Lambertian base under a GGX coat."""
        spec, cd = _microfacet(wi, wo, self.alpha)
        f0 = ((self.ior - 1) / (self.ior + 1)) ** 2
        fres = f0 + (1 - f0) * (1 - cd) ** 5
        fi = f0 + (1 - f0) * (1 - np.clip(_cos(wi), 0, 1)) ** 5
        fo = f0 + (1 - f0) * (1 - np.clip(_cos(wo), 0, 1)) ** 5
        diffuse = np.asarray(self.albedo) / np.pi * ((1 - fi) * (1 - fo))[..., None]
        out = diffuse + (spec * fres)[..., None]
        return np.where(_above(wi, wo)[..., None], out, 0.0)


#: Rows of a neural fit's network evaluated at once: its layers' arrays stay in the cache.
NETWORK_BLOCK = 32768


@dataclass(frozen=True)
class NeuralBRDF:
    """A neural fit of a measured BRDF: 6 -> 21 -> 21 -> 3 with ReLU, then ``exp(y) - 1``.

    Input is the Rusinkiewicz half vector rotated to ``phi_h = 0`` and the difference
    vector, ``(sin th, 0, cos th, sin td cos pd, sin td sin pd, cos td)``, in the fits' own
    convention (``robogonio.brdf.coords``: ``wi`` turned by ``-phi_h`` about z, then by
    ``-theta_h`` about y), ``phi_d`` over the whole circle as the fits were trained. The
    network is not symmetric under ``phi_d -> phi_d + pi`` (light and view swapped), so the
    material is the mean of the two (``at_angles``): one continuous, reciprocal function.
    Folding ``phi_d`` into [0, pi) instead made every material jump where ``phi_d`` crosses
    0 = pi, which every in-plane configuration does (up to 43 % on paper_blue).
    """

    weights: tuple = field(repr=False)
    name: str = "neural"

    @staticmethod
    def features(theta_h, theta_d, phi_d) -> np.ndarray:
        """The network's input (..., 6) at Rusinkiewicz angles (``phi_d`` as given)."""
        th, td = np.asarray(theta_h, float), np.asarray(theta_d, float)
        pd = np.asarray(phi_d, float)
        return np.stack(
            [
                np.sin(th),
                np.zeros_like(th),
                np.cos(th),
                np.sin(td) * np.cos(pd),
                np.sin(td) * np.sin(pd),
                np.cos(td),
            ],
            axis=-1,
        )

    @staticmethod
    def reciprocal_features(theta_h, theta_d, phi_d) -> tuple[np.ndarray, np.ndarray]:
        """The inputs at ``phi_d`` and at ``phi_d + pi`` (light and view swapped)."""
        pd = np.asarray(phi_d, float)
        return (NeuralBRDF.features(theta_h, theta_d, pd),
                NeuralBRDF.features(theta_h, theta_d, pd + np.pi))  # fmt: skip

    def network(self, x) -> np.ndarray:
        """RGB values (..., 3), 1/sr, of the network at inputs ``x`` (..., 6) (``features``),
        evaluated in place in blocks of ``NETWORK_BLOCK`` rows (the same values, twice as
        fast as whole arrays).
        """
        k1, b1, k2, b2, k3, b3 = self.weights
        x = np.asarray(x, float)
        flat = x.reshape(-1, x.shape[-1])
        out = np.empty((len(flat), np.shape(b3)[-1]))
        for i in range(0, len(flat), NETWORK_BLOCK):
            y = flat[i : i + NETWORK_BLOCK] @ k1
            y += b1
            np.maximum(y, 0.0, out=y)
            y = y @ k2
            y += b2
            np.maximum(y, 0.0, out=y)
            o = y @ k3
            o += b3
            np.expm1(o, out=o)
            np.maximum(o, 0.0, out=o)
            out[i : i + NETWORK_BLOCK] = o
        return out.reshape(*x.shape[:-1], out.shape[-1])

    def at_angles(self, theta_h, theta_d, phi_d) -> np.ndarray:
        """The material (..., 3) at Rusinkiewicz angles: the network's mean at ``phi_d`` and
        ``phi_d + pi``.
        """
        a, b = self.reciprocal_features(theta_h, theta_d, phi_d)
        return 0.5 * (self.network(a) + self.network(b))

    @staticmethod
    def vector_features(wi, wo) -> tuple[np.ndarray, np.ndarray]:
        """``reciprocal_features`` of direction pairs, from the vectors: the half vector's
        ``(sin th, 0, cos th)`` and the unit difference vector ``d`` itself (its angles'
        sines and cosines are its components; ``phi_d + pi`` is ``(-dx, -dy, dz)``), with
        no angle computed (``robogonio.brdf.coords``' convention, ``phi_h = 0`` where
        ``sin th = 0``).
        """
        wi, wo = np.asarray(wi, float), np.asarray(wo, float)
        h = wi + wo
        n = np.sqrt(np.sum(h * h, axis=-1, keepdims=True))
        h = np.where(n > 1e-12, h / np.where(n > 1e-12, n, 1.0), np.array([0.0, 0.0, 1.0]))
        st = np.hypot(h[..., 0], h[..., 1])
        ct = np.clip(h[..., 2], -1.0, 1.0)
        safe = np.where(st > 0, st, 1.0)
        cp, sp = np.where(st > 0, h[..., 0] / safe, 1.0), np.where(st > 0, h[..., 1] / safe, 0.0)
        vx = cp * wi[..., 0] + sp * wi[..., 1]  # R_z(-phi_h) wi, then R_y(-theta_h)
        dy = cp * wi[..., 1] - sp * wi[..., 0]
        dx = ct * vx - st * wi[..., 2]
        dz = st * vx + ct * wi[..., 2]
        a = np.stack([st, np.zeros_like(st), ct, dx, dy, dz], axis=-1)
        b = a.copy()
        b[..., 3:5] *= -1.0
        return a, b

    def __call__(self, wi, wo):
        """The material at the direction pairs' Rusinkiewicz angles (``at_angles``, its
        inputs computed from the vectors: ``vector_features``).
        """
        a, b = self.vector_features(wi, wo)
        f = 0.5 * (self.network(a) + self.network(b))
        return np.where(_above(wi, wo)[..., None], f, 0.0)


def _features(wi, wo):
    """Reciprocal features of a direction pair for ``PolynomialBRDF``, shape (..., 10).

    With ``a = cos i + cos o``, ``b = cos i cos o``, ``s`` the cosine between
    ``wo`` and the mirror direction of ``wi`` and ``g = 1 - b``: a quadratic in
    ``a`` and ``b`` (the diffuse part and its fall-off) and a forward lobe
    ``s^k g`` (k = 1, 2, 4, 8) that vanishes at normal incidence and viewing.
    """
    ci, co = _cos(wi), _cos(wo)
    mirror = np.asarray(wi, float) * np.array([-1.0, -1.0, 1.0])
    s = np.sum(mirror * np.asarray(wo, float), axis=-1)
    a, b = ci + co, ci * co
    g = 1.0 - b
    one = np.ones_like(a)
    return np.stack([one, a, b, a * a, b * b, a * b, s * g, s**2 * g, s**4 * g, s**8 * g], -1)


@dataclass(frozen=True)
class PolynomialBRDF:
    """A smooth reciprocal fit ``f = features(wi, wo) @ coef`` per channel (see ``_features``).

    Attributes
    ----------
    coef : ndarray, shape (10, 3)
    rms : ndarray, shape (3,)
        RMS residual of the fit to its data, 1/sr.
    """

    coef: np.ndarray = field(repr=False)
    rms: np.ndarray = field(default_factory=lambda: np.zeros(3))
    name: str = "polynomial"

    def __call__(self, wi, wo):
        """The fit at direction pairs; zero where either is below the horizon."""
        out = _features(wi, wo) @ self.coef
        return np.where(_above(wi, wo)[..., None], np.maximum(out, 0.0), 0.0)


def _ptfe_table() -> np.ndarray:
    ref = resources.files("robogonio") / "data" / "ptfe_brdf.csv.gz"
    with ref.open("rb") as raw, gzip.open(raw, "rt") as f:
        return np.loadtxt(f, delimiter=",", comments="#")


def ptfe_directions(table):
    """``wi``, ``wo`` (n, 3) of PTFE table rows (incidence angles are signed in the data)."""
    ti, pi_, tr, pr = (np.radians(table[:, k]) for k in (1, 2, 3, 4))
    wi = cartesian_from_spherical(1.0, np.abs(ti), pi_ + np.where(ti < 0, np.pi, 0.0))
    wo = cartesian_from_spherical(1.0, tr, pr)
    return wi, wo


#: The wavelengths, nm, at which the PTFE model stands for a colour camera's R, G and B.
RGB_WAVELENGTHS_NM = (633.0, 532.0, 460.0)
#: The wavelengths of the PTFE measurements, nm.
PTFE_WAVELENGTHS_NM = (351.0, 532.0, 633.0, 1064.0)


@functools.lru_cache(maxsize=8)
def _ptfe_fits() -> dict:
    """Per measured wavelength (nm): the least-squares ``_features`` fit of ``f_r11`` and its
    rms residual.
    """
    t = _ptfe_table()
    fits = {}
    for lam in PTFE_WAVELENGTHS_NM:
        sel = np.isclose(t[:, 0], lam / 1000)
        wi, wo = ptfe_directions(t[sel])
        X, y = _features(wi, wo), t[sel, 5]
        c, *_ = np.linalg.lstsq(X, y, rcond=None)
        fits[lam] = (c, float(np.sqrt(np.mean((X @ c - y) ** 2))))
    return fits


@functools.lru_cache(maxsize=8)
def spectralon(wavelengths_nm: tuple | None = None) -> PolynomialBRDF:
    """The white reference's truth: a fit of real sintered-PTFE measurements, one channel
    per wavelength (default ``RGB_WAVELENGTHS_NM``: R, G, B).

    At each measured wavelength (351, 532, 633 and 1064 nm), a least-squares fit of
    ``_features`` to the measured ``f_r11``; between them, linear in wavelength (633 nm for
    red, 532 nm for green, blue at 460 nm between 351 and 532 nm). Near 1/pi at normal
    incidence, with the measured departures at grazing angles. The residual is kept in
    ``rms``. A wavelength outside the measurements is refused.
    """
    lams = RGB_WAVELENGTHS_NM if wavelengths_nm is None else tuple(map(float, wavelengths_nm))
    lo, hi = PTFE_WAVELENGTHS_NM[0], PTFE_WAVELENGTHS_NM[-1]
    out = [lam for lam in lams if not lo <= lam <= hi]
    if out:
        raise ValueError(
            f"the reference's PTFE measurements span {lo:g} to {hi:g} nm: no model at {out} nm"
        )
    fits = _ptfe_fits()
    nodes = np.array(PTFE_WAVELENGTHS_NM)
    coefs, rms = [], []
    for lam in lams:
        k = int(np.clip(np.searchsorted(nodes, lam) - 1, 0, len(nodes) - 2))
        w = (lam - nodes[k]) / (nodes[k + 1] - nodes[k])
        (c0, r0), (c1, r1) = fits[nodes[k]], fits[nodes[k + 1]]
        coefs.append((1 - w) * c0 + w * c1)
        rms.append((1 - w) * r0 + w * r1)
    return PolynomialBRDF(coef=np.stack(coefs, -1), rms=np.array(rms), name="spectralon")
