"""Renders in Mitsuba 3 (the ``[render]`` extra), set up as ``robogonio.render.shading``'s:
an orthographic camera looking down -z at the object (the unit sphere at the origin) that
fills the frame, lit by one distant light of unit irradiance from a direction (camera frame),
direct light only. A measured material is an RGL ``.bsdf`` (``robogonio.io.rgl``) read by
Mitsuba's ``measured`` material; any other Mitsuba BSDF is given as its dict.

``psnr`` compares two linear images over the pixels that both cover fully (the object's
outline is left out: the project's renderer takes each pixel's centre, Mitsuba averages
over the pixel), the peak being the reference's 99.9th percentile.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

__all__ = ["EXTRA", "mitsuba_bsdf", "psnr", "render_mitsuba"]

#: What to install for these renders.
EXTRA = "pip install mitsuba (or the project's extra: pip install -e '.[render]')"


def _mitsuba(variant: str = "scalar_rgb"):
    try:
        import mitsuba as mi
    except ImportError:
        raise ValueError(f"rendering in Mitsuba 3 needs it: {EXTRA}") from None
    mi.set_variant(variant)
    mi.set_log_level(mi.LogLevel.Warn)  # not a line per file loaded
    return mi


def mitsuba_bsdf(material) -> dict:
    """Mitsuba's dict of a material: an RGL file's path, or a BSDF dict as it is."""
    if isinstance(material, dict):
        return material
    path = Path(material)
    if path.suffix != ".bsdf" or not path.is_file():
        raise ValueError(f"{path}: a measured material for Mitsuba is an RGL .bsdf file")
    return {"type": "measured", "filename": str(path)}


def render_mitsuba(material, size: int = 128, spp: int = 64, lights=None, seed: int = 0):
    """Linear RGB image (size, size, 3) of the unit sphere with ``material`` (see the module
    docstring), 0 outside it. ``lights``: directions toward them (m, 3) and their
    irradiance (m, 3), camera frame; default the key light of unit irradiance.
    """
    from robogonio.render.shading import KEY_LIGHT

    mi = _mitsuba()
    if lights is None:
        lights = (np.asarray([KEY_LIGHT], float), np.ones((1, 3)))
    dirs, irr = (np.atleast_2d(np.asarray(a, float)) for a in lights)
    dirs = dirs / np.linalg.norm(dirs, axis=1, keepdims=True)
    T = mi.ScalarTransform4f
    emitters = {f"light{k}": {"type": "directional", "direction": (-d).tolist(),
                              "irradiance": {"type": "rgb", "value": e.tolist()}}
                for k, (d, e) in enumerate(zip(dirs, irr, strict=True))}  # fmt: skip
    scene = mi.load_dict({
        "type": "scene",
        "integrator": {"type": "direct", "emitter_samples": 1, "bsdf_samples": 0},
        "sensor": {
            "type": "orthographic",
            # Looking down -z, +y up, +x to the image's right (the project's renders).
            "to_world": T().look_at(origin=[0, 0, 3], target=[0, 0, 0], up=[0, 1, 0]),
            "film": {"type": "hdrfilm", "width": size, "height": size, "rfilter": {"type": "box"},
                     "pixel_format": "rgb"},
            "sampler": {"type": "independent", "sample_count": spp, "seed": seed},
        },
        "ball": {"type": "sphere", "bsdf": mitsuba_bsdf(material)},
        **emitters,
    })  # fmt: skip
    return np.array(mi.render(scene), dtype=float)[..., :3]


def psnr(image, reference, mask=None) -> float:
    """PSNR, dB, of ``image`` against ``reference`` (both linear (h, w, 3)) over ``mask``
    (default: where the reference and its 4 neighbours are all lit), peak the reference's
    99.9th percentile there.
    """
    a, b = np.asarray(image, float), np.asarray(reference, float)
    if a.shape != b.shape:
        raise ValueError(f"images of shapes {a.shape} and {b.shape} do not compare")
    if mask is None:
        lit = b.max(axis=-1) > 0
        mask = lit.copy()
        mask[1:-1, 1:-1] &= lit[:-2, 1:-1] & lit[2:, 1:-1] & lit[1:-1, :-2] & lit[1:-1, 2:]
        mask[[0, -1], :] = mask[:, [0, -1]] = False
    peak = float(np.percentile(b[mask], 99.9))
    mse = float(np.mean((a[mask] - b[mask]) ** 2))
    return float("inf") if mse == 0 else 10 * np.log10(peak * peak / mse)
