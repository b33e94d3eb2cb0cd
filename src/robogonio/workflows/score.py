"""Scoring a simulated run against the twin's truth.

Nothing here is used by the pipeline: these functions read the truth files the
twin writes beside each session (``truth/truth.json``, ``truth/captures.jsonl``)
and the true material, and compare the pipeline's outputs with them.
"""

from __future__ import annotations

import numpy as np

from robogonio.frames import invert_transform, rotation_angle_between
from robogonio.io.calibration import read_json
from robogonio.io.truth import read_capture_truth, read_truth

__all__ = [
    "axis_errors",
    "bulb_errors",
    "bulb_errors_per_bulb",
    "cube_errors",
    "fill_errors",
    "handeye_errors",
    "has_truth",
    "if_twin",
    "plan_samples",
    "pose_errors",
    "pose_errors_against_truth",
    "pose_term_from_truth",
    "sample_errors",
    "sample_level_errors",
    "true_camera_poses",
    "true_cube",
]


def _truth(root) -> dict:
    t = read_truth(root)
    if t is None:
        raise ValueError(f"{root} has no twin truth to score against")
    return t


def _true_cam2base(root) -> dict:
    captures = read_capture_truth(root)
    if captures is None:
        raise ValueError(f"{root} has no twin truth to score against")
    return {c: d["cam2base"] for c, d in captures.items()}


def has_truth(root) -> bool:
    """Whether a session is the twin's, with a truth to score against."""
    return read_truth(root) is not None


def if_twin(root, fn, *args):
    """``fn(root, *args)`` for a twin session; None for a session of the real cell."""
    return fn(root, *args) if has_truth(root) else None


def stray_against_truth(root, fit) -> dict:
    """A light-trap session's measured stray light (``fit``, a ``StrayFit``) against the
    twin's true fraction (its seeded flare, one for every channel).
    """
    true = float(_truth(root)["stray_fraction"])
    err = np.asarray(fit.fraction, float) - true
    return {"true_fraction": true, "error": err.tolist(),
            "error_over_std": (err / np.asarray(fit.std, float)).tolist()}  # fmt: skip


def axis_errors(root, photometric: dict) -> dict:
    """Optical-axis errors (``deg``: the axis' direction, ``mm``: its lateral offset at the
    sample) before and after a photometric refinement (its ``photometric.json`` record).
    """
    from robogonio.calib.photometric import axis_error

    Xt = np.array(_truth(root)["cam2flange"])
    out = {}
    for key, X in (
        ("before", photometric["cam2flange_before"]),
        ("after", photometric["cam2flange"]),
    ):
        out[f"axis_error_{key}"] = dict(
            zip(("deg", "mm"), axis_error(np.array(X), Xt), strict=True)
        )
    return out


def bulb_errors_per_bulb(root, fits) -> dict:
    """``{bulb: (position error mm, direction error deg)}`` of the measured bulbs among
    bulb fits (``BulbFit``; the nominal ones are left out).
    """
    tb = np.array(_truth(root)["bulbs_sample_mm"])
    out = {}
    for f in (f for f in fits if f.status != "nominal"):
        p, q = np.asarray(f.position, float), tb[f.bulb]
        c = p @ q / (np.linalg.norm(p) * np.linalg.norm(q))
        out[f.bulb] = (
            float(np.linalg.norm(p - q)),
            float(np.degrees(np.arccos(np.clip(c, -1, 1)))),
        )
    return out


def handeye_errors(root, cam2flange) -> dict:
    """Rotation (deg) and translation (mm) error of a camera-to-flange estimate."""
    X = np.array(_truth(root)["cam2flange"])
    est = np.asarray(cam2flange, float)
    return {
        "rotation_deg": float(np.degrees(rotation_angle_between(est, X))),
        "translation_mm": float(np.linalg.norm(est[:3, 3] - X[:3, 3])),
    }


def true_camera_poses(root) -> dict:
    """The twin session's true camera pose of every capture, cam2sample (4, 4), mm."""
    t = _truth(root)
    base2sample = invert_transform(np.array(t["sample2base"]))
    return {c: base2sample @ T for c, T in _true_cam2base(root).items()}


def pose_errors_against_truth(root, fits, K=None) -> dict:
    """Angle (deg) and position (mm) error of every good pose of an artifact session.

    ``fits``: the artifact calibration's ``PoseFit`` list, or ``{capture: cam2sample}``.
    With the intrinsics ``K`` the poses were fitted with, also ``ray_deg``: per pose, the
    largest angle (sample frame) between the camera rays through a 3 x 3 grid over the
    middle half of the image, from (``K``, pose) and from the true pair. A principal point
    error and the rotation it induces in the pose cancel there, as they do for the rays
    that the bulb calibration and the region of interest use.
    """
    t = _truth(root)
    base2sample = invert_transform(np.array(t["sample2base"]))
    true = {c: base2sample @ T for c, T in _true_cam2base(root).items()}
    if not isinstance(fits, dict):
        fits = {f.capture: invert_transform(f.artifact2cam) for f in fits if f.ok}
    h, w = t["image_shape"]
    uu, vv = np.meshgrid(np.linspace(0.25, 0.75, 3) * w, np.linspace(0.25, 0.75, 3) * h)
    px = np.column_stack([uu.ravel(), vv.ravel(), np.ones(9)])

    def rays(Km, cam2sample):
        r = px @ np.linalg.inv(Km).T @ cam2sample[:3, :3].T
        return r / np.linalg.norm(r, axis=1, keepdims=True)

    ang, pos, ray = [], [], []
    for c, est in fits.items():
        est, tr = np.asarray(est, float), true[c]
        ang.append(float(np.degrees(rotation_angle_between(est, tr))))
        pos.append(float(np.linalg.norm(est[:3, 3] - tr[:3, 3])))
        if K is not None:
            cos = np.sum(rays(np.asarray(K, float), est) * rays(np.array(t["K"]), tr), axis=1)
            ray.append(float(np.degrees(np.arccos(np.clip(cos, -1, 1)).max())))
    out = {"angle_deg": np.array(ang), "position_mm": np.array(pos)}
    if K is not None:
        out["ray_deg"] = np.array(ray)
    return out


def pose_errors(root, poses_json) -> dict:
    """Median and 90th percentile angle (deg), position (mm) and ray (deg, see
    ``pose_errors_against_truth``) errors of the poses in an artifact calibration's file.
    """
    d = read_json(poses_json, "poses file of the sphere artifact calibration")
    fits = {p["capture"]: np.array(p["cam2sample"]) for p in d["poses"] if p.get("ok")}
    if not fits:
        return {"images": 0}
    e = pose_errors_against_truth(root, fits, d.get("K"))
    out = {"images": len(fits)}
    for key, name, unit in (("angle_deg", "angle", "deg"), ("position_mm", "position", "mm"),
                            ("ray_deg", "ray", "deg")):  # fmt: skip
        if key in e:
            out[f"{name}_median_{unit}"] = float(np.median(e[key]))
            out[f"{name}_p90_{unit}"] = float(np.percentile(e[key], 90))
    return out


def bulb_errors(root, bulbs_json) -> dict:
    """Position (mm) and direction-from-the-centre (deg) errors of the triangulated bulbs."""
    tb = np.array(_truth(root)["bulbs_sample_mm"])
    d = read_json(bulbs_json, "bulbs file of the mirror calibration")
    err, ang = [], []
    for b in d["bulbs"]:
        if b["ok"]:
            p, q = np.array(b["position_mm"]), tb[b["bulb"]]
            err.append(float(np.linalg.norm(p - q)))
            c = p @ q / (np.linalg.norm(p) * np.linalg.norm(q))
            ang.append(float(np.degrees(np.arccos(np.clip(c, -1, 1)))))
    if not err:
        return {"bulbs": 0}
    return {
        "bulbs": len(err),
        "nominal_kept": d.get("nominal_bulbs", []),
        "position_median_mm": float(np.median(err)),
        "position_max_mm": float(np.max(err)),
        "direction_median_deg": float(np.median(ang)),
        "direction_max_deg": float(np.max(ang)),
    }


def sample_errors(material_root, samples, brdf) -> dict:
    """Relative error of the valid samples against the true BRDF at the true directions of
    each capture (true camera pose, true bulb position, sample centre), per channel.
    """
    t = _truth(material_root)
    s2b = np.array(t["sample2base"])
    bulbs = np.array(t["bulbs_sample_mm"])
    true = _true_cam2base(material_root)
    cam = np.array([(invert_transform(s2b) @ true[int(c)])[:3, 3] for c in samples.capture])
    wo = cam / np.linalg.norm(cam, axis=1, keepdims=True)
    b = bulbs[samples.light]
    wi = b / np.linalg.norm(b, axis=1, keepdims=True)
    f_true = np.asarray(brdf(wi, wo), float)
    rel = np.abs(samples.values - f_true) / np.maximum(np.abs(f_true), 1e-12)
    ok = samples.valid
    out = {"samples": len(samples), "masked_fraction": (1 - ok.mean(axis=0)).round(4).tolist()}
    out["rel_err_median"] = [float(np.median(rel[ok[:, c], c])) for c in range(3)]
    out["rel_err_p90"] = [float(np.percentile(rel[ok[:, c], c], 90)) for c in range(3)]
    return out


def coverage(samples, brdf, k: float = 2.0) -> dict:
    """How often the truth lies within ``k`` standard uncertainties of the valid samples:
    ``|f - f_true| <= k u f`` with ``f_true`` the true BRDF at the reported directions
    (what a user of the samples relies on), per channel, overall and per region of the
    budget (``robogonio.brdf.budget.regions``), with the median expanded uncertainty and
    the median of ``|f - f_true| / (u f)`` (``median_abs_z``: 0.674 where u is right).
    """
    from robogonio.brdf.budget import regions

    f_true = np.asarray(brdf(samples.wi, samples.wo), float)
    ok = samples.valid & np.isfinite(samples.rel_unc) & (f_true > 0)
    inside = np.abs(samples.values - f_true) <= k * samples.rel_unc * np.abs(samples.values)
    out = {"k": k, "valid": int(ok.sum())}
    # What the count leaves out, so that the counts add up to samples x channels.
    out["left_out"] = {
        "sample_channels": int(samples.valid.size),
        "masked": int((~samples.valid).sum()),
        "no_uncertainty": int((samples.valid & ~np.isfinite(samples.rel_unc)).sum()),
        "true_brdf_zero": int((samples.valid & np.isfinite(samples.rel_unc) & ~(f_true > 0)).sum()),
    }

    def frac(m):
        return [round(float(inside[m[:, c], c].mean()), 4) if m[:, c].any() else None
                for c in range(3)]  # fmt: skip

    out["fraction"] = frac(ok)
    out["fraction_all_channels"] = round(float(inside[ok].mean()), 4)
    out["median_expanded"] = [
        round(float(k * np.median(samples.rel_unc[ok[:, c], c])), 5) for c in range(3)
    ]
    rel = np.abs(samples.values / np.where(f_true > 0, f_true, np.nan) - 1)
    out["median_rel_err"] = [round(float(np.median(rel[ok[:, c], c])), 5) for c in range(3)]
    # |error| / u: 0.674 at the median for a stated u that is right (a Gaussian); a u too
    # large gives a small value, a u too small a large one (coverage alone sees only that).
    with np.errstate(divide="ignore", invalid="ignore"):
        z = np.abs(samples.values - f_true) / (samples.rel_unc * np.abs(samples.values))
    out["median_abs_z"] = round(float(np.median(z[ok])), 4)
    out["regions"] = {}
    for name, m in regions(samples.wi, samples.wo).items():
        mm = ok & m[:, None]
        out["regions"][name] = {"samples": int(m.sum()), "fraction": frac(mm)}
    return out


def true_cube(brdf) -> np.ndarray:
    """The true BRDF tabulated at the MERL cells' centres (NaN below the horizon)."""
    from robogonio.brdf.nearest import tabulate

    return tabulate(brdf)


def cube_errors(cube, truth, theta_h_below_deg: float | None = None) -> dict:
    """Errors of a filled cube against the true one over the cells above the horizon.

    ``log_rmse``: the rms of ``ln((f c + eps) / (f_true c + eps))``, ``c = cos theta_i cos
    theta_o`` (clipped at 0.01), ``eps = 0.001``: the mapping of the PCA prior (Nielsen et al.),
    which weighs grazing cells by the light they reflect. ``rel_err_median``: median relative
    error where both directions are within 75 deg of the normal, per channel.
    ``theta_h_below_deg``: only the cells whose half vector is that close to the normal
    (the highlight: within that angle of the mirror direction).
    """
    from robogonio.brdf.merl import MERL_SHAPE
    from robogonio.brdf.nearest import cell_directions
    from robogonio.brdf.pca import EPS, cell_cos

    flat, x6 = cell_directions()
    c = np.asarray(cube, float).reshape(-1, 3)[flat]
    t = np.asarray(truth, float).reshape(-1, 3)[flat]
    w = cell_cos(flat)[:, None]
    ok = np.all(np.isfinite(c), axis=1) & np.all(np.isfinite(t), axis=1)
    if theta_h_below_deg is not None:
        i = np.unravel_index(flat, MERL_SHAPE)[0]
        ok &= ((i + 0.5) / MERL_SHAPE[0]) ** 2 * 90.0 < theta_h_below_deg
    lr = np.log((np.clip(c[ok], 0, None) * w[ok] + EPS) / (np.clip(t[ok], 0, None) * w[ok] + EPS))
    x6 = np.asarray(x6, float)
    inner = ok & (x6[:, 2] > np.cos(np.radians(75))) & (x6[:, 5] > np.cos(np.radians(75)))
    rel = np.abs(c[inner] - t[inner]) / np.maximum(t[inner], 1e-9)
    return {
        "log_rmse": np.sqrt(np.mean(lr * lr, axis=0)).round(4).tolist(),
        "rel_err_median": np.median(rel, axis=0).round(4).tolist(),
        "cells": int(ok.sum()),
    }


#: Relative noise (k = 1) of the sample-level comparison: above the reduction's own errors on
#: the twin (0.05 % to 0.2 % median), so that it does not flatter a plan.
SAMPLE_LEVEL_NOISE = 0.01


def plan_samples(plan, brdf, noise: float = SAMPLE_LEVEL_NOISE, seed: int = 0):
    """The true BRDF at a plan's captures (nominal camera stop and bulb, the sample centre),
    times ``1 + noise`` drawn per sample and channel: a plan's samples without the images.
    """
    from robogonio.brdf.reduction import directions
    from robogonio.brdf.samples import Samples

    cam = plan.ik.cam2base[:, :3, 3] - plan.sample2base[:3, 3]
    wi, wo = directions(cam[plan.schedule.stop], plan.light_pos_sample[plan.schedule.light])
    rgb = np.asarray(brdf(wi, wo), float)
    rgb = rgb * (1 + noise * np.random.default_rng(seed).standard_normal(rgb.shape))
    return Samples.from_arrays(wi, wo, rgb)


def pose_term_from_truth(brdf, cam, bulb, cov, channel: int = 0) -> np.ndarray:
    """The camera pose's term of samples (n,) built from its cause and the truth ``brdf``:
    for each component of the pose's error (``robogonio.frames.POSE_COV_ORDER``) the true
    camera is rotated and moved by it, its ray through the sample centre's pixels is traced
    to the sample plane, and ``ln f`` at that point and camera is differenced centrally;
    the term is ``sqrt(L cov L')`` with those changes ``L`` (n, 6) and ``cov`` (6, 6) or
    (n, 6, 6). ``cam``, ``bulb``: (n, 3) in the sample frame, the camera looking at the
    centre.
    """
    from scipy.spatial.transform import Rotation

    from robogonio.brdf.reduction import directions

    cam, bulb = np.asarray(cam, float), np.asarray(bulb, float)
    n, look = len(cam), -cam / np.linalg.norm(cam, axis=1, keepdims=True)

    def lnf(delta):
        centre = cam + delta[3:]
        ray = Rotation.from_rotvec(delta[:3]).apply(look)
        hit = centre - (centre[:, 2] / ray[:, 2])[:, None] * ray
        with np.errstate(divide="ignore", invalid="ignore"):
            return np.log(np.asarray(brdf(*directions(centre, bulb, hit)))[:, channel])

    L = np.zeros((n, 6))
    for k, step in enumerate([1e-5] * 3 + [1e-3] * 3):
        e = np.eye(6)[k] * step
        L[:, k] = (lnf(e) - lnf(-e)) / (2 * step)
    cov = np.broadcast_to(np.asarray(cov, float), (n, 6, 6))
    return np.sqrt(np.einsum("ni,nij,nj->n", L, cov, L))


def plan_budget_inputs(plan, brdf, image_slope: bool = False):
    """The uncertainty budget's inputs (``robogonio.brdf.budget.BudgetInputs``) of a plan's
    captures valued by the truth (nominal camera stops and bulbs, the sample centre; noise
    0.1 %, the two signals at 30 and 50 % of a 16,000 DN range, a 1/pi reference), and each
    capture's bulb: what the budget makes of a scan's geometry without its images, or with
    ``image_slope`` the slope across the region that ideal images would show (the truth's
    ``ln f`` differenced across the surface, 0.5 mm either side, the camera and bulb held;
    no curvature).
    """
    from robogonio.brdf.budget import BudgetInputs
    from robogonio.brdf.reduction import directions

    cam = (plan.ik.cam2base[:, :3, 3] - plan.sample2base[:3, 3])[plan.schedule.stop]
    bulb = plan.light_pos_sample[plan.schedule.light]
    wi, wo = directions(cam, bulb)
    f = np.asarray(brdf(wi, wo), float)
    ok = (wi[:, 2] > 0.05) & (wo[:, 2] > 0.05) & np.all(f > 0, axis=1)
    n = len(f)

    def full(v):
        return np.full((n, 3), v)

    G = None
    if image_slope:
        G = np.zeros((n, f.shape[1], 2))
        for a in range(2):
            e = np.eye(3)[a] * 0.5
            with np.errstate(divide="ignore", invalid="ignore"):
                up, down = (np.log(np.asarray(brdf(*directions(cam, bulb, x)), float))
                            for x in (e, -e))  # fmt: skip
            G[:, :, a] = (up - down) / 1.0
    inp = BudgetInputs(wi, wo, cam, bulb, f, np.repeat(ok[:, None], 3, 1), full(1e-3), full(0.3),
                       full(0.5), 16000.0, full(1 / np.pi), full(1 / np.pi), G,
                       None if G is None else np.zeros((n, f.shape[1], 2, 2)))  # fmt: skip
    return inp, np.asarray(plan.schedule.light)


def sample_level_errors(plan, brdf, prior, truth, noise: float = SAMPLE_LEVEL_NOISE) -> dict:
    """Cube log-RMSE (per channel, ``cube_errors``) of every fill the demo runs
    (``robogonio.brdf.FILL_METHODS``) from a plan's samples at sample level
    (``plan_samples``): what the plan's directions allow.
    """
    from robogonio.brdf import FILL_METHODS, fill_cube

    s = plan_samples(plan, brdf, noise)
    fills = {n: fill_cube(s, n, prior) for n, m in FILL_METHODS.items() if m.in_demo}
    errors = fill_errors(fills, truth)
    return {
        "captures": len(s),
        "noise": noise,
        "fills": {n: {"label": e["label"], "log_rmse": e["log_rmse"]} for n, e in errors.items()},
    }


def fill_errors(cubes: dict, truth) -> dict:
    """``cube_errors`` of each fill's cube (name -> cube), with the fill's label."""
    from robogonio.brdf import fill_method

    return {n: {"label": fill_method(n).label, **cube_errors(c, truth)} for n, c in cubes.items()}
