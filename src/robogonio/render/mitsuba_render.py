"""Renders in Mitsuba 3 (the ``[render]`` extra), set up as ``robogonio.render.shading``'s:
an orthographic camera looking down -z at the object (the unit sphere at the origin, or the
torus as a smooth-shaded triangle mesh of ``TORUS_SEGMENTS``) that fills the frame, lit by
distant lights of given irradiance from directions in the camera frame, direct light only.
Mitsuba traces shadows: the torus shadows itself (the project's renderer with ``shadows``).
A measured material is an RGL ``.bsdf`` (``robogonio.io.rgl``) read by
Mitsuba's ``measured`` material; any other Mitsuba BSDF is given as its dict.

``psnr`` compares two linear images over the pixels that both cover fully (the object's
outline is left out: the project's renderer takes each pixel's centre, Mitsuba averages
over the pixel), the peak being the reference's 99.9th percentile.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

__all__ = ["EXTRA", "TORUS_SEGMENTS", "mitsuba_bsdf", "psnr", "render_mitsuba", "torus_mesh"]

#: The torus mesh's segments around its axis and around its tube.
TORUS_SEGMENTS = (192, 96)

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


def torus_mesh(segments=TORUS_SEGMENTS):
    """The project's torus (``robogonio.render.shading.TORUS``) in the camera frame: vertex
    positions (n, 3), their exact normals (n, 3) and triangles (m, 3) of vertex indices.
    """
    from robogonio.render.shading import TORUS, torus_rotation

    big, small = TORUS[:2]
    nu, nv = segments
    u, v = np.meshgrid(np.arange(nu) * 2 * np.pi / nu, np.arange(nv) * 2 * np.pi / nv,
                       indexing="ij")  # fmt: skip
    normal = np.stack([np.cos(v) * np.cos(u), np.cos(v) * np.sin(u), np.sin(v)], -1)
    ring = np.stack([np.cos(u), np.sin(u), np.zeros_like(u)], -1) * big
    rot = torus_rotation()
    pos, nrm = (ring + small * normal) @ rot.T, normal @ rot.T
    i, j = np.meshgrid(np.arange(nu), np.arange(nv), indexing="ij")
    a, b = i * nv + j, ((i + 1) % nu) * nv + j
    c, d = ((i + 1) % nu) * nv + (j + 1) % nv, i * nv + (j + 1) % nv
    faces = np.concatenate([np.stack([a, b, c], -1).reshape(-1, 3),
                            np.stack([a, c, d], -1).reshape(-1, 3)])  # fmt: skip
    return pos.reshape(-1, 3), nrm.reshape(-1, 3), faces


def _write_ply(path: Path, pos, nrm, faces) -> None:
    """A binary PLY of a mesh with vertex normals (Mitsuba's ``ply`` shape reads it)."""
    head = (
        "ply\nformat binary_little_endian 1.0\n"
        f"element vertex {len(pos)}\n"
        + "".join(f"property float {k}\n" for k in ("x", "y", "z", "nx", "ny", "nz"))
        + f"element face {len(faces)}\nproperty list uchar int vertex_indices\nend_header\n"
    )
    verts = np.hstack([pos, nrm]).astype("<f4")
    tri = np.zeros(len(faces), dtype=[("n", "u1"), ("v", "<i4", (3,))])
    tri["n"], tri["v"] = 3, faces
    path.write_bytes(head.encode() + verts.tobytes() + tri.tobytes())  # fmt: skip


def _shape(obj: str, bsdf: dict, folder: Path) -> dict:
    if obj == "sphere":
        return {"type": "sphere", "bsdf": bsdf}
    if obj == "torus":
        path = folder / "torus.ply"
        _write_ply(path, *torus_mesh())
        return {"type": "ply", "filename": str(path), "bsdf": bsdf, "face_normals": False}
    raise ValueError(f"object must be 'sphere' or 'torus', got {obj!r}")


def render_mitsuba(material, size: int = 128, spp: int = 64, lights=None, seed: int = 0,
                   obj: str = "sphere"):  # fmt: skip
    """Linear RGB image (size, size, 3) of ``obj`` (the unit sphere or the torus) with
    ``material`` (see the module docstring), 0 outside it. ``lights``: directions toward
    them (m, 3) and their irradiance (m, 3), camera frame; default the key light of unit
    irradiance.
    """
    import tempfile

    from robogonio.render.shading import KEY_LIGHT

    mi = _mitsuba()
    if lights is None:
        lights = (np.asarray([KEY_LIGHT], float), np.ones((1, 3)))
    dirs, irr = (np.atleast_2d(np.asarray(a, float)) for a in lights)
    dirs = dirs / np.linalg.norm(dirs, axis=1, keepdims=True)
    emitters = {f"light{k}": {"type": "directional", "direction": (-d).tolist(),
                              "irradiance": {"type": "rgb", "value": e.tolist()}}
                for k, (d, e) in enumerate(zip(dirs, irr, strict=True))}  # fmt: skip
    with tempfile.TemporaryDirectory() as folder:
        shape = _shape(obj, mitsuba_bsdf(material), Path(folder))
        scene = mi.load_dict(_scene(mi, size, spp, seed, shape, emitters))
    return np.array(mi.render(scene), dtype=float)[..., :3]


def _scene(mi, size: int, spp: int, seed: int, shape: dict, emitters: dict) -> dict:
    T = mi.ScalarTransform4f
    return {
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
        "object": shape,
        **emitters,
    }  # fmt: skip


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
