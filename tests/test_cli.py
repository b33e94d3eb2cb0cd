import json

import numpy as np
import pytest

from robogonio.cli import main

#: Optical axis after the photometric refinement on 338 x 270 px twin images with the robot's
#: kinematic errors, which bound it (the benchmark has the distribution).
AXIS_DEG, AXIS_MM = 0.1, 0.3


def test_init_then_plan_json(tmp_path, capsys):
    rig = tmp_path / "rig.toml"
    assert main(["init", str(rig)]) == 0
    assert main(["init", str(rig)]) == 2
    assert "exists; it may be replaced (--force)" in capsys.readouterr().err
    out = tmp_path / "plan"
    assert (
        main(
            [
                "plan",
                "--config",
                str(rig),
                "--out",
                str(out),
                "--step-deg",
                "30",
                "--json",
                "--no-plot",
            ]
        )
        == 0
    )
    summary = json.loads(capsys.readouterr().out)
    from robogonio.config import load_config
    from robogonio.plan.trajectory import hemisphere_stops

    assert summary["stops"] == len(hemisphere_stops(load_config(rig).hemisphere.with_step(30)))
    assert (out / "scan.mod").exists() and not (out / "trajectory.png").exists()


def test_plan_prints_margins(tmp_path, capsys):
    assert main(["plan", "--out", str(tmp_path), "--step-deg", "15", "--no-plot"]) == 0
    text = capsys.readouterr().out
    assert "66 stops" in text and "worst singularity margin (wrist |q5|)" in text
    assert "per-light" in text


def test_bad_config_names_the_key(tmp_path, capsys):
    rig = tmp_path / "rig.toml"
    rig.write_text("[hemisphere]\nradius_mm = -1\n")
    assert main(["plan", "--config", str(rig), "--out", str(tmp_path / "o")]) == 2
    assert "hemisphere.radius_mm" in capsys.readouterr().err


def test_acquire_from_plan_folder_and_resume(tmp_path, capsys):
    plan_dir = tmp_path / "plan"
    assert main(["plan", "--out", str(plan_dir), "--step-deg", "30", "--no-plot"]) == 0
    capsys.readouterr()
    out = tmp_path / "session"
    args = [
        "acquire",
        "--kind",
        "checkerboard",
        "--plan",
        str(plan_dir),
        "--out",
        str(out),
        "--scale",
        "0.03",
        "--json",
    ]
    assert main(args) == 0
    first = json.loads(capsys.readouterr().out)
    from robogonio.io.plan import read_plan

    stops = len(read_plan(plan_dir).stops)  # a checkerboard scan: one capture per stop
    assert first["captures"] == first["acquired"] == stops
    assert main(args) == 2
    assert "--resume" in capsys.readouterr().err
    assert main([*args, "--resume"]) == 0
    assert json.loads(capsys.readouterr().out)["already_done"] == stops


def test_acquire_refuses_an_edited_plan(tmp_path, capsys):
    plan_dir = tmp_path / "plan"
    assert main(["plan", "--out", str(plan_dir), "--step-deg", "30", "--no-plot"]) == 0
    rig = plan_dir / "rig.toml"
    rig.write_text(rig.read_text().replace("radius_mm = 350.0", "radius_mm = 340.0"))
    assert (
        main(
            ["acquire", "--kind", "material", "--plan", str(plan_dir), "--out", str(tmp_path / "s")]
        )
        == 2
    )
    assert "does not match" in capsys.readouterr().err


def test_fill_nearest_and_pca_with_a_saved_prior(tmp_path, capsys):
    import numpy as np

    from robogonio.brdf.pca import build_prior, training_from_fits
    from robogonio.brdf.samples import Samples
    from robogonio.frames import cartesian_from_spherical
    from robogonio.io.materials import load_material
    from robogonio.io.merl import read_merl
    from robogonio.io.prior import write_prior
    from robogonio.io.samples import write_samples

    rng = np.random.default_rng(0)
    th = np.arccos(rng.uniform(0.1, 1, (2, 300)))
    ph = rng.uniform(-np.pi, np.pi, (2, 300))
    wi = cartesian_from_spherical(1, th[0], ph[0])
    wo = cartesian_from_spherical(1, th[1], ph[1])
    write_samples(tmp_path / "s.csv", Samples.from_arrays(wi, wo, load_material("plastic")(wi, wo)))
    assert main(["fill", str(tmp_path / "s.csv"), "--out", str(tmp_path / "nn.binary")]) == 0
    assert "directional albedo" in capsys.readouterr().out
    names = ["merl/blue-acrylic", "merl/delrin"]
    fits = [load_material(n) for n in names]
    write_prior(build_prior(training_from_fits(fits), names), tmp_path / "prior")

    def fill(*extra):
        return main(["fill", str(tmp_path / "s.csv"), "--method", "pca", *extra])

    assert fill("--prior", str(tmp_path / "prior"), "--out", str(tmp_path / "pca.binary")) == 0
    cube = read_merl(tmp_path / "pca.binary")
    assert np.isfinite(cube[0, 0]).all()
    assert fill("--prior", str(tmp_path / "nothing"), "--out", str(tmp_path / "x.binary")) == 2


def test_calibrate_from_a_calibration_session(tmp_path, capsys):
    out = tmp_path / "cb"
    assert (
        main(
            [
                "acquire",
                "--kind",
                "checkerboard",
                "--calibration-poses",
                "14",
                "--out",
                str(out),
                "--scale",
                "0.1",
                "--json",
            ]
        )
        == 0
    )
    capsys.readouterr()
    assert main(["calibrate", "handeye", str(out), "--method", "park"]) == 0
    text = capsys.readouterr().out
    assert "intrinsics: fx" in text and "cam2flange (park)" in text
    assert json.loads((out / "calibration" / "handeye.json").read_text())["method"] == "park"
    # The photometric refinement drives the twin of that session again.
    assert main(["calibrate", "refine", str(out), "--evaluations", "2", "--frames", "1"]) == 0
    text = capsys.readouterr().out
    assert "E " in text and "against the twin's truth: optical axis" in text
    photo = json.loads((out / "calibration" / "photometric.json").read_text())
    assert (
        photo["method"] == "photometric" and (out / "calibration" / "fig6_difference.png").exists()
    )
    from robogonio.workflows.score import axis_errors

    after = axis_errors(out, photo)["axis_error_after"]
    assert after["deg"] < AXIS_DEG and after["mm"] < AXIS_MM
    assert (
        main(
            [
                "acquire",
                "--kind",
                "material",
                "--calibration-poses",
                "5",
                "--out",
                str(tmp_path / "m"),
            ]
        )
        == 2
    )
    assert "checkerboard and artifact" in capsys.readouterr().err
    # One calibration record for the reduction: the photometric result wins over hand-eye.
    rec_path = tmp_path / "calib.json"
    cal = ["calibrate", "combine", "--calibration", str(out / "calibration")]
    assert main([*cal, "--out", str(rec_path)]) == 0
    assert "bulbs stay at their nominal positions" in capsys.readouterr().out
    rec = json.loads(rec_path.read_text())
    assert rec["cam2flange"] == photo["cam2flange"]
    assert rec["sources"]["cam2flange"].endswith("photometric.json") and "K" in rec
    from robogonio.config import default_config
    from robogonio.workflows.reduce import geometry_from

    intr = json.loads((out / "calibration" / "intrinsics.json").read_text())
    geo = geometry_from(default_config(), (intr["image_height"], intr["image_width"]), rec)
    np.testing.assert_allclose(geo.camera.cam2flange, photo["cam2flange"])
    assert main([*cal, "--out", str(rec_path), "--bulbs", str(tmp_path / "none.json")]) == 2
    assert main(["calibrate", "combine", "--out", str(rec_path)]) == 2


def test_calibrate_handeye_from_a_poses_file(tmp_path, capsys, cfg, rng):
    from scipy.spatial.transform import Rotation

    from robogonio.frames import invert_transform, transform_from_rotation

    X = cfg.camera.cam2flange
    W = transform_from_rotation(Rotation.identity(), [400.0, 0, 322])
    F = [
        transform_from_rotation(Rotation.from_rotvec(rng.normal(0, 0.6, 3)), rng.normal(0, 80, 3))
        for _ in range(8)
    ]
    T = [invert_transform(f @ X) @ W for f in F]
    src = tmp_path / "poses.json"
    src.write_text(
        json.dumps({"flange2base": [f.tolist() for f in F], "target2cam": [t.tolist() for t in T]})
    )
    assert main(["calibrate", "handeye", "--poses-json", str(src)]) == 0
    got = np.array(json.loads((tmp_path / "handeye.json").read_text())["cam2flange"])
    np.testing.assert_allclose(got, X, atol=1e-6)
    assert "8 poses" in capsys.readouterr().out
    src.write_text(json.dumps({"flange2base": []}))
    assert main(["calibrate", "handeye", "--poses-json", str(src)]) == 2
    assert "target2cam" in capsys.readouterr().err


def test_calibrate_poses_and_lights_on_small_sessions(tmp_path, capsys):
    art, mir = tmp_path / "a", tmp_path / "m"
    args = ["--calibration-poses", "4", "--out", str(art), "--json"]
    assert main(["acquire", "--kind", "artifact", *args]) == 0
    capsys.readouterr()
    assert main(["calibrate", "poses", str(art)]) == 2  # no annotation, no terminal
    assert "--centres" in capsys.readouterr().err
    assert main(["calibrate", "poses", str(art), "--from-truth"]) == 0
    text = capsys.readouterr().out
    assert "images fitted" in text and "against the twin's truth" in text
    assert (
        main(["acquire", "--kind", "mirror", "--step-deg", "30", "--out", str(mir), "--json"]) == 0
    )
    capsys.readouterr()
    assert main(["calibrate", "lights", str(mir)]) == 0
    text = capsys.readouterr().out
    assert "bulbs measured" in text and "bulb 12" in text
    assert (mir / "calibration" / "bulbs.json").exists()


def test_acquire_dry_run_on_the_real_cell(tmp_path, capsys):
    out = tmp_path / "dry"
    args = ["acquire", "--kind", "spectralon", "--out", str(out), "--step-deg", "30"]
    assert main([*args, "--rig", "real", "--dry-run"]) == 0
    said = capsys.readouterr().out
    assert "none sent" in said
    lines = (out / "dry_run.txt").read_text().splitlines()
    assert lines[0].startswith("capture 0: robot  MoveAbsJ [")
    assert not (out / "session.json").exists()  # nothing acquired
    assert main([*args, "--dry-run"]) == 2  # the twin has no dry run
    assert "--rig real" in capsys.readouterr().err


def test_filling_in_the_hardware_section_keeps_the_plan(tmp_path, capsys):
    plan_dir = tmp_path / "plan"
    assert main(["plan", "--out", str(plan_dir), "--step-deg", "30", "--no-plot"]) == 0
    rig = plan_dir / "rig.toml"
    text = rig.read_text()
    assert 'camera_cti = ""' in text and 'lights_port = "/dev/ttyACM0"' in text
    rig.write_text(
        text.replace('camera_cti = ""', 'camera_cti = "/opt/spinnaker/lib/spinnaker.cti"').replace(
            'lights_port = "/dev/ttyACM0"', 'lights_port = "/dev/ttyACM1"'
        )
    )
    args = ["acquire", "--kind", "mirror", "--plan", str(plan_dir), "--rig", "real", "--dry-run"]
    assert main([*args, "--out", str(tmp_path / "dry")]) == 0
    assert "none sent" in capsys.readouterr().out


def test_a_cell_that_cannot_be_reached_is_a_device_error(tmp_path, capsys, monkeypatch):
    rig = tmp_path / "rig.toml"
    assert main(["init", str(rig)]) == 0
    rig.write_text(
        rig.read_text()
        .replace('camera_cti = ""', 'camera_cti = "/opt/vendor/producer.cti"')
        .replace('lights_port = "/dev/ttyACM0"', f'lights_port = "{tmp_path / "no-such-port"}"')
    )
    args = ["acquire", "--config", str(rig), "--rig", "real", "--kind", "spectralon"]
    args += ["--step-deg", "30", "--out", str(tmp_path / "s")]
    monkeypatch.delenv("ROBOGONIO_RWS_USER", raising=False)
    monkeypatch.delenv("ROBOGONIO_RWS_CREDENTIALS", raising=False)
    assert main(args) == 2
    assert "no RWS credentials" in capsys.readouterr().err
    monkeypatch.setenv("ROBOGONIO_RWS_USER", "lab")
    monkeypatch.setenv("ROBOGONIO_RWS_PASSWORD", "pw")
    assert main(args) == 4
    assert "check [hardware] lights_port" in capsys.readouterr().err
    assert not (tmp_path / "s").exists()  # no session for a cell that is not there


def test_cell_check_names_what_is_missing(tmp_path, capsys, monkeypatch):
    rig = tmp_path / "rig.toml"
    assert main(["init", str(rig)]) == 0
    monkeypatch.setenv("ROBOGONIO_RWS_USER", "lab")
    monkeypatch.setenv("ROBOGONIO_RWS_PASSWORD", "pw")
    assert main(["cell", "--config", str(rig)]) == 2
    assert "camera_cti is not set" in capsys.readouterr().err
    rig.write_text(rig.read_text().replace("/dev/ttyACM0", str(tmp_path / "no-such-port")))
    assert main(["cell", "--config", str(rig), "--no-camera"]) == 4
    assert "lights_port" in capsys.readouterr().err
    text = rig.read_text().replace('camera_cti = ""', 'camera_cti = "producer.cti"')
    rig.write_text(
        text.replace("camera_filter_wheel_nm = []", "camera_filter_wheel_nm = [450, 550]")
    )
    assert main(["cell", "--config", str(rig)]) == 2  # before any device is opened
    assert "no filter wheel's driver yet" in capsys.readouterr().err


def test_materials_lists_what_acquire_takes(capsys):
    assert main(["materials"]) == 0
    out = capsys.readouterr().out
    assert "rgl/paper_blue_rgb" in out and "merl/alum-bronze" in out and "lambertian" in out
    assert main(["materials", "--json"]) == 0
    names = json.loads(capsys.readouterr().out)
    assert "rgl/satin_gold_rgb" in names
    from robogonio.cli import build_parser
    from robogonio.io.materials import DEFAULT_MATERIAL

    assert DEFAULT_MATERIAL in names  # the demo's and plain acquire's default is shipped
    for cmd in (["demo"], ["acquire", "--kind", "material", "--out", "s"]):
        assert build_parser().parse_args(cmd).material == DEFAULT_MATERIAL
    from robogonio.io.materials import load_material

    with pytest.raises(ValueError, match="robogonio materials"):
        load_material("rgl/no_such_fit")


def _parsers(parser, path=()):
    import argparse

    yield path, parser
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for name, sub in action.choices.items():
                yield from _parsers(sub, (*path, name))


def test_every_help_text_states_its_default(capsys):
    """Each option with a default says it in ``--help`` (a flag or an option the command
    works out has none); every subcommand has its own help.
    """
    from robogonio.cli import build_parser

    seen = 0
    for path, parser in _parsers(build_parser()):
        text = parser.format_help()
        for action in parser._actions:
            if not action.option_strings or action.default in (None, False, True, "==SUPPRESS=="):
                continue
            seen += 1
            i = text.index(action.option_strings[-1], text.index("options:"))
            j = min([text.find("\n  -", i + 1) % (len(text) + 1), len(text)])
            assert "default" in text[i:j], (path, action.option_strings)
    assert seen > 20
    from robogonio.cli import main

    capsys.readouterr()
    assert main(["prior", "select", "--help"]) == 0
    assert "--n N" in capsys.readouterr().out
