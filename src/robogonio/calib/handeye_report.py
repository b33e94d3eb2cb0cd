"""How good a hand-eye result is on real data, where there is no truth to compare with.

For a camera-to-flange ``X`` from robot poses ``F`` (flange2base) and board poses ``T``
(target2cam, by PnP), the figures a lab can judge it by:

- the AX = XB residuals over pose pairs (rotation, deg; translation, mm);
- the spread of the board's pose in the base that each pose pair implies (``F X T``);
- the reprojection error of the board's corners through the poses the robot reported (not
  through poses the solver adjusted), px; for the reprojection refinement also its own fit
  through the poses it corrected (``fit_px_median``) and the corrections (mm, deg per pose:
  what the refinement took the robot's error to be);
- a k-fold cross-validated reprojection error: solved without a fold's images, measured on
  them, px. What generalises to the next scan, and the figure a refinement that adjusts
  the robot's poses must not make worse;
- outlier poses (``outlier_poses``), by either of two rules. Among many images (from
  ``GROSS_MIN_IMAGES``; among fewer the median and its spread are too uncertain), one whose
  reprojection error through its reported pose is far above the others' (above the median
  by ``OUTLIER_MAD`` robust sigmas, by 1.5 medians and by 1 px). Among a few, a bad pose
  drags the solution toward itself and raises every image's error, so its own error does
  not single it out; a pose without which the others' median error falls by a factor
  ``OUTLIER_GAIN`` (and by ``OUTLIER_MIN_PX``), where leaving out any other changes it
  little, is flagged. Both look for a gross error such as a pose of the wrong line, not a
  robot's ordinary inaccuracy.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from robogonio.calib.handeye import (
    hand_eye,
    hand_eye_method,
    motion_pairs,
    refine_reprojection,
)
from robogonio.calib.intrinsics import view_points
from robogonio.frames import invert_transform

__all__ = [
    "GROSS_MIN_IMAGES",
    "OUTLIER_GAIN",
    "OUTLIER_MAD",
    "OUTLIER_MIN_PX",
    "board_in_base",
    "gross_errors",
    "outlier_poses",
    "quality",
    "reprojection_rms",
    "solve",
]

#: Leaving out an outlier pose lowers the others' median reprojection error by this factor
#: against leaving out any other pose, and by at least ``OUTLIER_MIN_PX``.
OUTLIER_GAIN, OUTLIER_MIN_PX = 1.5, 0.3
#: An image whose own error is above the median by this many robust sigmas (and by 1.5
#: medians and 1 px) is an outlier.
OUTLIER_MAD = 5.0
GROSS_MIN_IMAGES = 10
#: The fewest poses kept, and the largest share flagged.
OUTLIER_KEEP, OUTLIER_SHARE = 5, 0.25


def board_in_base(F, T, X):
    """The board's mean pose in the base, and each pose pair's departure from it (deg, mm)."""
    B = F @ X @ T
    R = Rotation.from_matrix(B[:, :3, :3])
    mean = Rotation.mean(R)
    W = np.eye(4)
    W[:3, :3], W[:3, 3] = mean.as_matrix(), B[:, :3, 3].mean(axis=0)
    rot = np.degrees((R * mean.inv()).magnitude())
    return W, rot, np.linalg.norm(B[:, :3, 3] - W[:3, 3], axis=1)


def _ax_xb(F, T, X):
    """The AX = XB residuals of every pose pair: rotation (deg) and translation (mm)."""
    A, B = motion_pairs(F, T)
    L, R = A @ X, X @ B
    rot = Rotation.from_matrix(L[:, :3, :3] @ np.swapaxes(R[:, :3, :3], 1, 2)).magnitude()
    return np.degrees(rot), np.linalg.norm(L[:, :3, 3] - R[:, :3, 3], axis=1)


def reprojection_rms(F, corners, board, K, dist, X, W) -> np.ndarray:
    """RMS (px) per image of the board's corners projected through the reported poses."""
    import cv2

    out = []
    for f, c in zip(F, corners, strict=True):
        obj, seen = view_points(board, c)
        t2c = invert_transform(f @ X) @ W
        rvec = Rotation.from_matrix(t2c[:3, :3]).as_rotvec()
        uv, _ = cv2.projectPoints(obj, rvec, t2c[:3, 3], K, dist)
        out.append(float(np.sqrt(np.mean(np.sum((uv.reshape(-1, 2) - seen) ** 2, axis=1)))))
    return np.array(out)


def solve(F, T, corners, board, K, dist, method: str, weights=None):
    """``(X, W, fit)`` by a pose-based method (``fit`` None), or by a refinement on the
    corners (``reprojection``: Liang and Mao refined with ``weights``; ``fit`` its
    ``ReprojectionFit``).
    """
    how = hand_eye_method(method)
    X = hand_eye(F, T, how.base).cam2flange
    W, _, _ = board_in_base(F, T, X)
    if how.start is None:
        return X, W, None
    fit = refine_reprojection(F, corners, board.points, K, dist, X, W, weights)
    return fit.cam2flange, fit.target2base, fit


def _corrections(fit) -> dict:
    """What the refinement changed in the robot's poses: its own fit and the corrections."""
    deg, mm = fit.correction_sizes()
    return {
        "fit_px_median": float(np.median(fit.rms_px)),
        "robot_correction_mm_median": float(np.median(mm)),
        "robot_correction_mm_max": float(mm.max()),
        "robot_correction_deg_median": float(np.median(deg)),
        "robot_correction_deg_max": float(deg.max()),
        "robot_corrections_mm": mm.tolist(),
        "robot_corrections_deg": deg.tolist(),
        "robot_corrections": fit.robot_corrections.tolist(),
    }


def gross_errors(rms) -> list[int]:
    """The images whose own reprojection error ``rms`` (px, per image) is far above the
    others' (the first rule of the module docstring).
    """
    rms = np.asarray(rms, float)
    if len(rms) < GROSS_MIN_IMAGES:
        return []
    med = float(np.median(rms))
    mad = 1.4826 * float(np.median(np.abs(rms - med)))
    return np.flatnonzero(rms > med + max(OUTLIER_MAD * mad, 1.5 * med, 1.0)).tolist()


def outlier_poses(F, T, corners, board, K, dist, method: str = "liang-mao") -> list[int]:
    """The poses the second rule of the module docstring flags, found one at a time (each
    round leaves out every remaining pose in turn and solves by the pose-based ``method``).
    """
    idx, out = list(range(len(F))), []
    while len(idx) > OUTLIER_KEEP and len(out) < OUTLIER_SHARE * len(F):
        rest = {}
        for i in idx:
            keep = [j for j in idx if j != i]
            seen = [corners[j] for j in keep]
            X, W, _ = solve(F[keep], T[keep], seen, board, K, dist, method)
            rest[i] = float(np.median(reprojection_rms(F[keep], seen, board, K, dist, X, W)))
        k = min(rest, key=rest.get)
        others = float(np.median([v for i, v in rest.items() if i != k]))
        if others < OUTLIER_GAIN * rest[k] or others - rest[k] < OUTLIER_MIN_PX:
            break
        out.append(k)
        idx.remove(k)
    return sorted(out)


def quality(F, T, corners, board, camera, method: str, folds: int = 4, weights=None) -> dict:
    """Every figure of the module docstring for ``method`` on this data; ``camera`` holds
    the intrinsics (``K``, ``distortion``: a ``CameraIntrinsics``).
    """
    K, dist = np.asarray(camera.K, float), np.asarray(camera.distortion, float)
    F, T = np.asarray(F, float), np.asarray(T, float)
    X, W, fit = solve(F, T, corners, board, K, dist, method, weights)
    _, spread_deg, spread_mm = board_in_base(F, T, X)
    pair_deg, pair_mm = _ax_xb(F, T, X)
    rms = reprojection_rms(F, corners, board, K, dist, X, W)
    held = np.full(len(F), np.nan)
    order = np.random.default_rng(0).permutation(len(F))
    for k in range(folds):
        test = order[k::folds]
        train = np.setdiff1d(order, test)
        Xk, Wk, _ = solve(
            F[train], T[train], [corners[i] for i in train], board, K, dist, method, weights
        )
        held[test] = reprojection_rms(F[test], [corners[i] for i in test], board, K, dist, Xk, Wk)
    med = float(np.median(rms))
    base = hand_eye_method(method).base
    outliers = sorted(
        set(gross_errors(rms)) | set(outlier_poses(F, T, corners, board, K, dist, base))
    )
    return {
        "method": method,
        "cam2flange": X.tolist(),
        **(_corrections(fit) if fit is not None else {}),
        "ax_xb_deg_median": float(np.median(pair_deg)),
        "ax_xb_mm_median": float(np.median(pair_mm)),
        "board_spread_deg_max": float(spread_deg.max()),
        "board_spread_mm_max": float(spread_mm.max()),
        "reprojection_px_median": med,
        "cross_validated_px_median": float(np.median(held)),
        "cross_validated_px_mean": float(np.mean(held)),
        "outlier_images": outliers,
    }
