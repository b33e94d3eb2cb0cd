"""Any arm behind one kinematics interface: the ABB's plans unchanged by it, the UR family's
forward kinematics against the maker's solver, its inverse kinematics (every solution, in
its slot, on perturbed parameters too), its singularity margin against the Jacobian, and
the rig's model choosing all of it.
"""

import dataclasses
import hashlib

import numpy as np
import pytest

from robogonio.config import ConfigError, config_from_dict, default_config
from robogonio.plan.arms import (
    ARM_MODELS,
    arm_model,
    config_for_arm,
    kinematics_for,
    robot_config_for,
)

UR_MODELS = [n for n, a in ARM_MODELS.items() if a.family == "ur"]
#: IK round trip: the solution's forward kinematics against the pose, mm (the issue asks
#: 1e-9 rad in the joints; in mm, 1e-6 is well within it at these lengths).
ROUND_TRIP_MM = 1e-6
#: The default rig's 30 deg plan before the arms were put behind one interface: its
#: digest and the RAPID module, byte for byte (the 7.5 deg plan's: cd445a9b...7a67fd,
#: scan.mod 8cb03d27...23347d).
ABB_PLAN_DIGEST = "70d419a70c137633fa5cd4380feede7c366a74759afb505756bb9e230f0063d4"
ABB_RAPID_SHA256 = "238c2572a06877b8f985f1fa7f44f724f77de4242069fdbb99e8f5e197a85d59"


def test_the_abbs_plan_and_rapid_module_are_unchanged(tmp_path, capsys):
    from robogonio.cli import main

    assert main(["plan", "--step-deg", "30", "--out", str(tmp_path / "p"), "--no-plot"]) == 0
    assert ABB_PLAN_DIGEST in (tmp_path / "p" / "plan.json").read_text()
    rapid = hashlib.sha256((tmp_path / "p" / "scan.mod").read_bytes()).hexdigest()
    assert rapid == ABB_RAPID_SHA256


def _random_joints(kin, n, rng):
    lo, hi = np.maximum(kin.limits[:, 0], -np.pi), np.minimum(kin.limits[:, 1], np.pi)
    return rng.uniform(lo, hi, (n, 6))


@pytest.mark.parametrize("model", UR_MODELS)
def test_ur_forward_kinematics_is_the_makers(model, rng):
    import ur_analytic_ik

    kin = kinematics_for(robot_config_for(model))
    solver = getattr(ur_analytic_ik, model)
    q = _random_joints(kin, 50, rng)
    ours = kin.forward(q)
    theirs = np.array([solver.forward_kinematics(*row) for row in q])
    theirs[:, :3, 3] *= 1000.0  # the solver's metres
    assert np.abs(ours - theirs).max() < 1e-9
    # The flange is the last of the joint frames; the links end where the frames say.
    seg = kin.link_segments(q)
    assert np.allclose(seg[:, 0, 0], kin.joint_positions(q)[:, 0])
    assert np.allclose(np.linalg.norm(seg[:, 1, 1] - seg[:, 1, 0], axis=-1), abs(kin.params["a3"]))


@pytest.mark.parametrize("model", UR_MODELS)
def test_ur_inverse_kinematics_finds_every_solution_in_its_slot(model, rng):
    kin = kinematics_for(robot_config_for(model))
    q = _random_joints(kin, 200, rng)
    T = kin.forward(q)
    sol = kin.branches(T)  # (n, 8, 6)
    ok = np.isfinite(sol).all(axis=-1)
    err = np.linalg.norm(kin.forward(np.where(ok[..., None], sol, 0.0))[..., :3, 3]
                         - T[:, None, :3, 3], axis=-1)  # fmt: skip
    assert err[ok].max() < ROUND_TRIP_MM
    # The joints the pose came from are among its solutions (whole turns aside).
    d = np.abs(np.angle(np.exp(1j * (np.nan_to_num(sol) - q[:, None])))).max(axis=-1)
    assert np.all(np.where(ok, d, np.inf).min(axis=1) < 1e-7)
    # Each slot holds its configuration: elbow (bit 1) the sign of q3, wrist (bit 0) of q5.
    slot = np.arange(8)[None].repeat(len(q), 0)
    assert np.all((sol[..., 2][ok] < 0) == ((slot[ok] >> 1) & 1).astype(bool))
    assert np.all((sol[..., 4][ok] < 0) == (slot[ok] & 1).astype(bool))
    assert np.median(ok.sum(axis=1)) == 8  # a generic pose; some have 2, 4 or 6


def _vee(R):
    return 0.5 * np.stack([R[..., 2, 1] - R[..., 1, 2], R[..., 0, 2] - R[..., 2, 0],
                           R[..., 1, 0] - R[..., 0, 1]], -1)  # fmt: skip


def _numeric_solutions(kin, T, starts=160, seed=0):
    """Every solution that Gauss-Newton on the forward kinematics finds for the pose ``T``
    from random starts (an independent construction of "all solutions"), wrapped, distinct.
    """
    q = np.random.default_rng(seed).uniform(-np.pi, np.pi, (starts, 6))

    def error(q):
        F = kin.forward(q)
        w = np.einsum("...ij,...j->...i", F[..., :3, :3],
                      _vee(np.swapaxes(F[..., :3, :3], -1, -2) @ T[:3, :3]))  # fmt: skip
        return np.concatenate([T[:3, 3] - F[..., :3, 3], 1000 * w], -1)

    for _ in range(40):
        e = error(q)
        J = np.stack([(error(q + 1e-7 * np.eye(6)[j]) - e) / -1e-7 for j in range(6)], -1)
        # Damped Gauss-Newton, steps clipped: it converges from most starts.
        step = np.linalg.solve(np.swapaxes(J, 1, 2) @ J + 1e-6 * np.eye(6),
                               np.einsum("nji,nj->ni", J, e)[..., None])[..., 0]  # fmt: skip
        q = q + np.clip(step, -0.5, 0.5)
    # Converged where the pose is the pose (a rotation by pi has no skew part: compare all).
    q = np.angle(np.exp(1j * q[np.abs(kin.forward(q) - T).max(axis=(1, 2)) < 1e-8]))
    found = []
    for x in q:
        if not any(np.abs(np.angle(np.exp(1j * (x - f)))).max() < 1e-5 for f in found):
            found.append(x)
    return found


def test_the_ur_solver_misses_no_solution(rng):
    kin = kinematics_for(robot_config_for("ur5e"))
    counts = []
    for q in _random_joints(kin, 12, rng):
        T = kin.forward(q)
        sol = kin.branches(T[None])[0]
        sol = sol[np.isfinite(sol).all(axis=1)]
        found = _numeric_solutions(kin, T)
        for f in found:  # every solution found from the random starts is the solver's
            assert np.abs(np.angle(np.exp(1j * (sol - f)))).max(axis=1).min() < 1e-5
        counts.append((len(found), len(sol)))
    assert sum(f == s for f, s in counts) >= 8, counts  # and mostly all of them


def test_a_perturbed_ur_solves_its_own_kinematics(rng):
    kin = kinematics_for(robot_config_for("ur5e"))
    p = dict(kin.params)
    p.update(d1=p["d1"] + 0.4, a2=p["a2"] - 0.3, d5=p["d5"] + 0.2,
             offsets=tuple(rng.normal(0, 2e-4, 6)))  # fmt: skip
    true = kin.with_parameters(p)
    q = _random_joints(kin, 30, rng)
    T = true.forward(q)
    assert np.abs(T[:, :3, 3] - kin.forward(q)[:, :3, 3]).max() > 0.1  # it is another arm
    sol = true.branches(T)
    ok = np.isfinite(sol).all(axis=-1)
    err = np.linalg.norm(true.forward(np.where(ok[..., None], sol, 0))[..., :3, 3]
                         - T[:, None, :3, 3], axis=-1)  # fmt: skip
    assert err[ok].max() < ROUND_TRIP_MM


def _jacobian_det(kin, q, h=1e-6):
    """The determinant of the 6 x 6 geometric Jacobian, by central differences of the forward
    kinematics (position and the small rotation), an independent construction.
    """
    J = np.zeros((6, 6))
    for j in range(6):
        dq = np.zeros(6)
        dq[j] = h
        a, b = kin.forward(q + dq), kin.forward(q - dq)
        J[:3, j] = (a[:3, 3] - b[:3, 3]) / (2 * h) / 1000.0
        dR = a[:3, :3] @ b[:3, :3].T
        J[3:, j] = np.array([dR[2, 1] - dR[1, 2], dR[0, 2] - dR[2, 0], dR[1, 0] - dR[0, 1]]) / (
            4 * h
        )
    return abs(np.linalg.det(J))


def test_the_ur_singularity_margin_is_where_the_jacobian_is(rng):
    kin = kinematics_for(robot_config_for("ur5e"))
    q = _random_joints(kin, 40, rng)
    margin = kin.singularity_margin(q)
    det = np.array([_jacobian_det(kin, x) for x in q])
    # The wrist (q5 = 0), the elbow (q3 = 0) and the shoulder: each margin's zero is singular.
    for j in (4, 2):
        s = q.copy()
        s[:, j] = 0.0
        assert np.all(kin.singularity_margin(s) < 1e-12)
        assert max(_jacobian_det(kin, x) for x in s) < 1e-6 * np.median(det)
    # Away from them the Jacobian is not singular, and a smaller margin, a smaller det.
    far = margin > np.radians(20)
    assert det[far].min() > 1e-3 * np.median(det)
    assert np.corrcoef(np.log(margin), np.log(det))[0, 1] > 0.5


def test_the_ur_shoulder_singularity_is_the_wrist_point_on_the_d4_cylinder():
    kin = kinematics_for(robot_config_for("ur5e"))
    # At q1 = 0 the arm's plane is offset d4 along y from the J1 axis, so the wrist point's
    # distance from that axis is hypot(x, d4): d4 exactly where its x crosses 0, found by
    # bisection on x over the shoulder angle with the elbow fixed.
    q = np.array([0.0, -1.0, 2.2, -1.0, 1.2, 0.3])

    def x_of(q2):
        z = q.copy()
        z[1] = q2
        T = kin.forward(z)
        return (T[:3, 3] - kin.params["d6"] * T[:3, 2])[0]

    lo, hi = -np.pi, 0.0
    grid = np.linspace(lo, hi, 50)
    xs = np.array([x_of(g) for g in grid])
    k = int(np.flatnonzero(np.sign(xs[:-1]) != np.sign(xs[1:]))[0])
    lo, hi = grid[k], grid[k + 1]
    for _ in range(60):
        mid = (lo + hi) / 2
        lo, hi = (mid, hi) if x_of(lo) * x_of(mid) > 0 else (lo, mid)
    q[1] = lo
    assert kin.singularity_margin(q) < 1e-4
    assert _jacobian_det(kin, q) < 1e-6


def test_the_rigs_model_picks_the_arm_and_its_makers_data():
    rig = config_from_dict({"robot": {"model": "ur10e"},
                            "hemisphere": {"centre_mm": [500.0, 0.0, 100.0]}})  # fmt: skip
    assert rig.robot.axis_speed_deg_s[0] == 120.0 and rig.robot.reach_mm == 1300.0
    assert kinematics_for(rig.robot).family == "ur"
    assert arm_model("abb-irb1600-10/1.45").name == default_config().robot.model
    assert kinematics_for(default_config().robot).family == "opw"
    with pytest.raises(ConfigError, match=r"robot\.model: got 'ur7'.*ur5e"):
        config_from_dict({"robot": {"model": "ur7"}})
    with pytest.raises(ConfigError, match="within the robot's reach"):
        config_from_dict({"robot": {"model": "ur5e"},
                          "hemisphere": {"centre_mm": [700.0, 0.0, 100.0]}})  # fmt: skip


def test_the_twin_perturbs_a_urs_own_parameters():
    from robogonio.plan.arms import config_for_arm
    from robogonio.rig.sim.twin import make_twin

    cfg = config_for_arm(default_config(), "ur10e")
    twin = make_twin(cfg, seed=2)
    nominal, true = twin.robot.nominal, twin.robot.true
    assert nominal.family == true.family == "ur"
    assert set(twin.robot.true_params) >= {"d1", "a2", "a3", "d4", "d5", "d6", "offsets"}
    q = np.radians([10.0, -80.0, 70.0, -60.0, 80.0, 20.0])
    off = np.linalg.norm(true.forward(q)[:3, 3] - nominal.forward(q)[:3, 3])
    assert 0.01 < off < 5.0  # the link errors' size, mm
    assert dataclasses.asdict(twin.params.robot)  # levels from the twin's own file


def test_stops_out_of_reach_and_stops_that_collide_are_named_apart():
    from robogonio.plan import make_plan
    from robogonio.plan.kinematics import UnreachableError

    cfg = config_for_arm(default_config(), "ur5e")
    far = cfg.replace(hemisphere=dataclasses.replace(cfg.hemisphere, centre_mm=(350.0, 0, 150.0)))
    with pytest.raises(UnreachableError) as info:
        make_plan(far, step_deg=30)
    text = str(info.value)
    assert "within the joint limits: stop 2 (el 30.0, az -30.0 deg)" in text
    assert "more stops cannot be reached without a collision" in text
