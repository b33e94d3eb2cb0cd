"""Telling a lit frame from the dark frame of its exposure."""

import numpy as np

from robogonio.sensor import brighter_than_dark

DRIFT_DN = 0.1  # the black level's drift between frames, rms (the default stated level)


def _frames(rng, offset_dn=0.0, shape=(81, 101, 3)):
    dark = np.round(64 + rng.normal(0, 2.0, shape))
    img = np.round(64 + offset_dn + rng.normal(0, 2.0, shape))
    return img, dark


def test_a_black_level_drift_is_not_light_but_a_dim_light_is(rng):
    # Two dark frames whose black levels differ by 3 times the drift's rms (a frame in 50 of
    # a dead bulb's retries): not lit, unless the drift is left out of the test.
    img, dark = _frames(rng, offset_dn=3 * DRIFT_DN * np.sqrt(2))
    assert not brighter_than_dark(img, dark, DRIFT_DN)
    assert brighter_than_dark(img, dark)
    img, dark = _frames(rng, offset_dn=2.0)  # 2 DN of light over the whole frame
    assert brighter_than_dark(img, dark, DRIFT_DN)


def test_a_bulb_that_lights_only_an_edge_is_lit(rng):
    img, dark = _frames(rng)
    img[:2, :, :] += 50.0  # 2 % of the pixels, well above the noise
    assert brighter_than_dark(img, dark, DRIFT_DN)
    img, dark = _frames(rng)
    assert not brighter_than_dark(img, dark, DRIFT_DN)
