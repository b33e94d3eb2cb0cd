"""The report reads as a paper's table: quantities with their units and significant digits,
nested figures as tables of their own, no Python values.
"""

import re

from robogonio.io.summary import DemoSummary
from robogonio.render.report import write_report

SUMMARY = {
    "material": "rgl/paper_blue_rgb",
    "seed": 0,
    "step_deg": 15.0,
    "image_size": [422, 338],
    "plan": {"stops": 80, "captures": 900, "modeled_s": 1200.0},
    "steps": [{"step": "plan the hemisphere", "compute_s": 1.234, "robot_s": None}],
    "totals": {"compute_s": 1.2, "robot_s": 0.0},
    "calibration": {
        "intrinsics_rms_px": 0.03775050735497721,
        "intrinsics_std_px": [0.21034, 0.2133, 0.30151, 0.2211],
        "photometric_energy": [241.4789994484713, 159.84635342735282],
        "pose_images_failed": 1,
        "bulbs_nominal_kept": [0, 12],
        "bulbs_used": list(range(13)),
        "bulbs_from_nominal": [{"bulb": 1, "offset_mm": 2.1158829962893253, "std_mm": 1.6376}],
    },
    "reduction": {"uncertainty": {"regions": {"diffuse": {"samples": 3,
                                                          "median": {"noise": [0.01] * 3}}}}},
    "errors": {
        "handeye": {"rotation_deg": 0.11022119934133795, "translation_mm": 1.7897448510472527},
        "optical_axis_after_photometric": {"deg": 0.0896969, "mm": 0.0581368},
        "camera_poses": {
            "images": 275, "angle_median_deg": 0.1021, "angle_p90_deg": 0.1313,
            "position_median_mm": 0.2984, "position_p90_mm": 0.5423,
            "ray_median_deg": 0.0355, "ray_p90_deg": 0.0690,
        },
        "bulbs": {"bulbs": 11, "position_median_mm": 1.4589490656729422, "position_max_mm": 2.99,
                  "direction_median_deg": 0.024, "direction_max_deg": 0.0597},
        "coverage": {"fraction_all_channels": 0.975,
                     "regions": {"diffuse": {"samples": 3, "fraction": [1.0] * 3}},
                     "valid": 2353, "left_out": {"sample_channels": 2355, "masked": 0,
                                                 "no_uncertainty": 0, "true_brdf_zero": 2},
                     "median_expanded": [0.05, 0.03, 0.03], "median_rel_err": [0.01] * 3},
        "samples": {"rel_err_median": [0.01] * 3, "rel_err_p90": [0.09] * 3,
                    "masked_fraction": [0.0] * 3},
        "fills": {"nearest": {"label": "nearest", "log_rmse": [0.3] * 3,
                              "rel_err_median": [0.08] * 3}},
    },
}  # fmt: skip


def cells(html: str) -> list[str]:
    return re.findall(r"<td>(.*?)</td>", html)


def test_the_calibration_tables_carry_units_and_few_digits(tmp_path):
    html = write_report(tmp_path / "r.html", DemoSummary.from_dict(SUMMARY), []).read_text()
    values = cells(html)
    assert not [v for v in values if "{" in v or "[" in v], "a Python value in a cell"
    assert not [v for v in values if re.search(r"\d\.\d{5,}", v)], "a float of many digits"
    assert "0.11 deg, 1.79 mm" in values  # hand-eye against the truth
    assert "1.46 mm / 2.99 mm" in values  # bulbs: median / max
    assert "241.5 -&gt; 159.8 DN" in values  # the energy, before and after
    assert "0.21 px / 0.213 px / 0.302 px / 0.221 px" in values  # the intrinsics' std
    assert "0, 12" in values  # the bulbs kept nominal read as a list, not a triple
    assert "2.12" in values and "1.3" in values  # bulb 1: offset, in uncertainties
    # The coverage's counts add up, and say what they leave out.
    assert "97.5 % of 2353" in values
    assert (
        "2355: 0 masked (under the noise floor or saturated), 0 without an uncertainty, "
        "2 where the true BRDF is 0" in values
    )
