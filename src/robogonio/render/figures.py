"""The figures of a run: renderings of the truth and each fill with their error images
(Fig. 9), BRDF plots, the uncertainty, the instrument (trajectory, captures, the
photometric refinement's difference images, a sweep of bulbs).

``demo_figures`` writes them as PNGs and returns (section, caption, path) for the report;
it draws what it is given and reads no session.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

__all__ = [
    "BACKGROUND",
    "ERROR_BACKGROUND",
    "ERROR_FULL_SCALE",
    "Sweep",
    "brdf_figures",
    "demo_figures",
    "error_heat",
    "error_scale",
    "renderings",
]


@dataclass(frozen=True)
class Sweep:
    """The material under each bulb from one stop (Fig. 4): the first frame of each capture,
    its exposure, the session's black level and the bulbs.
    """

    stop: int
    images: list
    exposures_s: list
    black_dn: float
    bulbs: list


#: The renderings' background (8-bit grey), the error images' (light, so that the dark end of
#: the scale stands out) and the relative error at full scale in the error images.
BACKGROUND, ERROR_BACKGROUND, ERROR_FULL_SCALE = 70, 235, 0.5


def error_scale(shape) -> np.ndarray:
    """An RGB uint8 tile of ``shape`` (h, w) with the error images' colour scale: a bar from
    0 to ``ERROR_FULL_SCALE`` and its labels, for the slot under the truth.
    """
    import cv2

    h, w = shape
    tile = np.full((h, w, 3), ERROR_BACKGROUND, np.uint8)
    x0, x1, y0, y1 = w // 10, w - w // 10, h // 2 - h // 16, h // 2 + h // 16
    ramp = np.linspace(0, 255, x1 - x0).astype(np.uint8)[None, :].repeat(y1 - y0, 0)
    tile[y0:y1, x0:x1] = cv2.applyColorMap(ramp, cv2.COLORMAP_INFERNO)[..., ::-1]
    font, size = cv2.FONT_HERSHEY_SIMPLEX, max(h / 640, 0.3)
    for text, x in (("0", x0), (f"{ERROR_FULL_SCALE:.0%}", x1 - int(60 * size * 1.6))):
        cv2.putText(tile, text, (x, y1 + int(30 * size * 1.6)), font, size, (0, 0, 0), 1,
                    cv2.LINE_AA)  # fmt: skip
    cv2.putText(tile, "relative error", (x0, y0 - int(14 * size * 1.6)), font, size, (0, 0, 0),
                1, cv2.LINE_AA)  # fmt: skip
    return tile


def error_heat(img, truth) -> np.ndarray:
    """An RGB uint8 image of the mean relative error of ``img`` against ``truth`` over the
    channels, black at 0 to yellow at ``ERROR_FULL_SCALE`` and beyond (a pixel dark in the
    truth and lit in ``img`` is off the scale; dark in both, no error).
    """
    import cv2

    with np.errstate(divide="ignore", invalid="ignore"):
        rel = np.abs(img / truth - 1).mean(axis=-1)
    e = np.clip(np.nan_to_num(rel, nan=0.0, posinf=ERROR_FULL_SCALE) / ERROR_FULL_SCALE, 0, 1)
    return cv2.applyColorMap((e * 255).astype(np.uint8), cv2.COLORMAP_INFERNO)[..., ::-1].copy()


def renderings(fig: Path, brdfs: dict) -> list:
    """The BRDFs side by side (as in the paper's Fig. 9): sphere and torus under a key light
    with a fill light, a sphere under the environment; with a ``"truth"`` among them, each
    other's relative error image against it beneath. Exposed for the first BRDF (the truth
    when there is one).
    """
    import cv2

    from robogonio.render.shading import KEY_LIGHT, render, surface, tonemap

    items = []
    for obj, light, size in (
        ("sphere", "point", 320),
        ("torus", "point", 320),
        ("sphere", "environment", 192),
    ):
        imgs = {k: render(b, obj, size, light, fill=0.2) for k, b in brdfs.items()}
        mask = surface(obj, size)[1]
        ref = imgs.get("truth", next(iter(imgs.values())))
        lit = ref[mask]
        white = float(np.percentile(lit, 99)) if len(lit) else 1.0
        tiles, errs = [], []
        for k, img in imgs.items():
            t = tonemap(img, white)
            t[~mask] = BACKGROUND
            tiles.append(t)
            if "truth" in imgs:
                heat = error_heat(img, imgs["truth"])
                heat[~mask] = ERROR_BACKGROUND
                errs.append(heat if k != "truth" else error_scale(heat.shape[:2]))
        row = np.vstack([np.hstack(tiles), np.hstack(errs)]) if errs else np.hstack(tiles)
        p = fig / f"render_{obj}_{light}.png"
        cv2.imwrite(str(p), row[..., ::-1])
        how = (
            f"key light toward {list(KEY_LIGHT)} (camera frame: upper left, in front), fill "
            "light at 20 % from the opposite side"
            if light == "point"
            else "sky and ground environment"
        )
        below = (
            ". Bottom: each one's relative error against the truth, black 0 to yellow "
            f"{ERROR_FULL_SCALE:.0%}."
            if errs
            else "."
        )
        items.append(("Renderings", f"{obj}, {how}. Left to right: {' | '.join(imgs)}{below}", p))
    return items


def fit_comparison(fig: Path, measured, fitted, label: str) -> list:
    """A fitted model beside the measurement it was fitted to, as a renderer shows it: the
    sphere and the torus under the key light (the torus shadowing itself), left the measured,
    middle the fit, right the fit's relative difference; the PSNR of the fit against the
    measured in the caption. ``measured``, ``fitted``: BRDF callables.
    """
    import cv2

    from robogonio.render.mitsuba_render import psnr
    from robogonio.render.shading import render, surface, tonemap

    tiles, dbs = [], []
    for obj in ("sphere", "torus"):
        ref, img = (render(b, obj, 256, "point", shadows=True) for b in (measured, fitted))
        mask = surface(obj, 256)[1]
        white = float(np.percentile(ref[mask], 99)) if mask.any() else 1.0
        heat = error_heat(img, ref)
        heat[~mask] = ERROR_BACKGROUND
        row = [tonemap(ref, white), tonemap(img, white)]
        for t in row:
            t[~mask] = BACKGROUND
        tiles.append(np.hstack([*row, heat]))
        dbs.append(f"{obj} {psnr(img, ref):.1f} dB")
    p = fig / "render_fit.png"
    cv2.imwrite(str(p), np.vstack(tiles)[..., ::-1])
    caption = (f"the {label} beside the measurement it was fitted to (left: measured, middle: "
               f"fit, right: the fit's relative error, black 0 to yellow {ERROR_FULL_SCALE:.0%}),"
               f" key light; PSNR of the fit against the measured: {', '.join(dbs)}")  # fmt: skip
    return [("Renderings", caption, p)]


def demo_figures(fig: Path, plan, samples, brdfs: dict, cubes: dict, sweep: Sweep, fig6=None):
    """Renderings (Fig. 9), BRDF plots, trajectory (Fig. 3), Fig. 6 (``fig6``, when it
    exists) and a sweep (Fig. 4) into the folder ``fig``; (section, caption, path) each.
    ``brdfs`` and ``cubes``: the truth and each fill by label, as BRDFs and MERL cubes.
    """
    from robogonio.render import plots

    items = renderings(fig, {k if k == "truth" else f"{k} fill": b for k, b in brdfs.items()})
    items += [
        (
            "BRDF plots",
            "In-plane slices of the truth and both fills (lines), with the measured samples "
            "within 4 deg of each incidence angle and 12 deg of the plane (dots); rows R, G, B",
            plots.plot_polar_slices(samples, brdfs, fig / "polar.png"),
        ),
        (
            "BRDF plots",
            "theta_h x theta_d at phi_d = 90 deg",
            plots.plot_half_diff(cubes, fig / "half_diff.png"),
        ),
        ("BRDF plots", "directional albedo", plots.plot_albedo(cubes, fig / "albedo.png")),
        (
            "BRDF plots",
            "coverage of the measurements",
            plots.plot_coverage(samples, fig / "coverage.png"),
        ),
        (
            "Uncertainty",
            "the samples' expanded uncertainty over (theta_h, theta_d) and its dominant term",
            plots.plot_uncertainty(samples, fig / "uncertainty.png"),
        ),
        (
            "Uncertainty",
            "each sample's measured over true value at its reported directions, and that "
            "error over its expanded uncertainty (the twin's truth, after the run)",
            plots.plot_ratio_to_truth(samples, brdfs["truth"], fig / "ratio_to_truth.png"),
        ),
        (
            "Instrument",
            "trajectory (as the paper's Fig. 3)",
            plots.plot_trajectory(plan, fig / "trajectory.png"),
        ),
        (
            "Instrument",
            "the material scan's captures on the hemisphere, seen from above the sample "
            "(polar angle from the normal as radius)",
            plots.plot_captures(plan, fig / "captures.png"),
        ),
    ]
    if fig6 is not None and Path(fig6).exists():
        items.append(
            (
                "Instrument",
                "photometric refinement: difference images (as the paper's Fig. 6)",
                fig6,
            )
        )
    items.append(
        (
            "Instrument",
            f"the material under the sweep of bulbs from stop {sweep.stop} (as the paper's "
            "Fig. 4), each tile its bulb's number, all on one scale (signal per second of "
            "exposure)",
            plots.sweep_image(
                sweep.images,
                fig / "sweep.png",
                exposures_s=sweep.exposures_s,
                black_dn=sweep.black_dn,
                labels=[f"bulb {b}" for b in sweep.bulbs],
            ),
        )
    )
    return items


def brdf_figures(fig: Path, brdfs: dict, cubes: dict, samples=None) -> list:
    """The figures of any BRDFs (``brdfs``: label -> BRDF, ``"truth"`` among them when known;
    ``cubes``: label -> MERL cube) and samples table: renderings, in-plane slices (with the
    samples as dots), the theta_h x theta_d map, the albedo, the samples' coverage and
    uncertainty, and the samples against the truth. (section, caption, path) each.
    """
    from robogonio.render import plots

    items = renderings(fig, brdfs) if brdfs else []
    if brdfs:
        dots = (
            ""
            if samples is None
            else ", with the samples within 4 deg of each incidence angle and 12 deg of the "
            "plane (dots)"
        )
        items.append(("BRDF plots", f"in-plane slices (lines){dots}; rows R, G, B",
                      plots.plot_polar_slices(samples, brdfs, fig / "polar.png")))  # fmt: skip
    if cubes:
        items.append(("BRDF plots", "theta_h x theta_d at phi_d = 90 deg",
                      plots.plot_half_diff(cubes, fig / "half_diff.png")))  # fmt: skip
        items.append(
            ("BRDF plots", "directional albedo", plots.plot_albedo(cubes, fig / "albedo.png"))
        )
    if samples is not None:
        items.append(("Samples", "coverage of the measurements",
                      plots.plot_coverage(samples, fig / "coverage.png")))  # fmt: skip
        if np.any(samples.rel_unc > 0) and samples.channels.is_rgb:
            items.append(("Samples", "the samples' expanded uncertainty over (theta_h, theta_d)",
                          plots.plot_uncertainty(samples, fig / "uncertainty.png")))  # fmt: skip
        if "truth" in brdfs:
            items.append(("Samples", "each sample's value over the truth's at its directions, "
                          "and that error over its expanded uncertainty",
                          plots.plot_ratio_to_truth(samples, brdfs["truth"],
                                                    fig / "ratio_to_truth.png")))  # fmt: skip
    return items
