import dataclasses
import json

import numpy as np
import pytest

from robogonio.acquire import AcquireOptions, ExposurePolicy
from robogonio.brdf.linearity import MIN_PAIRS, fit_linearity
from robogonio.brdf.models import spectralon
from robogonio.brdf.reduction import (
    INTENSITY_COLUMNS,
    SensorModel,
    directions,
    ratio,
    roi_signal,
    samples_from_intensities,
)
from robogonio.io.materials import load_material

#: One worker runs this module: its module fixtures are built once.
pytestmark = pytest.mark.xdist_group("test_reduction")

#: Median relative error of reduced samples against the twin's truth, nominal geometry,
#: measured (PTFE) reference.
REDUCTION_MEDIAN_REL_ERR = 0.05
REDUCTION_P90_REL_ERR = 0.15
#: Fraction of the valid samples (30 deg grid) whose truth lies within twice their stated
#: uncertainty (the benchmark asks 95 +- 3 % at 15 and 7.5 deg).
COVERAGE_K2_MIN = 0.9
#: The median of |error| / u, two-sided: 0.674 for a right u; a u three times too large
#: gives about 0.22 and one three times too small about 2.
MEDIAN_Z = (0.4, 1.2)
#: No valid sample further from the truth than this many of its standard uncertainties.
MAX_Z = 4.0
#: The response's fitted departure from linear against the truth: within this many of its
#: standard errors, and ``LINEARITY_ABS`` besides (the fit's first-order model).
LINEARITY_Z_MAX = 3.0
LINEARITY_ABS = 1e-4


def test_roi_signal_merges_exposures_and_skips_saturated():
    rng = np.random.default_rng(0)
    mask = np.zeros((20, 20), bool)
    mask[5:15, 5:15] = True
    rate = np.array([1000.0, 50000.0, 40.0])  # DN/s; blue: per-pixel SNR about 5 at 0.4 s
    frames, darks, ts = [], [], [0.05, 0.4]
    for t in ts:
        dark = 64 + rng.normal(0, 2, (20, 20, 3))
        img = np.minimum(dark + rate * t + rng.normal(0, 2, (20, 20, 3)), 16383)
        frames.append(img)
        darks.append(dark)
    s = roi_signal(frames, darks, ts, mask, SensorModel(gain_dn_per_e=0.0, read_noise_dn=2.0))
    np.testing.assert_allclose(s.rate, rate, rtol=0.02)
    assert s.valid.all()
    # Green saturates in the long exposure: its rate comes from the short one alone.
    only_short = roi_signal(frames[:1], darks[:1], ts[:1], mask, SensorModel())
    assert s.rate[1] == pytest.approx(only_short.rate[1], rel=1e-9)


@pytest.mark.parametrize("bits", [8, 10, 12, 14, 16])
def test_roi_signal_knows_the_sensors_range(bits):
    """A channel clipped at the top of a sensor of ``bits`` is not a measurement."""
    rng = np.random.default_rng(2)
    top = 2**bits - 1
    sensor = SensorModel(bits=bits, black_level_dn=0.004 * top, gain_dn_per_e=0.1, read_noise_dn=1)
    mask = np.ones((20, 20), bool)
    dark = np.full((20, 20, 3), sensor.black_level_dn) + rng.normal(0, 1, (20, 20, 3))
    level = np.array([0.5, 1.5, 3.0]) * top  # red in range, green and blue far above it
    img = np.clip(np.round(dark + level), 0, top)
    s = roi_signal([img], [dark], [0.1], mask, sensor)
    assert s.valid.tolist() == [True, False, False]
    np.testing.assert_allclose(s.rate[0], level[0] / 0.1, rtol=0.01)


def test_roi_signal_masks_noise():
    rng = np.random.default_rng(1)
    mask = np.ones((30, 30), bool)
    dark = 64 + rng.normal(0, 5, (30, 30, 3))
    img = dark + np.array([500.0, 0.5, 0.0]) + rng.normal(0, 5, (30, 30, 3))
    s = roi_signal([img], [dark], [0.1], mask, SensorModel())
    assert s.valid.tolist() == [True, False, False]
    assert np.isnan(s.rate[1:]).all()
    with pytest.raises(ValueError, match="empty"):
        roi_signal([img], [dark], [0.1], np.zeros((30, 30), bool), SensorModel())


def test_ratio_plain_and_corrected():
    from robogonio.brdf.reduction import RoiSignal

    m = RoiSignal(np.array([2.0, 1.0, 1.0]), np.full(3, 0.01), np.full(3, 50.0), np.ones(3, bool))
    r = RoiSignal(np.array([4.0, 4.0, 4.0]), np.full(3, 0.02), np.full(3, 50.0), np.ones(3, bool))
    f, u, ok = ratio(m, r)
    np.testing.assert_allclose(f, np.array([0.5, 0.25, 0.25]) / np.pi)
    np.testing.assert_allclose(u, np.hypot(0.01, 0.02))
    assert ok.all()
    wi, wo = np.array([0, 0.6, 0.8]), np.array([0.6, 0, 0.8])
    f2, _, _ = ratio(m, r, wi, wo, spectralon())
    np.testing.assert_allclose(
        f2, np.array([0.5, 0.25, 0.25]) * spectralon()(wi[None], wo[None])[0]
    )


def test_directions_put_the_light_at_azimuth_90():
    cam = np.array([200.0, -100.0, 250.0])
    bulb = np.array([300.0, 400.0, 800.0])
    wi, wo = directions(cam, bulb)
    assert np.arctan2(wi[1], wi[0]) == pytest.approx(np.pi / 2)
    u, v = bulb / np.linalg.norm(bulb), cam / np.linalg.norm(cam)
    assert wi @ wo == pytest.approx(u @ v)
    assert wi[2] == pytest.approx(u[2]) and wo[2] == pytest.approx(v[2])


def test_samples_from_a_plain_intensity_table():
    t = dict.fromkeys(INTENSITY_COLUMNS, np.array([30.0, 60.0]))
    t.update(phi_i_deg=np.array([90.0, 90.0]), phi_o_deg=np.array([-90.0, 0.0]))
    t.update(mat_r=np.array([1.0, 0.0]), ref_r=np.array([2.0, 2.0]))
    s = samples_from_intensities(t)
    assert s.values[0, 0] == pytest.approx(0.5 / np.pi)
    assert not s.valid[1, 0] and s.valid[1, 1]
    with pytest.raises(ValueError, match="missing"):
        samples_from_intensities({"mat_r": [1]})


@pytest.fixture(scope="module")
def twin_sessions(cfg, tmp_path_factory):
    from robogonio.acquire import acquire_twin
    from robogonio.plan import make_plan
    from robogonio.rig.sim.twin import TwinParams

    plan = make_plan(cfg, step_deg=30.0)
    d = tmp_path_factory.mktemp("red")
    # A sensor five times less linear than the stated bound: the reduction fits its
    # response from the reference scan's linearity frames.
    p = TwinParams(scale=0.05).varied(sensor={"nonlinearity": 0.01})
    acquire_twin(
        plan,
        "material",
        d / "m",
        material="merl/blue-metallic-paint",
        seed=4,
        params=p,
        options=AcquireOptions(progress=False),
    )
    acquire_twin(
        plan, "spectralon", d / "s", seed=4, params=p, options=AcquireOptions(progress=False)
    )
    return d / "m", d / "s"


def test_reduced_samples_match_the_truth(twin_sessions):
    from robogonio.workflows.reduce import reduce_sessions

    truth = load_material("merl/blue-metallic-paint")
    s, rep = reduce_sessions(*twin_sessions, corrected_reference=True)
    assert rep["pairs"] == len(s) > 100
    rel = np.abs(s.values / truth(s.wi, s.wo) - 1)[s.valid]
    assert np.median(rel) < REDUCTION_MEDIAN_REL_ERR
    assert np.percentile(rel, 90) < REDUCTION_P90_REL_ERR
    plain, _ = reduce_sessions(*twin_sessions, corrected_reference=False)
    rel_plain = np.abs(plain.values / truth(plain.wi, plain.wo) - 1)[plain.valid]
    assert np.median(rel_plain) > np.median(rel)  # Spectralon is not Lambertian
    from robogonio.workflows.score import coverage

    for samples in (s, plain):  # the Lambertian reference's departure is in its budget
        cov = coverage(samples, truth)
        assert cov["fraction_all_channels"] >= COVERAGE_K2_MIN
        assert MEDIAN_Z[0] <= cov["median_abs_z"] <= MEDIAN_Z[1]
        lo = cov["left_out"]  # the counts add up to samples x channels
        assert (
            cov["valid"] + lo["masked"] + lo["no_uncertainty"] + lo["true_brdf_zero"]
            == (lo["sample_channels"])
        )
        # The check is two-sided: a u three times too large fails it as one too small does.
        for k in (3.0, 1 / 3):
            wrong = dataclasses.replace(samples, rel_unc=k * samples.rel_unc)
            z = coverage(wrong, truth)["median_abs_z"]
            assert not MEDIAN_Z[0] <= z <= MEDIAN_Z[1], (k, z)
    assert np.median(plain.rel_unc[plain.valid]) > np.median(s.rel_unc[s.valid])


def test_reduce_refuses_swapped_sessions(twin_sessions):
    from robogonio.workflows.reduce import reduce_sessions

    with pytest.raises(ValueError, match="material session and a spectralon"):
        reduce_sessions(twin_sessions[1], twin_sessions[0])


def test_reduce_refuses_camera_poses_of_another_plan(twin_sessions):
    from robogonio.workflows.reduce import reduce_sessions

    calibration = {"stop_cam2sample": {}, "stop_cam2sample_plan_digest": "0" * 64}
    with pytest.raises(ValueError, match="camera poses are by stop of another plan"):
        reduce_sessions(*twin_sessions, calibration=calibration)


def test_sensor_model_checks_and_round_trips():
    from robogonio.sensor import SensorModel as S

    s = S(bits=12, black_level_dn=40.0, gain_dn_per_e=0.4, read_noise_dn=1.2)
    assert s.saturation_dn == 4095 and s.clip_dn == pytest.approx(40 + 0.98 * 4055)
    assert S.from_dict(s.to_dict()) == s
    np.testing.assert_allclose(s.snr(100.0), 100 / np.sqrt(0.4 * 100 + 1.2**2))
    for bad in ({"bits": 7}, {"bits": 12, "black_level_dn": 5000.0}, {"read_noise_dn": -1.0}):
        with pytest.raises(ValueError):
            S(**bad)
    with pytest.raises(ValueError, match="unknown key"):
        S.from_dict({"bits": 12, "gain": 1.0})


def test_a_12_bit_camera_clipped_at_its_range_gives_no_valid_sample(cfg, tmp_path):
    """A 12-bit camera whose full well is beyond its range, held at long exposures: the
    frames clip at 4095 DN and the reduction, reading the session's sensor, masks them.
    """
    from robogonio.acquire import acquire_twin, session_sensor
    from robogonio.acquire.exposure import ExposurePolicy
    from robogonio.acquire.session import Session
    from robogonio.plan import make_plan
    from robogonio.plan.trajectory import hemisphere_stops
    from robogonio.rig.sim.twin import TwinParams
    from robogonio.workflows.reduce import reduce_sessions

    plan = make_plan(
        cfg, stops=hemisphere_stops(cfg.hemisphere.with_step(30.0)).take(slice(0, 15, 3))
    )
    p = TwinParams(scale=0.05).varied(sensor={"bits": 12, "gain_dn_per_e": 16383.0 / 10500.0})
    hold = ExposurePolicy(start_s=0.1, min_s=0.1, max_bracket=1)  # cannot shorten
    kw = dict(seed=4, params=p, options=AcquireOptions(progress=False, exposure=hold))
    acquire_twin(plan, "material", tmp_path / "m", material="lambertian:0.8", **kw)
    acquire_twin(plan, "spectralon", tmp_path / "s", **kw)
    with Session.open(tmp_path / "m") as s:
        assert session_sensor(s.info).saturation_dn == 4095
    samples, _ = reduce_sessions(tmp_path / "m", tmp_path / "s", corrected_reference=True)
    truth = load_material("lambertian:0.8")(samples.wi, samples.wo)
    assert (~samples.valid).any()  # the clipped ones
    z = (np.abs(samples.values / truth - 1) / samples.rel_unc)[samples.valid]
    assert len(z) and np.max(z) < MAX_Z


#: Of the samples whose region's curvature bias exceeds 2 %, the rms log-error against the
#: truth once the bias is removed, relative to the uncorrected one, is below this.
ROI_CORRECTION_GAIN_MAX = 0.8


def test_the_regions_curvature_bias_is_removed_where_the_images_give_it(twin_sessions):
    from robogonio.workflows.reduce import reduce_sessions

    truth = load_material("merl/blue-metallic-paint")
    s, _ = reduce_sessions(*twin_sessions, corrected_reference=True)
    fix = s.budget.corrections["roi_average"]
    with np.errstate(divide="ignore", invalid="ignore"):
        err = np.log(s.values / truth(s.wi, s.wo))
    ok = s.valid & np.isfinite(err)
    big = ok & (np.abs(fix) > 0.02)
    assert big.sum() >= 10, big.sum()
    rms = lambda e: np.sqrt(np.mean(e[big] ** 2))  # noqa: E731
    assert rms(err) < ROI_CORRECTION_GAIN_MAX * rms(err + fix), (rms(err), rms(err + fix))


def _response(signal, a, full_range):
    """A sensor's reading of a linear ``signal`` (DN) whose response departs from linear
    by ``a`` across ``full_range``: per pixel, ``S = s (1 + a (s / range - 1/2))``.
    """
    return signal * (1 + a * (signal / full_range - 0.5))


def test_bracketed_frames_give_the_responses_departure_from_linear():
    rng = np.random.default_rng(5)
    sensor = SensorModel(gain_dn_per_e=0.0, read_noise_dn=2.0)
    full = sensor.full_range_dn
    mask = np.ones((30, 30), bool)
    ts = [0.01, 0.05]
    for a in (0.004, -0.01, 0.0):
        brackets = []
        for _ in range(30):
            rate = rng.uniform(2e4, 2.5e5, 3)  # DN/s: levels 1 % to 15 %, then 6 % to 76 %
            frames, darks = [], []
            for t in ts:
                dark = 64 + rng.normal(0, 2, (30, 30, 3))
                img = dark + _response(rate * t, a, full) + rng.normal(0, 2, (30, 30, 3))
                frames.append(img)
                darks.append(dark)
            sig = roi_signal(frames, darks, ts, mask, sensor)
            assert sig.brackets.shape == (1, 3, 4)
            brackets.append(sig.brackets)
        fit = fit_linearity(brackets)
        assert fit.pairs >= MIN_PAIRS and fit.std < 2e-4
        assert abs(fit.coefficient - a) < LINEARITY_Z_MAX * fit.std + LINEARITY_ABS, (a, fit)
        # The ratio of two readings at two levels carries a (L_m - L_r) in ln f.
        assert fit.correction(0.6, 0.1) == pytest.approx(0.5 * fit.coefficient)
    # Captures of one frame each say nothing of it.
    one = roi_signal(frames[:1], darks[:1], ts[:1], mask, sensor)
    assert one.brackets.shape == (0, 3, 4) and fit_linearity([one.brackets] * 50) is None


def test_the_twins_response_is_fitted_from_the_reference_scans_linearity_frames(twin_sessions):
    from robogonio.acquire import Session
    from robogonio.workflows.reduce import reduce_sessions

    m, ref = twin_sessions
    with Session.open(ref) as ses:
        recs = ses.captures()
    with Session.open(m) as ses:
        assert all(len(r.exposures_s) <= 1 for r in ses.captures())
    # Twelve captures of the Spectralon scan, spread over it, have a frame far longer than
    # their first.
    every = len(recs) // ExposurePolicy().linearity_frames
    taken = [r for r in recs if max(r.exposures_s) >= 2 * r.exposures_s[0]]
    turns = {r.capture for r in taken if r.capture % every == 0}
    assert len(turns) >= 10 and max(turns) >= 0.8 * len(recs)
    s, rep = reduce_sessions(m, ref)
    true = json.loads((ref / "truth" / "truth.json").read_text())["nonlinearity"]
    fit = rep["linearity"]
    assert fit is not None and fit["pairs"] >= MIN_PAIRS
    assert abs(fit["coefficient"] - true) < LINEARITY_Z_MAX * fit["std"] + LINEARITY_ABS
    # The value leaves the fitted departure; the budget keeps its standard error.
    fix, term = s.budget.corrections["nonlinearity"], s.budget.terms["nonlinearity"]
    ok = s.valid & (np.abs(fix) > 0)
    assert ok.sum() > 100
    np.testing.assert_allclose(term[ok] / np.abs(fix[ok]), fit["std"] / abs(fit["coefficient"]),
                               rtol=1e-3)  # fmt: skip


def test_a_stop_whose_measured_pose_is_far_takes_the_robots(twin_sessions):
    """A single artifact fit gone wrong costs that stop its measured pose, not the scan;
    poses far off at every stop (another plan, another frame) are refused.
    """
    from robogonio.acquire import Session
    from robogonio.frames import invert_transform
    from robogonio.io.calibration import CellCalibration
    from robogonio.io.truth import read_capture_truth, read_truth
    from robogonio.workflows.reduce import reduce_sessions

    m, ref = twin_sessions
    base2sample = invert_transform(np.array(read_truth(m)["sample2base"]))
    with Session.open(m) as s:
        stop_of = {int(r.capture): int(r.stop) for r in s.captures()}
    poses = {stop_of[c]: base2sample @ np.array(v["cam2base"])
             for c, v in read_capture_truth(m).items()}  # fmt: skip
    first = min(poses)
    bad = {k: v.copy() for k, v in poses.items()}
    bad[first][:3, 3] += 50.0
    s_bad, rep = reduce_sessions(m, ref, CellCalibration(stop_cam2sample=bad))
    assert list(rep["stops_with_the_robots_pose"]) == [str(first)]
    without = {k: v for k, v in poses.items() if k != first}
    s_wo, rep_wo = reduce_sessions(m, ref, CellCalibration(stop_cam2sample=without))
    assert rep_wo["stops_with_the_robots_pose"] == {}
    np.testing.assert_array_equal(s_bad.values, s_wo.values)
    np.testing.assert_array_equal(s_bad.rel_unc, s_wo.rel_unc)
    for v in bad.values():
        v[:3, 3] += 50.0
    with pytest.raises(ValueError, match="from where the robot put the camera"):
        reduce_sessions(m, ref, CellCalibration(stop_cam2sample=bad))
