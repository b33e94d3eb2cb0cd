"""The twin's own world: the file of its error sources and how each one is drawn.

The twin is a world of its own: nothing here reads the reduction's uncertainty budget or
the rig's ``[uncertainty]`` section, so when the pipeline's stated uncertainty agrees with
the twin's true errors that is evidence, not an identity. ``robogonio acquire|demo --twin
FILE.toml`` runs a world whose errors differ from the stated ones in level and in shape;
``robogonio twin --write FILE.toml`` writes this file with every level documented (its
defaults are the twin's ``TwinParams``).

The file has one table per thing the twin perturbs (``TWIN_FILE``): ``[robot]``,
``[camera]``, ``[sensor]``, ``[bulbs]``, ``[targets]``, ``[references]``, ``[sample]``, and
``[shape]``, the distribution every drawn error follows:

- ``tails = "normal"``: Gaussian draws of the stated rms;
- ``"student-t"``: Student's t with ``dof`` degrees of freedom, scaled to the same rms
  (heavy tails: a few bulbs or surfaces far off);
- ``"uniform"``: a uniform law of the same rms (bounded, as a tolerance band is);
- ``"laplace"``: a double exponential of the same rms.
"""

from __future__ import annotations

import dataclasses
import tomllib
from pathlib import Path

import numpy as np

__all__ = ["TAILS", "TWIN_FILE", "draw", "load_twin_file", "twin_file_text"]

TAILS = ("normal", "student-t", "uniform", "laplace")

#: The twin file's tables: each field of ``TwinParams`` the file sets, with what it means.
TWIN_FILE: dict[str, dict[str, str]] = {
    "robot": {
        "link_sigma_mm": "rms error of each OPW link length (a perturbed kinematic model), mm",
        "offset_sigma_deg": "rms error of each joint's zero offset, deg",
        "repeat_sigma_mm": "repeatability: rms of the flange's scatter per visit, mm",
    },
    "camera": {
        "cam_offset_sigma_mm": "true camera mounting against the nominal, rms per axis, mm",
        "cam_rotation_sigma_deg": "its rotation, rms per axis, deg",
        "focal_sigma": "relative error of the nominal focal length",
        "principal_sigma_px": "principal point against the image centre, rms, full-size px",
        "distortion": "true lens distortion (k1, k2, p1, p2, k3)",
        "vignetting": "relative fall-off of the image's corners",
    },
    "sensor": {
        "full_well_e": "full well, electrons",
        "read_noise_e": "read noise, electrons rms",
        "dark_current_e_s": "dark current, electrons per second",
        "black_level_dn": "black level, DN",
        "bits": "bit depth of the output",
        "electrons_per_unit": "radiance to electrons per second at the pixel",
        "nonlinearity": "largest departure of the response from linear (drawn in +-)",
        "black_drift_dn": "black level's drift between frames, DN rms",
    },
    "bulbs": {
        "bulb_sigma_mm": "each bulb against the arch's drawing, rms per axis, mm",
        "arch_shift_mm": "the whole arch shifted (one vector for all bulbs), rms per axis, mm",
        "bulb_intensity_range": "each bulb's relative intensity, drawn uniform in [lo, hi]",
        "bulb_tint": "the bulbs' colour (R, G, B)",
        "intensity": "a bulb's radiant intensity, scene units",
        "bulb_radius_mm": "radius of a lit bulb's emitting sphere, mm",
        "stray_fraction": "veiling radiance over a white diffuser's at normal incidence "
        "(drawn in [0.5, 1.5] times)",
    },
    "targets": {
        "sphere_sigma_mm": "the artifact's sphere centres and radii against nominal, rms, mm",
        "board_scale_sigma": "the printed board's relative scale error, rms",
    },
    "references": {
        "reference_rel_unc": "the Spectralon panel's departure from the PTFE model, rms at "
        "normal incidence and view (a smooth seeded field)",
        "reference_grazing": "its rise toward grazing: times 1 + g ((1 - cos_i)^2 + (1 - cos_o)^2)",
        "certificate_offset_rel": "a per-twin scale error of the whole panel (fully correlated "
        "over every sample), rms",
    },
    "sample": {
        "sample_height_sigma_mm": "each surface's height against the sample plane, rms, mm",
        "sample_height_bias_mm": "a height common to every surface (the stand's offset), mm",
        "sample_size_mm": "side of the square sample, mm",
    },
    "shape": {
        "tails": f"distribution of every drawn error: one of {', '.join(TAILS)}",
        "tail_dof": "degrees of freedom of the student-t tails (above 2)",
    },
    "render": {
        "scale": "image size relative to the 3376 x 2704 sensor",
        "supersample": "sub-rays per pixel side; 0: 3 where edges matter, else 1",
    },
}


def draw(rng: np.random.Generator, sigma, size=None, tails: str = "normal", dof: float = 3.0):
    """Draws of rms ``sigma`` (zero mean) in the distribution ``tails``. ``"normal"`` draws
    exactly what ``rng.normal(0, sigma, size)`` does.
    """
    if tails == "normal":
        return rng.normal(0, sigma, size)
    if tails == "student-t":
        return sigma * rng.standard_t(dof, size) * np.sqrt((dof - 2) / dof)
    if tails == "uniform":
        return rng.uniform(-1, 1, size) * sigma * np.sqrt(3.0)
    if tails == "laplace":
        return rng.laplace(0, sigma / np.sqrt(2.0), size)
    raise ValueError(f"the twin's tails must be one of {TAILS}, got {tails!r}")


def _toml_value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, str):
        return f'"{v}"'
    if isinstance(v, tuple | list):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    return repr(float(v)) if isinstance(v, float) else str(v)


def twin_file_text(params=None) -> str:
    """The twin file of ``params`` (default: the twin's defaults), every level documented."""
    from robogonio.rig.sim.twin import TwinParams

    params = params or TwinParams()
    lines = [
        "# The digital twin's world: how far the simulated cell departs from the nominal rig.",
        "# Read by `robogonio acquire|demo --twin FILE.toml`; a table or key left out keeps",
        "# its default. Independent of the reduction's stated levels ([uncertainty]).",
    ]
    for section, keys in TWIN_FILE.items():
        lines += ["", f"[{section}]"]
        for key, doc in keys.items():
            lines.append(f"{key} = {_toml_value(getattr(params, key))}  # {doc}")
    return "\n".join(lines) + "\n"


def load_twin_file(path, **overrides):
    """The ``TwinParams`` of a twin file (``overrides`` win, e.g. a ``scale`` from the
    command line). Unknown tables and keys are refused with their place in the file.
    """
    from robogonio.rig.sim.twin import TwinParams

    path = Path(path)
    try:
        data = tomllib.loads(path.read_text())
    except FileNotFoundError:
        raise ValueError(f"twin file {path} does not exist") from None
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise ValueError(f"twin file {path} is not TOML: {exc}") from None
    fields = {f.name: f for f in dataclasses.fields(TwinParams)}
    values = {}
    for section, table in data.items():
        if section not in TWIN_FILE:
            raise ValueError(
                f"twin file {path}: no table [{section}] (tables: {', '.join(TWIN_FILE)})"
            )
        if not isinstance(table, dict):
            raise ValueError(f"twin file {path}: {section} must be a table")
        for key, value in table.items():
            if key not in TWIN_FILE[section]:
                raise ValueError(
                    f"twin file {path}: [{section}] has no key {key!r} "
                    f"(keys: {', '.join(TWIN_FILE[section])})"
                )
            default = fields[key].default
            if isinstance(default, tuple):
                value = tuple(value) if isinstance(value, list) else value
            values[key] = value
    values.update(overrides)
    try:
        return TwinParams(**values)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"twin file {path}: {exc}") from None
