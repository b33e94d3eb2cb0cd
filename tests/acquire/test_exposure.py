"""Exposure for a few bright pixels in a dark image: a bulb's image in the mirror."""

import numpy as np

from robogonio.acquire.exposure import ExposurePolicy, RoiStats

FULL, CLIP = 16319.0, 15993.0  # the range and the clipping level over black, DN


def _stats(peak_dn):
    z = np.zeros(3)
    return RoiStats(mean=z + 5.0, high=z + 10.0, saturated=0.0, snr=z + 1.0, pixels=10**5,
                    peak=np.array([peak_dn, 0.5 * peak_dn, 0.2 * peak_dn]))  # fmt: skip


def test_the_brightest_pixel_is_put_in_range_and_the_images_mean_is_not_asked():
    pol = ExposurePolicy()
    # In range: kept, however dark the image's mean (a plain frame would be lengthened).
    assert pol.next_peak_exposure(0.01, _stats(0.5 * FULL), CLIP, FULL) == (True, 0.01)
    assert not pol.next_exposure(0.01, _stats(0.5 * FULL), FULL)[0]
    ok, nxt = pol.next_peak_exposure(0.01, _stats(CLIP + 1), CLIP, FULL)  # clipped: shorter
    assert not ok and nxt < 0.01 / 3
    ok, nxt = pol.next_peak_exposure(0.01, _stats(0.01 * FULL), CLIP, FULL)  # dim: longer
    assert not ok and 0.3 < nxt < 1.0
    # At the shortest exposure a clipped image is kept: nothing shorter can be taken.
    assert pol.next_peak_exposure(pol.min_s, _stats(CLIP + 1), CLIP, FULL)[0]


def test_a_view_without_a_bright_image_is_not_exposed_longer():
    pol = ExposurePolicy()
    noise = 4.7  # read noise, DN
    assert pol.next_peak_exposure(1e-4, _stats(30.0), CLIP, FULL, noise) == (True, 1e-4)
    assert not pol.next_peak_exposure(1e-4, _stats(300.0), CLIP, FULL, noise)[0]  # a dim bulb


def test_the_region_statistics_are_the_pixels_own():
    # Integer frames are read through histograms: the figures must be numpy's own on the
    # pixels (mean, linear 99.5th percentile, brightest pixel, fraction clipped anywhere).
    from robogonio.acquire.exposure import roi_stats
    from robogonio.sensor import SensorModel

    rng = np.random.default_rng(1)
    for _ in range(60):
        bits, black = int(rng.choice([12, 14])), float(rng.integers(200))
        sensor = SensorModel(bits=bits, black_level_dn=black)
        (h, w), c = rng.integers(1, 50, 2), int(rng.choice([1, 3, 4]))
        img = rng.integers(0, int(sensor.clip_dn) + 5, (h, w, c)).astype(np.uint16)
        mask = rng.random((h, w)) < rng.choice([0.3, 1.1])
        if not mask.any():
            continue
        px = (img.reshape(-1, c) if mask.all() else img[mask]).astype(float)
        for frame in (img, img.astype(float)):
            st = roi_stats(frame, mask, sensor)
            np.testing.assert_allclose(st.mean, px.mean(0) - sensor.black_level_dn, atol=1e-9)
            np.testing.assert_allclose(st.high, np.percentile(px, 99.5, 0) - sensor.black_level_dn,
                                       atol=1e-9)  # fmt: skip
            np.testing.assert_allclose(st.peak, px.max(0) - sensor.black_level_dn)
            assert st.saturated == np.mean(np.any(px >= sensor.clip_dn, axis=1))
