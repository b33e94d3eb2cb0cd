"""The twin's own world: its file, its distributions, and its independence of the budget."""

import ast
import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest

import robogonio
from robogonio.cli import main
from robogonio.rig.sim.twin import TwinParams, make_twin
from robogonio.rig.sim.world import (
    GROUPS,
    TAILS,
    TWIN_FILE,
    draw,
    load_twin_file,
    twin_file_text,
)

SIM = Path(robogonio.__file__).parent / "rig" / "sim"

#: Relative tolerance of a sample rms of 20,000 draws against its level (heavy tails: wider).
RMS_RTOL = {"normal": 0.03, "uniform": 0.03, "laplace": 0.05, "student-t": 0.25}


def test_nothing_in_the_twin_reads_the_budget_or_the_stated_levels():
    for path in SIM.glob("*.py"):
        tree = ast.parse(path.read_text())
        for node in ast.walk(tree):
            if isinstance(node, ast.ImportFrom) and node.module:
                assert "budget" not in node.module, f"{path.name} imports {node.module}"
                assert "reduce" not in node.module.split("."), f"{path.name}: {node.module}"
            if isinstance(node, ast.Attribute):
                assert node.attr != "uncertainty", f"{path.name} reads [uncertainty]"


def test_the_twin_file_round_trips_its_defaults(tmp_path):
    f = tmp_path / "twin.toml"
    f.write_text(twin_file_text())
    assert load_twin_file(f) == TwinParams()
    # Every documented key is a field of its group, and every field but the derived one is
    # in the file: the groups are the file's tables.
    for table, keys in TWIN_FILE.items():
        cls = TwinParams if table == "render" else GROUPS[table]
        fields = {f.name for f in dataclasses.fields(cls) if table != "render" or f.name in keys}
        assert set(keys) <= fields
        assert fields - set(keys) <= {"gain_dn_per_e"}, table
    assert set(GROUPS) == set(TWIN_FILE) - {"render"}
    changed = load_twin_file(f, scale=0.05)
    assert changed.scale == 0.05


@pytest.mark.parametrize(
    ("text", "match"),
    [
        ("[bulbs]\nfoo = 1\n", "no key 'foo'"),
        ("[lamps]\nbulb_sigma_mm = 1\n", r"no table \[lamps\]"),
        ("[shape]\ntails = 'cauchy'\n", "tails must be one of"),
        ("[shape]\ntails = 'student-t'\ntail_dof = 2\n", "dof above 2"),
        ("[bulbs]\nbulb_sigma_mm = -1\n", "bulb_sigma_mm must be >= 0"),
        ("[bulbs]\nbulb_sigma_mm = nan\n", "must be finite"),
        ("[bulbs\n", "not TOML"),
    ],
)
def test_a_bad_twin_file_is_refused_with_its_place(tmp_path, text, match):
    f = tmp_path / "twin.toml"
    f.write_text(text)
    with pytest.raises(ValueError, match=match):
        load_twin_file(f)


@pytest.mark.parametrize("tails", TAILS)
def test_every_distribution_has_the_stated_rms(tails):
    x = draw(np.random.default_rng(1), 2.0, 20_000, tails, 5.0)
    assert np.sqrt(np.mean(x**2)) == pytest.approx(2.0, rel=RMS_RTOL[tails])
    assert abs(np.mean(x)) < 0.1
    kurt = np.mean(x**4) / np.mean(x**2) ** 2
    # Normal 3, uniform 1.8, Laplace 6, t(5) 9: the shapes are what they say.
    assert {"normal": 2.7 < kurt < 3.3, "uniform": kurt < 2.0, "laplace": kurt > 4.5,
            "student-t": kurt > 5.0}[tails]  # fmt: skip


def test_normal_tails_draw_what_the_twin_always_drew():
    a = draw(np.random.default_rng(7), 1.5, (13, 3))
    np.testing.assert_array_equal(a, np.random.default_rng(7).normal(0, 1.5, (13, 3)))


def test_the_common_sources_move_every_bulb_and_scale_the_whole_panel(cfg):
    base = TwinParams(scale=0.02)
    world = base.varied(bulbs={"arch_shift_mm": 3.0}, references={"certificate_offset_rel": 0.05})
    a = make_twin(cfg, "spectralon", seed=4, params=base)
    b = make_twin(cfg, "spectralon", seed=4, params=world)
    shift = b.true_bulbs_sample - a.true_bulbs_sample
    np.testing.assert_allclose(shift, np.broadcast_to(shift[0], shift.shape), atol=1e-12)
    assert np.linalg.norm(shift[0]) > 0.5
    wi, wo = np.array([[0.3, 0.0, 0.954]]), np.array([[-0.2, 0.1, 0.975]])
    ratio = b.scene.reference(wi, wo) / a.scene.reference(wi, wo)
    off = b.truth()["certificate_offset"]
    assert 0 < abs(off) < 0.25
    np.testing.assert_allclose(ratio, 1 + off, rtol=1e-12)
    # A world without them is the same world: the other draws are untouched.
    np.testing.assert_array_equal(a.true_cam2flange, b.true_cam2flange)


def test_acquire_runs_in_the_world_of_a_twin_file(tmp_path):
    f = tmp_path / "twin.toml"
    f.write_text("[bulbs]\nbulb_sigma_mm = 4.0\n[render]\nscale = 0.02\n")
    out = tmp_path / "ses"
    code = main(["--quiet", "acquire", "--kind", "spectralon", "--out", str(out), "--step-deg",
                 "45", "--twin", str(f)])  # fmt: skip
    assert code == 0
    params = json.loads((out / "session.json").read_text())["device"]["params"]
    assert params["bulbs"]["bulb_sigma_mm"] == 4.0 and params["scale"] == 0.02
    assert main(["acquire", "--kind", "spectralon", "--out", str(tmp_path / "x"),
                 "--twin", str(tmp_path / "none.toml")]) == 2  # fmt: skip


def test_the_groups_are_what_the_twin_reads_and_old_sessions_still_read(cfg):
    p = TwinParams(scale=0.02).varied(camera={"vignetting": 0.1}, sensor={"bits": 12})
    assert TwinParams.from_dict(json.loads(json.dumps(p.to_dict()))) == p
    # A session made before the groups recorded its levels flat.
    flat = {"scale": 0.02, "vignetting": 0.1, "bits": 12, "bulb_tint": [1.0, 0.8, 0.5]}
    old = TwinParams.from_dict(flat)
    assert old.camera.vignetting == 0.1 and old.sensor.bits == 12
    assert old.bulbs.bulb_tint == (1.0, 0.8, 0.5)
    # Zeroing the error sources leaves the levels the reduction models alone.
    exact = p.without_error_sources()
    assert exact.references.reference_rel_unc == 0 and exact.sensor.nonlinearity == 0
    assert exact.robot == p.robot and exact.camera == p.camera
    assert sum(map(len, p.error_sources().values())) == 12
    with pytest.raises(ValueError, match="no group 'lens'"):
        p.varied(lens={"k1": 0.0})
