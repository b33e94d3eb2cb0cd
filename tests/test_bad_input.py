"""Bad input through the command line, as a new user gives it: each case exits with its
documented code and one line naming the cause, never a traceback, and leaves every input
file byte-identical.
"""

import hashlib
import json
import re
import shutil
import sqlite3
from pathlib import Path

import numpy as np
import pytest

from robogonio.acquire import AcquireOptions, Session, acquire_twin
from robogonio.cli import main
from robogonio.rig.sim.twin import TwinParams

#: One worker runs this module: its module fixtures are built once.
pytestmark = pytest.mark.xdist_group("test_bad_input")

TINY = TwinParams(scale=0.03)
QUIET = AcquireOptions(progress=False)


@pytest.fixture(scope="module")
def sessions(coarse_plan, tmp_path_factory):
    d = tmp_path_factory.mktemp("sessions")
    for name, kind, seed in (("m", "material", 4), ("s", "spectralon", 4), ("s5", "spectralon", 5)):
        acquire_twin(
            coarse_plan,
            kind,
            d / name,
            material="lambertian:0.5",
            seed=seed,
            params=TINY,
            options=QUIET,
        )
    return d


@pytest.fixture
def work(sessions, tmp_path):
    for name in ("m", "s", "s5"):
        shutil.copytree(sessions / name, tmp_path / name)
    return tmp_path


def digest(paths) -> dict:
    out = {}
    for p in paths:
        for f in [p] if p.is_file() else sorted(x for x in p.rglob("*") if x.is_file()):
            if not f.name.startswith("journal.sqlite-"):  # SQLite's own WAL files
                out[str(f)] = hashlib.sha256(f.read_bytes()).hexdigest()
    return out


def first_frame(root):
    with Session.open(root) as s:
        return root / s.captures()[0].images[0], root / s.captures()[3].images[0]


def calib(work, **fields):
    path = work / "calib.json"
    path.write_text(json.dumps(fields))
    return path


def halve(path):
    path.write_bytes(path.read_bytes()[: path.stat().st_size // 2])


def reduce_args(work, *extra):
    return [
        "reduce",
        str(work / "m"),
        "--reference",
        str(work / "s"),
        "--out",
        str(work / "out.csv"),
        *extra,
    ]


def _reduce_to(work, out):
    return ["reduce", str(work / "m"), "--reference", str(work / "s"), "--out", str(out)]


def _incomplete(work):
    db = sqlite3.connect(work / "s" / "journal.sqlite")
    db.execute("DELETE FROM captures WHERE capture >= 40")
    db.commit()
    db.close()
    return reduce_args(work)


def _other_plan_poses(work):
    with Session.open(work / "m") as s:
        stops = sorted({c.stop for c in s.captures()})
    shifted = np.eye(4)
    shifted[:3, 3] = [0.0, 0.0, 350.0]  # every stop at the zenith: poses of another plan
    return reduce_args(
        work,
        "--calibration",
        str(calib(work, stop_cam2sample={str(k): shifted.tolist() for k in stops})),
    )


CASES = {
    # reduce trusts nothing on disk
    "a frame halved in place": (
        lambda w: (halve(first_frame(w / "m")[1]), reduce_args(w))[1],
        "fails its checksum",
    ),
    "a header that claims a huge frame": (
        lambda w: (
            first_frame(w / "m")[0].write_bytes(first_frame(w / "m")[0].read_bytes()[:400]),
            reduce_args(w),
        )[1],
        "not a readable frame|header claims",
    ),
    "a reference of another twin": (
        lambda w: ["reduce", str(w / "m"), "--reference", str(w / "s5"), "--out", str(w / "o.csv")],
        "another device",
    ),
    "an incomplete reference": (_incomplete, "incomplete"),
    "camera poses of another plan": (_other_plan_poses, "from where the robot put the camera"),
    "intrinsics of images of another size": (
        lambda w: reduce_args(
            w, "--calibration", str(calib(w, K=_K_844().tolist(), image_size=[844, 676]))
        ),
        "camera matrix is for 844 x 676 px images",
    ),
    "intrinsics of other images, their size not recorded": (
        lambda w: reduce_args(w, "--calibration", str(calib(w, K=_K_844().tolist()))),
        "principal point .* lies far from the centre",
    ),
    # calibration steps refuse nonsense before they start (they crashed or accepted it)
    "a refinement averaging 0 frames": (
        lambda w: ["calibrate", "refine", str(w / "m"), "--frames", "0"],
        "frames averaged per image must be 1 or more",
    ),
    "a refinement of 0 evaluations": (
        lambda w: ["calibrate", "refine", str(w / "m"), "--evaluations", "0"],
        "rig evaluations of the energy must be 1 or more",
    ),
    "a mirror a thousand kilometres above the sample": (
        lambda w: ["calibrate", "lights", str(w / "m"), "--mirror-z", "1e9"],
        "mirror surface height 1e\\+09 mm",
    ),
    "sphere centres with a NaN": (
        lambda w: ["calibrate", "poses", str(w / "m"), "--centres", str(_nan_centres(w))],
        "centre 1 of centres_px is not a number",
    ),
    "a plan folder and a step": (
        lambda w: [
            "acquire",
            "--kind",
            "material",
            "--out",
            str(w / "new"),
            "--plan",
            str(w / "m" / "plan"),
            "--step-deg",
            "15",
        ],
        "a plan folder carries its own rig.toml and grid",
    ),
    "a billion calibration poses": (
        lambda w: [
            "acquire",
            "--kind",
            "checkerboard",
            "--out",
            str(w / "new"),
            "--calibration-poses",
            "1000000000",
        ],
        "calibration takes 3 to 1000 poses",
    ),
    # outputs never land on inputs, and are checked before the work
    "a plan written into a session": (
        lambda w: ["plan", "--step-deg", "30", "--no-plot", "--out", str(w / "m" / "plan")],
        "lies in the session",
    ),
    "a rig.toml forced into a session": (
        lambda w: ["init", str(w / "m" / "plan" / "rig.toml"), "--force"],
        "lies in the session",
    ),
    "a reduction whose budget file is the calibration": (
        lambda w: [
            *_reduce_to(w, w / "x.csv"),
            "--calibration",
            str(_json_named(w, "x_budget.csv")),
        ],
        "is one of the command's inputs",
    ),
    "a reduction into a folder that does not exist": (
        lambda w: _reduce_to(w, w / "no-such-folder" / "s.csv"),
        "there is no folder",
    ),
    "hand-eye written over its robot poses": (
        lambda w: [
            "calibrate",
            "handeye",
            "--images",
            str(w),
            "--robot-poses",
            str(_json_named(w, "robot_poses.csv")),
            "--out",
            str(w / "robot_poses.csv"),
        ],
        "is one of the command's inputs",
    ),
    "a combined calibration over its intrinsics": (
        lambda w: [
            "calibrate",
            "combine",
            "--calibration",
            str(_cal_folder(w)),
            "--out",
            str(w / "cal" / "intrinsics.json"),
        ],
        "is one of the command's inputs",
    ),
    "a region of radius 0": (lambda w: reduce_args(w, "--roi-radius-mm", "0"), "positive"),
    "a negative region": (lambda w: reduce_args(w, "--roi-radius-mm", "-15"), "positive"),
    "a calibration that is a list": (
        lambda w: reduce_args(w, "--calibration", str(_list(w))),
        "JSON object",
    ),
    "a camera matrix of zeros": (
        lambda w: reduce_args(w, "--calibration", str(calib(w, K=np.zeros((3, 3)).tolist()))),
        "focal lengths must be positive",
    ),
    "three distortion coefficients": (
        lambda w: reduce_args(w, "--calibration", str(calib(w, distortion=[0.1, 0.0, 0.0]))),
        "3 coefficients",
    ),
    "camera-to-flange in metres": (
        lambda w: reduce_args(w, "--calibration", str(calib(w, cam2flange=_metres()))),
        "metres",
    ),
    # outputs that would destroy data
    "reduce into the session": (
        lambda w: [
            "reduce",
            str(w / "m"),
            "--reference",
            str(w / "s"),
            "--out",
            str(w / "m" / "session.json"),
        ],
        "lies in the session",
    ),
    "reduce into a folder": (
        lambda w: ["reduce", str(w / "m"), "--reference", str(w / "s"), "--out", str(w)],
        "is a folder",
    ),
    "fill over its input": (
        lambda w: ["fill", str(_csv(w)), "--out", str(_csv(w))],
        "one of the command's inputs",
    ),
    "fill under a file": (
        lambda w: ["fill", str(_csv(w)), "--out", str(_csv(w) / "x.binary")],
        "is a file, not a folder",
    ),
    "plan into a file": (lambda w: ["plan", "--out", str(_csv(w)), "--no-plot"], "exists"),
    # useless results
    "a plan without captures": (
        lambda w: ["plan", "--config", str(_no_pairs(w)), "--out", str(w / "p"), "--no-plot"],
        "no .stop, light. pair",
    ),
    "fill with eta nan": (
        lambda w: [
            "fill",
            str(_csv(w)),
            "--method",
            "pca",
            "--prior",
            str(w / "nothing"),
            "--eta",
            "nan",
        ],
        "prior|eta",
    ),
    "calibration poses 0": (
        lambda w: [
            "acquire",
            "--kind",
            "artifact",
            "--out",
            str(w / "a"),
            "--calibration-poses",
            "0",
        ],
        "calibration takes 3 to 1000 poses, got 0",
    ),
    "a twin of scale 0": (
        lambda w: ["acquire", "--kind", "spectralon", "--out", str(w / "z"), "--scale", "0"],
        "scale must be",
    ),
    # calibration inputs
    "combine a malformed bulbs file": (
        lambda w: [
            "calibrate",
            "combine",
            "--calibration",
            str(_cal_folder(w)),
            "--bulbs",
            str(_bulbs(w)),
            "--out",
            str(w / "c.json"),
        ],
        "bulbs_sample_mm",
    ),
    "hand-eye poses in metres": (
        lambda w: ["calibrate", "handeye", "--poses-json", str(_poses_in_metres(w))],
        "metres",
    ),
    # readers through the commands
    "samples with theta 95": (
        lambda w: ["fill", str(_text(w, "t.csv", CSV_BAD)), "--out", str(w / "f.binary")],
        r"line 2, column 'theta_i_deg'",
    ),
    "a MERL file of 7 bytes": (
        lambda w: [
            "acquire",
            "--kind",
            "material",
            "--out",
            str(w / "x"),
            "--material",
            str(_text(w, "x.binary", "1234567")),
        ],
        "truncated MERL file",
    ),
    "a prior with a wrong-size array": (
        lambda w: [
            "fill",
            str(_csv(w)),
            "--method",
            "pca",
            "--prior",
            str(_bad_prior(w)),
            "--out",
            str(w / "f.binary"),
        ],
        "shape",
    ),
    "a MERL material of unmeasured cells only": (
        lambda w: [
            "acquire",
            "--kind",
            "material",
            "--out",
            str(w / "x"),
            "--material",
            str(_merl(w, "unmeasured.binary", -1.0)),
        ],
        "no cell of this MERL file holds a BRDF value",
    ),
    "a prior with NaN in its mean": (
        lambda w: [
            "fill",
            str(_csv(w)),
            "--method",
            "pca",
            "--prior",
            str(_bad_prior(w, mean=np.full(10, np.nan))),
            "--out",
            str(w / "f.binary"),
        ],
        "mean.npy holds values that are not finite",
    ),
    "a prior built from MERL files of zeros": (
        lambda w: ["prior", "build", "--from", str(_zero_merls(w)), "--cache", str(w / "cache")],
        "do not vary",
    ),
    "a plan of a 0.5 deg grid": (
        lambda w: ["plan", "--step-deg", "0.5", "--no-plot", "--out", str(w / "fine")],
        "at most 10000 are planned",
    ),
    "a rig.toml with a bad value": (
        lambda w: [
            "plan",
            "--out",
            str(w / "p"),
            "--config",
            str(_text(w, "r.toml", "[hemisphere]\nradius_mm = -3\n")),
        ],
        "radius_mm",
    ),
}


CSV_BAD = "theta_i_deg,phi_i_deg,theta_o_deg,phi_o_deg,r,g,b\n95,90,45,0,0.1,0.1,0.1\n"


def _text(w, name, text):
    p = w / name
    p.write_text(text)
    return p


def _merl(w, name, value):
    """A MERL file (header and every cell at ``value``), written byte by byte."""
    p = w / name
    p.write_bytes(
        np.array([90, 90, 180], np.int32).tobytes() + np.full(3 * 90 * 90 * 180, value).tobytes()
    )
    return p


def _zero_merls(w):
    d = w / "zeros"
    d.mkdir(exist_ok=True)
    for i in range(3):
        _merl(d, f"z{i}.binary", 0.0)
    return d


def _bad_prior(w, **override):
    """A prior folder with ``median`` of the wrong size, or the arrays ``override`` gives."""
    d = w / "prior"
    d.mkdir(exist_ok=True)
    arrays = {
        "flat": np.arange(10),
        "cos": np.ones(10),
        "median": np.ones(9),
        "mean": np.ones(10),
        "pcs": np.ones((2, 10), np.float32),
        "singular": np.ones(2),
    }
    if override:
        arrays.update(median=np.ones(10), **override)
    for name, arr in arrays.items():
        np.save(d / f"{name}.npy", arr)
    (d / "names.json").write_text('["a", "b"]')
    return d


def _no_pairs(w):
    p = w / "rig.toml"
    p.write_text("[schedule]\nmin_light_elevation_deg = 90.0\n")
    return p


def _cal_folder(w):
    from robogonio.calib.intrinsics import CameraIntrinsics
    from robogonio.io.calibration import write_intrinsics

    d = w / "cal"
    d.mkdir(exist_ok=True)
    K = np.array([[800.0, 0, 320], [0, 800.0, 240], [0, 0, 1]])
    write_intrinsics(d / "intrinsics.json", CameraIntrinsics(K, np.zeros(5), (640, 480)))
    X = np.eye(4)
    X[:3, 3] = [0.0, 60.0, 100.0]
    (d / "handeye.json").write_text(json.dumps({"cam2flange": X.tolist()}))
    return d


def _bulbs(w):
    p = w / "bulbs.json"
    p.write_text(json.dumps({"bulbs_sample_mm": {"a": 1}}))
    return p


def _poses_in_metres(w):
    from scipy.spatial.transform import Rotation

    from robogonio.frames import transform_from_rotation

    rng = np.random.default_rng(0)
    F = [
        transform_from_rotation(Rotation.from_rotvec(rng.normal(0, 0.5, 3)), rng.normal(0, 0.1, 3))
        for _ in range(6)
    ]
    p = w / "poses.json"
    p.write_text(
        json.dumps({"flange2base": [f.tolist() for f in F], "target2cam": [f.tolist() for f in F]})
    )
    return p


def _nan_centres(w):
    p = w / "centres.json"
    p.write_text('{"centres_px": [[10.0, 20.0], [NaN, 30.0], [40.0, 50.0]]}')
    return p


def _K_844():
    """A camera matrix of 844 x 676 px images (the sessions' frames are far smaller)."""
    return np.array([[1700.0, 0, 422.0], [0, 1700.0, 338.0], [0, 0, 1]])


def _json_named(w, name: str):
    p = w / name
    p.write_text("{}")
    return p


def _list(w):
    p = w / "list.json"
    p.write_text("[1, 2, 3]")
    return p


def _metres():
    X = np.eye(4)
    X[:3, 3] = [0.0, 0.06, 0.1]
    return X.tolist()


def _csv(w):
    p = w / "samples.csv"
    if not p.exists():
        p.write_text("theta_i_deg,phi_i_deg,theta_o_deg,phi_o_deg,r,g,b\n10,90,20,0,0.1,0.1,0.1\n")
    return p


@pytest.mark.parametrize("case", sorted(CASES))
def test_bad_input_is_one_line_with_exit_code_2(case, work, capsys):
    make, message = CASES[case]
    argv = make(work)
    before = digest(
        [work / n for n in ("m", "s", "s5")] + list(work.glob("*.json")) + list(work.glob("*.csv"))
    )
    code = main(argv)
    err = capsys.readouterr().err
    assert code == 2, err
    assert "Traceback" not in err and len(err.strip().splitlines()) == 1, err
    assert re.search(message, err), err
    assert digest([Path(p) for p in before]) == before


def test_partial_reduces_an_incomplete_session(work, capsys):
    assert main([*_incomplete(work), "--partial", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["pairs"] == 40


def test_an_unexpected_error_is_a_bug_with_its_log(tmp_path, monkeypatch, capsys):
    import robogonio.cli as cli

    monkeypatch.setenv("ROBOGONIO_CACHE", str(tmp_path))

    def broken(args):
        raise RuntimeError("something robogonio did not expect")

    monkeypatch.setattr(cli, "_cmd_init", broken)
    assert main(["init", str(tmp_path / "rig.toml")]) == 1
    err = capsys.readouterr().err
    assert "internal error (a bug)" in err and len(err.strip().splitlines()) == 1
    log = next((tmp_path / "logs").iterdir())
    assert "RuntimeError" in log.read_text() and str(log) in err


def test_ctrl_c_is_exit_130_in_one_line(monkeypatch, capsys, tmp_path):
    import robogonio.cli as cli

    def interrupted(args):
        raise KeyboardInterrupt

    monkeypatch.setattr(cli, "_cmd_init", interrupted)
    assert main(["init", str(tmp_path / "rig.toml")]) == 130
    assert capsys.readouterr().err.strip() == "robogonio init: interrupted"


def test_a_deleted_working_folder_is_named(tmp_path, monkeypatch):
    from robogonio.exits import exit_for

    gone = tmp_path / "gone"
    gone.mkdir()
    monkeypatch.chdir(gone)
    gone.rmdir()
    try:
        Path("x.csv").resolve(strict=False).parent.stat()
        import os

        os.getcwd()
    except FileNotFoundError as exc:
        code, line = exit_for(exc, "fill")
    else:
        pytest.skip("this system keeps a deleted working folder readable")
    assert code == 2 and "working folder no longer exists" in line
