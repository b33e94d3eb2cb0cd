"""Fitted analytic models (``robogonio.brdf.fit``) in the files renderers and material tools
read.

- ``fit.json``: every model fitted, its parameters, its log error per channel and its time;
- a glTF 2.0 material (``pbrMetallicRoughness``, from the ``gltf`` fit; ``pygltflib``);
- a MaterialX document with a ``gltf_pbr`` (the ``gltf`` fit) and an ``open_pbr_surface``
  (the ``principled`` fit) material, checked by MaterialX's own validation (``materialx``);
- a Mitsuba 3 scene dict of the ``principled`` fit (its ``principled`` BSDF);
- a Blender Principled BSDF's inputs (the ``principled`` fit), as JSON.

The other models (Lambert + GGX, Cook-Torrance, Ashikhmin-Shirley) have no counterpart in
those formats and are written in ``fit.json`` only.
"""

from __future__ import annotations

import json
from pathlib import Path

from robogonio.io.atomic import atomic_write, write_json

__all__ = [
    "blender_inputs",
    "gltf_material",
    "materialx_document",
    "mitsuba_dict",
    "read_fits",
    "write_fit_files",
]


def _base(p: dict) -> list:
    return [round(p[f"base_color_{c}"], 6) for c in "rgb"]


def _need(fit, model: str):
    if fit is None or fit.model != model:
        raise ValueError(f"this file is written from the {model!r} fit")
    return fit.parameters


def gltf_material(fit, name: str = "measured"):
    """A glTF 2.0 asset (``pygltflib.GLTF2``) holding the ``gltf`` fit as its one material."""
    import pygltflib

    p = _need(fit, "gltf")
    pbr = pygltflib.PbrMetallicRoughness(baseColorFactor=[*_base(p), 1.0],
                                         metallicFactor=round(p["metallic"], 6),
                                         roughnessFactor=round(p["roughness"], 6))  # fmt: skip
    material = pygltflib.Material(name=name, pbrMetallicRoughness=pbr)
    asset = pygltflib.Asset(version="2.0", generator="robogonio")
    return pygltflib.GLTF2(asset=asset, materials=[material])


def _materialx_library():
    import MaterialX as mx

    lib = mx.createDocument()
    mx.loadLibraries(mx.getDefaultDataLibraryFolders(), mx.getDefaultDataSearchPath(), lib)
    return lib


def materialx_document(gltf_fit, principled_fit) -> str:
    """The MaterialX document (XML) of a ``gltf_pbr`` and an ``open_pbr_surface`` material,
    validated against MaterialX's standard libraries (a ValueError says why it is not valid).
    """
    import MaterialX as mx

    g, q = _need(gltf_fit, "gltf"), _need(principled_fit, "principled")
    doc = mx.createDocument()
    gl = doc.addNode("gltf_pbr", "SR_gltf", "surfaceshader")
    gl.setInputValue("base_color", mx.Color3(*_base(g)))
    gl.setInputValue("metallic", float(g["metallic"]))
    gl.setInputValue("roughness", float(g["roughness"]))
    doc.addMaterialNode("M_gltf", gl)
    op = doc.addNode("open_pbr_surface", "SR_open_pbr", "surfaceshader")
    op.setInputValue("base_color", mx.Color3(*_base(q)))
    op.setInputValue("base_metalness", float(q["metallic"]))
    op.setInputValue("specular_roughness", float(q["roughness"]))
    op.setInputValue("specular_weight", float(2 * q["specular"]))  # 0.5 is the default 1
    doc.addMaterialNode("M_open_pbr", op)
    doc.importLibrary(_materialx_library())
    ok, why = doc.validate()
    if not ok:
        raise ValueError(f"the MaterialX document is not valid: {why}")
    opts = mx.XmlWriteOptions()
    opts.writeXIncludeEnable = False
    opts.elementPredicate = lambda e: not e.hasSourceUri()  # the fit's own elements only
    return mx.writeToXmlString(doc, opts)


def mitsuba_dict(fit) -> dict:
    """Mitsuba 3's ``principled`` BSDF of the ``principled`` fit."""
    p = _need(fit, "principled")
    return {"type": "principled", "base_color": {"type": "rgb", "value": _base(p)},
            "metallic": p["metallic"], "roughness": p["roughness"],
            "specular": p["specular"]}  # fmt: skip


def read_fits(path) -> tuple[dict, str]:
    """The fits of a ``fit.json`` (model name -> ``Fit``) and the source it names; a file
    that is not one is refused with a line saying why.
    """
    from robogonio.brdf.fit import FIT_MODELS, Fit

    path = Path(path)
    try:
        record = json.loads(path.read_text())
        fits = {k: Fit(v["model"], dict(v["parameters"]), list(v["log_error"]),
                       float(v["seconds"])) for k, v in record["fits"].items()}  # fmt: skip
    except (OSError, ValueError, KeyError, TypeError) as e:
        raise ValueError(f"{path}: not a fit file of robogonio fit ({e})") from None
    for f in fits.values():
        model = FIT_MODELS.lookup(f.model)
        missing = {p[0] for p in model.parameters} - set(f.parameters)
        if missing:
            raise ValueError(f"{path}: the {f.model} fit lacks {', '.join(sorted(missing))}")
    return fits, str(record.get("source", ""))


def blender_inputs(fit) -> dict:
    """A Blender Principled BSDF's inputs of the ``principled`` fit (its IOR level is the
    Disney ``specular``).
    """
    p = _need(fit, "principled")
    return {"Base Color": [*_base(p), 1.0], "Metallic": p["metallic"],
            "Roughness": p["roughness"], "Specular IOR Level": p["specular"]}  # fmt: skip


#: What writes the glTF and MaterialX files.
EXTRA = "pip install pygltflib materialx (or the project's extra: pip install -e '.[render]')"


def write_fit_files(path, fits: dict, source: str, skipped: list | None = None) -> list[Path]:
    """Write ``fit.json`` (every fit) at ``path`` and, beside it with its stem, the glTF,
    MaterialX, Mitsuba and Blender files of the fits they take; returns the files. A file
    whose library is not installed is not written, and ``skipped`` (when given) gets a line
    naming the extra.
    """
    path = Path(path)
    record = {"source": source, "error": "cosine-weighted log error, rms per channel",
              "fits": {k: f.to_dict() for k, f in fits.items()}}  # fmt: skip
    out = [write_json(path, record, indent=2)]
    stem = path.with_suffix("")
    g, q = fits.get("gltf"), fits.get("principled")
    makers = []
    if g is not None:
        makers.append((Path(f"{stem}.gltf"), lambda: gltf_material(g).gltf_to_json()))
    if g is not None and q is not None:
        makers.append((Path(f"{stem}.mtlx"), lambda: materialx_document(g, q)))
    for target, make in makers:
        try:
            text = make()
        except ImportError:
            if skipped is not None:
                skipped.append(f"{target.name} not written: {EXTRA}")
            continue
        with atomic_write(target, "w") as f:
            f.write(text)
        out.append(target)
    if q is not None:
        for suffix, d in (("_mitsuba.json", mitsuba_dict(q)), ("_blender.json", blender_inputs(q))):
            p = Path(f"{stem}{suffix}")
            with atomic_write(p, "w") as f:
                f.write(json.dumps(d, indent=2) + "\n")
            out.append(p)
    return out
