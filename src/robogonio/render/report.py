"""A self-contained HTML report of a run: tables, errors, renderings and plots (images inlined
as base64 PNG, so the file can be mailed or archived alone).
"""

from __future__ import annotations

import base64
import html
from pathlib import Path

from robogonio.io.summary import CalibrationFigures, DemoSummary, TruthErrors
from robogonio.render.notices import notices

__all__ = ["write_report", "write_view_report"]

_CSS = """
body { font-family: sans-serif; max-width: 1150px; margin: 2em auto; color: #222; }
table { border-collapse: collapse; margin: 0.6em 0 1.4em; }
td, th { border: 1px solid #bbb; padding: 3px 9px; text-align: right; }
td:first-child, th:first-child { text-align: left; }
img { max-width: 100%; margin: 0.3em 0; }
figure { margin: 0.6em 0 1.4em; } figcaption { color: #555; font-size: 90%; }
"""


def _img(path, caption: str) -> str:
    data = base64.b64encode(Path(path).read_bytes()).decode()
    return (
        f'<figure><img alt="{html.escape(caption)}" src="data:image/png;base64,{data}">'
        f"<figcaption>{html.escape(caption)}</figcaption></figure>"
    )


def _stray_sentence(stray) -> str:
    """What the report says of the stray light: a light trap's fit, or the stated level."""
    if not stray or "stray_std" not in stray:
        level = (stray or {}).get("stray_fraction")
        return (
            "<p>No light trap measured the cell's stray light: it is not removed, and the "
            "stray-light term is the stated level"
            + (f" ({level:.2g} of a white diffuser's radiance)" if level is not None else "")
            + ".</p>"
        )
    pairs = zip(stray["stray_fraction"], stray["stray_std"], strict=True)
    return (
        "<p>The cell's stray light, measured through a light trap: "
        + ", ".join(f"{f:.3g} +- {u:.2g}" for f, u in pairs)
        + " of a white diffuser's radiance per channel; removed from the values, its "
        "standard uncertainty in the stray-light term.</p>"
    )


def _table(rows, head) -> str:
    h = "".join(f"<th>{html.escape(str(c))}</th>" for c in head)
    body = "".join(
        "<tr>" + "".join(f"<td>{html.escape(str(c))}</td>" for c in r) + "</tr>" for r in rows
    )
    return f"<table><tr>{h}</tr>{body}</table>"


def _fmt(v, digits=4, sep=" / "):
    """A value for a table cell: lists joined by ``sep`` (" / " for R / G / B triples)."""
    if isinstance(v, float):
        return f"{v:.{digits}g}"
    if isinstance(v, list | tuple):
        return sep.join(_fmt(x, digits) for x in v) if v else "none"
    return "" if v is None else str(v)


def _q(v, unit: str, digits: int = 3) -> str:
    """A quantity with its significant digits and unit."""
    return "" if v is None else f"{v:.{digits}g} {unit}".strip()


def _bulb_list(ids) -> str:
    return ", ".join(str(b) for b in ids) if ids else "none"


def _truth_rows(e: TruthErrors) -> list:
    """The calibration's errors against the twin's truth: (quantity, value) rows."""
    rows = []
    for he, label in (
        (e.handeye, "hand-eye"),
        (e.handeye_after_photometric, "hand-eye after the photometric refinement"),
    ):
        if he is not None:
            value = f"{_q(he.rotation_deg, 'deg')}, {_q(he.translation_mm, 'mm')}"
            rows.append((f"{label}: rotation, translation", value))
    ax = e.optical_axis_after_photometric
    if ax:
        rows.append(("optical axis after the photometric refinement: direction, position",
                     f"{_q(ax.deg, 'deg')}, {_q(ax.mm, 'mm')}"))  # fmt: skip
    cp = e.camera_poses
    if cp.images:
        for what, median, p90, unit in (
            ("angle", cp.angle_median_deg, cp.angle_p90_deg, "deg"),
            ("position", cp.position_median_mm, cp.position_p90_mm, "mm"),
            ("ray", cp.ray_median_deg, cp.ray_p90_deg, "deg"),
        ):
            rows.append((f"camera poses ({cp.images} images): {what}, median / 90 %",
                         f"{_q(median, unit)} / {_q(p90, unit)}"))  # fmt: skip
    bu = e.bulbs
    if bu.bulbs:
        for what, median, top, unit in (
            ("position", bu.position_median_mm, bu.position_max_mm, "mm"),
            ("direction", bu.direction_median_deg, bu.direction_max_deg, "deg"),
        ):
            rows.append((f"bulbs ({bu.bulbs} triangulated): {what}, median / max",
                         f"{_q(median, unit)} / {_q(top, unit)}"))  # fmt: skip
    return rows


def _residual_rows(cal: CalibrationFigures) -> list:
    """What the calibration says of itself, without the truth: (quantity, value) rows."""
    rows = [("intrinsics: reprojection rms", _q(cal.intrinsics_rms_px, "px"))]
    if cal.intrinsics_std_px:
        rows.append(("intrinsics: std of fx / fy / cx / cy (the jackknife's over the views)",
                     " / ".join(_q(v, "px") for v in cal.intrinsics_std_px)))  # fmt: skip
    energy = cal.photometric_energy
    if energy:
        rows.append(("photometric refinement: shading energy, before -> after",
                     f"{energy[0]:.1f} -> {energy[1]:.1f} DN"))  # fmt: skip
    rows.append(("artifact images without a camera pose", str(cal.pose_images_failed)))
    rows.append(("bulbs kept at their nominal positions", _bulb_list(cal.bulbs_nominal_kept)))
    return rows


def _bulb_table(cal: CalibrationFigures) -> str:
    """Each triangulated bulb's distance from its nominal position, with its uncertainty."""
    rows = [(b.bulb, f"{b.offset_mm:.2f}", f"{b.std_mm:.2f}",
             f"{b.offset_mm / b.std_mm:.1f}" if b.std_mm > 0 else "")
            for b in cal.bulbs_from_nominal]  # fmt: skip
    if not rows:
        return ""
    head = ("bulb", "from nominal, mm", "standard uncertainty, mm", "in uncertainties")
    return _table(rows, head)


def _pct(v) -> str:
    """Fractions as percent, R / G / B."""
    if isinstance(v, list | tuple):
        return " / ".join(f"{100 * x:.2f} %" for x in v)
    return f"{100 * v:.2f} %"


def _budget_section(s: DemoSummary) -> list:
    """The uncertainty budget: each term's median (green, %) per region, and the coverage."""
    u = s.reduction.get("uncertainty")
    if not u:
        return []
    regions = u["regions"]
    names = list(next(iter(regions.values()))["median"])
    rows = []
    for t in names:
        cells = []
        for r in regions.values():
            v = r["median"][t][1]
            cells.append("" if v is None else f"{100 * v:.3f}")
        rows.append((t.replace("_", " "), *cells))
    head = ("term (relative, k = 1, green, %)",
            *(f"{k} ({r['samples']} samples)" for k, r in regions.items()))  # fmt: skip
    out = ["<h2>Uncertainty budget</h2>",
           "<p>Median of each term's relative standard uncertainty over the valid samples of "
           "each region: diffuse, highlight (half vector within 10 deg of the normal) and "
           "grazing (light or view beyond 70 deg). The terms are combined in quadrature into "
           "the samples' rel_unc_r/g/b; budget.csv has every sample's terms.</p>",
           _table(rows, head)]  # fmt: skip
    lin = s.reduction.get("linearity")
    out.append(
        "<p>The sensor's response, fitted on the scan's bracketed frames: departure from "
        f"linear {lin['coefficient']:.5f} +- {lin['std']:.5f} across the range, from "
        f"{lin['pairs']} pairs of frames (chi-square per dof {lin['chi2_per_dof']:.1f}); "
        "removed from the values, its standard error in the nonlinearity term.</p>"
        if lin
        else "<p>No bracketed frames measured the sensor's response: the nonlinearity term "
        "is the stated bound.</p>"
    )
    out.append(_stray_sentence(s.reduction.get("stray_light")))
    cov = s.errors.coverage
    if cov:
        rows = [
            (
                "valid samples and channels within 2 u of the truth",
                f"{100 * cov.fraction_all_channels:.1f} % of {cov.valid}",
            )
        ]
        lo = cov.left_out
        if lo:
            rows.append(
                (
                    "  of the samples x channels",
                    f"{lo['sample_channels']}: {lo['masked']} masked (under the noise floor or "
                    f"saturated), {lo['no_uncertainty']} without an uncertainty, "
                    f"{lo['true_brdf_zero']} where the true BRDF is 0",
                )
            )
        rows += [(f"  {k}", " / ".join("" if v is None else f"{100 * v:.1f} %"
                                       for v in r["fraction"]))
                 for k, r in cov.regions.items()]  # fmt: skip
        rows.append(
            (
                "median expanded uncertainty U (k = 2), R / G / B",
                " / ".join(f"{100 * v:.2f} %" for v in cov.median_expanded),
            )
        )
        rows.append(
            (
                "median true error, R / G / B",
                " / ".join(f"{100 * v:.2f} %" for v in cov.median_rel_err),
            )
        )
        out.append(_table(rows, ("coverage against the twin's truth", "value")))
    return out


def _workflow_table(s) -> str:
    """The steps: compute time, modeled robot time and the software's share of it."""
    return _table(
        [
            (
                r.step,
                f"{r.compute_s:.1f}",
                f"{r.robot_s / 60:.1f}" if r.robot_s else "",
                f"{r.software_s / r.robot_s:.1%}" if r.robot_s and r.software_s is not None else "",
            )
            for r in s.steps
        ]
        + [
            (
                "total",
                f"{s.totals['compute_s']:.1f}",
                f"{s.totals['robot_s'] / 60:.1f}",
                f"{s.totals['software_s'] / s.totals['robot_s']:.1%}"
                if s.totals.get("robot_s")
                else "",
            )
        ],
        (
            "step",
            "compute, s (measured)",
            "robot, min (modeled)",
            "of it the software's: trials, retakes, computation between captures",
        ),
    )


def write_report(path, summary: DemoSummary, figures: list[tuple[str, str, Path]],
                 viewer: str = "") -> Path:  # fmt: skip
    """Write ``report.html``. ``figures``: (section, caption, PNG path) in order; ``viewer``:
    the interactive viewer's section (``robogonio.render.viewer``), before the figures.
    """
    s = summary
    parts = [
        "<!DOCTYPE html><html><head><meta charset='utf-8'>",
        f"<title>robogonio run: {html.escape(s.material)}</title><style>{_CSS}</style>",
        "</head><body>",
        f"<h1>robogonio: {html.escape(s.material)}</h1>",
        f"<p>Simulated cell, seed {s.seed}, {s.plan_words()}, images "
        f"{s.image_size[0]} x {s.image_size[1]} px. The workflow follows Lyngby, "
        "Matthiassen, Frisvad, Dahl and Aan&aelig;s, <i>Using a Robotic Arm for Measuring "
        "BRDFs</i> (SCIA 2019). The twin's truth is used once during the run (the sphere "
        "centres of the first artifact image, which an operator clicks on the real cell); "
        "everything below is scored against it afterwards.</p>",
        "<h2>Workflow</h2>",
        _workflow_table(s),
    ]
    says = notices(s)
    if says:
        parts.append("<h2>What to notice</h2><ul>")
        parts += [f"<li>{html.escape(t)}</li>" for t in says]
        parts.append("</ul>")
    parts.append("<h2>Calibration</h2>")
    parts.append(_table(_truth_rows(s.errors), ("against the twin's truth", "value")))
    parts.append(_table(_residual_rows(s.calibration), ("without the truth", "value")))
    parts.append(_bulb_table(s.calibration))
    parts.append("<h2>BRDF against the truth</h2>")
    e = s.errors
    parts.append(
        "<p>Relative errors in percent, R / G / B. Log-RMSE: the rms over the MERL cube's "
        "cells above the horizon of ln((f c + 0.001) / (f<sub>true</sub> c + 0.001)), "
        "c = cos &theta;<sub>i</sub> cos &theta;<sub>o</sub> (the PCA prior's mapping, which "
        "weighs grazing cells by the light they reflect); lower is better.</p>"
    )
    parts.append(
        _table(
            [
                ("samples: median relative error", _pct(e.samples.rel_err_median)),
                ("samples: 90th percentile relative error", _pct(e.samples.rel_err_p90)),
                (
                    "samples: masked (under the noise floor or saturated)",
                    _pct(e.samples.masked_fraction),
                ),
                *(
                    row
                    for f in e.fills.values()
                    for row in (
                        (f"{f.label} fill: log-RMSE", _fmt(f.log_rmse, 3)),
                        (f"{f.label} fill: median relative error", _pct(f.rel_err_median)),
                    )
                ),
            ],
            ("quantity (R / G / B)", "value"),
        )
    )
    parts += _budget_section(s)
    parts.append(viewer)
    parts += _figure_parts(figures)
    parts.append("</body></html>")
    Path(path).write_text("\n".join(parts))
    return Path(path)


def _figure_parts(figures) -> list:
    parts, section = [], None
    for sec, cap, p in figures:
        if sec != section:
            parts.append(f"<h2>{html.escape(sec)}</h2>")
            section = sec
        parts.append(_img(p, cap))
    return parts


def write_view_report(path, title: str, tables: list, figures: list, viewer: str = "") -> Path:
    """Write the report of ``robogonio view``: ``tables`` as (heading, rows, head) of figures,
    the interactive ``viewer``, then ``figures`` (section, caption, PNG path) in order.
    """
    parts = [
        "<!DOCTYPE html><html><head><meta charset='utf-8'>",
        f"<title>robogonio view: {html.escape(title)}</title><style>{_CSS}</style>",
        "</head><body>",
        f"<h1>robogonio view: {html.escape(title)}</h1>",
    ]
    for heading, rows, head in tables:
        parts += [f"<h2>{html.escape(heading)}</h2>", _table(rows, head)]
    parts.append(viewer)
    parts += _figure_parts(figures)
    parts.append("</body></html>")
    Path(path).write_text("\n".join(parts))
    return Path(path)
