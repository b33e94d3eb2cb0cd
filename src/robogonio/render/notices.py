"""What a reader of a run's summary should notice, in words.

``notices(summary)`` reads a demo's summary (``robogonio.io.summary.DemoSummary``) and
gives short sentences: a step that made a result worse, a bulb far from its nominal
position, images or samples left out, an uncertainty that does not cover the error, a fill
that wins on one metric and loses on another. The terminal prints them under the step
table and the report under its workflow.
"""

from __future__ import annotations

from robogonio.io.summary import DemoSummary, TruthErrors

__all__ = ["BULB_FAR_SIGMA", "COVERAGE_LOW", "MASKED_HIGH", "notices"]

#: A calibrated bulb this many of its standard uncertainties from its nominal position is
#: worth a look at the arch.
BULB_FAR_SIGMA = 3.0
#: Below this fraction of the valid samples within 2 u of the truth, the budget misses an
#: error source.
COVERAGE_LOW = 0.9
#: Above this fraction of a channel's samples under the noise floor, the fill of that
#: channel leans on few samples.
MASKED_HIGH = 0.05


def _ranges(ids) -> str:
    """``[0, 1, 2, 5, 7, 8]`` as ``0-2, 5, 7-8``."""
    ids = sorted(int(i) for i in ids)
    out, start = [], None
    for a, b in zip(ids, [*ids[1:], None], strict=True):
        start = a if start is None else start
        if b != a + 1:
            out.append(f"{start}" if start == a else f"{start}-{a}")
            start = None
    return ", ".join(out)


def _calibration(s: DemoSummary) -> list[str]:
    says = []
    cal, e = s.calibration, s.errors
    energy = cal.photometric_energy
    if energy and not energy[1] < energy[0]:
        says.append(
            f"The photometric refinement found no lower energy ({energy[0]:.1f} -> "
            f"{energy[1]:.1f} DN) and kept the hand-eye estimate."
        )
    before, after = e.handeye, e.handeye_after_photometric
    if before and after and (not energy or energy[1] < energy[0]):
        worse = [
            f"{label} ({getattr(before, k):.4g} -> {getattr(after, k):.4g} {unit})"
            for k, label, unit in (
                ("rotation_deg", "rotation", "deg"),
                ("translation_mm", "translation", "mm"),
            )
            if getattr(after, k) > getattr(before, k)
        ]
        if worse:
            says.append(
                "Against the truth, the photometric refinement made the hand-eye estimate "
                f"worse in {' and '.join(worse)}, although it lowered the shading energy."
            )
    if cal.pose_images_failed:
        says.append(
            f"{cal.pose_images_failed} artifact image(s) gave no camera pose and were left out."
        )
    for b in cal.bulbs_from_nominal:
        if b.offset_mm > BULB_FAR_SIGMA * b.std_mm:
            says.append(
                f"Bulb {b.bulb} is {b.offset_mm:.1f} mm from its nominal position, "
                f"{b.offset_mm / b.std_mm:.0f} times its uncertainty "
                f"({b.std_mm:.1f} mm): the arch's drawing or mounting may be off there. "
                "The calibrated position is used."
            )
    kept = list(cal.bulbs_nominal_kept)
    if cal.bulbs_used is not None:  # a bulb no capture lights matters to no sample
        kept = [b for b in kept if b in cal.bulbs_used]
    if len(kept) == 1:
        says.append(
            f"Bulb {kept[0]} kept its nominal position: the mirror scan did not measure it "
            "(bulbs.json says why)." + _nominal_cost(s)
        )
    elif kept:
        says.append(
            f"Bulbs {_ranges(kept)} kept their nominal positions: the mirror scan did not "
            "measure them (bulbs.json says why, bulb by bulb)." + _nominal_cost(s)
        )
    return says


def _nominal_cost(s: DemoSummary) -> str:
    """What the bulbs kept nominal cost their samples, from the reduction's budget."""
    cost = (s.reduction.get("uncertainty") or {}).get("nominal_bulbs")
    if not cost or not cost.get("samples"):
        return ""
    theirs = [v for v in cost["bulb_term_median"] if v is not None]
    others = [v for v in cost["others_bulb_term_median"] if v is not None]
    if not theirs or not others:
        return ""
    return (
        f" Their {cost['samples']} samples keep the arch drawing's tolerance in their "
        f"uncertainty: bulb-position term {100 * max(theirs):.2f} % (median, largest "
        f"channel), against {100 * max(others):.2f} % for the triangulated bulbs' samples."
    )


def _fills(e: TruthErrors) -> list[str]:
    """Which fill is better, channel by channel, in each metric (the fills the run scored)."""
    fills = list(e.fills.values())
    if len(fills) < 2:
        return []
    metrics = (("log-RMSE", "log_rmse"), ("median relative error", "rel_err_median"))
    best = {
        name: [min(fills, key=lambda f, c=c: getattr(f, key)[c]).label for c in range(len(f0))]
        for name, key in metrics
        for f0 in [getattr(fills[0], key)]
    }
    labels = [f.label for f in fills]
    winners = {w for ws in best.values() for w in ws}
    if len(winners) == 1:
        (w,) = winners
        return [
            f"The {w} fill is better than the {_others(labels, w)} fill in every channel, in "
            "log-RMSE and in median relative error."
        ]
    parts = []
    for name, ws in best.items():
        if len(set(ws)) == 1:
            parts.append(
                f"the {ws[0]} fill is better than the {_others(labels, ws[0])} fill in {name}"
            )
            continue
        by = {w: [c for c, x in zip("RGB", ws, strict=False) if x == w] for w in dict.fromkeys(ws)}
        few = sorted(by, key=lambda w: len(by[w]))[:-1]  # all but the one that wins most
        parts += [f"the {w} fill wins {name} in {', '.join(by[w])} only" for w in few]
    text = "; ".join(parts) + (
        ": the two metrics weigh the cube differently (the log-RMSE its grazing cells by "
        "the light they reflect, the median the directions within 75 deg)"
    )
    return [text[0].upper() + text[1:] + "."]


def _others(labels, w) -> str:
    return " and the ".join(x for x in labels if x != w)


def _samples(e: TruthErrors) -> list[str]:
    says = []
    masked = e.samples.masked_fraction if e.samples else None
    if masked:
        high = [f"{c} {m:.0%}" for c, m in zip("RGB", masked, strict=True) if m > MASKED_HIGH]
        if high:
            says.append(
                f"Many samples lie under the noise floor and are masked ({', '.join(high)}): "
                "those channels are filled from fewer samples."
            )
    cov = e.coverage
    if cov and cov.fraction_all_channels is not None and cov.fraction_all_channels < COVERAGE_LOW:
        says.append(
            f"The truth lies within 2 u for only {cov.fraction_all_channels:.0%} of the "
            "valid samples: the uncertainty budget misses an error of this run."
        )
    return says


def _check(summary: DemoSummary) -> list[str]:
    """The truth-free checks: the stated uncertainty when it calls the levels too small, and
    the bulbs whose samples disagree with the others'.
    """
    check = summary.reduction.get("uncertainty", {}).get("check")
    if not check:
        return []
    says = [f"Without the truth, the data say: {check['says']}."] if check.get("flagged") else []
    bulbs = check.get("bulbs", {})
    if bulbs.get("flagged"):
        text = bulbs["says"]
        says.append(f"Without the truth, the bulbs disagree: {text[0].upper()}{text[1:]}.")
    return says


def notices(summary: DemoSummary) -> list[str]:
    """Sentences on what a reader of ``summary`` should notice (module docstring)."""
    e = summary.errors
    return _calibration(summary) + _samples(e) + _check(summary) + _fills(e)
