"""Few-capture plans: chosen for the prior, reachable and checked, in a short tour, and kept
through the plan folder like any plan.
"""

import dataclasses
import json

import numpy as np
import pytest

from robogonio.brdf.pca import ETA, prior_rows, reconstruct
from robogonio.brdf.reduction import directions
from robogonio.brdf.samples import Samples
from robogonio.io.materials import load_material
from robogonio.io.plan import read_plan, write_plan
from robogonio.plan import make_plan
from robogonio.plan.captures import (
    MIN_MARGIN_DEG,
    candidate_stops,
    design_captures,
    plan_captures,
    short_tour,
    toured_plan,
)
from robogonio.plan.kinematics import move_time_s
from robogonio.plan.schedule import allowed_pairs

#: One worker runs this module: its module fixtures are built once.
pytestmark = [pytest.mark.xdist_group("test_captures"), pytest.mark.slow]

N = 8


@pytest.fixture(scope="module")
def few(cfg, prior):
    return plan_captures(cfg, N, prior)


def plan_samples(plan, f):
    cam = plan.ik.cam2base[:, :3, 3] - plan.sample2base[:3, 3]
    wi, wo = directions(cam[plan.schedule.stop], plan.light_pos_sample[plan.schedule.light])
    return Samples.from_arrays(wi, wo, f(wi, wo))


def test_the_plan_has_the_captures_asked_reachable_and_checked(few, cfg):
    plan, design = few
    assert plan.checked and plan.listed and int(plan.keep.sum()) == N == design.captures
    assert plan.config.schedule.order == "per-stop"
    assert np.degrees(plan.ik.margin.min()) >= MIN_MARGIN_DEG - 1e-6
    # Every capture is one the schedule allows there.
    allowed, _, _ = allowed_pairs(cfg, plan.stops.wo)
    assert not np.any(plan.keep & ~allowed)
    # Stops are on the hemisphere, camera looking at the centre.
    r = np.linalg.norm(plan.stops.cam2sample[:, :3, 3], axis=1)
    np.testing.assert_allclose(r, cfg.hemisphere.radius_mm)
    np.testing.assert_allclose(plan.stops.wo, plan.stops.cam2sample[:, :3, 3] / r[:, None])
    assert np.all(np.diff(design.expected_rms) <= 1e-9)
    assert plan.durations["per-stop"]["total_s"] < 60


def test_the_design_beats_random_captures_of_the_same_count(few, cfg, prior):
    from robogonio.plan.captures import candidate_rows

    plan, design = few
    stops, _ = candidate_stops(cfg)
    _, _, rows = candidate_rows(prior, cfg, stops)
    P = np.asarray(prior.pcs[:N], float)

    def expected_rms(r):
        A = P[:, r].T
        Sigma = np.linalg.inv(A.T @ A + ETA * np.eye(N))
        return np.sqrt(ETA / (3 * len(prior.names)) * np.sum(Sigma * (P @ P.T)) / P.shape[1])

    chosen = prior_rows(prior, *_plan_directions(plan))
    # The same captures (a sample on a cell boundary may fall in the neighbour cell).
    assert expected_rms(chosen) == pytest.approx(design.expected_rms[-1], rel=0.01)
    rng = np.random.default_rng(0)
    random = [expected_rms(rng.choice(rows, N, replace=False)) for _ in range(20)]
    assert design.expected_rms[-1] < np.min(random)


def _plan_directions(plan):
    cam = plan.ik.cam2base[:, :3, 3] - plan.sample2base[:3, 3]
    return directions(cam[plan.schedule.stop], plan.light_pos_sample[plan.schedule.light])


def test_a_material_is_reconstructed_better_than_from_random_captures(few, cfg, prior):
    """A material outside the training set, from the design's captures and from random
    captures of the same count (same rig, same allowed pairs).
    """
    from robogonio.workflows.score import cube_errors, true_cube

    plan, design = few
    f = load_material("merl/red-plastic")
    truth = true_cube(f)

    def err(p):
        return float(
            np.mean(cube_errors(reconstruct(prior, plan_samples(p, f)), truth)["log_rmse"])
        )

    stops, joints = candidate_stops(cfg, step_deg=7.5)
    allowed, _, _ = allowed_pairs(cfg, stops.wo)
    rng = np.random.default_rng(1)
    random = []
    for _ in range(6):
        pick = np.argwhere(allowed)[rng.choice(int(allowed.sum()), N, replace=False)]
        at = np.unique(pick[:, 0])
        keep = np.zeros((len(at), cfg.lights.count), bool)
        for s_, b in pick:
            keep[np.searchsorted(at, s_), b] = True
        sub = type(stops)(stops.elevation[at], stops.azimuth[at], stops.cam2sample[at])
        d = dataclasses.replace(design, stops=sub, keep=keep, joints=joints[at])
        random.append(err(toured_plan(plan.config, d)[0]))
    assert err(plan) < np.median(random)


def test_the_tour_is_short(cfg):
    rng = np.random.default_rng(3)
    _, joints = candidate_stops(cfg, step_deg=7.5)
    q = joints[rng.choice(len(joints), 15, replace=False)]
    speed = np.radians(cfg.robot.axis_speed_deg_s) * cfg.robot.speed_fraction
    accel = np.radians(cfg.robot.axis_accel_deg_s2)

    def length(order):
        return float(move_time_s(q[order[:-1]], q[order[1:]], speed, accel).sum())

    tour = short_tour(q, cfg)
    assert sorted(tour) == list(range(15))
    random = [length(rng.permutation(15)) for _ in range(50)]
    assert length(tour) < 0.6 * np.median(random)
    assert length(tour) <= length(np.arange(15)) + 1e-9


def test_the_plan_folder_keeps_the_listed_captures(few, tmp_path):
    plan, design = few
    write_plan(plan, tmp_path, {"design": design.to_dict()})
    back = read_plan(tmp_path)
    assert back.digest() == plan.digest() and np.array_equal(back.keep, plan.keep)
    assert json.loads((tmp_path / "plan.json").read_text())["design"]["captures"] == N
    d = json.loads((tmp_path / "stops.json").read_text())
    d["lights"][0] = d["lights"][0][:-1] or [6]  # a different capture at the first stop
    (tmp_path / "stops.json").write_text(json.dumps(d))
    with pytest.raises(ValueError, match=r"does not match|leaves out"):
        read_plan(tmp_path)
    (tmp_path / "stops.json").write_text("{}")
    with pytest.raises(ValueError, match="not the stops of a plan"):
        read_plan(tmp_path)


def test_a_grid_plan_written_over_a_listed_one_reads_back_as_the_grid(few, coarse_plan, tmp_path):
    write_plan(few[0], tmp_path)
    write_plan(coarse_plan, tmp_path)
    assert not (tmp_path / "stops.json").exists()
    assert read_plan(tmp_path).digest() == coarse_plan.digest()


def test_listed_captures_are_checked(coarse_plan, cfg):
    keep = coarse_plan.keep.copy()
    with pytest.raises(ValueError, match="shape"):
        make_plan(cfg, step_deg=30.0, stops=coarse_plan.stops, captures=keep[:, :3])
    excluded = np.argwhere(~coarse_plan.keep)[0]
    keep[tuple(excluded)] = True
    with pytest.raises(ValueError, match="leaves out"):
        make_plan(cfg, step_deg=30.0, stops=coarse_plan.stops, captures=keep)
    with pytest.raises(ValueError, match="must be 1 to 2000"):
        design_captures(None, cfg, 0)


def test_the_command(tmp_path, prior, capsys):
    from robogonio.cli import main
    from robogonio.io.prior import write_prior

    write_prior(prior, tmp_path / "prior")
    argv = ["plan", "--captures", "6", "--prior", str(tmp_path / "prior"), "--no-plot"]
    assert main([*argv, "--out", str(tmp_path / "p")]) == 0
    out = capsys.readouterr().out
    assert "few-capture design: 6 captures" in out and "stops.json" in out
    assert read_plan(tmp_path / "p").keep.sum() == 6
    assert main([*argv, "--out", str(tmp_path / "q"), "--step-deg", "15"]) == 2
    assert "chooses its own stops" in capsys.readouterr().err
    assert main(["plan", "--prior", str(tmp_path / "prior"), "--out", str(tmp_path / "r")]) == 2
    assert main(["plan", "--highlight-minutes", "1", "--out", str(tmp_path / "r")]) == 2
    assert "go with --captures" in capsys.readouterr().err


def test_a_highlight_pass_adds_captures_for_the_highlight_within_its_budget(cfg, prior):
    from robogonio.plan.captures import GreedyDesign, highlight_cells, highlight_pass

    minutes = 0.2
    design = highlight_pass(prior, cfg, N, minutes)
    assert design.captures > N
    assert sum(design.cost_s[N:]) <= 60 * minutes + 1e-9
    # The highlight's expected error after the pass is below that of as many captures
    # chosen for the whole cube.
    cells = highlight_cells(prior)
    assert 0 < len(cells) < len(prior.flat)

    def highlight_rms(d):
        g = GreedyDesign(prior, cfg, min(prior.k, 2 * N), 2.5, cells=cells)
        rows = {(int(s), int(b)) for s, b in zip(g.s, g.b, strict=True)}
        assert rows  # candidates exist
        chosen = []
        for i, keep in enumerate(d.keep):
            stop = int(
                np.argmin(
                    np.linalg.norm(
                        g.stops.cam2sample[:, :3, 3] - d.stops.cam2sample[i, :3, 3], axis=1
                    )
                )
            )
            for b in np.flatnonzero(keep):
                chosen.append(int(np.flatnonzero((g.s == stop) & (g.b == b))[0]))
        for j in chosen:
            g.take(j)
        return g.expected_rms()

    plain = design_captures(prior, cfg, design.captures)
    assert highlight_rms(design) < highlight_rms(plain)
    with pytest.raises(ValueError, match="highlight's robot time") as info:
        highlight_pass(prior, cfg, N, -1.0)
    assert info.value.parameter == "highlight_minutes"


def test_cube_errors_of_the_highlight_alone():
    from robogonio.workflows.score import cube_errors, true_cube

    f = load_material("merl/red-plastic")
    truth = true_cube(f)
    off = truth.copy()
    from robogonio.brdf.merl import MERL_SHAPE

    i = np.arange(MERL_SHAPE[0])
    far = ((i + 0.5) / MERL_SHAPE[0]) ** 2 * 90.0 >= 10.0
    off[far] *= 2.0  # wrong only away from the highlight
    assert max(cube_errors(off, truth, theta_h_below_deg=10.0)["log_rmse"]) == 0.0
    assert min(cube_errors(off, truth)["log_rmse"]) > 0.1


def test_the_expected_error_is_what_reconstructions_of_the_prior_show(few, prior):
    """Cubes drawn from the model the ridge assumes (coefficients of the training columns'
    spread, mean square 1 / N over the N = 3 x materials columns, and the noise the ridge
    implies, eta / N), reconstructed from the design's rows: their RMS error over the cells
    is the design's expected one (it was sqrt(N / eta) times too large).
    """
    plan, design = few
    P = np.asarray(prior.pcs[:N], float)
    ncol = 3 * len(prior.names)
    rows = prior_rows(prior, *_plan_directions(plan))
    rng = np.random.default_rng(1)
    x = rng.normal(0, np.sqrt(1 / ncol), (N, 400))
    b = P[:, rows].T @ x + rng.normal(0, np.sqrt(ETA / ncol), (len(rows), 400))
    A = P[:, rows].T
    x_hat = np.linalg.solve(A.T @ A + ETA * np.eye(N), A.T @ b)  # the fill's ridge
    # The cubes' errors P' d, their mean square over cells and draws without forming them.
    d = x_hat - x
    ms = np.einsum("ik,ij,jk->", d, P @ P.T, d) / (P.shape[1] * d.shape[1])
    assert np.sqrt(ms) == pytest.approx(design.expected_rms[-1], rel=0.1)
