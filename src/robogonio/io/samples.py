"""Samples table as CSV: one row per measurement, angles in degrees at this boundary.

Columns: ``capture, stop, light, theta_i_deg, phi_i_deg, theta_o_deg, phi_o_deg``, then
per channel its value, ``valid_`` and ``rel_unc_`` (``columns``): for RGB ``r, g, b,
valid_r, valid_g, valid_b, rel_unc_r, rel_unc_g, rel_unc_b``, for a filter wheel's bands
``nm450, ..., valid_nm450, ..., rel_unc_nm450, ...`` (``robogonio.channels``). BRDF values
in 1/sr, directions in the sample frame (theta from the normal, phi from the sample's +x
axis).
"""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np

from robogonio.brdf.samples import MAX_BRDF, Samples
from robogonio.channels import RGB, Channels, channels_from_columns
from robogonio.frames import cartesian_from_spherical, spherical_from_cartesian
from robogonio.io.atomic import atomic_write

__all__ = ["COLUMNS", "REQUIRED", "columns", "read_samples", "write_budget", "write_samples"]

#: The columns before the channels': where each sample came from, and its directions.
IDS = ["capture", "stop", "light"]
ANGLES = ["theta_i_deg", "phi_i_deg", "theta_o_deg", "phi_o_deg"]


def columns(channels: Channels = RGB) -> list[str]:
    """The table's columns for ``channels``: ids, angles, then the channels' values, their
    validity and their relative uncertainty.
    """
    return [*IDS, *ANGLES, *channels.columns(), *channels.columns("valid_"),
            *channels.columns("rel_unc_")]  # fmt: skip


#: The columns of an RGB table.
COLUMNS = columns(RGB)


def write_budget(path, samples: Samples) -> Path:
    """Write the samples' uncertainty budget as CSV: per sample ``capture, stop, light``,
    each term's relative standard uncertainty per channel (``<term>_r, _g, _b`` for RGB), the
    combined one, the dominant term per channel (``robogonio.brdf.budget.TERMS``), and
    ``fallback_r, _g, _b``: the terms (``;``-separated) that could not be computed for the
    sample and hold a conservative value, and per corrected term ``<term>_corrected_r, ...``:
    the signed bias of ``ln f`` that the reduction removed from the value
    (``Budget.corrections``). What each term is common to (its correlation group) is
    ``robogonio.brdf.budget.COMMON_TO``, also in the reduction's report.
    """
    from robogonio.brdf.budget import TERMS

    b = samples.budget
    if b is None:
        raise ValueError("these samples carry no uncertainty budget (reduce them to get one)")
    path = Path(path)
    names = [*TERMS, "combined"]
    cols = ["capture", "stop", "light"]
    ch = samples.channels.names
    cols += [f"{t}_{c}" for t in names for c in ch] + [f"dominant_{c}" for c in ch]
    cols += [f"fallback_{c}" for c in ch]
    fixes = b.corrections or {}
    cols += [f"{t}_corrected_{c}" for t in fixes for c in ch]
    fb = b.fallback or {}
    with atomic_write(path, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(cols)
        for n in range(len(samples)):
            ids = [int(samples.capture[n]), int(samples.stop[n]), int(samples.light[n])]
            vals = [repr(float(v)) for t in TERMS for v in b.terms[t][n]]
            vals += [repr(float(v)) for v in b.combined[n]]
            dom = [TERMS[d] if d >= 0 else "" for d in b.dominant[n]]
            flags = [";".join(t for t, m in fb.items() if m[n, c]) for c in range(len(ch))]
            fixed = [repr(float(v)) for t in fixes for v in fixes[t][n]]
            w.writerow([*ids, *vals, *dom, *flags, *fixed])
    return path


def write_samples(path, samples: Samples) -> Path:
    """Write a samples table as CSV (atomically: temporary file, then rename)."""
    path = Path(path)
    _, ti, pi_ = spherical_from_cartesian(samples.wi)
    _, to, po = spherical_from_cartesian(samples.wo)
    with atomic_write(path, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(columns(samples.channels))
        for n in range(len(samples)):
            w.writerow(
                [
                    int(samples.capture[n]),
                    int(samples.stop[n]),
                    int(samples.light[n]),
                    *(repr(float(np.degrees(a))) for a in (ti[n], pi_[n], to[n], po[n])),
                    *(repr(float(v)) for v in samples.values[n]),
                    *(int(v) for v in samples.valid[n]),
                    *(repr(float(v)) for v in samples.rel_unc[n]),
                ]
            )
    return path


#: The columns a table must have, besides one or more channels (``r, g, b`` or bands named
#: by their wavelength, ``nm450``); the others are optional (another instrument's samples).
REQUIRED = ANGLES
#: Values of the optional columns when absent: valid where finite, no stated uncertainty,
#: not from a session.
_DEFAULTS = {"capture": -1.0, "stop": -1.0, "light": -1.0}


#: The most samples a table may hold: a dense 7.5 deg scan has about 8000, and 10 million
#: rows asked for 9.5 GB.
MAX_ROWS = 1_000_000


def _rows(path: Path):
    """The header and the data rows (blank lines skipped, a UTF-8 byte-order mark allowed),
    each with its line number.
    """
    try:
        with open(path, newline="", encoding="utf-8-sig") as f:
            reader = csv.reader(f)
            rows = []
            for r in reader:
                if any(c.strip() for c in r):
                    rows.append((reader.line_num, r))
                    if len(rows) > MAX_ROWS + 1:  # the header and MAX_ROWS samples
                        raise ValueError(
                            f"{path}: more than {MAX_ROWS} samples (a 7.5 deg scan has about "
                            "8000): a table this long is not read (its fill would need "
                            "gigabytes)"
                        )
    except UnicodeDecodeError as exc:
        raise ValueError(f"{path}: not a text CSV file ({exc})") from exc
    except csv.Error as exc:
        raise ValueError(f"{path}: line {reader.line_num}: not a CSV row ({exc})") from exc
    if not rows:
        raise ValueError(f"{path}: empty samples file")
    return [h.strip() for h in rows[0][1]], rows[1:]


def _table(path: Path, header, rows, cols) -> np.ndarray:
    """The table's numbers in ``cols`` order (the defaults where a column is absent)."""
    dup = sorted({h for h in header if header.count(h) > 1})
    if dup:
        raise ValueError(f"{path}: column(s) {dup} appear twice")
    if not rows:
        raise ValueError(f"{path}: no samples (a header and at least one row are needed)")
    data = np.full((len(rows), len(cols)), np.nan)
    where = {name: header.index(name) for name in cols if name in header}
    for n, (line, r) in enumerate(rows):
        if len(r) != len(header):
            raise ValueError(f"{path}: line {line} has {len(r)} fields, the header {len(header)}")
        for j, name in enumerate(cols):
            if name not in where:
                default = 0.0 if name.startswith("rel_unc_") else np.nan
                data[n, j] = _DEFAULTS.get(name, default)
                continue
            text = r[where[name]].strip()
            try:
                data[n, j] = float(text) if text else np.nan
            except ValueError:
                raise ValueError(
                    f"{path}: line {line}, column {name!r}: {text!r} is not a number"
                ) from None
    return data


def _check(path: Path, data, rows, cols, has_valid: bool) -> None:
    """Every value within its range, naming the line and column of the first that is not."""
    lines = np.array([line for line, _ in rows])
    k = (len(cols) - len(IDS) - len(ANGLES)) // 3  # channels
    value, valid_at, unc_at = (range(7 + i * k, 7 + (i + 1) * k) for i in range(3))

    def refuse(bad, col, what):
        n = int(np.flatnonzero(bad)[0])
        raise ValueError(
            f"{path}: line {lines[n]}, column {cols[col]!r}: {float(data[n, col]):g} {what}"
        )

    for col in (3, 5):
        bad = ~((data[:, col] >= 0) & (data[:, col] <= 90))
        if bad.any():
            refuse(bad, col, "is not a polar angle in [0, 90] deg")
    for col in (4, 6):
        bad = ~(np.abs(data[:, col]) <= 360)
        if bad.any():
            refuse(bad, col, "is not an azimuth in [-360, 360] deg")
    for col in (0, 1, 2):
        v = data[:, col]
        bad = ~(np.isfinite(v) & (v == np.round(v)) & (v >= -1))
        if bad.any():
            refuse(bad, col, "is not an index (an integer, -1 when unknown)")
    if has_valid:
        for col in valid_at:
            bad = ~np.isin(data[:, col], (0.0, 1.0))
            if bad.any():
                refuse(bad, col, "is not 0 or 1")
    valid = data[:, list(valid_at)] > 0.5 if has_valid else np.isfinite(data[:, list(value)])
    for c, col in enumerate(value):
        v = data[:, col]
        bad = valid[:, c] & ~(np.isfinite(v) & (v >= 0) & (v <= MAX_BRDF))
        if bad.any():
            refuse(bad, col, f"is marked valid but is not a BRDF value in [0, {MAX_BRDF:g}] 1/sr")
    for c, col in enumerate(unc_at):
        # A masked channel holds no value and no uncertainty (NaN), as the reduction writes.
        u = data[:, col]
        bad = (valid[:, c] & ~np.isfinite(u)) | (u < 0)
        if bad.any():
            refuse(bad, col, "is not a relative uncertainty >= 0")


def _check_duplicates(path: Path, data, rows, k: int) -> None:
    """The same direction pair twice with different values is refused (which is right?)."""
    key = np.round(data[:, 3:7], 9)
    order = np.lexsort(key.T[::-1])
    same = np.all(key[order][1:] == key[order][:-1], axis=1)
    vals = np.nan_to_num(data[:, 7 : 7 + k], nan=-1.0)
    for i in np.flatnonzero(same):
        a, b = order[i], order[i + 1]
        if not np.allclose(vals[a], vals[b], rtol=1e-9, atol=0):
            raise ValueError(
                f"{path}: lines {rows[a][0]} and {rows[b][0]} hold the same directions with "
                "different values"
            )


def read_samples(path) -> Samples:
    """Read a samples CSV, every value checked; an error names the line and column.

    Only the angles and the channels' values are required (``r, g, b``, or bands named by
    their wavelength: ``nm450, nm500, ...``, ``robogonio.channels``). Without ``valid_*`` a
    value is valid where it is finite; without ``rel_unc_*`` its uncertainty is 0 (not
    stated); without ``capture, stop, light`` they are -1. Refused: polar angles outside
    [0, 90] deg, azimuths beyond 360 deg, indices that are not integers, validity other
    than 0 or 1, a valid value that is not finite or outside [0, ``MAX_BRDF``], a negative
    uncertainty or a valid value's that is not finite, and the same directions twice with
    different values.
    """
    path = Path(path)
    header, rows = _rows(path)
    missing = [c for c in REQUIRED if c not in header]
    if missing:
        raise ValueError(
            f"{path}: missing column(s) {missing}; required {REQUIRED} and the channels "
            "(r, g, b, or bands named by their wavelength: nm450)"
        )
    channels = channels_from_columns(header)
    partial = [c for c in RGB.columns() if c not in header]
    if channels is None and len(partial) < len(RGB):
        raise ValueError(f"{path}: missing column(s) {partial}; an RGB table has r, g and b")
    if channels is None:
        raise ValueError(
            f"{path}: no channel columns: r, g, b, or bands named by their wavelength (nm450)"
        )
    cols = columns(channels)
    data = _table(path, header, rows, cols)
    k = len(channels)
    has_valid = all(c in header for c in channels.columns("valid_"))
    _check(path, data, rows, cols, has_valid)
    _check_duplicates(path, data, rows, k)
    values = data[:, 7 : 7 + k]
    valid = data[:, 7 + k : 7 + 2 * k] > 0.5 if has_valid else np.isfinite(values)
    ang = np.radians(data[:, 3:7])
    wi = cartesian_from_spherical(1.0, ang[:, 0], ang[:, 1])
    wo = cartesian_from_spherical(1.0, ang[:, 2], ang[:, 3])
    return Samples(
        wi=wi,
        wo=wo,
        values=values,
        valid=valid,
        rel_unc=data[:, 7 + 2 * k : 7 + 3 * k],
        capture=data[:, 0].astype(int),
        stop=data[:, 1].astype(int),
        light=data[:, 2].astype(int),
        channels=channels,
    )
