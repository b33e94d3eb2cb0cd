import dataclasses
import tomllib

import numpy as np
import pytest

from robogonio.config import (
    ConfigError,
    config_from_dict,
    default_config,
    load_config,
    render_toml,
    write_default_config,
)


def test_defaults_are_the_instrument(cfg):
    h, li = cfg.hemisphere, cfg.lights
    assert h.radius_mm == 350.0
    assert h.elevation_step_deg == h.azimuth_step_deg == h.first_elevation_deg == 7.5
    assert (h.azimuth_min_deg, h.azimuth_max_deg) == (-90.0, 90.0)
    assert not np.allclose(h.centre, 0.0)
    assert (li.count, li.spacing_deg, li.radius_mm, li.azimuth_deg) == (13, 7.5, 1000.0, 90.0)
    np.testing.assert_allclose(cfg.camera.cam2flange[:3, 3], [0, 0, 120.0])
    assert cfg.robot.joint_limits_deg[4] == (-115.0, 115.0)


def test_written_default_reads_back_equal(tmp_path):
    path = write_default_config(tmp_path / "rig.toml")
    assert load_config(path) == default_config()
    text = path.read_text()
    assert "# hemisphere centre in the base frame" in text
    with pytest.raises(FileExistsError):
        write_default_config(path)


def test_render_toml_round_trips_a_modified_rig(cfg):
    mod = cfg.replace(hemisphere=dataclasses.replace(cfg.hemisphere, radius_mm=300.0))
    assert config_from_dict(tomllib.loads(render_toml(mod))) == mod


def test_missing_keys_take_defaults():
    assert config_from_dict({"hemisphere": {"radius_mm": 300}}).hemisphere.radius_mm == 300.0


@pytest.mark.parametrize(
    ("data", "key", "allowed"),
    [
        ({"hemisphere": {"radius_mm": -5}}, "hemisphere.radius_mm", r"\(0.0, 1500.0\]"),
        ({"hemisphere": {"azimuth_step_deg": 7}}, "hemisphere.azimuth_step_deg", "divides"),
        ({"hemisphere": {"elevation_step_deg": 10}}, "hemisphere.elevation_step_deg", "divides"),
        ({"lights": {"count": 0}}, "lights.count", r"\[1, 64\]"),
        ({"lights": {"count": 14}}, "lights.count", "zenith"),
        ({"lights": {"count": 2.5}}, "lights.count", "integer"),
        ({"hemisphere": {"centre_mm": [1500, 0, 100]}}, "hemisphere.centre_mm", "reach"),
        ({"hemisphere": {"centre_mm": [1, 2]}}, "hemisphere.centre_mm", "shape"),
        ({"hemisphere": {"zenith": "yes"}}, "hemisphere.zenith", "true or false"),
        ({"schedule": {"order": "random"}}, "schedule.order", "per-stop"),
        (
            {"robot": {"joint_limits_deg": [[10, -10]] + [[-1, 1]] * 5}},
            "robot.joint_limits_deg",
            "lower < upper",
        ),
        ({"safety": {"box_names": ["a", "b"]}}, "safety.box_names", "as many"),
        ({"hemisphere": {"radius_mm": float("nan")}}, "hemisphere.radius_mm", "finite"),
        ({"calibration": {"board": {"kind": "circles"}}}, "calibration.board.kind", "charuco"),
        ({"calibration": {"board": {"cols": 2}}}, "calibration.board.cols", r"\[3, 200\]"),
        (
            {"calibration": {"board": {"kind": "charuco", "marker_mm": 12}}},
            "calibration.board.marker_mm",
            "below square_mm",
        ),
    ],
)
def test_bad_values_name_key_and_allowed_range(data, key, allowed):
    with pytest.raises(ConfigError, match=key) as info:
        config_from_dict(data)
    assert info.match(allowed)


def test_unknown_keys_and_sections_are_errors():
    with pytest.raises(ConfigError, match=r"hemisphere\.radius"):
        config_from_dict({"hemisphere": {"radius": 350}})
    with pytest.raises(ConfigError, match="unknown section"):
        config_from_dict({"hemisfere": {}})


def test_the_calibration_board_is_read_written_and_left_out_of_the_digest(cfg, tmp_path):
    from robogonio.acquire import rig_digest
    from robogonio.targets import Board, CharucoBoard

    text = "[calibration.board]\nkind = 'charuco'\ncols = 14\nrows = 11\nsquare_mm = 20.0\n"
    (tmp_path / "rig.toml").write_text(text)
    rig = load_config(tmp_path / "rig.toml")
    board = rig.board.board
    assert isinstance(board, CharucoBoard) and (board.cols, board.rows) == (14, 11)
    assert board.square_mm == 20.0 and board.marker_mm == 8.0
    assert "[calibration.board]" in render_toml(rig)
    assert config_from_dict(tomllib.loads(render_toml(rig))) == rig
    # A session planned before the section existed, or with another board, resumes.
    assert rig_digest(rig) == rig_digest(cfg)
    assert cfg.board.board == Board(13, 10, 11.0)
    with pytest.raises(ConfigError, match=r"calibration\.lights"):
        config_from_dict({"calibration": {"lights": {}}})


def test_unreadable_and_malformed_files(tmp_path):
    with pytest.raises(ConfigError, match="cannot read"):
        load_config(tmp_path / "missing.toml")
    bad = tmp_path / "bad.toml"
    bad.write_text("[hemisphere\nradius_mm = 3")
    with pytest.raises(ConfigError, match=r"bad\.toml"):
        load_config(bad)


@pytest.mark.parametrize(("step", "first"), [(2.5, 7.5), (5.0, 10.0), (15.0, 15.0), (30.0, 30.0)])
def test_step_override_never_adds_lower_rings(cfg, step, first):
    h = cfg.hemisphere.with_step(step)
    assert h.elevation_step_deg == h.azimuth_step_deg == step
    assert h.first_elevation_deg == first
    with pytest.raises(ConfigError, match="grid step") as info:
        cfg.hemisphere.with_step(-1)
    assert info.value.parameter == "step_deg"


def test_nominal_intrinsics_for_an_image_size_and_the_sample_frame(cfg):
    from robogonio.plan.trajectory import sample2base_from_centre

    cam = cfg.camera
    np.testing.assert_allclose(cam.K_for((cam.height_px, cam.width_px)), cam.K)
    # Independent construction: a 2 x 2 binned image sees a point at half the pixel
    # coordinates (about the image corner) and half the focal length.
    K2 = cam.K_for((cam.height_px // 2, cam.width_px // 2, 3))
    assert K2[0, 0] == pytest.approx(cam.K[0, 0] / 2) and K2[2, 2] == 1.0
    assert K2[0, 2] == pytest.approx(cam.K[0, 2] / 2)
    np.testing.assert_allclose(
        cfg.hemisphere.sample2base, sample2base_from_centre(cfg.hemisphere.centre)
    )
    p = cfg.hemisphere.sample2base @ np.array([0.0, 0.0, 0.0, 1.0])
    np.testing.assert_allclose(p[:3], cfg.hemisphere.centre)
