"""The truth-free check of the stated uncertainty, on samples whose scatter is known."""

import numpy as np
import pytest

from robogonio.brdf import budget as B
from robogonio.brdf.consistency import (
    BULB_FLAG_Z,
    FLAG_RATIO,
    bulb_agreement,
    consistency,
    repeated_pairs,
)
from robogonio.brdf.samples import Samples
from robogonio.frames import cartesian_from_spherical, rotate_about_z


def _repeated(
    scatter: float,
    stated: float,
    n: int = 200,
    seed: int = 0,
    top_deg=70.0,
    tilt_deg=0.0,
    steep=0.0,
    reciprocal=False,
):
    """N configurations, each measured from two stops (the pair rotated about the normal,
    which an isotropic BRDF cannot tell apart), with a random scatter ``scatter`` and a
    stated noise ``stated``. ``tilt_deg``: the second view's elevation off the first's by
    up to this (a calibrated stop is never where the plan put it), on a BRDF that changes
    by ``steep`` in ``ln f`` per unit of ``cos theta_i + cos theta_o`` (reciprocal);
    ``reciprocal``: the second measurement with light and view swapped.
    """
    g = np.random.default_rng(seed)
    t = np.radians(g.uniform(5, top_deg, (2, n)))
    phi = g.uniform(0, 2 * np.pi, n)
    wi = cartesian_from_spherical(1.0, t[0], np.full(n, np.pi / 2))
    wo = cartesian_from_spherical(1.0, t[1], phi)
    a = g.uniform(0.3, 2.0, n)
    tilt = np.radians(g.uniform(-tilt_deg, tilt_deg, n)) if tilt_deg else np.zeros(n)
    wi2, wo2 = (
        rotate_about_z(wi, a),
        rotate_about_z(cartesian_from_spherical(1.0, t[1] + tilt, phi), a),
    )

    def brdf(wi, wo):
        return (0.1 + wi[:, 2:] * wo[:, 2:]) * np.exp(steep * (wi[:, 2:] + wo[:, 2:])) * [
            1.0, 0.8, 0.5]  # fmt: skip

    if reciprocal:
        wi2, wo2 = wo2, wi2

    f = np.concatenate([brdf(wi, wo), brdf(wi2, wo2)])
    rgb = f * np.exp(g.normal(0, scatter, (2 * n, 3)))
    terms = {k: np.zeros((2 * n, 3)) for k in B.TERMS}
    terms["noise"][:] = stated
    b = B.Budget(terms=terms, combined=np.full((2 * n, 3), stated), dominant=np.zeros((2 * n, 3)))
    ids = np.arange(2 * n)
    return Samples(
        np.concatenate([wi, wi2]), np.concatenate([wo, wo2]), rgb, np.ones((2 * n, 3), bool),
        b.combined, ids, ids % n // 10 + 100 * (ids >= n), np.zeros(2 * n, int), budget=b,
    )  # fmt: skip


def test_the_pairs_are_the_same_configuration_or_its_reciprocal():
    s = _repeated(0.01, 0.01, n=50)
    pairs = repeated_pairs(s.wi, s.wo)
    assert {tuple(p) for p in pairs} >= {(k, k + 50) for k in range(50)}
    # The reciprocal (light and view swapped) is found as well.
    rec = repeated_pairs(np.concatenate([s.wi[:5], s.wo[:5]]), np.concatenate([s.wo[:5], s.wi[:5]]))
    assert {tuple(p) for p in rec} >= {(k, k + 5) for k in range(5)}


@pytest.mark.parametrize(
    ("scatter", "verdict"),
    [(0.01, "consistent"), (0.015, "stated levels too small"), (0.02, "stated levels too small"),
     (0.0033, "stated levels larger than the scatter")],
)  # fmt: skip
def test_the_check_tells_a_stated_level_from_the_scatter(scatter, verdict):
    c = consistency(_repeated(scatter, 0.01))
    assert c["all"]["verdict"] == verdict
    assert c["all"]["robust_ratio"] == pytest.approx(scatter / 0.01, rel=0.2)
    assert (c["flagged"] != []) == (verdict == "stated levels too small")
    assert ("too small" in c["says"]) == (verdict == "stated levels too small")


def test_a_region_flagged_alone_is_said_with_its_own_ratio():
    """Pairs at grazing scattering 1.6 times the stated level beside a consistent rest: the
    sentence quotes the grazing region's ratio, not the overall one.
    """
    s = _repeated(0.01, 0.01, n=400, top_deg=78.0)
    grazing = np.flatnonzero(B.regions(s.wi, s.wo)["grazing"])
    g = np.random.default_rng(5)
    s.values[grazing] *= np.exp(g.normal(0, 0.012, (len(grazing), 3)))
    c = consistency(s)
    assert c["flagged"] == ["grazing"] and c["regions"]["diffuse"]["verdict"] == "consistent"
    ratio = c["regions"]["grazing"]["robust_ratio"]
    assert ratio > FLAG_RATIO and ratio > c["regions"]["grazing"]["null_ratio_p99"]
    assert f"{ratio:.2f} times in the grazing region" in c["says"]
    assert c["says"].endswith("there")


def test_the_check_flags_1_5x_in_most_worlds_and_1x_rarely():
    flagged = {k: [bool(consistency(_repeated(0.01 * k, 0.01, seed=s))["flagged"])
                   for s in range(20)] for k in (1.0, 1.5)}  # fmt: skip
    assert sum(flagged[1.0]) <= 1
    assert sum(flagged[1.5]) >= 18
    assert FLAG_RATIO < 1.5


def test_nearby_configurations_differ_by_the_brdfs_slope_not_by_an_error():
    """Two views of one configuration whose calibrated elevations differ by up to 0.12 deg,
    on a BRDF steep in the view: the pair's difference is the BRDF's, which the check
    takes out with the local slope; taken as an error, it would flag a right statement.
    """
    for reciprocal in (False, True):  # a view and the reciprocal's light are nearby too
        s = _repeated(0.005, 0.005, n=300, seed=6, tilt_deg=0.12, steep=6.0,
                      reciprocal=reciprocal)  # fmt: skip
        assert len(repeated_pairs(s.wi, s.wo)) >= 250  # the tilted views still pair
        c = consistency(s)
        assert c["all"]["verdict"] == "consistent", (reciprocal, c["all"])
        assert c["all"]["robust_ratio"] == pytest.approx(1.0, rel=0.2), (reciprocal, c["all"])


def test_a_sample_set_without_repeats_says_so():
    s = _repeated(0.01, 0.01, n=10)
    c = consistency(Samples(**{**s.__dict__, "capture": np.zeros(len(s), int)}))
    assert c["all"]["verdict"] == "too few pairs" and "too few" in c["says"]


def _lit(bias_bulb=None, bias=0.0, n=150, seed=0, bulbs=5, scatter=0.01):
    """``n`` configurations, each measured under every one of ``bulbs`` bulbs (the pair
    rotated about the normal), with a random scatter and a stated noise of 1 %; the samples
    of ``bias_bulb`` read ``1 + bias`` times the truth.
    """
    g = np.random.default_rng(seed)
    t = np.radians(g.uniform(5, 70, (2, n)))
    wi = cartesian_from_spherical(1.0, t[0], np.full(n, np.pi / 2))
    wo = cartesian_from_spherical(1.0, t[1], g.uniform(0, 2 * np.pi, n))
    a = g.uniform(0, 2 * np.pi, (bulbs, n))
    WI = np.concatenate([rotate_about_z(wi, a[k]) for k in range(bulbs)])
    WO = np.concatenate([rotate_about_z(wo, a[k]) for k in range(bulbs)])
    f = np.tile((0.1 + wi[:, 2:] * wo[:, 2:]) * [1.0, 0.8, 0.5], (bulbs, 1))
    light = np.repeat(np.arange(bulbs), n)
    rgb = (
        f
        * np.exp(g.normal(0, scatter, f.shape))
        * np.where(light == bias_bulb, 1 + bias, 1)[:, None]
    )
    m = len(f)
    terms = {k: np.zeros((m, 3)) for k in B.TERMS}
    terms["noise"][:] = 0.01
    b = B.Budget(terms=terms, combined=np.full((m, 3), 0.01), dominant=np.zeros((m, 3)))
    ids = np.arange(m)
    return Samples(WI, WO, rgb, np.ones((m, 3), bool), b.combined, ids, ids % n, light, budget=b)


def test_a_bulb_that_reads_high_is_told_from_the_others():
    c = bulb_agreement(_lit(3, 0.05))
    assert c["flagged"] == [3]
    r = c["bulbs"]["3"]
    # Offsets are about the bulbs' median: the four that agree sit at 0.
    np.testing.assert_allclose(r["offset_rel"], 0.05, atol=0.01)
    assert min(r["z"]) > BULB_FLAG_Z
    assert (
        "bulb 3's samples read +5." in c["says"] and "times their stated uncertainty" in c["says"]
    )
    assert consistency(_lit(3, 0.05))["bulbs"]["flagged"] == [3]


def test_bulbs_that_agree_are_rarely_flagged():
    flagged = [bool(bulb_agreement(_lit(seed=s))["flagged"]) for s in range(20)]
    assert sum(flagged) <= 1
    # A bias within the stated uncertainty (0.5 % against 1 %) is not flagged, though its
    # hundreds of pairs make it significant.
    c = bulb_agreement(_lit(2, 0.005))
    assert c["flagged"] == [] and max(c["bulbs"]["2"]["z"]) > BULB_FLAG_Z


def test_too_few_neighbours_give_no_verdict():
    c = bulb_agreement(_lit(n=4, bulbs=2))
    assert c["flagged"] == [] and "too few" in c["says"]


def test_a_common_error_that_moves_each_sample_its_own_way_is_not_taken_as_shared():
    # One error common to every sample (a calibration's pose, say) whose effect on each
    # sample is its own loading a . e: two samples of one configuration differ by
    # (a_1 - a_2) . e, which the budget's loadings state and the check must count.
    import dataclasses

    s = _repeated(0.01, 0.01, seed=3)
    n = len(s.values)
    g = np.random.default_rng(9)
    load = g.normal(0, 0.02, (n, 3, 6))  # a loading of 2 % per unit of each component
    e = np.sign(g.normal(0, 1.0, 6))  # each component one unit, either way
    moved = s.values * np.exp(np.einsum("nck,k->nc", load, e))
    terms = dict(s.budget.terms)
    terms["camera_calibration"] = np.linalg.norm(load, axis=2)
    with_load = dataclasses.replace(s.budget, terms=terms, loadings={"camera_calibration": load})
    counted = consistency(dataclasses.replace(s, values=moved, budget=with_load))
    ignored = consistency(
        dataclasses.replace(s, values=moved, budget=dataclasses.replace(with_load, loadings={}))
    )
    assert counted["all"]["verdict"] == "consistent", counted["all"]
    assert ignored["all"]["verdict"] == "stated levels too small", ignored["all"]


def test_a_bulb_error_seen_from_two_azimuths_is_not_taken_as_shared():
    # The zenith bulb seen from every azimuth: one position error, common to the bulb's
    # samples, moves each view its own way. The budget's bulb loadings state it, and two
    # samples of one bulb differ by the difference of theirs.
    import dataclasses

    s = _repeated(0.01, 0.01, seed=4)
    n = len(s.values)
    g = np.random.default_rng(11)
    load = g.normal(0, 0.02, (n, 3, 3))  # 2 % per unit of each axis of the bulb's error
    e = np.sign(g.normal(0, 1.0, 3))
    moved = s.values * np.exp(np.einsum("nck,k->nc", load, e))
    terms = dict(s.budget.terms)
    terms["bulb_direction"] = np.linalg.norm(load, axis=2)
    with_load = dataclasses.replace(s.budget, terms=terms, loadings={"bulb_direction": load})
    assert np.all(s.light == s.light[0])  # one bulb: without loadings its error is shared
    counted = consistency(dataclasses.replace(s, values=moved, budget=with_load))
    ignored = consistency(
        dataclasses.replace(s, values=moved, budget=dataclasses.replace(with_load, loadings={}))
    )
    assert counted["all"]["verdict"] == "consistent", counted["all"]
    # Without the loadings the bulb's term is one scalar shared by its samples, which
    # leaves the pairs' differences unexplained (a wide null keeps the verdict open).
    assert ignored["all"]["robust_ratio"] > 1.5 * counted["all"]["robust_ratio"], ignored["all"]
    # Two bulbs: a pair across them counts both terms in full, as before.
    two = dataclasses.replace(s, light=(np.arange(n) >= n // 2).astype(int))
    across = consistency(dataclasses.replace(two, values=moved, budget=with_load))
    assert across["all"]["verdict"] != "stated levels too small", across["all"]


def _one_bulb_world(seed: int, scale: float = 1.0):
    """Pairs of one bulb whose one position error (3 components, drawn ``scale`` times the
    stated level) dominates their differences: few degrees of freedom, as the zenith bulb
    kept at its drawing gives.
    """
    import dataclasses

    s = _repeated(0.01, 0.01, seed=seed)
    n = len(s.values)
    load = np.random.default_rng(100).normal(0, 0.03, (n, 3, 3))
    e = scale * np.random.default_rng(1000 + seed).normal(0, 1.0, 3)
    terms = dict(s.budget.terms)
    terms["bulb_direction"] = np.linalg.norm(load, axis=2)
    b = dataclasses.replace(s.budget, terms=terms, loadings={"bulb_direction": load})
    moved = s.values * np.exp(np.einsum("nck,k->nc", load, e))
    return dataclasses.replace(s, values=moved, budget=b)


def test_a_shared_error_widens_the_verdicts_null_and_the_check_knows_it():
    # One bulb's error drawn at its stated level: the robust ratio swings from world to
    # world far more than independent pairs would make it, and a fixed threshold flags
    # many of these worlds. The verdict's null comes from the stated model's own draws.
    worlds = [consistency(_one_bulb_world(k)) for k in range(40)]
    ratios = np.array([c["all"]["robust_ratio"] for c in worlds])
    assert np.sum(ratios > 1.3) >= 4  # what a fixed threshold of 1.3 would have flagged
    assert sum(bool(c["flagged"]) for c in worlds) <= 2
    p = np.array([c["all"]["p_value"] for c in worlds])
    assert 0.3 < np.median(p) < 0.7  # the p-values of a right statement spread over (0, 1)
    # The same worlds with the bulb's error twice its stated level: flagged in most.
    assert sum(bool(consistency(_one_bulb_world(k, 2.0))["flagged"]) for k in range(40)) >= 18
