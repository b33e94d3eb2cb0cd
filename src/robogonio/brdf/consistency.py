"""The samples' uncertainty checked on the data themselves, without the truth.

A scan measures many isotropic configurations more than once: the zenith bulb seen from
every stop of one elevation, a configuration and its reciprocal (light and view swapped),
the same configuration from two stops that the grid's symmetry maps onto each other. Two
such samples differ by the errors they do not share, and the budget says how large those
are: the random terms (``robogonio.brdf.budget.RANDOM``), the stop's pose terms when the
stops differ, the bulb's when the bulbs differ, and, where the two share a stop, a bulb or
a calibration, what that one error does to each of them differently (the zenith bulb's
position error seen from two azimuths). What they share (the certificate, stray
light, the sensor's non-linearity, the surface height, the region's averaging over the
same configuration) cancels, and no check of this kind can see it.

For each such pair and channel, ``z = (ln f_1 - ln f_2) / sqrt(var)`` over what the two
do not share; their ``chi2 / dof`` and a robust ratio ``sqrt(median(z^2) / 0.455)`` (1 where
the stated levels are right; 0.455 is the median of a chi-square of one degree of freedom)
are reported per region and overall. Pairs that share a sample, a stop or a bulb are not
independent, so the ratio of a right statement swings far more than independent pairs
would make it: its null distribution is drawn from the stated model itself (``NULL_DRAWS``
worlds of the random terms per sample, one error per stop and per bulb through each
sample's loading, each common error once; the same pairs formed), and the p-value is the
share of those worlds whose ratio is at least the data's. A region is flagged when that
p-value is under ``ALPHA`` and its ratio above ``FLAG_RATIO``: the stated levels are too
small for what the data show (the mirror case is reported as conservative). Its
false-alarm and detection rates are measured on synthetic repeats
(``tests/brdf/test_consistency.py``) and on the twin (``benchmarks/bench_mismatch.py``,
``benchmarks/bench_check_power.py``).
"""

from __future__ import annotations

import numpy as np

from robogonio.brdf.budget import COMMON_TO, RANDOM, isotropic_q, local_log_quadratic, regions

__all__ = [
    "ALPHA",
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
#: A region's stated levels are called too small when its robust ratio is beyond what
#: the stated model's own scatter gives (a share ``ALPHA`` of its draws) and above
#: ``FLAG_RATIO`` (smaller excesses are reported, not flagged).
FLAG_RATIO = 1.1
#: The false-alarm share of each verdict (all, and each region) under the stated model.
ALPHA = 0.01
#: Draws of the stated model that give a verdict's null distribution.
NULL_DRAWS = 200
#: Fewest pairs a region needs for a verdict.
MIN_PAIRS = 20
#: Median of a chi-square of one degree of freedom.
CHI2_1_MEDIAN = 0.4549364
#: A bulb's offset from the other bulbs' is real beyond this many standard errors.
BULB_FLAG_Z = 4.0
#: Fewest pairs with other bulbs a bulb needs for a verdict.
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


def _unshared_var(terms, i, j, stop, light, loadings=None) -> np.ndarray:
    """(m, C) the variance of ``ln f_i - ln f_j`` from the terms the two do not share, and
    from the shared errors that move them differently (``Budget.loadings``): a stop's pose
    or a bulb's position common to both counts through the difference of their loadings,
    and in full (both terms) when their stops or bulbs differ.
    """
    loadings = loadings or {}
    var = sum(terms[t][i] ** 2 + terms[t][j] ** 2 for t in RANDOM)
    for name, load in loadings.items():
        if COMMON_TO[name] == "every sample":
            var = var + np.nan_to_num(np.sum((load[i] - load[j]) ** 2, axis=-1))
    for name, group in (("camera_pose", stop), ("bulb_direction", light)):
        other = (group[i] != group[j])[:, None]
        var = var + other * (terms[name][i] ** 2 + terms[name][j] ** 2)
        load, rest = _group_parts(terms, loadings, name)
        diff = np.sum((load[i] - load[j]) ** 2, axis=-1) + (rest[i] - rest[j]) ** 2
        var = var + ~other * diff
    return var


def _group_parts(terms, loadings, name):
    """A group's term split into its loadings (n, C, k) and the rest (n, C) that they do not
    carry (a floor; all of the term without loadings), which the group shares as one
    scalar error.
    """
    t = np.nan_to_num(terms[name])
    load = np.nan_to_num(loadings.get(name, np.zeros((*t.shape, 0))))
    return load, np.sqrt(np.clip(t**2 - np.sum(load**2, axis=-1), 0, None))


def _subset(b, keep):
    """The budget ``b``'s terms and loadings of the samples ``keep`` only."""
    import dataclasses

    return dataclasses.replace(
        b,
        terms={k: v[keep] for k, v in b.terms.items()},
        loadings={k: v[keep] for k, v in b.loadings.items()},
    )


def _stated_errors(b, stop, light, draws: int, seed: int) -> np.ndarray:
    """(draws, n, C) errors of ``ln f`` drawn from the stated model itself: the random terms
    independent per sample; each stop's pose and each bulb's position one draw for its
    samples, through each sample's loading (the part of a term its loading does not
    carry, a floor, shared by the group as one scalar); each common error one draw for all.
    """
    g = np.random.default_rng(seed)
    t = {k: np.nan_to_num(v) for k, v in b.terms.items()}
    n, C = t["noise"].shape
    rnd = np.sqrt(sum(t[k] ** 2 for k in RANDOM))
    e = rnd * g.standard_normal((draws, n, C))
    for name, load in b.loadings.items():
        if COMMON_TO[name] == "every sample":
            e += np.einsum(
                "nck,dk->dnc", np.nan_to_num(load), g.standard_normal((draws, load.shape[-1]))
            )
    for name, group in (("camera_pose", stop), ("bulb_direction", light)):
        _, ids = np.unique(group, return_inverse=True)
        k = ids.max() + 1 if n else 0
        load, rest = _group_parts(t, b.loadings, name)
        xi = g.standard_normal((draws, k, load.shape[-1]))
        e += np.einsum("nck,dnk->dnc", load, xi[:, ids])
        e += rest * g.standard_normal((draws, k))[:, ids, None]
    return e


def _ratio(z: np.ndarray, axis=None):
    """The robust ratio ``sqrt(median(z^2) / 0.455)`` over the finite ``z``."""
    return np.sqrt(np.nanmedian(z**2, axis=axis) / CHI2_1_MEDIAN)


def _verdict(z: np.ndarray, null: np.ndarray | None = None) -> dict:
    """The verdict on ``z`` (any shape), with ``null`` (draws, *z.shape) the same pairs'
    ``z`` under the stated model (``_stated_errors``): its p-values are the shares of the
    null's robust ratios at least as far out as the data's.
    """
    keep = np.isfinite(z)
    if keep.sum() < MIN_PAIRS:
        return {"pairs": int(keep.sum()), "verdict": "too few pairs"}
    c2 = float(np.sum(z[keep] ** 2))
    ratio = float(_ratio(z[keep]))
    out = {"pairs": int(keep.sum()), "chi2_per_dof": round(float(c2 / keep.sum()), 4),
           "robust_ratio": round(ratio, 4)}  # fmt: skip
    high = low = 1.0
    if null is not None:
        sim = _ratio(np.where(keep, null, np.nan).reshape(len(null), -1), axis=1)
        high = (1 + np.sum(sim >= ratio)) / (len(sim) + 1)
        low = (1 + np.sum(sim <= ratio)) / (len(sim) + 1)
        out["null_ratio_p99"] = round(float(np.quantile(sim, 0.99)), 4)
    out["p_value"] = round(float(high), 4)
    out["p_value_low"] = round(float(low), 4)
    out["verdict"] = (
        "stated levels too small" if ratio > FLAG_RATIO and high < ALPHA
        else "stated levels larger than the scatter" if ratio < 1 / FLAG_RATIO and low < ALPHA
        else "consistent"
    )  # fmt: skip
    return out


def configuration_difference(samples, i, j) -> np.ndarray:
    """(m, C) what the BRDF itself changes between the pairs' two configurations: they lie
    within ``PAIR_TOL_Q`` in ``q``, not on one point, and where the BRDF is steep (a felt
    viewed at 75 deg changes 0.3 % over 0.2 deg of calibrated view) that is more than the
    pair's unshared errors. The local quadratic's gradient (``local_log_quadratic``, its own
    slope) at the two points, averaged, times their difference; a reciprocal pair's second
    point and gradient are taken with light and view swapped (the BRDF is the same there).
    """
    q = isotropic_q(samples.wi, samples.wo)
    swap = [1, 0, 2]
    qj = q[j]
    rec = np.linalg.norm(q[i] - qj[:, swap], axis=1) < np.linalg.norm(q[i] - qj, axis=1)
    qj = np.where(rec[:, None], qj[:, swap], qj)
    out = np.zeros((len(i), samples.values.shape[1]))
    with np.errstate(divide="ignore", invalid="ignore"):
        logf = np.log(np.where(samples.values > 0, samples.values, np.nan))
    for c in range(out.shape[1]):
        ok = samples.valid[:, c] & np.isfinite(logf[:, c])
        g, _ = local_log_quadratic(q, logf[:, c], ok, steepest=False)
        gj = np.where(rec[:, None], g[j][:, swap], g[j])
        out[:, c] = np.einsum("mk,mk->m", 0.5 * (g[i] + gj), q[i] - qj)
    return np.nan_to_num(out)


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
    ok = samples.valid[i] & samples.valid[j] & (samples.values[i] > 0) & (samples.values[j] > 0)
    with np.errstate(divide="ignore", invalid="ignore"):
        d = np.log(samples.values[i]) - np.log(samples.values[j])
        d = d - configuration_difference(samples, i, j)
        var = _unshared_var(b.terms, i, j, samples.stop, samples.light, b.loadings)
        z = np.where(ok, d / np.sqrt(var), np.nan)
        used, at = np.unique(np.concatenate([i, j]), return_inverse=True)
        e = _stated_errors(_subset(b, used), samples.stop[used], samples.light[used],
                           NULL_DRAWS, seed=len(i))  # fmt: skip
        null = (e[:, at[: len(i)]] - e[:, at[len(i) :]]) / np.sqrt(var)
    out = {"tolerance_q": tol, "flag_ratio": FLAG_RATIO, "alpha": ALPHA, "all": _verdict(z, null)}
    reg = regions(samples.wi[i], samples.wo[i]) if len(i) else {}
    out["regions"] = {name: _verdict(z[m], null[:, m]) for name, m in reg.items()}
    flagged = [k for k, v in {"all": out["all"], **out["regions"]}.items()
               if v["verdict"] == "stated levels too small"]  # fmt: skip
    out["flagged"] = flagged
    a = out["all"]
    if a["verdict"] == "too few pairs":
        out["says"] = (f"only {a['pairs']} repeated measurements: too few to check the stated "
                       "uncertainty on the data")  # fmt: skip
    elif flagged:
        v = {"all": out["all"], **out["regions"]}
        where = [
            f"{v[k]['robust_ratio']:.2f} "
            + ("times overall" if k == "all" else f"times in the {k} region")
            + f" (p = {v[k]['p_value']:.3f})"
            for k in flagged
        ]
        out["says"] = (
            f"the repeated measurements scatter {' and '.join(where)} as much as the stated "
            "uncertainty says: the stated levels are too small"
            + ("" if "all" in flagged else " there")
        )
    elif a["verdict"] == "stated levels larger than the scatter":
        out["says"] = (
            f"the repeated measurements scatter {a['robust_ratio']:.2f} times the stated "
            f"uncertainty's unshared part ({a['pairs']} pairs, p = {a['p_value_low']:.3f} "
            "against the stated model's own scatter): it is conservative there"
        )
    else:
        out["says"] = (f"the repeated measurements scatter as the stated uncertainty says "
                       f"(ratio {a['robust_ratio']:.2f}, {a['pairs']} pairs; the stated model's "
                       f"own draws give a ratio at least as large in {a['p_value']:.0%} of "
                       "them)")  # fmt: skip
    out["bulbs"] = bulb_agreement(samples)
    return out


#: Two samples lit by two bulbs measure the same configuration within this distance in q:
#: wider than ``PAIR_TOL_Q``, as calibrated directions never repeat exactly (on the 15 deg
#: demo 2 pairs lie within 0.003), and narrower than the nearest different configurations
#: of neighbouring bulbs (0.0086 at the zenith on the 7.5 deg arch).
BULB_PAIR_TOL_Q = 0.006


def _bulb_offsets(d, var, a, b, bulbs):
    """Per channel, the offsets (k, C) of ``bulbs`` that best explain the pairs' log
    differences ``d`` (m, C) as ``beta[a] - beta[b]`` (weighted by ``1 / var``), their
    standard errors (k, C) and the residuals' robust ratio (C,) that scales them. Only
    differences are seen (one bulb high reads as every other one low), so the offsets are
    taken about their median: the bulbs that agree with most others sit at zero.
    """
    k = len(bulbs)
    col = {int(x): n for n, x in enumerate(bulbs)}
    ia, ib = np.array([col[int(x)] for x in a]), np.array([col[int(x)] for x in b])
    ch = d.shape[1]
    beta, se, ratio = np.full((k, ch), np.nan), np.full((k, ch), np.nan), np.full(ch, np.nan)
    for c in range(ch):
        ok = np.isfinite(d[:, c]) & np.isfinite(var[:, c]) & (var[:, c] > 0)
        if ok.sum() < k:
            continue
        w = 1.0 / np.sqrt(var[ok, c])
        A = np.zeros((int(ok.sum()), k))
        A[np.arange(len(A)), ia[ok]] += w
        A[np.arange(len(A)), ib[ok]] -= w
        y = d[ok, c] * w
        x, *_ = np.linalg.lstsq(A, y, rcond=None)
        r = y - A @ x
        ratio[c] = max(1.0, float(np.sqrt(np.median(r**2) / CHI2_1_MEDIAN)))
        cov = np.linalg.pinv(A.T @ A) * ratio[c] ** 2
        beta[:, c] = x - np.median(x)
        se[:, c] = np.sqrt(np.clip(np.diag(cov), 0, None))
    return beta, se, ratio


def bulb_agreement(samples, tol: float = BULB_PAIR_TOL_Q) -> dict:
    """Whether each bulb's samples agree with the same configurations (or their reciprocals)
    lit by other bulbs, without the truth: per channel, the bulbs' relative offsets that
    best explain those pairs' log differences (weighted by the unshared part of the stated
    uncertainty; only their differences are seen, so they are taken about their median).
    A bulb is flagged when, in a channel, its offset is both real (beyond ``BULB_FLAG_Z``
    standard errors, scaled by the residuals' robust ratio) and larger than its samples'
    stated uncertainty (k = 1, their median): its position or its light is off beyond what
    the budget states. Either alone is not enough: many pairs make a small real offset
    significant, and a few pairs make a large one noise.
    """
    b = samples.budget
    if b is None:
        raise ValueError("these samples carry no uncertainty budget (reduce them to get one)")
    pairs = repeated_pairs(samples.wi, samples.wo, tol)
    L = samples.light
    pairs = pairs[L[pairs[:, 0]] != L[pairs[:, 1]]] if len(pairs) else pairs
    pairs = pairs[samples.capture[pairs[:, 0]] != samples.capture[pairs[:, 1]]]
    i, j = pairs[:, 0], pairs[:, 1]
    counts = np.bincount(np.concatenate([L[i], L[j]]), minlength=1) if len(i) else np.zeros(0)
    bulbs = [int(x) for x in np.flatnonzero(counts >= MIN_BULB_PAIRS)]
    out = {"tolerance_q": tol, "flag_z": BULB_FLAG_Z, "bulbs": {}, "flagged": []}
    keep = np.isin(L[i], bulbs) & np.isin(L[j], bulbs)
    i, j = i[keep], j[keep]
    if len(bulbs) < 3 or not len(i):
        out["says"] = (f"{len(bulbs)} bulbs share {MIN_BULB_PAIRS} or more configurations with "
                       "others: too few to tell a bulb that disagrees")  # fmt: skip
        return out
    ok = samples.valid[i] & samples.valid[j] & (samples.values[i] > 0) & (samples.values[j] > 0)
    with np.errstate(divide="ignore", invalid="ignore"):
        d = np.where(ok, np.log(samples.values[i]) - np.log(samples.values[j]), np.nan)
    var = _unshared_var(b.terms, i, j, samples.stop, L, b.loadings)
    beta, se, ratio = _bulb_offsets(d, var, L[i], L[j], bulbs)
    # The yardstick: the bulb's samples' own stated uncertainty (k = 1, median).
    stated = np.array(
        [np.nanmedian(np.where(samples.valid[L == x], samples.rel_unc[L == x], np.nan), axis=0)
         for x in bulbs]
    )  # fmt: skip
    with np.errstate(divide="ignore", invalid="ignore"):
        z = beta / se
        beyond = np.abs(beta) / stated
    for n, bulb in enumerate(bulbs):
        mine = (L[i] == bulb) | (L[j] == bulb)
        out["bulbs"][str(bulb)] = {
            "pairs": int(mine.sum()),
            "offset_rel": np.round(np.expm1(beta[n]), 5).tolist(),
            "z": np.round(z[n], 2).tolist(),
            "stated_rel_unc": np.round(stated[n], 5).tolist(),
        }
        if np.any((np.abs(z[n]) > BULB_FLAG_Z) & (beyond[n] > 1)):
            out["flagged"].append(bulb)
    out["residual_ratio"] = np.round(ratio, 3).tolist()
    out["says"] = _bulb_words(out, bulbs, samples.channels)
    return out


def _bulb_words(out: dict, bulbs: list, channels) -> str:
    """The bulb check's sentence."""
    if not out["flagged"]:
        return (f"each of the {len(bulbs)} bulbs that share configurations with others agrees "
                "with them within its samples' stated uncertainty, or within "
                f"{BULB_FLAG_Z:g} standard errors")  # fmt: skip
    parts = []
    for bulb in out["flagged"]:
        r = out["bulbs"][str(bulb)]
        pairs = zip(r["offset_rel"], r["stated_rel_unc"], strict=True)
        big = [abs(o) / u if u else 0.0 for o, u in pairs]
        c = int(np.argmax(big))
        parts.append(
            f"bulb {bulb}'s samples read {100 * r['offset_rel'][c]:+.1f} % "
            f"({channels.label(c)}) against "
            f"the same configurations lit by the other bulbs, {big[c]:.1f} times their stated "
            f"uncertainty ({100 * r['stated_rel_unc'][c]:.1f} %) and {abs(r['z'][c]):.0f} "
            f"standard errors ({r['pairs']} pairs)"
        )
    return "; ".join(parts) + ": its position or light is off beyond the stated uncertainty"
