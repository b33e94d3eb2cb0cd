"""The light-trap scan: the views at which the cell's stray light is measured.

A light trap (a black cavity whose reflectance is a few 1e-5) stands where the sample
stands. What the camera sees of its aperture under a lit bulb is the cell's stray light
alone: the veiling radiance of the enclosure and the lens's flare, which adds to the
sample's and the reference's radiance alike and biases their ratio where the sample is
dark. ``design_trap_views`` takes a few stops of the plan's schedule, spread over its
elevations, with every bulb the schedule lights there: the reduction pairs each trap
capture with the reference capture of the same (stop, bulb), and the ratio of the two is
the stray light as a fraction of the bulb's irradiance (``robogonio.brdf.stray``).
"""

from __future__ import annotations

import numpy as np

__all__ = ["TRAP_MIN_CAPTURES", "TRAP_STOPS", "design_trap_views"]

#: Stops of the light-trap scan: two are enough to see whether the stray light depends on
#: the view as well as on the bulb, and each costs its bulbs' long exposures (the trap's
#: signal is about 1e-4 of a white diffuser's, so its frames take seconds).
TRAP_STOPS = 2
#: The fewest captures the trap takes where the schedule has them: a plan of a few captures
#: lights a bulb or two per stop, and its trap takes more of its stops (those with the most
#: bulbs first) until it has this many.
TRAP_MIN_CAPTURES = 12


def design_trap_views(plan, n_stops: int = TRAP_STOPS) -> tuple[np.ndarray, np.ndarray]:
    """Stops and bulbs (m,) of the light-trap scan: ``n_stops`` stops of the schedule at
    the quantiles (k + 1/2) / n of its stops' elevations (two stops: a low and a high one),
    and more of its stops, those with the most bulbs first, while they hold fewer than
    ``TRAP_MIN_CAPTURES``; each with the bulbs the schedule lights there, in the schedule's
    order.
    """
    if int(n_stops) < 1:
        raise ValueError(f"a light-trap scan needs at least one stop, got {n_stops}")
    stop, light = plan.schedule.stop, plan.schedule.light
    if not len(stop):
        raise ValueError("the plan has no (stop, light) pair: no light-trap view to take")
    scheduled = np.unique(stop)
    el = np.asarray(plan.stops.elevation)[scheduled]
    order = scheduled[np.argsort(el, kind="stable")]
    n = min(int(n_stops), len(order))
    picks = list(
        np.unique(order[np.round((np.arange(n) + 0.5) / n * (len(order) - 1)).astype(int)])
    )
    count = {int(s): int(np.sum(stop == s)) for s in scheduled}
    rest = sorted((s for s in count if s not in picks), key=lambda s: -count[s])
    while rest and sum(count[int(s)] for s in picks) < TRAP_MIN_CAPTURES:
        picks.append(rest.pop(0))
    keep = np.isin(stop, picks)
    return stop[keep].copy(), light[keep].copy()
