"""The cell's stray light, measured through a light trap and removed from the ratio.

Stray light (the enclosure's veiling radiance, the lens's flare) adds a radiance ``L`` to
the sample's and the reference's images alike while a bulb is lit. With ``L`` a fraction
``phi`` of a white diffuser's radiance at normal incidence under that bulb,
``L = phi E / pi`` (``E`` the bulb's irradiance at normal incidence), the ratio that
gives ``f`` carries

    ln f_measured - ln f = -ln(1 - phi / (pi cos_i f)) + ln(1 - phi / (pi cos_i f_ref))

to first order in ``L`` over each signal: a bias that grows as the sample darkens, and
that the scan's own material and reference images cannot tell from the sample's BRDF.

A light trap (a black cavity) in the sample's place shows ``L`` alone. A trap capture
reduced against the reference capture of the same (stop, bulb) is an apparent BRDF ``f_t``
(``rate_trap / rate_ref * f_ref``), and ``phi = pi cos_i f_t`` at that view: that is what
``fit_stray`` fits, per channel, over every trap capture. Its standard error comes from the
captures' own scatter: where the captures disagree beyond their noise (a flare that
depends on the bulb or the view), the spread between them is added to the mean's error, so
that ``std`` is the error of ``phi`` at a view the trap did not see. The trap's own
residual reflectance (a few 1e-5: ``[uncertainty] trap_reflectance``) adds to it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["MAX_SHARE", "MIN_TRAP_CAPTURES", "StrayFit", "fit_stray"]

#: The fewest trap captures a fit takes (per channel); with fewer the stated level stays.
MIN_TRAP_CAPTURES = 3
#: The largest share of a signal the correction removes as stray light: a fitted fraction
#: a little high would otherwise take all of a dark sample's signal (``ln`` of nothing).
#: Near it the term (``StrayFit.term``) grows as ``1 / (1 - share)``: such a value is
#: mostly stray light, and its uncertainty says so.
MAX_SHARE = 0.9


@dataclass(frozen=True)
class StrayFit:
    """The stray light's fitted fraction ``fraction`` (C,) of a white diffuser's radiance at
    normal incidence, its standard error ``std`` (C,) at any view, the trap captures it
    rests on, the chi-square per degree of freedom of their scatter (C,) and the spread
    between views beyond their noise (C,; zero where they agree). A fit read back from a
    calibration file has only the first two (``captures`` 0, the others None).
    """

    fraction: np.ndarray
    std: np.ndarray
    captures: int = 0
    chi2_per_dof: np.ndarray | None = None
    spread: np.ndarray | None = None

    def __post_init__(self):
        f, u = np.atleast_1d(np.asarray(self.fraction, float)), np.atleast_1d(self.std)
        if f.shape != np.shape(u) or not np.all(np.isfinite(f)) or not np.all(u >= 0):
            raise ValueError(
                f"a stray-light fit needs a finite fraction and a std >= 0 per channel, got "
                f"{self.fraction!r} and {self.std!r}"
            )
        object.__setattr__(self, "fraction", f)
        object.__setattr__(self, "std", np.asarray(u, float))

    def shares(self, values, f_ref, cos_i) -> tuple[np.ndarray, np.ndarray]:
        """The stray light's share of the material's and the reference's signals (each
        (n, C)) at samples of ``values`` (n, C) and ``f_ref`` (n, C), ``cos_i`` (n,);
        at most ``MAX_SHARE``.
        """
        scale = self.fraction / (np.pi * np.clip(np.asarray(cos_i, float), 1e-3, 1))[:, None]
        with np.errstate(divide="ignore", invalid="ignore"):
            xm, xr = scale / np.asarray(values, float), scale / np.asarray(f_ref, float)
        return np.clip(xm, 0, MAX_SHARE), np.clip(xr, 0, MAX_SHARE)

    def correction(self, values, f_ref, cos_i) -> np.ndarray:
        """What the stray light adds to ``ln f`` (n, C) at these samples (``shares``)."""
        xm, xr = self.shares(values, f_ref, cos_i)
        return -np.log1p(-xm) + np.log1p(-xr)

    def term(self, values, f_ref, cos_i) -> np.ndarray:
        """The correction's standard uncertainty (n, C): the size of ``loading``."""
        return np.abs(self.loading(values, f_ref, cos_i))

    def loading(self, values, f_ref, cos_i) -> np.ndarray:
        """The change of ``ln f`` (n, C) per standard uncertainty of the fitted fraction:
        ``std`` through the correction's derivative in the fraction, ``(1 / (pi cos_i f)) /
        (1 - x_m) - (1 / (pi cos_i f_ref)) / (1 - x_r)`` (``x``: the shares), which is
        ``(1/f - 1/f_ref) / (pi cos_i)`` where stray light is a small share of both signals.
        One error for every sample, each its own loading: two samples lit from different
        heights differ by it.
        """
        xm, xr = self.shares(values, f_ref, cos_i)
        c = np.pi * np.clip(np.asarray(cos_i, float), 1e-3, 1)[:, None]
        with np.errstate(divide="ignore", invalid="ignore"):
            d = 1 / (c * np.asarray(values, float) * (1 - xm)) - 1 / (
                c * np.asarray(f_ref, float) * (1 - xr)
            )
        return self.std * d

    def to_dict(self) -> dict:
        """The fit as JSON-ready values (``stray.json``, the reduction's report)."""
        out = {
            "stray_fraction": [float(f"{v:.4g}") for v in self.fraction],
            "stray_std": [float(f"{v:.3g}") for v in self.std],
        }
        if self.captures:
            out["captures"] = self.captures
        if self.chi2_per_dof is not None:
            out["chi2_per_dof"] = [round(float(v), 3) for v in self.chi2_per_dof]
        if self.spread is not None:
            out["spread"] = [float(f"{v:.3g}") for v in self.spread]
        return out


def fit_stray(values, rel_unc, cos_i, trap_reflectance: float = 0.0) -> StrayFit | None:
    """The stray light's fraction from trap captures: their apparent BRDF ``values`` (m, C)
    against the reference (NaN where a channel is invalid), its relative uncertainty
    ``rel_unc`` (m, C), and the light's cosine ``cos_i`` (m,) at each; ``trap_reflectance``:
    the trap's residual reflectance (a standard uncertainty, added to ``std``). Per channel,
    each capture's ``phi = pi cos_i f_t`` is weighed by its inverse variance with the spread
    between views beyond their noise (a random-effects mean); ``std`` is that mean's error
    and the spread together: the error at a view the trap did not see. None when a channel
    has fewer than ``MIN_TRAP_CAPTURES`` captures.
    """
    f = np.atleast_2d(np.asarray(values, float))
    u = np.atleast_2d(np.asarray(rel_unc, float))
    ci = np.asarray(cos_i, float).reshape(-1)
    if f.shape != u.shape or len(ci) != len(f):
        raise ValueError(
            f"the trap's values {f.shape}, uncertainties {u.shape} and cosines {ci.shape} "
            "must describe the same captures"
        )
    phi = np.pi * ci[:, None] * f
    sd = np.abs(phi) * u
    ok = np.isfinite(phi) & np.isfinite(sd) & (sd > 0) & (ci[:, None] > 0)
    n = ok.sum(axis=0)
    if len(f) == 0 or int(n.min()) < MIN_TRAP_CAPTURES:
        return None
    w = np.where(ok, 1.0 / np.where(ok, sd, 1.0) ** 2, 0.0)
    y = np.where(ok, phi, 0.0)
    mean = np.sum(w * y, axis=0) / np.sum(w, axis=0)
    q = np.sum(w * (y - mean) ** 2, axis=0)
    chi2 = q / (n - 1)
    # The spread of phi between views beyond their noise (DerSimonian and Laird's moment
    # estimate), and the mean weighed with it: what a view the trap did not see may differ
    # by is that spread and the mean's own error together.
    scale = np.sum(w, axis=0) - np.sum(w * w, axis=0) / np.sum(w, axis=0)
    tau2 = np.maximum(q - (n - 1), 0.0) / np.where(scale > 0, scale, np.inf)
    wr = np.where(ok, 1.0 / (np.where(ok, sd, 1.0) ** 2 + tau2), 0.0)
    mean = np.sum(wr * y, axis=0) / np.sum(wr, axis=0)
    std = np.sqrt(1.0 / np.sum(wr, axis=0) + tau2 + float(trap_reflectance) ** 2)
    return StrayFit(fraction=mean, std=std, captures=int(n.min()), chi2_per_dof=chi2,
                    spread=np.sqrt(tau2))  # fmt: skip
