"""The samples' uncertainty checked on the data themselves, without the truth.

A scan measures many isotropic configurations more than once: the zenith bulb seen from
every stop of one elevation, a configuration and its reciprocal (light and view swapped),
the same configuration from two stops that the grid's symmetry maps onto each other. Two
such samples differ by the errors they do not share, and the budget says how large those
are: the random terms (``robogonio.brdf.budget.RANDOM``), the stop's pose terms when the
stops differ, the bulb's when the bulbs differ. What they share (the certificate, stray
light, the sensor's non-linearity, the surface height, the region's averaging over the
same configuration) cancels, and no check of this kind can see it.

For each such pair and channel, ``z = (ln f_1 - ln f_2) / sqrt(u_1^2 + u_2^2)`` over the
unshared terms; their ``chi2 / dof`` (with its p-value for independent pairs) and a robust
ratio ``sqrt(median(z^2) / 0.455)`` (1 where the stated levels are right; 0.455 is the
median of a chi-square of one degree of freedom) are reported per region and overall. A
region whose robust ratio exceeds ``FLAG_RATIO`` is flagged: the stated levels are too
small for what the data show (one under ``1 / FLAG_RATIO`` is reported as conservative).
Pairs that share a sample or a stop are not independent, so the p-value is a guide and the
flag rests on the robust ratio, whose false-alarm and detection rates are measured on
synthetic repeats (``tests/brdf/test_consistency.py``) and on the twin
(``benchmarks/bench_mismatch.py``).
"""

from __future__ import annotations

import numpy as np

from robogonio.brdf.budget import RANDOM, isotropic_q, regions

__all__ = [
    "BULB_FLAG_Z",
    "FLAG_RATIO",
    "PAIR_TOL_Q",
    "bulb_agreement",
    "consistency",
    "repeated_pairs",
]

#: Two samples measure the same configuration when their isotropic coordinates
#: ``(cos_i, cos_o, wi . wo)`` (or the reciprocal's) lie within this distance.
PAIR_TOL_Q = 0.003
#: The robust ratio above which a region's stated levels are called too small.
FLAG_RATIO = 1.3
#: Fewest pairs a region needs for a verdict.
MIN_PAIRS = 20
#: Median of a chi-square of one degree of freedom.
CHI2_1_MEDIAN = 0.4549364
#: A bulb whose samples' offset from the other bulbs' is this many of its standard errors
#: (in one channel or more) is flagged.
BULB_FLAG_Z = 4.0
#: Fewest samples with other bulbs' around them a bulb needs for a verdict.
MIN_BULB_PAIRS = 10


def repeated_pairs(wi, wo, tol: float = PAIR_TOL_Q) -> np.ndarray:
    """Index pairs (m, 2) of samples that measure the same isotropic configuration, or each
    other's reciprocal, within ``tol`` in ``(cos_i, cos_o, wi . wo)``.
    """
    from scipy.spatial import cKDTree

    q = isotropic_q(wi, wo)
    fin = np.flatnonzero(np.isfinite(q).all(axis=1))
    if len(fin) < 2:
        return np.zeros((0, 2), int)
    t = cKDTree(q[fin])
    same = t.query_pairs(tol, output_type="ndarray")
    rec = np.array(list(t.sparse_distance_matrix(cKDTree(q[fin][:, [1, 0, 2]]), tol).keys()))
    rec = rec.reshape(-1, 2).astype(int)
    pairs = np.concatenate([same.reshape(-1, 2).astype(int), np.sort(rec, axis=1)])
    pairs = pairs[pairs[:, 0] != pairs[:, 1]]
    return fin[np.unique(pairs, axis=0)] if len(pairs) else np.zeros((0, 2), int)


def _unshared_var(terms, i, j, stop, light) -> np.ndarray:
    """(m, 3) the variance of ``ln f_i - ln f_j`` from the terms the two do not share."""
    var = sum(terms[t][i] ** 2 + terms[t][j] ** 2 for t in RANDOM)
    other_stop = (stop[i] != stop[j])[:, None]
    for t in ("camera_direction", "roi_position"):
        var = var + other_stop * (terms[t][i] ** 2 + terms[t][j] ** 2)
    other_bulb = (light[i] != light[j])[:, None]
    return var + other_bulb * (terms["bulb_direction"][i] ** 2 + terms["bulb_direction"][j] ** 2)


def _verdict(z: np.ndarray) -> dict:
    from scipy.stats import chi2

    z = z[np.isfinite(z)]
    if len(z) < MIN_PAIRS:
        return {"pairs": len(z), "verdict": "too few pairs"}
    c2 = float(np.sum(z**2))
    ratio = float(np.sqrt(np.median(z**2) / CHI2_1_MEDIAN))
    return {
        "pairs": len(z),
        "chi2_per_dof": round(c2 / len(z), 4),
        "p_value": float(chi2.sf(c2, len(z))),
        "robust_ratio": round(ratio, 4),
        "verdict": "stated levels too small"
        if ratio > FLAG_RATIO
        else "stated levels larger than the scatter"
        if ratio < 1 / FLAG_RATIO
        else "consistent",
    }


def consistency(samples, tol: float = PAIR_TOL_Q) -> dict:
    """The check of the samples' stated uncertainty on their repeated configurations (see
    the module's description): per region and overall, JSON-ready, with ``flagged`` (the
    regions whose stated levels the data show too small) and a sentence ``says``.
    """
    b = samples.budget
    if b is None:
        raise ValueError("these samples carry no uncertainty budget (reduce them to get one)")
    pairs = repeated_pairs(samples.wi, samples.wo, tol)
    i, j = pairs[:, 0], pairs[:, 1]
    pairs = pairs[samples.capture[i] != samples.capture[j]]
    i, j = pairs[:, 0], pairs[:, 1]
    ok = samples.valid[i] & samples.valid[j] & (samples.rgb[i] > 0) & (samples.rgb[j] > 0)
    with np.errstate(divide="ignore", invalid="ignore"):
        d = np.log(samples.rgb[i]) - np.log(samples.rgb[j])
        z = np.where(ok, d / np.sqrt(_unshared_var(b.terms, i, j, samples.stop, samples.light)),
                     np.nan)  # fmt: skip
    out = {"tolerance_q": tol, "flag_ratio": FLAG_RATIO, "all": _verdict(z.ravel())}
    reg = regions(samples.wi[i], samples.wo[i]) if len(i) else {}
    out["regions"] = {name: _verdict(z[m].ravel()) for name, m in reg.items()}
    flagged = [k for k, v in {"all": out["all"], **out["regions"]}.items()
               if v["verdict"] == "stated levels too small"]  # fmt: skip
    out["flagged"] = flagged
    a = out["all"]
    if a["verdict"] == "too few pairs":
        out["says"] = (f"only {a['pairs']} repeated measurements: too few to check the stated "
                       "uncertainty on the data")  # fmt: skip
    elif flagged:
        where = [
            f"{out[k]['robust_ratio'] if k == 'all' else out['regions'][k]['robust_ratio']:.2f} "
            + ("times overall" if k == "all" else f"times in the {k} region")
            for k in flagged
        ]
        out["says"] = (
            f"the repeated measurements scatter {' and '.join(where)} as much as the stated "
            "uncertainty says: the stated levels are too small"
            + ("" if "all" in flagged else " there")
        )
    elif a["robust_ratio"] < 1 / FLAG_RATIO:
        out["says"] = (
            f"the repeated measurements scatter {a['robust_ratio']:.2f} times the stated "
            f"uncertainty's unshared part ({a['pairs']} pairs): it is conservative there"
        )
    else:
        out["says"] = (f"the repeated measurements scatter as the stated uncertainty says "
                       f"(ratio {a['robust_ratio']:.2f}, {a['pairs']} pairs)")  # fmt: skip
    out["bulbs"] = bulb_agreement(samples)
    return out


#: How far, in ``q``, the samples of other bulbs that predict a sample may lie.
BULB_RADIUS_Q = 0.03
#: Fewest samples of other bulbs a prediction needs (a plane in q and a margin).
MIN_NEIGHBOURS = 6


def _unshared_sigma(terms, n) -> np.ndarray:
    """(n, 3) a sample's own random part: what no other capture shares with it."""
    return np.sqrt(sum(terms[t][n] ** 2 for t in RANDOM))


def _predicted_by_others(samples, radius: float = BULB_RADIUS_Q, left_out=()):
    """Per sample and channel, ``ln f`` minus its prediction by the samples of the other
    bulbs around it (a plane in ``q`` fitted to them, weighted by their own random part,
    the reciprocal configurations counted too; the bulbs ``left_out`` predict nothing), and
    that difference's standard deviation. NaN where fewer than ``MIN_NEIGHBOURS`` are near.
    """
    from scipy.spatial import cKDTree

    from robogonio.brdf.budget import isotropic_q

    q = isotropic_q(samples.wi, samples.wo)
    n = len(q)
    qq = np.concatenate([q, q[:, [1, 0, 2]]])  # each sample and its reciprocal
    src = np.concatenate([np.arange(n), np.arange(n)])
    tree = cKDTree(qq)
    sig = _unshared_sigma(samples.budget.terms, np.arange(n))
    with np.errstate(divide="ignore", invalid="ignore"):
        lnf = np.where(samples.valid & (samples.rgb > 0), np.log(samples.rgb), np.nan)
    d, sd = np.full((n, 3), np.nan), np.full((n, 3), np.nan)
    for i, near in enumerate(tree.query_ball_point(q, radius)):
        j = src[near]
        other = (samples.light[j] != samples.light[i]) & ~np.isin(samples.light[j], left_out)
        j, dq = j[other], qq[np.asarray(near)[other]] - q[i]
        for c in range(3):
            ok = np.isfinite(lnf[j, c]) & (sig[j, c] > 0)
            if ok.sum() < MIN_NEIGHBOURS or not np.isfinite(lnf[i, c]):
                continue
            w = 1.0 / sig[j[ok], c]
            A = np.column_stack([np.ones(ok.sum()), dq[ok]]) * w[:, None]
            coef, *_ = np.linalg.lstsq(A, lnf[j[ok], c] * w, rcond=None)
            cov = np.linalg.pinv(A.T @ A)
            d[i, c] = lnf[i, c] - coef[0]
            sd[i, c] = np.sqrt(sig[i, c] ** 2 + max(cov[0, 0], 0.0))
    return d, sd


def _bulb_stats(samples, radius: float, left_out: list):
    """Per bulb with enough neighbours: its samples' median difference from the other bulbs'
    prediction (``_predicted_by_others``, the bulbs ``left_out`` not predicting), about the
    median of the bulbs not left out, and its z; and the differences' robust ratio.
    """
    d, sd = _predicted_by_others(samples, radius, left_out)
    z = d / sd
    ok = np.isfinite(z)
    ratio = np.array([max(1.0, float(np.sqrt(np.median(z[ok[:, c], c] ** 2) / CHI2_1_MEDIAN)))
                      if ok[:, c].sum() >= MIN_PAIRS else 1.0 for c in range(3)])  # fmt: skip
    L = samples.light
    counted = [int(b) for b in np.unique(L) if ok[L == b].any(axis=1).sum() >= MIN_BULB_PAIRS]
    med = np.full((len(counted), 3), np.nan)
    se = np.full((len(counted), 3), np.nan)
    for k, b in enumerate(counted):
        for c in range(3):
            m = (L == b) & ok[:, c]
            if m.sum() >= MIN_BULB_PAIRS:
                med[k, c] = np.median(d[m, c])
                se[k, c] = 1.2533 * ratio[c] * np.median(sd[m, c]) / np.sqrt(m.sum())
    clean = [k for k, b in enumerate(counted) if b not in left_out]
    if clean:
        med = med - np.nanmedian(med[clean], axis=0)
    with np.errstate(divide="ignore", invalid="ignore"):
        zb = med / se
    n = {b: int(((L == b) & ok.any(axis=1)).sum()) for b in counted}
    return counted, med, zb, n, ratio


def bulb_agreement(samples, radius: float = BULB_RADIUS_Q) -> dict:
    """Whether each bulb's samples agree with the samples of the other bulbs around them, in
    ``q`` within ``radius``, without the truth: each sample against a plane through those
    neighbours (``_predicted_by_others``); per bulb and channel the median of the
    differences and its z (the median's standard error from the differences' stated
    spread, scaled by their robust ratio when it exceeds 1). The worst bulb beyond
    ``BULB_FLAG_Z`` in a channel is flagged and leaves the others' predictions, and the rest
    are judged again without it, until none is beyond: a bulb reading high otherwise makes
    every bulb around it read low. A flagged bulb's position or light is off beyond what
    the budget states.
    """
    if samples.budget is None:
        raise ValueError("these samples carry no uncertainty budget (reduce them to get one)")
    out = {"radius_q": radius, "flag_z": BULB_FLAG_Z, "bulbs": {}, "flagged": []}
    flagged: list = []
    while True:
        counted, off, zb, n, ratio = _bulb_stats(samples, radius, flagged)
        if len(counted) < 3:
            break
        worst = [(np.nanmax(np.abs(zb[k])), b) for k, b in enumerate(counted)
                 if b not in flagged and np.isfinite(zb[k]).any()]  # fmt: skip
        top = max(worst, default=(0.0, None))
        if top[0] <= BULB_FLAG_Z or len(flagged) >= len(counted) // 2:
            break
        flagged.append(top[1])
    if len(counted) < 3:
        out["says"] = (f"{len(counted)} bulbs have {MIN_BULB_PAIRS} or more samples with other "
                       "bulbs' around them: too few to tell a bulb that disagrees")  # fmt: skip
        return out
    for k, b in enumerate(counted):
        out["bulbs"][str(b)] = {
            "samples": n[b],
            "offset_rel": np.round(np.expm1(off[k]), 5).tolist(),
            "z": np.round(zb[k], 2).tolist(),
        }
    out["flagged"] = sorted(flagged)
    out["residual_ratio"] = np.round(ratio, 3).tolist()
    out["says"] = _bulb_words(out, counted)
    return out


def _bulb_words(out: dict, bulbs: list) -> str:
    """The bulb check's sentence."""
    if not out["flagged"]:
        return (f"each of the {len(bulbs)} bulbs with other bulbs' samples around its own agrees "
                f"with them within {BULB_FLAG_Z:g} standard errors")  # fmt: skip
    parts = []
    for bulb in out["flagged"]:
        r = out["bulbs"][str(bulb)]
        c = int(np.nanargmax(np.abs(r["z"])))
        parts.append(
            f"bulb {bulb}'s samples read {100 * r['offset_rel'][c]:+.1f} % ({'RGB'[c]}) against "
            f"the other bulbs' samples around them, {abs(r['z'][c]):.1f} standard "
            f"errors ({r['samples']} samples)"
        )
    return "; ".join(parts) + ": its position or light is off beyond the stated uncertainty"
