import csv
import json

import numpy as np
import pytest

from robogonio.io.plan import TARGET_COLUMNS, write_plan
from robogonio.plan import make_plan


def test_default_plan_summary(default_plan):
    s = default_plan.summary()
    assert s["stops"] == 276 and s["lights"] == 13
    assert s["worst_wrist_margin_deg"] > 5 and s["worst_joint_margin_deg"] > 5
    assert s["duration_s"]["per-stop"] < s["duration_s"]["per-light"]
    assert s["max_fk_error_mm"] < 1e-6
    print(
        f"\ndefault plan: worst |q5| {s['worst_wrist_margin_deg']:.1f} deg, worst joint "
        f"margin {s['worst_joint_margin_deg']:.1f} deg, per joint "
        f"{s['worst_joint_margin_per_axis_deg']}"
    )


def test_written_files(coarse_plan, tmp_path):
    from robogonio.render.plots import plot_captures, plot_trajectory

    files = write_plan(coarse_plan, tmp_path)
    assert set(files) == {"targets", "schedule", "plan", "rig", "rapid"}
    files["trajectory"] = plot_trajectory(coarse_plan, tmp_path / "trajectory.png")
    assert plot_captures(coarse_plan, tmp_path / "captures.png").stat().st_size > 10_000
    with files["targets"].open() as f:
        rows = list(csv.DictReader(f))
    assert list(rows[0]) == TARGET_COLUMNS
    assert len(rows) == len(coarse_plan.stops)
    # The camera position in targets.csv sits on the hemisphere around centre_mm.
    plan = json.loads(files["plan"].read_text())
    c = np.array(plan["centre_mm"])
    for r in rows:
        p = np.array([float(r[k]) for k in ("cam_x_mm", "cam_y_mm", "cam_z_mm")])
        assert np.linalg.norm(p - c) == pytest.approx(plan["radius_mm"], abs=1e-5)
        q = np.array([float(r[k]) for k in ("cam_qx", "cam_qy", "cam_qz", "cam_qw")])
        assert np.linalg.norm(q) == pytest.approx(1.0, abs=1e-8)
    for key in (
        "stops",
        "captures",
        "centre_mm",
        "radius_mm",
        "duration_s",
        "worst_wrist_margin_deg",
        "worst_joint_margin_deg",
    ):
        assert key in plan
    assert set(plan["duration_s"]) == {"per-stop", "per-light"}
    with files["schedule"].open() as f:
        assert sum(1 for _ in f) - 1 == plan["captures"]
    assert files["trajectory"].read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_digest_tells_plans_apart(cfg, coarse_plan):
    assert make_plan(cfg, step_deg=30.0).digest() == coarse_plan.digest()
    assert make_plan(cfg, step_deg=15.0).digest() != coarse_plan.digest()


def test_the_hemisphere_map_of_the_captures_plot(rng):
    """Polar angle as radius, azimuth as angle: against points built from their angles."""
    from robogonio.frames import cartesian_from_spherical
    from robogonio.render.plots import hemisphere_xy

    theta, phi = rng.uniform(0, np.pi / 2, 50), rng.uniform(-np.pi, np.pi, 50)
    p = cartesian_from_spherical(rng.uniform(100, 1000, 50), theta, phi)
    xy = hemisphere_xy(p)
    np.testing.assert_allclose(np.hypot(*xy.T), np.degrees(theta), atol=1e-9)
    np.testing.assert_allclose(np.arctan2(xy[:, 1], xy[:, 0]), phi, atol=1e-9)
