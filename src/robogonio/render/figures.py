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

__all__ = ["BACKGROUND", "ERROR_FULL_SCALE", "Sweep", "demo_figures", "error_heat"]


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


#: The renderings' background (8-bit grey) and the relative error at full scale in the error
#: images beneath them.
BACKGROUND, ERROR_FULL_SCALE = 70, 0.5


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


def _renderings(fig: Path, brdfs: dict) -> list:
    """Truth and fills side by side (Fig. 9): sphere and torus under a key light with a fill
    light, a sphere under the environment; beneath each fill its relative error image
    against the truth.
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
        lit = imgs["truth"][mask]
        white = float(np.percentile(lit, 99)) if len(lit) else 1.0
        tiles, errs = [], []
        for k, img in imgs.items():
            t = tonemap(img, white)
            t[~mask] = BACKGROUND
            tiles.append(t)
            heat = error_heat(img, imgs["truth"])
            heat[~mask] = BACKGROUND
            errs.append(heat if k != "truth" else np.full_like(heat, BACKGROUND))
        row = np.vstack([np.hstack(tiles), np.hstack(errs)])
        p = fig / f"render_{obj}_{light}.png"
        cv2.imwrite(str(p), row[..., ::-1])
        how = (
            f"key light toward {list(KEY_LIGHT)} (camera frame: upper left, in front), fill "
            "light at 20 % from the opposite side"
            if light == "point"
            else "sky and ground environment"
        )
        items.append(
            (
                "Renderings",
                f"{obj}, {how}. Top: "
                + " | ".join(f"{k} fill" if k != "truth" else k for k in imgs)
                + ". Bottom: each fill's relative error against the truth, black 0 to yellow "
                f"{ERROR_FULL_SCALE:.0%}.",
                p,
            )
        )
    return items


def demo_figures(fig: Path, plan, samples, brdfs: dict, cubes: dict, sweep: Sweep, fig6=None):
    """Renderings (Fig. 9), BRDF plots, trajectory (Fig. 3), Fig. 6 (``fig6``, when it
    exists) and a sweep (Fig. 4) into the folder ``fig``; (section, caption, path) each.
    ``brdfs`` and ``cubes``: the truth and each fill by label, as BRDFs and MERL cubes.
    """
    from robogonio.render import plots

    items = _renderings(fig, brdfs)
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
            "trajectory (Fig. 3)",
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
        items.append(("Instrument", "photometric refinement: difference images (Fig. 6)", fig6))
    items.append(
        (
            "Instrument",
            f"the material under the sweep of bulbs from stop {sweep.stop} (Fig. 4), each tile "
            "its bulb's number, all on one scale (signal per second of exposure)",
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
