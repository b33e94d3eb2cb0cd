"""The sensor's departure from a linear response, from the scan's own bracketed frames.

A capture whose region is taken at two exposures measures the same radiance twice: with a
linear sensor the two rates (signal per second) agree. With a response
``S = s (1 + a (s / range - 1/2))`` (``a``: the departure across the range, as
``[uncertainty] nonlinearity`` bounds it) the longer exposure's rate exceeds the shorter's by
``a`` times the difference of their levels, to first order:

    r_long / r_short - 1 = a (L_long - L_short)

``fit_linearity`` fits ``a`` by weighted least squares to every such pair of the material's
and the reference's sessions (``RoiSignal.brackets``: the frames that a dark channel's
bracket and the reference scan's linearity frames give: ``ExposurePolicy.linearity_frames``),
one ``a`` for every channel. Its standard error is scaled by the chi-square per degree of
freedom of the pairs' own estimates where that exceeds one (a response of another shape, or
pairs noisier than their model says, or errors two frames share in every channel). A rate
at level ``L`` reads ``1 + a (L - 1/2)`` times its linear value, so the ratio of two signals
at levels ``L_m`` and ``L_r`` carries ``a (L_m - L_r)`` in ``ln f``: the reduction removes
it, and the budget keeps ``std (L_m - L_r)``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["MIN_PAIRS", "MIN_SPAN", "LinearityFit", "fit_linearity"]

#: The fewest pairs of frames a fit takes; with fewer the stated bound stays.
MIN_PAIRS = 8
#: A pair whose levels differ by less than this fraction of the range says little of ``a``
#: (and its first-order model least): left out.
MIN_SPAN = 0.05


@dataclass(frozen=True)
class LinearityFit:
    """The response's fitted departure from linear ``coefficient`` (``a``), its standard
    error ``std``, the pairs of frames it rests on (``pairs``; ``channels``: their channels
    used) and the chi-square per degree of freedom of the pairs' own estimates.
    """

    coefficient: float
    std: float
    pairs: int
    channels: int
    chi2_per_dof: float

    def correction(self, level_m, level_r) -> np.ndarray:
        """What the departure adds to ``ln f`` of a ratio of signals at these levels."""
        return self.coefficient * (np.asarray(level_m, float) - np.asarray(level_r, float))

    def to_dict(self) -> dict:
        """The fit as JSON-ready values (the reduction's report)."""
        return {
            "coefficient": round(self.coefficient, 7),
            "std": round(self.std, 7),
            "pairs": self.pairs,
            "channels": self.channels,
            "chi2_per_dof": round(self.chi2_per_dof, 3),
        }


def fit_linearity(brackets) -> LinearityFit | None:
    """The response's departure from linear from ``brackets``: arrays (k, C, 4) of
    ``RoiSignal.brackets`` (levels shorter and longer, rate ratio minus one, its variance),
    any number of them. Each pair of frames gives its own estimate from its channels; the
    fit is their weighted mean, its standard error scaled by their chi-square per degree of
    freedom where that exceeds one: what two frames share in every channel (the black
    level's drift, the bulb's flicker) then counts once, not once a channel. None with
    fewer than ``MIN_PAIRS`` pairs.
    """
    rows = [np.asarray(b, float).reshape(-1, np.shape(b)[-2], 4) for b in brackets if np.size(b)]
    if not rows:
        return None
    lo, hi, dev, var = np.moveaxis(np.concatenate(rows), -1, 0)  # each (pairs, C)
    span = hi - lo
    ok = np.isfinite(lo + hi + dev + var) & (var > 0) & (np.abs(span) >= MIN_SPAN)
    w = np.where(ok, 1.0 / np.where(ok, var, 1.0), 0.0)
    x, y = np.where(ok, span, 0.0), np.where(ok, dev, 0.0)
    info = np.sum(w * x * x, axis=1)  # each pair's information on a
    used = info > 0
    if int(used.sum()) < MIN_PAIRS:
        return None
    own = np.sum(w * x * y, axis=1)[used] / info[used]
    info = info[used]
    a = float(np.sum(info * own) / np.sum(info))
    chi2 = float(np.sum(info * (own - a) ** 2)) / (len(own) - 1)
    std = float(np.sqrt(max(chi2, 1.0) / np.sum(info)))
    return LinearityFit(coefficient=a, std=std, pairs=len(own), channels=int(ok[used].sum()),
                        chi2_per_dof=chi2)  # fmt: skip
