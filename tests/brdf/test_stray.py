"""The cell's stray light: measured through a light trap, removed from the ratio."""

import json

import numpy as np
import pytest

from robogonio.acquire import AcquireOptions
from robogonio.brdf.stray import MAX_SHARE, MIN_TRAP_CAPTURES, StrayFit, fit_stray
from robogonio.io.calibration import CellCalibration
from robogonio.io.materials import load_material

#: One worker runs this module: its module fixture is built once.
pytestmark = pytest.mark.xdist_group("test_stray")

#: The trap's fraction against the twin's true one: within this many of its standard errors.
STRAY_Z_MAX = 3.0
#: A fit's standard error, relative, in a world ten times the stated stray light (the
#: trap's stated residual reflectance, 3e-5, is 1 % of that world's 3e-3).
STRAY_REL_STD_MAX = 0.1
#: The dark channel's median |ln error| without the trap's correction over that with it, in
#: that world (0.118 without at the 30 deg grid, 0.0126 with, the nominal geometry's errors
#: the rest of it).
DARK_GAIN_MIN = 5.0


def _phi_samples(rng, m=40, phi=4e-4, noise=0.02, spread=0.0):
    """Trap values (m, 3) whose fraction ``pi cos_i f_t`` is ``phi`` with relative noise
    ``noise`` and a view-to-view spread ``spread`` (absolute).
    """
    ci = rng.uniform(0.2, 1.0, m)
    true = phi + spread * rng.normal(size=(m, 1))
    obs = true * (1 + noise * rng.normal(size=(m, 3)))
    return obs / (np.pi * ci[:, None]), np.full((m, 3), noise), ci


def test_fit_stray_recovers_the_fraction_and_states_its_error(rng):
    trials = [fit_stray(*_phi_samples(rng)) for _ in range(200)]
    z = np.array([(f.fraction - 4e-4) / f.std for f in trials])
    # Noise as stated: chi2/dof near one, the errors scatter as the stds say, or less: the
    # std is the error at a view the trap did not see, and a chance excess of the scatter
    # over its noise counts as a spread between views (0.76 here; 0.5 with the estimate of
    # the spread dropped, 1.0 with the mean's error alone).
    assert 0.8 < np.median([f.chi2_per_dof for f in trials]) < 1.2
    assert 0.65 < np.std(z) < 1.1
    assert np.all([f.captures == 40 for f in trials])


def test_a_view_to_view_spread_enters_the_std(rng):
    """A flare that changes between views: the std is the error at a view the trap did not
    see (the spread between views), not the mean's error alone.
    """
    f = fit_stray(*_phi_samples(rng, m=60, noise=0.002, spread=1e-4))
    assert np.all(f.chi2_per_dof > 10)
    np.testing.assert_allclose(f.spread, 1e-4, rtol=0.35)
    assert np.all(f.std >= f.spread)
    # And the trap's stated residual reflectance adds in quadrature.
    g = fit_stray(*_phi_samples(rng, m=60, noise=0.002), trap_reflectance=5e-5)
    assert np.all(g.std >= 5e-5) and np.all(g.std < 5.5e-5)


def test_fit_stray_refuses_too_few_or_mismatched_captures(rng):
    f, u, ci = _phi_samples(rng, m=MIN_TRAP_CAPTURES)
    assert fit_stray(f, u, ci) is not None
    f[0, 1] = np.nan  # one channel short
    assert fit_stray(f, u, ci) is None
    with pytest.raises(ValueError, match="same captures"):
        fit_stray(f, u[:-1], ci)
    with pytest.raises(ValueError, match="std >= 0"):
        StrayFit(np.array([1e-4]), np.array([-1e-5]))


def test_the_correction_removes_stray_light_from_a_ratio(rng):
    """A ratio built from its definition (both signals plus the veiling radiance) against
    the fit's correction.
    """
    n, phi = 500, np.full(3, 3e-3)
    ci = rng.uniform(0.1, 1, n)
    f_true = np.exp(rng.uniform(np.log(0.01), np.log(3), (n, 3)))
    f_ref = np.full((n, 3), 0.3)
    E = rng.uniform(0.5, 2, n)[:, None]  # the bulb's irradiance at normal incidence
    L = phi * E / np.pi
    measured = f_ref * (f_true * ci[:, None] * E + L) / (f_ref * ci[:, None] * E + L)
    fit = StrayFit(phi, np.zeros(3))
    fixed = measured * np.exp(-fit.correction(measured, f_ref, ci))
    before = np.abs(np.log(measured / f_true))
    after = np.abs(np.log(fixed / f_true))
    xm, _ = fit.shares(measured, f_ref, ci)
    small = xm < 0.2  # where stray light is under a fifth of the signal
    assert np.median(before[small]) > 1e-3
    assert np.all(after[small] <= 0.05 * before[small] + 1e-12)
    assert np.all(xm <= MAX_SHARE)


def test_a_calibration_carries_the_stray_light_and_refuses_nonsense(tmp_path):
    from robogonio.io.calibration import read_stray

    cal = CellCalibration(stray_fraction=np.array([3e-4, 3.1e-4, 2.9e-4]),
                          stray_std=np.array([3e-5] * 3))  # fmt: skip
    back = CellCalibration.from_dict(json.loads(json.dumps(cal.to_dict())))
    np.testing.assert_allclose(back.stray_fraction, cal.stray_fraction)
    for bad, match in (
        ({"stray_fraction": [3e-4], "stray_std": [-1e-5]}, ">= 0"),
        ({"stray_fraction": [3e-4, 3e-4], "stray_std": [1e-5]}, "go together"),
        ({"stray_fraction": [0.3], "stray_std": [1e-5]}, "below 0.1"),
        ({"stray_fraction": [3e-4]}, "go together"),
    ):
        with pytest.raises(ValueError, match=match):
            CellCalibration.from_dict(bad, "cal.json")
    p = tmp_path / "stray.json"
    p.write_text(json.dumps({"stray_fraction": [3e-4], "stray_std": [float("nan")]}))
    with pytest.raises(ValueError, match="stray_std"):
        read_stray(p)


def test_the_trap_views_are_a_low_and_a_high_stop_of_the_schedule(coarse_plan):
    from robogonio.acquire.runner import kind_schedule
    from robogonio.plan.trap import design_trap_views

    stops, lights = kind_schedule(coarse_plan, "light_trap")
    chosen = np.unique(stops)
    assert len(chosen) == 2
    el = np.asarray(coarse_plan.stops.elevation)
    scheduled = np.unique(coarse_plan.schedule.stop)
    assert el[chosen].min() <= np.median(el[scheduled]) <= el[chosen].max()
    assert el[chosen].min() < el[chosen].max()
    # Every pair the schedule lights at those stops, and no other.
    sc = coarse_plan.schedule
    sched = set(zip(sc.stop.tolist(), sc.light.tolist(), strict=True))
    mine = set(zip(stops.tolist(), lights.tolist(), strict=True))
    assert mine == {p for p in sched if p[0] in set(chosen.tolist())}
    with pytest.raises(ValueError, match="at least one stop"):
        design_trap_views(coarse_plan, 0)
    # A plan of a few captures (a bulb or two a stop): more of its stops, the fullest first,
    # until the trap has TRAP_MIN_CAPTURES.
    from types import SimpleNamespace

    from robogonio.plan.trap import TRAP_MIN_CAPTURES

    st = np.array([0, 1, 1, 2, 3, 3, 3, 4, 5, 5, 6, 7, 7, 7, 7, 8])
    few = SimpleNamespace(schedule=SimpleNamespace(stop=st, light=np.arange(len(st)) % 13),
                          stops=SimpleNamespace(elevation=np.linspace(0.2, 1.5, 9)))  # fmt: skip
    s, _ = design_trap_views(few)
    assert len(s) >= TRAP_MIN_CAPTURES and {3, 7} <= set(s.tolist())


@pytest.fixture(scope="module")
def stray_world(cfg, tmp_path_factory):
    """A Spectralon, a light-trap and a material scan of a twin with ten times the stated
    stray light.
    """
    from robogonio.acquire import acquire_twin
    from robogonio.plan import make_plan
    from robogonio.rig.sim.twin import TwinParams

    plan = make_plan(cfg, step_deg=30.0)
    d = tmp_path_factory.mktemp("stray")
    p = TwinParams(scale=0.035).varied(bulbs={"stray_fraction": 3e-3})
    o = AcquireOptions(progress=False)
    acquire_twin(plan, "spectralon", d / "s", seed=1, params=p, options=o)
    acquire_twin(plan, "light_trap", d / "t", seed=1, params=p, options=o)
    acquire_twin(plan, "material", d / "m", material="rgl/paper_blue_rgb", seed=1, params=p,
                 options=o)  # fmt: skip
    return d


def test_a_trap_capture_starts_from_the_one_before_of_any_bulb(cfg, tmp_path):
    """At the stated level the trap's frames take a second or more: each capture starts
    from the capture before it, of any bulb, so the scan takes one trial frame, not one a
    bulb.
    """
    from robogonio.acquire import Session, acquire_twin, modeled_robot_time
    from robogonio.plan import make_plan
    from robogonio.rig.sim.twin import TwinParams

    plan = make_plan(cfg, step_deg=30.0)
    acquire_twin(plan, "light_trap", tmp_path / "t", seed=2, params=TwinParams(scale=0.03),
                 options=AcquireOptions(progress=False))  # fmt: skip
    with Session.open(tmp_path / "t") as s:
        assert min(r.exposures_s[0] for r in s.captures()) > 0.3
    t = modeled_robot_time(plan, "light_trap", tmp_path / "t")
    assert t["trial_frames"] <= 1 and t["software_share"] < 0.05, t


def test_the_trap_measures_the_twins_stray_light(stray_world):
    from robogonio.acquire import Session
    from robogonio.workflows.reduce import measure_stray

    d = stray_world
    with Session.open(d / "t") as ses:
        exposures = [max(r.exposures_s) for r in ses.captures()]
    with Session.open(d / "s") as ses:
        ref_exposures = [max(r.exposures_s) for r in ses.captures()]
    # The trap is exposed far longer than the panel: its signal is the stray light alone.
    assert np.median(exposures) > 4 * np.median(ref_exposures)
    fit, rep = measure_stray(d / "t", d / "s")
    true = json.loads((d / "t" / "truth" / "truth.json").read_text())["stray_fraction"]
    assert rep["captures"] >= 20
    assert np.all(np.abs(fit.fraction - true) < STRAY_Z_MAX * fit.std)
    assert np.all(fit.std < STRAY_REL_STD_MAX * true)
    with pytest.raises(ValueError, match="light_trap session against a spectralon"):
        measure_stray(d / "m", d / "s")


def test_the_reduction_removes_the_measured_stray_light(stray_world):
    from robogonio.workflows.reduce import measure_stray, reduce_sessions

    d = stray_world
    truth = load_material("rgl/paper_blue_rgb")
    fit, _ = measure_stray(d / "t", d / "s")
    cal = CellCalibration(stray_fraction=fit.fraction, stray_std=fit.std,
                          sources={"stray_fraction": "stray.json"})  # fmt: skip
    runs = {}
    for name, c in (("stated", None), ("trap", cal)):
        s, rep = reduce_sessions(d / "m", d / "s", c)
        err = np.abs(np.log(s.values / truth(s.wi, s.wo)))
        runs[name] = (s, rep, err)
    s, rep, err = runs["trap"]
    _, rep0, err0 = runs["stated"]
    assert rep0["stray_light"]["source"] == "stated level"
    assert rep["stray_light"]["source"] == "stray.json"
    assert rep["geometry"] == rep0["geometry"] == "nominal"  # the stray light is no geometry
    dark = int(np.argmin(np.nanmedian(s.values, axis=0)))  # the red of a blue paper
    ok = s.valid[:, dark]
    assert np.median(err0[ok, dark]) > DARK_GAIN_MIN * np.median(err[ok, dark])
    # The correction is the budget's; its term is what the trap leaves of it.
    # It raises a ratio where the sample is darker than the reference and lowers it where
    # brighter (the highlight), and the stray light's share grows as the sample darkens.
    fix = s.budget.corrections["stray_light"][ok, dark]
    f_ref = load_material("spectralon")(s.wi, s.wo)[ok, dark]
    darker, brighter = s.values[ok, dark] < 0.9 * f_ref, s.values[ok, dark] > 1.1 * f_ref
    assert np.all(fix[darker] > 0) and np.all(fix[brighter] < 0) and np.median(fix) > 0.05
    term = s.budget.terms["stray_light"][ok, dark]
    small = (np.abs(fix) > 1e-3) & (np.abs(fix) < 0.05)  # first order: term / fix = std / phi
    assert small.sum() > 10
    np.testing.assert_allclose(term[small] / np.abs(fix[small]),
                               fit.std[dark] / fit.fraction[dark], rtol=0.1)  # fmt: skip
    # And the truth lies within twice the stated uncertainty more often than without it.
    z = np.abs(s.values / truth(s.wi, s.wo) - 1) / s.rel_unc
    z0 = np.abs(runs["stated"][0].values / truth(s.wi, s.wo) - 1) / runs["stated"][0].rel_unc
    assert np.mean(z[s.valid] <= 2) > np.mean(z0[runs["stated"][0].valid] <= 2) + 0.1


def test_the_command_line_measures_combines_and_reduces_with_the_trap(stray_world, capsys):
    from robogonio.calib.intrinsics import CameraIntrinsics
    from robogonio.cli import main
    from robogonio.io.atomic import write_json
    from robogonio.io.calibration import write_intrinsics

    d = stray_world
    assert main(["calibrate", "stray", str(d / "t"), "--reference", str(d / "s")]) == 0
    text = capsys.readouterr().out
    assert "trap captures against" in text and "twin's truth" in text
    stray = d / "t" / "calibration" / "stray.json"
    rec = json.loads(stray.read_text())
    assert (d / "t" / "calibration" / "stray.png").stat().st_size > 10_000
    assert len(rec["stray_fraction"]) == 3 and len(rec["per_capture"]) == rec["captures"]
    # A material session is no trap.
    assert main(["calibrate", "stray", str(d / "m"), "--reference", str(d / "s")]) == 2
    assert "light_trap session" in capsys.readouterr().err
    # Combined with the camera's calibration, and removed by the reduction.
    truth = json.loads((d / "s" / "truth" / "truth.json").read_text())
    cam = d / "cam"
    cam.mkdir(exist_ok=True)
    h, w = truth["image_shape"]
    intr = CameraIntrinsics(K=np.array(truth["K"]), distortion=np.array(truth["distortion"]),
                            image_size=(w, h))  # fmt: skip
    write_intrinsics(cam / "intrinsics.json", intr)
    write_json(cam / "handeye.json", {"cam2flange": truth["cam2flange"]})
    calib = d / "calib.json"
    args = ["calibrate", "combine", "--calibration", str(cam), "--out", str(calib)]
    assert main([*args, "--stray", str(stray)]) == 0
    assert "stray.json" in capsys.readouterr().out
    assert json.loads(calib.read_text())["stray_fraction"] == rec["stray_fraction"]
    out = d / "red.csv"
    cmd = ["reduce", str(d / "m"), "--reference", str(d / "s"), "--calibration", str(calib)]
    assert main([*cmd, "--out", str(out)]) == 0
    assert "stray light through the light trap, removed" in capsys.readouterr().out
    assert "stray_light_corrected_r" in (d / "red_budget.csv").read_text().splitlines()[0]


def test_the_term_is_the_corrections_change_with_the_fraction(rng):
    """Against a central difference of the correction in the fraction: small and large
    shares alike (the term grows as a value becomes mostly stray light).
    """
    n = 300
    ci = rng.uniform(0.2, 1, n)
    values = np.exp(rng.uniform(np.log(3e-4), np.log(3), (n, 3)))
    f_ref = np.full((n, 3), 0.3)
    phi, std, h = np.full(3, 1e-3), np.full(3, 1e-4), 1e-7
    fit = StrayFit(phi, std)
    up, down = StrayFit(phi + h, std), StrayFit(phi - h, std)
    xm, _ = fit.shares(values, f_ref, ci)
    inside = (xm > 0) & (xm < 0.95 * MAX_SHARE)
    assert inside.sum() > 500 and np.any(xm[inside] > 0.5)
    numeric = std * np.abs(up.correction(values, f_ref, ci) - down.correction(values, f_ref, ci))
    numeric /= 2 * h
    np.testing.assert_allclose(fit.term(values, f_ref, ci)[inside], numeric[inside], rtol=1e-4)
