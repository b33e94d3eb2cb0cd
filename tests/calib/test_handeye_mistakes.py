"""The mistakes users of hand-eye tools make most: poses in metres, inverted conventions,
swapped lists. Each is refused with what it likely is, never solved into a confident wrong
answer.
"""

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from robogonio.calib.handeye import diagnose
from robogonio.frames import invert_transform, transform_from_rotation

X_TRUE = transform_from_rotation(
    Rotation.from_euler("xyz", [2, -3, 91], degrees=True), [40.0, -25.0, 120.0]
)
W_TRUE = transform_from_rotation(Rotation.identity(), [700.0, 50.0, 20.0])


def pairs(n=12, noise_mm=0.05, seed=0):
    rng = np.random.default_rng(seed)
    F = []
    for _ in range(n):
        R = Rotation.from_euler(
            "xyz", [180 + rng.normal(0, 15), rng.normal(0, 15), rng.uniform(-90, 90)], degrees=True
        )
        F.append(transform_from_rotation(R, W_TRUE[:3, 3] + rng.normal(0, 60, 3) + [0, 0, 450]))
    F = np.array(F)
    T = np.array([invert_transform(f @ X_TRUE) @ W_TRUE for f in F])
    T[:, :3, 3] += rng.normal(0, noise_mm, (n, 3))
    return F, T


def test_good_poses_pass():
    F, T = pairs()
    he = diagnose(F, T)
    assert np.linalg.norm(he.cam2flange[:3, 3] - X_TRUE[:3, 3]) < 1.0


def test_poses_in_metres_are_refused():
    F, T = pairs()
    F[:, :3, 3] /= 1000.0
    with pytest.raises(ValueError, match="metres"):
        diagnose(F, T)


def test_inverted_flange_poses_are_named():
    F, T = pairs()
    with pytest.raises(ValueError, match="flange poses inverted"):
        diagnose(invert_transform(F), T)


def test_inverted_board_poses_are_named():
    F, T = pairs()
    with pytest.raises(ValueError, match="board poses inverted"):  # or the flange poses
        diagnose(F, invert_transform(T))


def test_swapped_or_shuffled_lists_are_refused():
    F, T = pairs()
    with pytest.raises(ValueError, match="lists swapped"):
        diagnose(T, F)
    with pytest.raises(ValueError, match="do not fit together"):
        diagnose(F, T[np.random.default_rng(1).permutation(len(T))])


def test_one_bad_pose_is_named_not_the_whole_set():
    from robogonio.calib.handeye import PoseOutlier

    F, T = pairs()
    F[5, :3, 3] += [40.0, -30.0, 0.0]  # one reading of the wrong line, or a typo
    with pytest.raises(PoseOutlier, match=r"pose 5 .* without it they fit") as info:
        diagnose(F, T)
    assert info.value.index == 5
    keep = np.arange(len(F)) != 5
    assert np.linalg.norm(diagnose(F[keep], T[keep]).cam2flange[:3, 3] - X_TRUE[:3, 3]) < 1.0


def test_noisy_poses_can_be_solved_on_request_with_the_diagnosis(tmp_path, capsys):
    import json

    from robogonio.calib.handeye import PoorFit
    from robogonio.cli import main

    # Camera poses noisier than a real cell gives (a peer benchmark refused at 46 mm / 2.3 deg).
    F, T = pairs(n=15, noise_mm=12.0, seed=3)
    rng = np.random.default_rng(4)
    for k in range(len(T)):
        dR = Rotation.from_rotvec(np.radians(rng.normal(0, 1.2, 3))).as_matrix()
        T[k, :3, :3] = dR @ T[k, :3, :3]
    with pytest.raises(PoorFit, match="do not fit together") as info:
        diagnose(F, T)
    assert info.value.handeye is not None
    src = tmp_path / "poses.json"
    src.write_text(json.dumps({"flange2base": F.tolist(), "target2cam": T.tolist()}))
    out = tmp_path / "he.json"
    assert main(["calibrate", "handeye", "--poses-json", str(src), "--out", str(out)]) == 2
    assert not out.exists()
    assert "A poor fit can be accepted all the same (--accept-poor-fit)" in capsys.readouterr().err
    code = main(["calibrate", "handeye", "--poses-json", str(src), "--out", str(out),
                 "--accept-poor-fit"])  # fmt: skip
    assert code == 0
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "warning: accepted a poor fit" in err
    rec = json.loads(out.read_text())
    assert "do not fit together" in rec["diagnosis"]
    # Solved, not invented: within the noise of the true mounting.
    assert np.linalg.norm(np.array(rec["cam2flange"])[:3, 3] - X_TRUE[:3, 3]) < 30.0
