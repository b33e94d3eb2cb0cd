"""A measured BRDF in a real renderer (``robogonio render``): the RGL file of a BRDF rendered
in Mitsuba 3 beside the project's own renderer of the same cube, under the arch's point
light and under the environment, with the difference image and its PSNR.

The two renders see the same scene (``robogonio.render.mitsuba_render``): the unit sphere,
an orthographic view down -z, distant lights of known irradiance (the environment is the
project's own, ``robogonio.render.shading.environment_lights``, as as many distant lights).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

__all__ = ["LIGHTINGS", "render_comparison"]

#: The lightings compared.
LIGHTINGS = ("point", "environment")


def _lights(lighting: str):
    """Directions (m, 3) toward the lights and their irradiance (m, 3), camera frame."""
    from robogonio.render.shading import KEY_LIGHT, environment_lights

    if lighting == "point":
        d = np.asarray(KEY_LIGHT, float)
        return (d / np.linalg.norm(d))[None], np.ones((1, 3))
    if lighting == "environment":
        return environment_lights()
    raise ValueError(f"lighting must be one of {LIGHTINGS}, got {lighting!r}")


#: Mitsuba's samples per pixel and light: it draws one light per sample.
SPP_PER_LIGHT = 16


def render_comparison(src: str, out, size: int = 128, spp: int = 64, progress=None) -> dict:
    """Write the RGL file of ``src`` (any BRDF ``robogonio.io.cube.source_cube`` takes) and,
    per lighting, Mitsuba's render of it, the project's render of the source cube and their
    difference, as PNGs in ``out``. Returns the files and each lighting's PSNR, dB.
    ``spp``: Mitsuba's samples per pixel under the point light; ``SPP_PER_LIGHT`` per light
    under the environment's many.
    """
    import cv2

    from robogonio.brdf.merl import MerlBRDF
    from robogonio.io.cube import source_cube
    from robogonio.io.rgl import write_rgl
    from robogonio.render.figures import error_heat
    from robogonio.render.mitsuba_render import psnr, render_mitsuba
    from robogonio.render.shading import render, tonemap

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    cube, channels = source_cube(src)
    if not channels.is_rgb:
        raise ValueError("the renders are R, G, B: a filter wheel's bands are exported, not shown")
    brdf = MerlBRDF(cube)
    bsdf = write_rgl(out / "brdf.bsdf", brdf, channels, description=f"robogonio: {src}")
    result = {"bsdf": str(bsdf), "psnr_db": {}, "images": []}
    for n, lighting in enumerate(LIGHTINGS):
        dirs, irr = _lights(lighting)
        ours = render(brdf, "sphere", size, lighting)
        n_spp = spp if len(dirs) == 1 else SPP_PER_LIGHT * len(dirs)
        theirs = render_mitsuba(bsdf, size, n_spp, lights=(dirs, irr))
        result["psnr_db"][lighting] = round(psnr(theirs, ours), 2)
        white = float(np.percentile(ours[ours.max(axis=-1) > 0], 99))
        row = np.concatenate([tonemap(ours, white), tonemap(theirs, white),
                              error_heat(theirs, ours)], axis=1)  # fmt: skip
        path = out / f"{lighting}.png"
        cv2.imwrite(str(path), np.ascontiguousarray(row[..., ::-1]))
        result["images"].append(str(path))
        if progress:
            progress(n + 1, len(LIGHTINGS))
    return result
