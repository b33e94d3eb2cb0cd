"""Samples table as CSV: one row per measurement, angles in degrees at this boundary.

Columns: ``capture, stop, light, theta_i_deg, phi_i_deg, theta_o_deg, phi_o_deg,
r, g, b, valid_r, valid_g, valid_b, rel_unc_r, rel_unc_g, rel_unc_b``; BRDF
values in 1/sr, directions in the sample frame (theta from the normal, phi
from the sample's +x axis).
"""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np

from robogonio.brdf.samples import Samples
from robogonio.frames import cartesian_from_spherical, spherical_from_cartesian
from robogonio.io.atomic import atomic_write

__all__ = ["COLUMNS", "REQUIRED", "read_samples", "write_samples"]

COLUMNS = [
    "capture",
    "stop",
    "light",
    "theta_i_deg",
    "phi_i_deg",
    "theta_o_deg",
    "phi_o_deg",
    "r",
    "g",
    "b",
    "valid_r",
    "valid_g",
    "valid_b",
    "rel_unc_r",
    "rel_unc_g",
    "rel_unc_b",
]


def write_samples(path, samples: Samples) -> Path:
    """Write a samples table as CSV (atomically: temporary file, then rename)."""
    path = Path(path)
    _, ti, pi_ = spherical_from_cartesian(samples.wi)
    _, to, po = spherical_from_cartesian(samples.wo)
    with atomic_write(path, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(COLUMNS)
        for n in range(len(samples)):
            w.writerow(
                [
                    int(samples.capture[n]),
                    int(samples.stop[n]),
                    int(samples.light[n]),
                    *(repr(float(np.degrees(a))) for a in (ti[n], pi_[n], to[n], po[n])),
                    *(repr(float(v)) for v in samples.rgb[n]),
                    *(int(v) for v in samples.valid[n]),
                    *(repr(float(v)) for v in samples.rel_unc[n]),
                ]
            )
    return path


#: The columns a table must have; the others are optional (another instrument's samples).
REQUIRED = ["theta_i_deg", "phi_i_deg", "theta_o_deg", "phi_o_deg", "r", "g", "b"]
#: Values of the optional columns when absent: valid where finite, no stated uncertainty,
#: not from a session.
_DEFAULTS = {"capture": -1.0, "stop": -1.0, "light": -1.0, "rel_unc_r": 0.0, "rel_unc_g": 0.0,
             "rel_unc_b": 0.0}  # fmt: skip


def read_samples(path) -> Samples:
    """Read a samples CSV; a missing column or a bad value names the row and column.

    Only the angles and ``r, g, b`` are required. Without ``valid_*`` a value is valid
    where it is finite; without ``rel_unc_*`` its uncertainty is 0 (not stated); without
    ``capture, stop, light`` they are -1.
    """
    path = Path(path)
    with open(path, newline="") as f:
        rows = list(csv.reader(f))
    if not rows:
        raise ValueError(f"{path}: empty samples file")
    header = [h.strip() for h in rows[0]]
    missing = [c for c in REQUIRED if c not in header]
    if missing:
        raise ValueError(f"{path}: missing column(s) {missing}; required {REQUIRED}")
    data = np.full((len(rows) - 1, len(COLUMNS)), np.nan)
    for j, name in enumerate(COLUMNS):
        if name not in header:
            data[:, j] = _DEFAULTS.get(name, np.nan)
            continue
        i = header.index(name)
        for n, r in enumerate(rows[1:]):
            try:
                data[n, j] = float(r[i])
            except (ValueError, IndexError):
                got = repr(r[i]) if i < len(r) else "nothing"
                raise ValueError(
                    f"{path}: row {n + 2}, column {name!r}: {got} is not a number"
                ) from None
    rgb = data[:, 7:10]
    has_valid = all(c in header for c in ("valid_r", "valid_g", "valid_b"))
    valid = data[:, 10:13] > 0.5 if has_valid else np.isfinite(rgb)
    ang = np.radians(data[:, 3:7])
    wi = cartesian_from_spherical(1.0, ang[:, 0], ang[:, 1])
    wo = cartesian_from_spherical(1.0, ang[:, 2], ang[:, 3])
    return Samples(
        wi=wi,
        wo=wo,
        rgb=rgb,
        valid=valid,
        rel_unc=data[:, 13:16],
        capture=data[:, 0].astype(int),
        stop=data[:, 1].astype(int),
        light=data[:, 2].astype(int),
    )
