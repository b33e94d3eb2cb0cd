"""Analytic models fitted to a measured BRDF, as renderers and material formats take them.

Each model is a ``FitModel``: its parameters (name, lower and upper bound, default) and its
BRDF ``f(params, wi, wo) -> (n, 3)``, 1/sr, isotropic:

- ``lambert_ggx``: a Lambertian ``kd`` plus a GGX microfacet lobe (height-correlated Smith
  masking) with Schlick's Fresnel from ``ks`` at normal incidence;
- ``cook_torrance``: a Lambertian ``kd`` plus Cook and Torrance's lobe (Beckmann
  distribution of slope rms ``m``, V-cavity masking), Schlick's Fresnel from ``ks``;
- ``ashikhmin_shirley``: Ashikhmin and Shirley's isotropic model (exponent ``n``, specular
  ``rs``, diffuse ``rd``), its coupled diffuse term included;
- ``principled``: the principled BSDF as Mitsuba 3's ``principled`` evaluates it without
  sheen, clearcoat, transmission or tint (``base_color``, ``metallic``, ``roughness``,
  ``specular``): Burley's 2015 diffuse with its retro-reflection, weighted ``1 - metallic``,
  and a GGX lobe of ``alpha = max(roughness^2, 0.001)`` with separable Smith masking whose
  Fresnel is ``(1 - metallic)`` times the exact dielectric one at the index of refraction
  ``2 / (1 - sqrt(0.08 specular)) - 1`` plus ``metallic`` times Schlick's from
  ``base_color``; so a fit renders in Mitsuba as it was fitted;
- ``gltf``: glTF 2.0's metallic-roughness material (``base_color``, ``metallic``,
  ``roughness``): the same lobe with ``F0 = lerp(0.04, base_color, metallic)`` over a
  Lambertian ``(1 - F)(1 - metallic) base_color``.

The error fitted and reported is the cosine-weighted log error, as the project's cube
log-RMSE: the rms over directions of ``ln((f c + 0.001) / (f_meas c + 0.001))``, ``c = cos
theta_i cos theta_o`` (Ngan, Durand and Matusik 2005 fit a like measure), at cells of the
measured cube drawn uniformly among those with both elevations under 80 deg.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from robogonio.registry import Registry

__all__ = ["FIT_MODELS", "Fit", "FitModel", "fit_brdf", "fit_cells", "fit_error", "register_model"]

#: The log error's offset (as the cube log-RMSE's).
LOG_EPS = 1e-3
#: Directions fitted: both elevations under this, deg.
MAX_THETA_DEG = 80.0
#: Cells drawn from the cube to fit at.
FIT_CELLS = 20_000


@dataclass(frozen=True)
class FitModel:
    """An analytic model: its parameters ``(name, lower, upper, start)`` (an RGB one is
    three, ``_r, _g, _b``), its BRDF ``brdf(p: dict, wi, wo) -> (n, 3)`` and its doc.
    """

    name: str
    parameters: tuple
    brdf: Callable
    doc: str

    def unpack(self, x) -> dict:
        """The parameters of a vector in the model's order."""
        return dict(zip((p[0] for p in self.parameters), map(float, x), strict=True))

    def __call__(self, params: dict, wi, wo) -> np.ndarray:
        """The model's BRDF (n, 3), 1/sr, with ``params`` at direction pairs (n, 3)."""
        return self.brdf(params, np.asarray(wi, float), np.asarray(wo, float))


#: The models, by name.
FIT_MODELS: Registry = Registry("fit model")


def register_model(model: FitModel) -> FitModel:
    """Add a model (its name must be new); returns it."""
    return FIT_MODELS.register(model)


def _rgb(name, lo, hi, start) -> tuple:
    return tuple((f"{name}_{c}", lo, hi, start) for c in "rgb")


def _col(p: dict, name: str) -> np.ndarray:
    return np.array([p[f"{name}_{c}"] for c in "rgb"])


def _geometry(wi, wo):
    h = wi + wo
    h = h / np.maximum(np.linalg.norm(h, axis=-1, keepdims=True), 1e-12)
    ci, co = np.clip(wi[..., 2], 1e-6, 1), np.clip(wo[..., 2], 1e-6, 1)
    return h, ci, co, np.clip(h[..., 2], 0, 1), np.clip(np.sum(wi * h, axis=-1), 0, 1)


def _schlick(f0, c):
    return f0 + (1 - f0) * (1 - c[..., None]) ** 5


def _ggx(ch, alpha):
    a2 = alpha * alpha
    return a2 / (np.pi * (ch * ch * (a2 - 1) + 1) ** 2)


def _smith_lambda(c, alpha):
    t2 = (1 - c * c) / (c * c)
    return (-1 + np.sqrt(1 + alpha * alpha * t2)) / 2


def _ggx_lobe(ci, co, ch, alpha):
    """GGX's ``D G2 / (4 ci co)`` with height-correlated Smith masking."""
    g2 = 1 / (1 + _smith_lambda(ci, alpha) + _smith_lambda(co, alpha))
    return _ggx(ch, alpha) * g2 / (4 * ci * co)


def _lambert_ggx(p, wi, wo):
    _, ci, co, ch, cd = _geometry(wi, wo)
    spec = _ggx_lobe(ci, co, ch, p["alpha"])[..., None] * _schlick(_col(p, "ks"), cd)
    return _col(p, "kd") / np.pi + spec


def _cook_torrance(p, wi, wo):
    _, ci, co, ch, cd = _geometry(wi, wo)
    m2 = p["m"] ** 2
    ch = np.clip(ch, 1e-6, 1)
    d = np.exp((ch * ch - 1) / (m2 * ch * ch)) / (np.pi * m2 * ch**4)
    g = np.minimum(
        1, np.minimum(2 * ch * co / np.maximum(cd, 1e-6), 2 * ch * ci / np.maximum(cd, 1e-6))
    )
    spec = (d * g / (4 * ci * co))[..., None] * _schlick(_col(p, "ks"), cd)
    return _col(p, "kd") / np.pi + spec


def _ashikhmin_shirley(p, wi, wo):
    _, ci, co, ch, cd = _geometry(wi, wo)
    n, rs, rd = p["n"], _col(p, "rs"), _col(p, "rd")
    spec = (n + 1) / (8 * np.pi) * ch**n / (np.maximum(cd, 1e-6) * np.maximum(ci, co))
    diff = (
        (28 / (23 * np.pi))
        * rd
        * (1 - rs)
        * ((1 - (1 - ci / 2) ** 5) * (1 - (1 - co / 2) ** 5))[..., None]
    )
    return diff + spec[..., None] * _schlick(rs, cd)


def _metal_rough(p, wi, wo, f0_dielectric):
    """The lobe and Fresnel of a metallic-roughness model, and its base colour."""
    _, ci, co, ch, cd = _geometry(wi, wo)
    base, metal = _col(p, "base_color"), p["metallic"]
    alpha = max(p["roughness"] ** 2, 1e-4)
    f0 = f0_dielectric * (1 - metal) + base * metal
    fres = _schlick(f0, cd)
    return _ggx_lobe(ci, co, ch, alpha)[..., None] * fres, fres, base, metal, (ci, co, cd)


def _fresnel_dielectric(c, eta):
    """Unpolarised Fresnel reflectance from outside a dielectric of index ``eta`` at the
    incidence cosine ``c``.
    """
    ct = np.sqrt(np.clip(1 - (1 - c * c) / (eta * eta), 0, 1))
    a_s = (c - eta * ct) / np.maximum(c + eta * ct, 1e-12)
    a_p = (ct - eta * c) / np.maximum(ct + eta * c, 1e-12)
    return 0.5 * (a_s * a_s + a_p * a_p)


def _smith_g1(c, alpha):
    """Smith's GGX masking of one direction of cosine ``c`` (separable form)."""
    t2 = (1 - c * c) / (c * c)
    return 2 / (1 + np.sqrt(1 + alpha * alpha * t2))


def _principled(p, wi, wo):
    _, ci, co, ch, cd = _geometry(wi, wo)
    base, metal, rough = _col(p, "base_color"), p["metallic"], p["roughness"]
    alpha = max(rough * rough, 1e-3)
    eta = 2 / (1 - np.sqrt(0.08 * p["specular"])) - 1
    fres = (1 - metal) * _fresnel_dielectric(cd, eta)[..., None] + metal * _schlick(base, cd)
    lobe = _ggx(ch, alpha) * _smith_g1(ci, alpha) * _smith_g1(co, alpha) / (4 * ci * co)
    fi, fo = (1 - ci) ** 5, (1 - co) ** 5
    rr = 2 * rough * cd * cd
    diffuse = (1 - fi / 2) * (1 - fo / 2) + rr * (fo + fi + fo * fi * (rr - 1))
    return (1 - metal) * base / np.pi * diffuse[..., None] + lobe[..., None] * fres


def _gltf(p, wi, wo):
    spec, fres, base, metal, _ = _metal_rough(p, wi, wo, 0.04)
    return (1 - fres) * (1 - metal) * base / np.pi + spec


register_model(FitModel("lambert_ggx", (*_rgb("kd", 0, 1, 0.3), *_rgb("ks", 0, 1, 0.05),
                                        ("alpha", 0.002, 1.0, 0.2)),
                        _lambert_ggx, "Lambert + GGX, Schlick's Fresnel"))  # fmt: skip
register_model(FitModel("cook_torrance", (*_rgb("kd", 0, 1, 0.3), *_rgb("ks", 0, 1, 0.05),
                                          ("m", 0.005, 1.0, 0.2)),
                        _cook_torrance, "Lambert + Cook-Torrance (Beckmann)"))  # fmt: skip
register_model(FitModel("ashikhmin_shirley", (*_rgb("rd", 0, 1, 0.3), *_rgb("rs", 0, 1, 0.05),
                                              ("n", 1.0, 1e5, 50.0)),
                        _ashikhmin_shirley, "Ashikhmin-Shirley (isotropic)"))  # fmt: skip
register_model(FitModel("principled", (*_rgb("base_color", 0, 1, 0.3), ("metallic", 0, 1, 0.1),
                                       ("roughness", 0.03, 1, 0.4), ("specular", 0, 1, 0.5)),
                        _principled, "principled (Mitsuba 3's, no sheen or coat)"))  # fmt: skip
register_model(FitModel("gltf", (*_rgb("base_color", 0, 1, 0.3), ("metallic", 0, 1, 0.1),
                                 ("roughness", 0.03, 1, 0.4)),
                        _gltf, "glTF 2.0 metallic-roughness"))  # fmt: skip


def fit_cells(cube, n: int = FIT_CELLS, seed: int = 0):
    """``wi``, ``wo`` (n, 3) and the measured values (n, 3) at cells of a cube drawn
    uniformly among those holding a value with both elevations under ``MAX_THETA_DEG``.
    """
    from robogonio.brdf.nearest import cell_directions

    flat, x6 = cell_directions()
    x6 = np.asarray(x6, float)
    v = np.asarray(cube, float).reshape(-1, np.shape(cube)[-1])[flat]
    lim = np.cos(np.radians(MAX_THETA_DEG))
    ok = np.isfinite(v).all(axis=1) & (v >= 0).all(axis=1) & (x6[:, 2] > lim) & (x6[:, 5] > lim)
    idx = np.flatnonzero(ok)
    if len(idx) < 100:
        raise ValueError(
            f"the cube holds {len(idx)} values under {MAX_THETA_DEG:g} deg: too few to fit"
        )
    pick = np.random.default_rng(seed).choice(idx, min(n, len(idx)), replace=False)
    return x6[pick, :3], x6[pick, 3:], v[pick]


def _residuals(f, meas, wi, wo) -> np.ndarray:
    c = (wi[:, 2] * wo[:, 2])[:, None]
    return (np.log(np.clip(f, 0, None) * c + LOG_EPS) - np.log(meas * c + LOG_EPS)).ravel()


def fit_error(model: FitModel, params: dict, wi, wo, meas) -> list:
    """The cosine-weighted log error per channel (module docstring) of a fit."""
    r = _residuals(model(params, wi, wo), meas, wi, wo).reshape(-1, 3)
    return [float(np.sqrt(np.mean(r[:, c] ** 2))) for c in range(3)]


@dataclass(frozen=True)
class Fit:
    """A fitted model: its parameters, its log error per channel and the time it took."""

    model: str
    parameters: dict
    log_error: list
    seconds: float

    def to_dict(self) -> dict:
        """JSON-ready."""
        return {"model": self.model, "parameters": self.parameters,
                "log_error": self.log_error, "seconds": self.seconds}  # fmt: skip


def fit_brdf(cube, model: str, seed: int = 0, cells: int = FIT_CELLS) -> Fit:
    """``model`` fitted to a cube (90, 90, 180, 3) by least squares on the log error at
    ``cells`` of its cells, from the model's start and from starts of other roughness; the
    best kept.
    """
    from scipy.optimize import least_squares

    m = FIT_MODELS.lookup(model)
    if np.shape(cube)[-1] != 3:
        raise ValueError(f"the models are R, G, B: a cube of {np.shape(cube)[-1]} channels")
    t0 = time.perf_counter()
    wi, wo, meas = fit_cells(cube, cells, seed)
    lo = np.array([p[1] for p in m.parameters])
    hi = np.array([p[2] for p in m.parameters])
    best = None
    for scale in (1.0, 0.25, 2.5):
        x0 = np.clip([p[3] * (scale if p[0] in ("alpha", "m", "roughness") else
                              (1 / scale if p[0] == "n" else 1.0)) for p in m.parameters],
                     lo + 1e-9, hi - 1e-9)  # fmt: skip
        r = least_squares(lambda x: _residuals(m(m.unpack(x), wi, wo), meas, wi, wo), x0,
                          bounds=(lo, hi), x_scale="jac", max_nfev=200)  # fmt: skip
        if best is None or r.cost < best.cost:
            best = r
    params = m.unpack(best.x)
    err = fit_error(m, params, wi, wo, meas)
    return Fit(m.name, params, err, round(time.perf_counter() - t0, 2))
