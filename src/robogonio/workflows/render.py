"""A measured BRDF in a real renderer (``robogonio render``): the RGL file of a BRDF rendered
in Mitsuba 3 beside the project's own renderer of the same cube, and each fitted model
(``robogonio fit``) beside the measurement, on the sphere and the torus, under the arch's
point light and under the environment, with the difference images and their PSNR.

The renders see the same scene (``robogonio.render.mitsuba_render``): the object, an
orthographic view down -z, distant lights of known irradiance (the environment is the
project's own, ``robogonio.render.shading.environment_lights``, as as many distant lights).
A fit that Mitsuba has a material for (the ``principled`` fit: ``robogonio.io.fits.
mitsuba_dict``) is rendered in Mitsuba; the others by the project's renderer of their formula.
Each fit is compared with the project's render of the measured cube, the reference. Every
render here traces shadows (the torus shadows itself), as Mitsuba does.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

__all__ = ["LIGHTINGS", "OBJECTS", "render_comparison"]

#: The lightings and objects rendered.
LIGHTINGS = ("point", "environment")
OBJECTS = ("sphere", "torus")
#: Mitsuba's samples per pixel and light: it draws one light per sample.
SPP_PER_LIGHT = 16
#: The fits Mitsuba renders with a material of its own.
MITSUBA_FITS = ("principled",)


def _lights(lighting: str):
    """Directions (m, 3) toward the lights and their irradiance (m, 3), camera frame."""
    from robogonio.render.shading import KEY_LIGHT, environment_lights

    if lighting == "point":
        d = np.asarray(KEY_LIGHT, float)
        return (d / np.linalg.norm(d))[None], np.ones((1, 3))
    if lighting == "environment":
        return environment_lights()
    raise ValueError(f"lighting must be one of {LIGHTINGS}, got {lighting!r}")


def _sources(src: str, fit_file):
    """The measured cube's source and the fits (name -> Fit): ``src`` is a BRDF, or a
    fit file whose source is one; ``fit_file`` adds a fit file's fits.
    """
    from robogonio.io.fits import read_fits

    if str(src).endswith(".json"):
        if fit_file is not None:
            raise ValueError(f"{src}: give the measured BRDF with the fit file, not two fits")
        fit_file, src = src, read_fits(src)[1]
        if not src:
            raise ValueError(f"{fit_file} names no source: give the BRDF and --fit {fit_file}")
    return src, (read_fits(fit_file)[0] if fit_file is not None else {})


def _write_row(path: Path, images, white: float) -> str:
    import cv2

    from robogonio.render.figures import error_heat
    from robogonio.render.shading import tonemap

    a, b = images
    row = np.concatenate([tonemap(a, white), tonemap(b, white), error_heat(b, a)], axis=1)
    cv2.imwrite(str(path), np.ascontiguousarray(row[..., ::-1]))
    return str(path)


def _fit_render(fit, obj, size, lighting, spp):
    """A fit's image: Mitsuba's material where it has one, else the project's renderer."""
    from robogonio.brdf.fit import FIT_MODELS
    from robogonio.io.fits import mitsuba_dict
    from robogonio.render.mitsuba_render import render_mitsuba
    from robogonio.render.shading import render

    if fit.model in MITSUBA_FITS:
        return render_mitsuba(mitsuba_dict(fit), size, spp, _lights(lighting), obj=obj)
    model = FIT_MODELS.lookup(fit.model)
    return render(lambda wi, wo: model(fit.parameters, wi, wo), obj, size, lighting, shadows=True)


def render_comparison(src: str, out, size: int = 128, spp: int = 64, progress=None,
                      fit_file=None, objects=OBJECTS) -> dict:  # fmt: skip
    """Write the RGL file of ``src`` (any BRDF ``robogonio.io.cube.source_cube`` takes, or
    a fit file naming one) and, per object and lighting, PNG rows of the project's render of
    the source cube, Mitsuba's render of the RGL file and their difference, then of the
    measured, each fit and their difference (the fits of ``src`` or ``fit_file``). Returns
    the files and the PSNRs, dB, against the project's render of the source cube, and
    writes them to ``render.json`` (with the renderer each fit was rendered by).
    ``spp``: Mitsuba's samples per pixel under the point light; ``SPP_PER_LIGHT`` per light
    under the environment's many.
    """
    from robogonio.brdf.merl import MerlBRDF
    from robogonio.io.cube import source_cube
    from robogonio.io.rgl import write_rgl
    from robogonio.render.mitsuba_render import psnr, render_mitsuba
    from robogonio.render.shading import render

    src, fits = _sources(src, fit_file)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    cube, channels = source_cube(src)
    if not channels.is_rgb:
        raise ValueError("the renders are R, G, B: a filter wheel's bands are exported, not shown")
    brdf = MerlBRDF(cube)
    bsdf = write_rgl(out / "brdf.bsdf", brdf, channels, description=f"robogonio: {src}")
    result = {"bsdf": str(bsdf), "psnr_db": {}, "images": [],
              "fits": {k: {"renderer": "mitsuba" if f.model in MITSUBA_FITS else "robogonio",
                           "psnr_db": {}} for k, f in fits.items()}}  # fmt: skip
    jobs = [(o, li) for o in objects for li in LIGHTINGS]
    for n, (obj, lighting) in enumerate(jobs):
        dirs, irr = _lights(lighting)
        n_spp = spp if len(dirs) == 1 else SPP_PER_LIGHT * len(dirs)
        ours = render(brdf, obj, size, lighting, shadows=True)
        theirs = render_mitsuba(bsdf, size, n_spp, lights=(dirs, irr), obj=obj)
        key = f"{obj} {lighting}"
        result["psnr_db"][key] = round(psnr(theirs, ours), 2)
        white = float(np.percentile(ours[ours.max(axis=-1) > 0], 99))
        result["images"].append(_write_row(out / f"{obj}_{lighting}.png", (ours, theirs), white))
        for name, fit in fits.items():
            img = _fit_render(fit, obj, size, lighting, n_spp)
            result["fits"][name]["psnr_db"][key] = round(psnr(img, ours), 2)
            path = out / f"fit_{name}_{obj}_{lighting}.png"
            result["images"].append(_write_row(path, (ours, img), white))
        if progress:
            progress(n + 1, len(jobs))
    from robogonio.io.atomic import write_json

    write_json(out / "render.json", result, indent=2)
    return result
