"""What a reader should notice: each sentence appears when its condition holds, and not
otherwise.
"""

import copy

from robogonio.io.summary import DemoSummary
from robogonio.render.notices import BULB_FAR_SIGMA
from robogonio.render.notices import notices as notices_of

QUIET = {
    "calibration": {
        "photometric_energy": [187.2, 173.4],
        "pose_images_failed": 0,
        "bulbs_nominal_kept": [],
        "bulbs_from_nominal": [{"bulb": 8, "offset_mm": 0.5, "std_mm": 0.5}],
    },
    "errors": {
        "handeye": {"rotation_deg": 0.09, "translation_mm": 2.1},
        "handeye_after_photometric": {"rotation_deg": 0.05, "translation_mm": 0.3},
        "samples": {"masked_fraction": [0.0, 0.01, 0.0]},
        "coverage": {"fraction_all_channels": 0.95},
        "fills": {
            "nearest": {
                "label": "nearest",
                "log_rmse": [0.3, 0.3, 0.3],
                "rel_err_median": [0.02, 0.02, 0.02],
            },
            "pca": {"label": "PCA", "log_rmse": [0.2, 0.2, 0.2], "rel_err_median": [0.01] * 3},
        },
    },
}


def notices(summary: dict) -> list[str]:
    """The notices of a summary given as its JSON (the parts a test leaves out keep their
    defaults).
    """
    return notices_of(DemoSummary.from_dict(summary))


def _with(path, value):
    s = copy.deepcopy(QUIET)
    d = s
    for k in path[:-1]:
        d = d[k]
    d[path[-1]] = value
    return s


def test_a_run_without_surprises_says_only_which_fill_wins():
    (says,) = notices(QUIET)
    assert "PCA fill is better than the nearest fill in every channel, in log-RMSE and" in says
    assert "weigh" not in says  # no mixed verdict to explain


def test_each_surprise_is_said():
    cases = [
        (("calibration", "photometric_energy"), [187.2, 187.3], "found no lower energy"),
        (
            ("errors", "handeye_after_photometric"),
            {"rotation_deg": 0.1, "translation_mm": 0.3},
            "worse in rotation (0.09 -> 0.1 deg)",
        ),
        (("calibration", "pose_images_failed"), 2, "2 artifact image(s) gave no camera pose"),
        (
            ("calibration", "bulbs_from_nominal"),
            [{"bulb": 8, "offset_mm": 0.5 * (BULB_FAR_SIGMA + 1), "std_mm": 0.5}],
            "Bulb 8 is 2.0 mm from its nominal position, 4 times",
        ),
        (("calibration", "bulbs_nominal_kept"), [0, 1, 2, 5, 7, 8], "Bulbs 0-2, 5, 7-8 kept"),
        (("errors", "samples", "masked_fraction"), [0.2, 0.0, 0.0], "masked (R 20%)"),
        (("errors", "coverage", "fraction_all_channels"), 0.7, "within 2 u for only 70%"),
        (
            ("errors", "fills", "pca", "rel_err_median"),
            [0.03, 0.01, 0.03],
            "wins median relative error in G only: the two metrics weigh",
        ),
        (
            ("errors", "fills", "pca"),
            {"label": "PCA", "log_rmse": [9.0, 9.0, 9.0], "rel_err_median": [9.0, 9.0, 9.0]},
            "The nearest fill is better than the PCA fill in every channel, in log-RMSE and",
        ),
    ]
    for path, value, expected in cases:
        said = " ".join(notices(_with(path, value)))
        assert expected in said, (path, said)
    # a bulb that no capture lights is not said to be kept nominal
    s = _with(("calibration", "bulbs_nominal_kept"), [0, 5])
    s["calibration"]["bulbs_used"] = list(range(1, 13))
    assert "Bulb 5 kept its nominal position" in " ".join(notices(s))
    s["calibration"]["bulbs_nominal_kept"] = [0]
    assert not any("kept their nominal" in t for t in notices(s))
    # no refinement worse than the truth is claimed when the refinement did not run through
    s = _with(("calibration", "photometric_energy"), [187.2, 187.3])
    s["errors"]["handeye_after_photometric"] = {"rotation_deg": 0.1, "translation_mm": 2.2}
    assert not any("worse in" in t for t in notices(s))


def test_a_summary_without_errors_says_nothing():
    assert notices({}) == []


def test_the_truth_free_check_is_said_when_it_flags_the_statement():
    says = "the repeated measurements scatter 1.62 times as much as the stated uncertainty says"
    s = copy.deepcopy(QUIET)
    s["reduction"] = {"uncertainty": {"check": {"flagged": ["all"], "says": says}}}
    assert any(says in line for line in notices(s))
    s["reduction"]["uncertainty"]["check"]["flagged"] = []
    assert not any(says in line for line in notices(s))


def test_a_bulb_that_disagrees_is_said():
    says = "bulb 7's samples read +3.1 % (R) against the same configurations lit by the others"
    s = copy.deepcopy(QUIET)
    check = {"flagged": [], "says": "", "bulbs": {"flagged": [7], "says": says}}
    s["reduction"] = {"uncertainty": {"check": check}}
    assert any("Bulb 7's samples read +3.1 %" in line for line in notices(s))
    check["bulbs"]["flagged"] = []
    assert not any("Bulb 7" in line for line in notices(s))


def test_a_summary_with_a_foreign_figure_is_refused():
    import pytest

    bad = _with(("errors", "handeye"), {"rotation": 0.1, "translation_mm": 0.3})
    with pytest.raises(ValueError, match=r"not a demo's summary .PoseError: unknown rotation"):
        notices(bad)
    with pytest.raises(ValueError, match="errors: unknown fits"):
        notices(_with(("errors", "fits"), {}))
