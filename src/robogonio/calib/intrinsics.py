"""Camera intrinsics by Zhang's method (OpenCV) from checkerboard captures.

Corners come from ``cv2.findChessboardCornersSB`` (sub-pixel); images where
the board is not found are reported and excluded, and every result keeps the
index of the capture each detection came from, so a detection is never paired
with the wrong robot pose. A chessboard looks the same after a half turn: when
a predicted projection of the board is available (from the robot pose and the
nominal mounting) the corner order closest to it is taken.

Intrinsics are read and written in OpenCV's conventions (``camera_matrix``,
``distortion_coefficients``, ``image_width``, ``image_height``) as JSON, and
as YAML through ``cv2.FileStorage``.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from robogonio.frames import transform_from_rotation
from robogonio.targets import Board, CharucoBoard  # Board: re-exported here

__all__ = [
    "BOARD_DETECTORS",
    "INTRINSIC_PARAMS",
    "Board",
    "CameraIntrinsics",
    "calibrate_intrinsics",
    "check_plausible",
    "detect_corners",
    "to_gray8",
    "view_points",
]


#: The parameters of ``CameraIntrinsics.cov``, in its order (OpenCV's: the focal lengths
#: and principal point in px, then the distortion coefficients).
INTRINSIC_PARAMS = ("fx", "fy", "cx", "cy", "k1", "k2", "p1", "p2", "k3")


@dataclass(frozen=True)
class CameraIntrinsics:
    """Calibrated pinhole camera with OpenCV distortion (k1, k2, p1, p2, k3).

    ``per_image_rms_px`` and ``used`` are aligned: the capture indices whose
    detections entered the fit; ``rejected`` lists those where the board was
    not found. ``cov``: the fitted parameters' stated covariance, in the order
    of ``INTRINSIC_PARAMS`` (the first 8 where k3 was held at zero), or None where
    the intrinsics were not fitted here (a file of another tool); ``fit_std``:
    each parameter's std from the fit's residuals alone (``intrinsics_covariance``),
    which ``cov`` is at least (``calibrate_intrinsics``).
    """

    K: np.ndarray
    distortion: np.ndarray
    image_size: tuple  # (width, height)
    rms_px: float = float("nan")
    per_image_rms_px: np.ndarray = field(default_factory=lambda: np.zeros(0))
    used: tuple = ()
    rejected: tuple = ()
    cov: np.ndarray | None = field(default=None, repr=False)
    fit_std: dict = field(default_factory=dict, repr=False)

    @property
    def std(self) -> dict:
        """Each fitted parameter's standard uncertainty, by name (empty without ``cov``)."""
        if self.cov is None:
            return {}
        return dict(zip(INTRINSIC_PARAMS, np.sqrt(np.diag(self.cov)).tolist(), strict=False))

    def to_dict(self) -> dict:
        """The intrinsics in OpenCV's JSON layout (``intrinsics.json``), with the fit's
        uncertainty where it has one (``intrinsics_std``, ``intrinsics_covariance``).
        """
        unc = {}
        if self.cov is not None:
            n = len(self.cov)
            unc = {
                "intrinsics_std": self.std,
                "intrinsics_std_fit": dict(self.fit_std),
                "intrinsics_covariance": {"order": list(INTRINSIC_PARAMS[:n]), "rows": n,
                                          "cols": n, "data": self.cov.ravel().tolist()},
            }  # fmt: skip
        return {
            "camera_matrix": {"rows": 3, "cols": 3, "data": self.K.ravel().tolist()},
            "distortion_coefficients": {
                "rows": 1,
                "cols": 5,
                "data": self.distortion.ravel().tolist(),
            },
            "image_width": int(self.image_size[0]),
            "image_height": int(self.image_size[1]),
            "avg_reprojection_error": self.rms_px,
            "per_image_rms_px": np.asarray(self.per_image_rms_px).tolist(),
            "used": list(self.used),
            "rejected": list(self.rejected),
            **unc,
        }

    @classmethod
    def from_dict(cls, d: dict) -> CameraIntrinsics:
        """Intrinsics from OpenCV's JSON layout; a ``ValueError`` names what is missing."""
        try:
            K = np.array(d["camera_matrix"]["data"], float).reshape(3, 3)
            dist = np.array(d["distortion_coefficients"]["data"], float).ravel()
            size = (int(d["image_width"]), int(d["image_height"]))
            c = d.get("intrinsics_covariance")
            cov = None if c is None else np.array(c["data"], float).reshape(c["rows"], c["cols"])
        except (KeyError, TypeError, ValueError) as exc:
            raise ValueError(f"not an intrinsics record in OpenCV's convention ({exc})") from exc
        return cls(
            K=K,
            distortion=dist,
            image_size=size,
            rms_px=float(d.get("avg_reprojection_error", float("nan"))),
            per_image_rms_px=np.array(d.get("per_image_rms_px", [])),
            used=tuple(d.get("used", ())),
            rejected=tuple(d.get("rejected", ())),
            cov=cov,
            fit_std=dict(d.get("intrinsics_std_fit", {})),
        )


#: The fewest ChArUco corners a view must show to be used.
MIN_CHARUCO_CORNERS = 6


def view_points(board, corners) -> tuple[np.ndarray, np.ndarray]:
    """The target points (n, 3) mm and image points (n, 2) px of one view: every corner of a
    checkerboard, or the corners a ChArUco view shows (``(ids, uv)``).
    """
    if isinstance(corners, tuple):
        ids, uv = corners
        return board.points[np.asarray(ids, int)], np.asarray(uv, float).reshape(-1, 2)
    return board.points, np.asarray(corners, float).reshape(-1, 2)


def _detect_charuco(gray, board):
    import cv2

    cc, ci, _, _ = cv2.aruco.CharucoDetector(board.opencv()).detectBoard(gray)
    if cc is None or ci is None or len(ci) < MIN_CHARUCO_CORNERS:
        return None
    return np.asarray(ci, int).ravel(), np.asarray(cc, float).reshape(-1, 2)


#: Luminance weights of R, G, B (ITU-R BT.601, as OpenCV's RGB2GRAY): a colour camera's
#: grey for the corner detector. The equal-weight mean lets the noisier blue channel in.
LUMA_RGB = np.array([0.299, 0.587, 0.114])


def to_gray8(image, black_level_dn: float = 0.0) -> np.ndarray:
    """A frame as 8-bit grey: luminance of an RGB frame, black level removed, the top 0.5 %
    of the range at full scale.
    """
    img = np.asarray(image, float)
    if img.ndim == 3:
        img = img[..., :3] @ LUMA_RGB if img.shape[2] >= 3 else img[..., 0]
    img = img - black_level_dn
    top = max(float(np.percentile(img, 99.5)), 1e-9)
    return (np.clip(img / top, 0, 1) * 255).astype(np.uint8)


def detect_corners(image, board: Board, black_level_dn: float = 0.0, predicted=None):
    """Sub-pixel inner corners (n, 2) in OpenCV's order, or None if the board is not found.

    ``predicted`` (n, 2): expected corner positions; of the orderings the
    board's symmetry allows, the one closest to them is returned. A ChArUco board
    (``robogonio.targets.CharucoBoard``) gives ``(ids, uv)`` of the corners in view instead
    (None under ``MIN_CHARUCO_CORNERS``). The detector is the board type's in
    ``BOARD_DETECTORS``.
    """
    detect = BOARD_DETECTORS.get(type(board))
    if detect is None:
        raise ValueError(
            f"no corner detector for the board type {type(board).__name__}: "
            f"one of {[t.__name__ for t in BOARD_DETECTORS]}"
        )
    gray = image if np.asarray(image).dtype == np.uint8 and np.ndim(image) == 2 else None
    gray = to_gray8(image, black_level_dn) if gray is None or black_level_dn else gray
    return detect(gray, board, predicted)


def _detect_checkerboard(gray, board: Board, predicted=None):
    import cv2

    flags = cv2.CALIB_CB_EXHAUSTIVE | cv2.CALIB_CB_ACCURACY
    # Histogram normalisation helps unevenly lit boards but loses small squares: try both.
    for extra in (0, cv2.CALIB_CB_NORMALIZE_IMAGE):
        ok, c = cv2.findChessboardCornersSB(gray, (board.cols, board.rows), flags=flags | extra)
        if ok:
            break
    else:
        return None
    c = c.reshape(board.rows, board.cols, 2)
    if predicted is not None:
        p = np.asarray(predicted, float).reshape(board.rows, board.cols, 2)
        # OpenCV may start its row-major order at any corner of the grid.
        options = [c, c[::-1, ::-1], c[::-1, :], c[:, ::-1]]
        if board.rows == board.cols:
            options += [np.rot90(o, 1) for o in list(options)]
        c = min(options, key=lambda o: float(np.mean(np.sum((o - p) ** 2, axis=-1))))
    return np.ascontiguousarray(c.reshape(-1, 2), dtype=np.float64)


#: The corner detector of each board type: ``detect(gray8, board, predicted) -> corners``
#: (``(n, 2)`` for a full-view board, ``(ids, uv)`` otherwise) or None. A new board type is
#: its class in ``robogonio.targets`` (``points``, ``square_mm``, ``full_view``) and an
#: entry here.
BOARD_DETECTORS = {
    Board: _detect_checkerboard,
    CharucoBoard: lambda gray, board, predicted=None: _detect_charuco(gray, board),
}


def why_not_found(image, board, black_level_dn: float = 0.0) -> str:
    """Why ``detect_corners`` finds no board in ``image``, in words: too dark or flat, too
    many clipped pixels, the board partly out of view (a smaller grid of it is found), or
    no board of that size in view (a wrong board size, blur).
    """
    import cv2

    img = np.asarray(image)
    gray = to_gray8(img, black_level_dn)
    raw = img[..., :3] @ LUMA_RGB if img.ndim == 3 else img.astype(float)
    top = float(np.iinfo(img.dtype).max) if np.issubdtype(img.dtype, np.integer) else raw.max()
    lo, hi = np.percentile(raw, [1, 99])
    if hi - lo < 0.02 * (top - black_level_dn):
        return f"too dark or flat (contrast {hi - lo:.0f} of {top:.0f}): check exposure and light"
    clipped = float(np.mean(raw >= 0.99 * top))
    if clipped > 0.05:
        return f"{clipped:.0%} of the pixels clipped: shorten the exposure"
    if board.full_view:
        # Any grid of 3 x 3 inner corners or more (CALIB_CB_LARGER): a part of the board?
        flags = cv2.CALIB_CB_EXHAUSTIVE | cv2.CALIB_CB_LARGER
        ok, c, meta = cv2.findChessboardCornersSBWithMeta(gray, (3, 3), flags=flags)
        if ok:
            cols, rows = meta.shape[:2]  # meta is indexed (x, y) here
            seen = f"{cols} x {rows}" if c is not None else "a part"
            return (
                f"the board is partly out of view or covered ({seen} inner corners seen of "
                f"{board.cols} x {board.rows}), or the board given is not the printed one"
            )
    what = (
        f"{board.cols} x {board.rows} inner corners"
        if board.full_view
        else f"ChArUco board with {MIN_CHARUCO_CORNERS} corners or more"
    )
    return f"no {what} in view: is the board given the printed one? is the image sharp?"


#: A Zhang fit is refused when its RMS reprojection error is above this, px (a sound board
#: view fits to about 0.1 px; a wrong --board size gave 1.5 px), or its focal length is
#: off the rig's nominal one by more than this factor (the wrong board gave 4.2 times).
PLAUSIBLE_RMS_PX, PLAUSIBLE_FOCAL_RATIO = 1.0, 1.5


def check_plausible(intr: CameraIntrinsics, K0=None) -> None:
    """Refuse an intrinsics fit that cannot be the camera's: residuals over
    ``PLAUSIBLE_RMS_PX``, or (with the nominal ``K0``) a focal length more than
    ``PLAUSIBLE_FOCAL_RATIO`` from it. The message names the likely cause.
    """
    hint = "is the board the printed one (its corner count and square)? are the images sharp?"
    if not intr.rms_px <= PLAUSIBLE_RMS_PX:
        raise ValueError(
            f"the intrinsics fit leaves {intr.rms_px:.2f} px rms (a sound fit: about 0.1 px, "
            f"refused over {PLAUSIBLE_RMS_PX:g} px): {hint}"
        )
    if K0 is not None:
        ratio = float(intr.K[0, 0]) / float(np.asarray(K0)[0, 0])
        if not 1 / PLAUSIBLE_FOCAL_RATIO <= ratio <= PLAUSIBLE_FOCAL_RATIO:
            raise ValueError(
                f"the intrinsics fit's focal length, {intr.K[0, 0]:.0f} px, is {ratio:.2f} times "
                f"the rig's nominal {np.asarray(K0)[0, 0]:.0f} px: {hint}"
            )


def calibrate_intrinsics(
    corners, image_size, board: Board, K0=None, fix_k3: bool = True, jackknife: bool = True
) -> CameraIntrinsics:
    """Zhang calibration from per-capture corners (a list with None where not found).

    ``fix_k3`` keeps the sixth-order radial term at zero, which views of a board
    near the image centre cannot determine. The stated covariance is the fit's
    (``intrinsics_covariance``), each std raised to the jackknife's over the views
    where there are ``JACKKNIFE_MIN_VIEWS`` or more (``jackknife_covariance``; False:
    the fit's alone).

    Raises
    ------
    ValueError
        With fewer than 3 usable views.
    """
    import cv2

    used = [i for i, c in enumerate(corners) if c is not None]
    rejected = [i for i, c in enumerate(corners) if c is None]
    if len(used) < 3:
        raise ValueError(
            f"intrinsics need the board in at least 3 images, found it in "
            f"{len(used)} of {len(corners)}"
        )
    views = [view_points(board, corners[i]) for i in used]
    obj = [o.astype(np.float32) for o, _ in views]
    img = [uv.astype(np.float32).reshape(-1, 1, 2) for _, uv in views]
    flags = cv2.CALIB_FIX_K3 if fix_k3 else 0
    if K0 is not None:
        flags |= cv2.CALIB_USE_INTRINSIC_GUESS
    K_init = None if K0 is None else np.array(K0, float)
    rms, K, dist, rvecs, tvecs = cv2.calibrateCamera(
        obj, img, tuple(image_size), K_init, None, flags=flags
    )
    per = []
    for o, im, r, t in zip(obj, img, rvecs, tvecs, strict=True):
        proj, _ = cv2.projectPoints(o, r, t, K, dist)
        per.append(float(np.sqrt(np.mean(np.sum((proj - im) ** 2, axis=-1)))))
    fitted = 8 if fix_k3 else 9
    formal = intrinsics_covariance(obj, img, rvecs, tvecs, K, dist, fitted)
    cov = formal
    if jackknife and len(obj) >= JACKKNIFE_MIN_VIEWS:
        cov = larger_std(formal, jackknife_covariance(obj, img, image_size, K, dist, flags, fitted))
    return CameraIntrinsics(
        K=K,
        distortion=dist.ravel()[:5],
        image_size=tuple(image_size),
        rms_px=float(rms),
        per_image_rms_px=np.array(per),
        used=tuple(used),
        rejected=tuple(rejected),
        cov=cov,
        fit_std=dict(zip(INTRINSIC_PARAMS, np.sqrt(np.diag(formal)).tolist(), strict=False)),
    )


#: The fewest views whose intrinsics take the jackknife's covariance (``calibrate_intrinsics``).
JACKKNIFE_MIN_VIEWS = 5


def _parameters(K, dist, fitted: int) -> np.ndarray:
    """The first ``fitted`` of ``INTRINSIC_PARAMS`` of a camera."""
    d = np.zeros(5)
    d[: min(5, np.size(dist))] = np.ravel(dist)[:5]
    return np.r_[K[0, 0], K[1, 1], K[0, 2], K[1, 2], d][:fitted]


def jackknife_covariance(obj, img, image_size, K, dist, flags, fitted: int = 8) -> np.ndarray:
    """The intrinsics' covariance (fitted, fitted) from the fits that leave out one view
    each: ``(V - 1) / V`` times the sum of their outer deviations from their mean.

    A fit's residuals state the corners' noise as if every corner erred alone; a real
    board's corners err together within a view (the board's flatness, the lens beyond its
    model, the light), so views, not corners, are the independent draws. On a lab's 28
    images (``benchmarks/bench_intrinsics.py``) the residuals' std is 7 to 9 times too
    small: two halves of the images differ by 6 to 10 of their stated std, and by about 1
    of this one's.
    """
    import cv2

    guess = flags | cv2.CALIB_USE_INTRINSIC_GUESS
    theta = []
    for j in range(len(obj)):
        rest = [o for i, o in enumerate(obj) if i != j], [m for i, m in enumerate(img) if i != j]
        _, Kj, dj, _, _ = cv2.calibrateCamera(*rest, tuple(image_size), K.copy(), dist.copy(),
                                              flags=guess)  # fmt: skip
        theta.append(_parameters(Kj, dj, fitted))
    theta = np.array(theta)
    d = theta - theta.mean(axis=0)
    V = len(theta)
    return (V - 1) / V * d.T @ d


def larger_std(fit, jackknife) -> np.ndarray:
    """The fit's covariance with each parameter's std the larger of the fit's and the
    jackknife's: the fit's correlations (how the parameters trade off in these views'
    geometry) stay, since a jackknife of few views has fewer draws than parameters.
    """
    s_fit, s_jk = np.sqrt(np.diag(fit)), np.sqrt(np.diag(jackknife))
    scale = np.fmax(s_jk / np.fmax(s_fit, 1e-300), 1.0)
    return fit * np.outer(scale, scale)


def intrinsics_covariance(obj, img, rvecs, tvecs, K, dist, fitted: int = 8) -> np.ndarray:
    """The covariance (fitted, fitted) of the first ``fitted`` of ``INTRINSIC_PARAMS`` after
    Zhang's fit: ``s^2 (J'J)^-1`` over every fitted parameter, each view's pose included, and
    its intrinsics' block (the views' poses marginalised by their Schur complement);
    ``s^2``, the corners' variance, from the fit's residuals over its degrees of freedom.
    ``J``: the projection's derivatives (``cv2.projectPoints``), at the solution.
    """
    import cv2

    dist5 = np.zeros(5)
    dist5[: min(5, np.size(dist))] = np.ravel(dist)[:5]
    S = np.zeros((fitted, fitted))
    sq, rows = 0.0, 0
    for o, im, r, t in zip(obj, img, rvecs, tvecs, strict=True):
        proj, jac = cv2.projectPoints(o, r, t, K, dist5)
        Je, Ji = jac[:, :6], jac[:, 6 : 6 + fitted]  # pose | fx fy cx cy k1 k2 p1 p2 k3
        B = Ji.T @ Je
        S += Ji.T @ Ji - B @ np.linalg.solve(Je.T @ Je, B.T)
        sq += float(np.sum((proj.reshape(-1, 2) - np.reshape(im, (-1, 2))) ** 2))
        rows += 2 * len(o)
    dof = rows - fitted - 6 * len(obj)
    if dof <= 0:
        raise ValueError(f"the intrinsics' fit has {dof} degrees of freedom: more views needed")
    cov = np.linalg.pinv(S) * sq / dof
    return 0.5 * (cov + cov.T)


def board_poses(corners, intr: CameraIntrinsics, board: Board) -> np.ndarray:
    """``target2cam`` (n, 4, 4) of each detection by PnP with the calibrated camera."""
    import cv2
    from scipy.spatial.transform import Rotation

    out = []
    for c in corners:
        obj, uv = view_points(board, c)
        ok, rvec, tvec = cv2.solvePnP(
            obj,
            uv.reshape(-1, 1, 2),
            intr.K,
            intr.distortion,
            flags=cv2.SOLVEPNP_ITERATIVE,
        )
        if not ok:
            raise ValueError("PnP failed on a detected board")
        out.append(transform_from_rotation(Rotation.from_rotvec(rvec.ravel()), tvec.ravel()))
    return np.array(out)
