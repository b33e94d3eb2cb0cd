"""Hand-eye calibration, AX = XB: the camera's pose on the flange.

For robot poses ``flange2base_i`` and board poses ``target2cam_i`` seen from
them, the unknown ``X = cam2flange`` satisfies, for every pair ``(i, j)``,

    A X = X B,   A = flange2base_j^-1 flange2base_i,   B = target2cam_j target2cam_i^-1,

because ``flange2base_i X target2cam_i`` is the fixed board pose in the base.

Methods (``method=``):

- ``"liang-mao"`` (default): the rotation from the null vector of the stacked
  Kronecker system ``(R_A (x) I - I (x) R_B^T) vec(R_X) = 0`` (row-major vec)
  by SVD, scaled and projected onto SO(3); that rotation starts a least-squares
  refinement of ``|R_A R_X - R_X R_B|``; then the translation by least squares
  from ``(I - R_A) t_X = t_A - R_X t_B``. Motions from all pairs of poses.
- ``"tsai"``, ``"park"``, ``"horaud"``, ``"andreff"``, ``"daniilidis"``:
  OpenCV's ``calibrateHandEye``, for comparison.

Degenerate input (fewer than 3 poses, rotation axes nearly parallel, tiny
rotations) is a ``ValueError`` naming the cause. Every result carries per-pose
residuals: the spread of the implied board pose in the base frame.
"""

from __future__ import annotations

import functools
from collections.abc import Callable
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
from scipy.optimize import least_squares
from scipy.spatial.transform import Rotation

from robogonio.frames import check_transform, invert_transform, transform_from_rotation
from robogonio.registry import Registry

__all__ = [
    "HAND_EYE_METHODS",
    "PAIR_CHUNK",
    "HandEye",
    "HandEyeMethod",
    "PoorFit",
    "PoseOutlier",
    "ReprojectionFit",
    "ReprojectionWeights",
    "check_motions",
    "consistent_robot_sigma",
    "diagnose",
    "hand_eye",
    "hand_eye_method",
    "kronecker_rows",
    "motion_pairs",
    "pose_methods",
    "refine_reprojection",
    "refine_reprojection_from",
    "register_hand_eye",
]


@dataclass(frozen=True)
class HandEyeMethod:
    """A way of finding the camera's mounting from a board's views.

    A pose-based method has ``solve(flange2base, target2cam) -> cam2flange`` (mm, (4, 4)).
    A refinement instead has ``start``, the pose-based method it starts from, and is solved
    on the board's corners by the workflow (``refine_reprojection``): it takes full
    checkerboard views.
    """

    name: str
    doc: str
    solve: Callable | None = None
    start: str | None = None

    @property
    def base(self) -> str:
        """The pose-based method behind it: its own name, or the one a refinement starts from."""
        return self.start or self.name


#: The hand-eye methods by name (``register_hand_eye``): the command line's choices, the
#: session's and the lab's images' workflows, the quality report.
HAND_EYE_METHODS: Registry = Registry("hand-eye method")


def register_hand_eye(method: HandEyeMethod) -> HandEyeMethod:
    """Add ``method`` to ``HAND_EYE_METHODS``: pose-based (``solve``) or a refinement of a
    registered pose-based method (``start``).
    """
    if (method.solve is None) == (method.start is None):
        raise ValueError("a hand-eye method either solves from poses or refines another")
    if method.start is not None and hand_eye_method(method.start).solve is None:
        raise ValueError(f"{method.name!r} must start from a pose-based method")
    return HAND_EYE_METHODS.register(method)


def hand_eye_method(name: str, board=None) -> HandEyeMethod:
    """The registered method of this name, or a ValueError listing the names. With the
    ``board`` the views show, a method that refines on the corners needs a full checkerboard.
    """
    how = HAND_EYE_METHODS.lookup(name)
    if board is not None and how.start is not None and not board.full_view:
        raise ValueError(f"the {name} refinement takes full checkerboard views, not ChArUco")
    return how


def pose_methods() -> tuple[str, ...]:
    """The names of the registered pose-based methods (a pose file is solved by these)."""
    return tuple(n for n, m in HAND_EYE_METHODS.items() if m.solve is not None)


#: Smallest useful rotation of a motion, rad, and smallest spread of motion axes.
MIN_ROTATION = np.radians(2.0)
MIN_AXIS_SPREAD = 0.05


@dataclass(frozen=True)
class HandEye:
    """Result of a hand-eye calibration.

    Attributes
    ----------
    cam2flange : ndarray, shape (4, 4), mm
    method : str
    rotation_residual_deg, translation_residual_mm : ndarray, shape (n,)
        Per pose: angle and distance between the board pose it implies in the
        base frame and the mean of all.
    """

    cam2flange: np.ndarray
    method: str
    rotation_residual_deg: np.ndarray
    translation_residual_mm: np.ndarray

    def to_dict(self) -> dict:
        """The result as JSON-ready values (``handeye.json``)."""
        return {
            "cam2flange": self.cam2flange.tolist(),
            "method": self.method,
            "residuals": {
                "rotation_deg": self.rotation_residual_deg.tolist(),
                "translation_mm": self.translation_residual_mm.tolist(),
            },
        }


#: Pairs of poses handled at once: the solver's memory is bounded by this, not by the pairs.
PAIR_CHUNK = 16384


def motion_pairs(flange2base, target2cam, chunk: int | None = None):
    """Relative motions ``A`` and ``B`` (m, 4, 4) of all pairs i < j.

    With ``chunk``, an iterator of ``(A, B)`` blocks of at most ``chunk`` pairs instead, so
    that the ``n (n - 1) / 2`` motions of many poses never stand in memory at once.
    """
    F = check_transform(flange2base, "flange2base")
    T = check_transform(target2cam, "target2cam")
    if F.shape != T.shape or F.ndim != 3:
        raise ValueError(
            f"need as many flange poses as board poses, got {F.shape[0]} and {T.shape[0]}"
        )
    i, j = np.triu_indices(len(F), k=1)

    def block(a, b):
        ii, jj = i[a:b], j[a:b]
        return invert_transform(F[jj]) @ F[ii], T[jj] @ invert_transform(T[ii])

    if chunk is None:
        return block(0, len(i))
    return (block(a, a + chunk) for a in range(0, len(i), chunk))


def check_motions(A) -> None:
    """Refuse motions that cannot determine X: too few, too small, or about one axis.

    ``A``: motions (m, 4, 4), or an iterable of such blocks.
    """
    blocks = [A] if isinstance(A, np.ndarray) else A
    count, big, largest = 0, 0, 0.0
    scatter = np.zeros((3, 3))  # sum of the outer products of the large motions' axes
    for blk in blocks:
        rv = Rotation.from_matrix(blk[:, :3, :3]).as_rotvec()
        ang = np.linalg.norm(rv, axis=1)
        count += len(ang)
        largest = max(largest, float(ang.max(initial=0.0)))
        sel = ang > MIN_ROTATION
        big += int(sel.sum())
        axes = rv[sel] / ang[sel, None]
        scatter += axes.T @ axes
    if count < 3:
        raise ValueError(f"hand-eye needs at least 3 poses (3 motions), got {count} motions")
    if big < 2:
        raise ValueError(
            f"hand-eye: the rotations between poses are tiny (largest "
            f"{np.degrees(largest):.2f} deg); rotate the flange by more than "
            f"{np.degrees(MIN_ROTATION):.0f} deg between poses"
        )
    # Singular values of the stacked axes, from the eigenvalues of their scatter.
    spread = np.sqrt(np.clip(np.linalg.eigvalsh(scatter)[::-1], 0, None))
    if spread[1] / spread[0] < MIN_AXIS_SPREAD:
        raise ValueError(
            "hand-eye: all rotations between poses are about nearly parallel axes "
            f"(spread {spread[1] / spread[0]:.3f}); X is not determined along them"
        )


def kronecker_rows(RA, RB):
    """``R_A (x) I - I (x) R_B^T`` (m, 9, 9): ``M vec(R_X) = vec(R_A R_X - R_X R_B)``,
    row-major ``vec``.
    """
    eye = np.eye(3)
    left = np.einsum("mac,bd->mabcd", RA, eye)  # (R_A (x) I)[3a+b, 3c+d] = R_A[a,c] d_bd
    right = np.einsum("ac,mdb->mabcd", eye, RB)  # (I (x) R_B^T)[3a+b, 3c+d] = d_ac R_B[d,b]
    return (left - right).reshape(-1, 9, 9)


def _liang_mao(F, T):
    """Liang and Mao on all pairs of poses, from sums over blocks of pairs.

    The stacked Kronecker system enters only through its 9 x 9 normal matrix ``N``: its
    null vector is the eigenvector of ``N``'s smallest eigenvalue, and the refinement's
    cost ``sum |R_A R - R R_B|^2`` is ``vec(R)^T N vec(R)``. The translation's normal
    equations are summed the same way, so memory does not grow with the number of pairs.
    """
    N = np.zeros((9, 9))
    for A, B in motion_pairs(F, T, PAIR_CHUNK):
        M = kronecker_rows(A[:, :3, :3], B[:, :3, :3])
        N += np.einsum("mki,mkj->ij", M, M)
    w, V = np.linalg.eigh(N)
    Rx = V[:, 0].reshape(3, 3)
    Rx = Rx / np.cbrt(np.linalg.det(Rx))  # scale (and sign) so that det = 1
    U, _, Wt = np.linalg.svd(Rx)
    Rx = U @ np.diag([1, 1, np.linalg.det(U @ Wt)]) @ Wt
    root = np.sqrt(np.clip(w, 0, None))[:, None] * V.T  # root.T @ root == N

    def res(r):
        return root @ Rotation.from_rotvec(r).as_matrix().ravel()

    r = least_squares(res, Rotation.from_matrix(Rx).as_rotvec(), method="lm").x
    Rx = Rotation.from_rotvec(r).as_matrix()
    CtC, Ctd = np.zeros((3, 3)), np.zeros(3)
    for A, B in motion_pairs(F, T, PAIR_CHUNK):
        C = np.eye(3) - A[:, :3, :3]
        d = A[:, :3, 3] - B[:, :3, 3] @ Rx.T
        CtC += np.einsum("mki,mkj->ij", C, C)
        Ctd += np.einsum("mki,mk->i", C, d)
    t = np.linalg.lstsq(CtC, Ctd, rcond=None)[0]
    return transform_from_rotation(Rx, t)


def _opencv(flange2base, target2cam, method):
    import cv2

    code = {
        "tsai": cv2.CALIB_HAND_EYE_TSAI,
        "park": cv2.CALIB_HAND_EYE_PARK,
        "horaud": cv2.CALIB_HAND_EYE_HORAUD,
        "andreff": cv2.CALIB_HAND_EYE_ANDREFF,
        "daniilidis": cv2.CALIB_HAND_EYE_DANIILIDIS,
    }[method]
    R, t = cv2.calibrateHandEye(
        list(flange2base[:, :3, :3]),
        list(flange2base[:, :3, 3]),
        list(target2cam[:, :3, :3]),
        list(target2cam[:, :3, 3]),
        method=code,
    )
    X = transform_from_rotation(R, np.ravel(t))
    if not np.all(np.isfinite(X)):
        raise ValueError(f"hand-eye method {method!r} failed on this input (non-finite result)")
    return X


def hand_eye(flange2base, target2cam, method: str = "liang-mao") -> HandEye:
    """Camera-to-flange from robot poses and board poses (each (n, 4, 4), mm).

    Raises
    ------
    ValueError
        On an unknown method, mismatched inputs or degenerate motions.
    """
    m = hand_eye_method(method)
    if m.solve is None:
        raise ValueError(
            f"{method!r} refines on the board's corners; solve poses by {pose_methods()}"
        )
    F = check_transform(flange2base, "flange2base")
    T = check_transform(target2cam, "target2cam")
    check_motions(A for A, _ in motion_pairs(F, T, PAIR_CHUNK))
    X = m.solve(F, T)
    board = F @ X @ T  # target2base implied by each pose
    mean_R = Rotation.from_matrix(board[:, :3, :3]).mean().as_matrix()
    rot = np.degrees(Rotation.from_matrix(board[:, :3, :3] @ mean_R.T).magnitude())
    trans = np.linalg.norm(board[:, :3, 3] - board[:, :3, 3].mean(axis=0), axis=1)
    return HandEye(
        cam2flange=X, method=method, rotation_residual_deg=rot, translation_residual_mm=trans
    )


#: Consistency a hand-eye result must show: the board's pose in the base, as each pose pair
#: implies it, within these of the mean (a real cell: a few mm and a few tenths of a degree).
PLAUSIBLE_MM, PLAUSIBLE_DEG = 20.0, 2.0
#: Flange translations shorter than this (mm) at every pose were given in metres.
METRES_BELOW_MM = 5.0
#: The farthest a camera is mounted from the flange, mm: a result beyond it is the board's
#: pose in the base (what swapped lists solve for), not a mounting.
MAX_MOUNT_MM = 500.0


def _worst(he: HandEye) -> tuple[float, float]:
    return float(he.translation_residual_mm.max()), float(he.rotation_residual_deg.max())


class PoorFit(ValueError):
    """The poses do not fit together as on a real cell; ``handeye`` holds the solution all
    the same (for a caller that accepts a poor fit, with the message as its diagnosis).
    """

    #: What accepts it (``errors.ParameterError.option``).
    option = "accept_poor_fit"

    def __init__(self, message: str, handeye=None):
        super().__init__(message)
        self.handeye = handeye


class PoseOutlier(PoorFit):
    """The poses fit together but for one: ``index``, the pose (and image) that does not."""

    option = "drop_outliers"

    def __init__(self, message: str, index: int, handeye=None):
        super().__init__(message, handeye)
        self.index = int(index)


def _single_bad_pose(F, T, method: str):
    """The one pose without which the others fit together, with their worst residuals, or
    None (fewer than 5 poses, none such, or more than one).
    """
    if len(F) < 5:
        return None
    fits = []
    for k in range(len(F)):
        keep = np.arange(len(F)) != k
        try:
            mm, deg = _worst(hand_eye(F[keep], T[keep], method))
        except ValueError:
            continue
        if mm <= PLAUSIBLE_MM and deg <= PLAUSIBLE_DEG:
            fits.append((k, mm, deg))
    return fits[0] if len(fits) == 1 else None


def diagnose(flange2base, target2cam, method: str = "liang-mao") -> HandEye:
    """``hand_eye``, refusing a result whose residuals show that the data do not fit together,
    and saying the likely mistake: translations in metres, poses given inverted (base to
    flange, or camera to target), the two lists swapped, or one bad pose (``PoseOutlier``,
    which names it).
    """
    F = check_transform(flange2base, "flange2base")
    T = check_transform(target2cam, "target2cam")
    for name, A in (("flange2base", F), ("target2cam", T)):
        if np.linalg.norm(A[:, :3, 3], axis=1).max() < METRES_BELOW_MM:
            raise ValueError(
                f"{name}: every translation is under {METRES_BELOW_MM} mm: the poses look like "
                "metres; give them in mm"
            )
    he = hand_eye(F, T, method)
    mm, deg = _worst(he)
    reach = float(np.linalg.norm(he.cam2flange[:3, 3]))
    if mm <= PLAUSIBLE_MM and deg <= PLAUSIBLE_DEG:
        if reach > MAX_MOUNT_MM:
            raise ValueError(
                f"the camera would sit {reach:.0f} mm from the flange (at most {MAX_MOUNT_MM:g} "
                "mm on a real mount): are the two lists swapped (target2cam given as "
                "flange2base)?"
            )
        return he
    alternatives = {
        "the flange poses inverted (base to flange given)": (invert_transform(F), T),
        "the board poses inverted (camera to target given)": (F, invert_transform(T)),
        "both inverted": (invert_transform(F), invert_transform(T)),
        "the two lists swapped": (T, F),
    }
    fits = []
    for mistake, (Fa, Ta) in alternatives.items():
        try:
            alt = _worst(hand_eye(Fa, Ta, method))
        except ValueError:
            continue
        if alt[0] <= PLAUSIBLE_MM and alt[1] <= PLAUSIBLE_DEG:
            fits.append(f"{mistake} ({alt[0]:.2f} mm / {alt[1]:.3f} deg)")
    if fits:
        raise ValueError(
            f"the poses do not fit together (board in the base spread {mm:.1f} mm / "
            f"{deg:.2f} deg); they do with " + " or with ".join(fits) + ": check the pose "
            "convention"
        )
    spread = (
        f"the board's pose in the base spreads {mm:.1f} mm / {deg:.2f} deg over the poses (at "
        f"most {PLAUSIBLE_MM} mm / {PLAUSIBLE_DEG} deg on a real cell)"
    )
    bad = _single_bad_pose(F, T, method)
    if bad is not None:
        k, mm_k, deg_k = bad
        raise PoseOutlier(
            f"pose {k} (0-based) does not fit with the others: {spread}; without it they fit "
            f"({mm_k:.2f} mm / {deg_k:.3f} deg). Check that pose, or leave it out",
            k,
            he,
        )
    raise PoorFit(
        f"the poses do not fit together: {spread}; are the robot poses and the images paired "
        "in the same order? A poor fit can be accepted all the same",
        he,
    )


@dataclass(frozen=True)
class ReprojectionWeights:
    """How ``refine_reprojection`` weighs the robot's poses against the corners.

    Attributes
    ----------
    robot_sigma_mm : float
        Standard deviation of the reported flange position (the repeatability, or the
        accuracy where the robot's kinematic errors matter); 0 trusts the poses.
    lever_mm : float
        The lever that turns it into a rotation: the robot's rotation error is
        ``robot_sigma_mm / lever_mm`` rad.
    corner_sigma_px : float, optional
        Standard deviation of a detected corner (default: estimated from the per-image PnP
        residuals).
    """

    robot_sigma_mm: float = 0.02
    lever_mm: float = 1000.0
    corner_sigma_px: float | None = None


def _corner_sigma(P, obs, K, distortion) -> float:
    """A corner's standard deviation, px, from the residuals of PnP on each image."""
    import cv2

    per = []
    for o in obs:
        _, rv, tv = cv2.solvePnP(P, o.reshape(-1, 1, 2), K, distortion)
        uv, _ = cv2.projectPoints(P, rv, tv, K, distortion)
        r = uv.reshape(-1, 2) - o
        per.append(np.sum(r * r) / max(1, 2 * len(o) - 6))
    return max(float(np.sqrt(np.median(per))), 0.01)


def _pack(X, W) -> np.ndarray:
    rv = [Rotation.from_matrix(T[:3, :3]).as_rotvec() for T in (X, W)]
    return np.concatenate([rv[0], X[:3, 3], rv[1], W[:3, 3]])


def _rigid(rotvec, t) -> np.ndarray:
    """Transforms (..., 4, 4) of rotation vectors and translations (..., 3), unchecked."""
    rotvec = np.asarray(rotvec, float)
    R = Rotation.from_rotvec(rotvec.reshape(-1, 3)).as_matrix().reshape(*rotvec.shape, 3)
    return transform_from_rotation(R, t)


def _unpack(x):
    return _rigid(x[:3], x[3:6]), _rigid(x[6:9], x[9:12])


def _rigid_inverse(T) -> np.ndarray:
    Rt = np.swapaxes(T[..., :3, :3], -1, -2)
    return transform_from_rotation(Rt, -np.einsum("...ij,...j->...i", Rt, T[..., :3, 3]))


class _BoardViews:
    """The reprojection refinement's model: the corners of every image as a function of
    the unknowns ``x`` (``X``'s and ``W``'s rotation vector and translation, then, with the
    robot's poses free, a correction ``(rotation * lever, translation)`` per pose), and its
    Jacobian. Image ``i`` depends on the 12 shared unknowns and its own 6 only, so the
    Jacobian takes 18 central differences of the board-to-camera transforms (each over
    every image at once) and the projection's own derivative (OpenCV's).
    """

    #: Central-difference step of the transforms' unknowns (rad, mm).
    STEP = 1e-6

    def __init__(self, F, obs, P, K, distortion, sigma_px, w: ReprojectionWeights):
        self.F, self.obs, self.P = F, np.asarray(obs), P
        self.K, self.dist = K, np.asarray(distortion, float)
        self.sigma_px, self.w = sigma_px, w

    def target2cam(self, x) -> np.ndarray:
        """Board-to-camera transforms (n, 4, 4) of the unknowns."""
        X, W = _unpack(x)
        F = self.F
        if len(x) > 12:
            d = x[12:].reshape(-1, 6)
            F = F @ _rigid(d[:, :3] / self.w.lever_mm, d[:, 3:])
        return _rigid_inverse(F @ X) @ W

    def _camera_points(self, T) -> np.ndarray:
        return np.swapaxes(T[..., :3, :3] @ self.P.T, -1, -2) + T[..., None, :3, 3]

    def _project(self, pc, jacobian: bool):
        """Pixels (n, m, 2) of camera-frame points and, asked, their derivative (n, m, 2, 3)."""
        import cv2

        zero = np.zeros(3)
        uv, du = [], []
        for p in pc:
            u, j = cv2.projectPoints(p, zero, zero, self.K, self.dist)
            uv.append(u.reshape(-1, 2))
            du.append(j[:, 3:6].reshape(-1, 2, 3) if jacobian else None)
        return np.array(uv), (np.array(du) if jacobian else None)

    def residuals(self, x) -> np.ndarray:
        uv, _ = self._project(self._camera_points(self.target2cam(x)), False)
        r = ((uv - self.obs) / self.sigma_px).ravel()
        return r if len(x) == 12 else np.concatenate([r, x[12:] / self.w.robot_sigma_mm])

    def fit(self, sol) -> ReprojectionFit:
        """The ``ReprojectionFit`` of a solution: X, W, each image's RMS, the corrections."""
        n, lever = len(self.F), self.w.lever_mm
        X, W = _unpack(sol.x)
        r = sol.fun[: n * 2 * len(self.P)].reshape(n, len(self.P), 2) * self.sigma_px
        d = sol.x[12:].reshape(n, 6) if len(sol.x) > 12 else np.zeros((n, 6))
        corrections = _rigid(d[:, :3] / lever, d[:, 3:])
        return ReprojectionFit(X, W, np.sqrt(np.mean(np.sum(r * r, axis=-1), axis=1)), corrections)

    def jacobian(self, x) -> np.ndarray:
        n, m = len(self.F), self.P.shape[0]
        free = len(x) > 12
        k = 18 if free else 12
        steps = np.zeros((k, len(x)))
        steps[np.arange(12), np.arange(12)] = self.STEP
        if free:  # one correction component of every pose at once: images are independent
            for c in range(6):
                steps[12 + c, 12 + c :: 6] = self.STEP
        dT = np.array([self.target2cam(x + s) - self.target2cam(x - s) for s in steps])
        dpc = self._camera_points(dT / (2 * self.STEP))  # (k, n, m, 3)
        _, du = self._project(self._camera_points(self.target2cam(x)), True)
        blocks = (du @ np.moveaxis(dpc, 0, -1)).reshape(n, 2 * m, k) / self.sigma_px
        J = np.zeros((n * 2 * m + (6 * n if free else 0), len(x)))
        for i in range(n):
            rows = slice(i * 2 * m, (i + 1) * 2 * m)
            J[rows, :12] = blocks[i, :, :12]
            if free:
                J[rows, 12 + 6 * i : 18 + 6 * i] = blocks[i, :, 12:]
        if free:
            J[n * 2 * m :, 12:] = np.eye(6 * n) / self.w.robot_sigma_mm
        return J


class ReprojectionFit(NamedTuple):
    """What ``refine_reprojection`` found.

    ``robot_corrections`` (n, 4, 4): the correction of each reported robot pose, in the
    flange frame: the refinement's pose of image ``i`` is ``flange2base[i] @
    robot_corrections[i]`` (identity when the robot's poses were held exact).
    """

    cam2flange: np.ndarray
    target2base: np.ndarray
    rms_px: np.ndarray
    robot_corrections: np.ndarray

    def prior_chi2_per_dof(self, weights: ReprojectionWeights) -> float:
        """The robot prior's chi-square over its degrees of freedom (6 per pose): the
        corrections against the sigma they were held to; near 1 where that sigma is the
        robot's own.
        """
        c = self.robot_corrections
        rv = Rotation.from_matrix(c[:, :3, :3]).as_rotvec() * weights.lever_mm
        x = np.concatenate([rv, c[:, :3, 3]], axis=1) / weights.robot_sigma_mm
        return float(np.sum(x * x) / x.size)

    def unknowns(self, lever_mm: float) -> np.ndarray:
        """The fit as the refinement's unknowns: ``X``, ``W``, then each correction."""
        c = self.robot_corrections
        rv = Rotation.from_matrix(c[:, :3, :3]).as_rotvec() * lever_mm
        d = np.concatenate([rv, c[:, :3, 3]], axis=1)
        return np.concatenate([_pack(self.cam2flange, self.target2base), d.ravel()])

    def correction_sizes(self) -> tuple[np.ndarray, np.ndarray]:
        """Each pose's correction: rotation (deg) and translation (mm)."""
        R = Rotation.from_matrix(self.robot_corrections[:, :3, :3])
        return np.degrees(R.magnitude()), np.linalg.norm(self.robot_corrections[:, :3, 3], axis=1)


def refine_reprojection(
    flange2base,
    corners,
    board_points,
    K,
    distortion,
    cam2flange0,
    target2base0,
    weights: ReprojectionWeights | None = None,
):
    """Joint maximum-likelihood refinement of camera-to-flange and target-to-base.

    Minimises the board corners' reprojection error in every image over the 12
    parameters of ``cam2flange`` and ``target2base`` together (intrinsics
    fixed), started from a pose-based estimate such as Liang and Mao's. The
    robot's reported poses are not taken as exact: each gets a small
    correction (rotation and translation) held to the robot's uncertainty by a
    prior, and the corners are weighted by their own (``weights``). A camera
    translation and a tilt look alike in a narrow field of view; without the
    corrections a tenth of a pixel of robot error would be read as a tilt of
    the camera.

    Parameters
    ----------
    flange2base : ndarray, shape (n, 4, 4)
    corners : sequence of ndarray, shape (m, 2)
        Detected corners of each image, px.
    board_points : ndarray, shape (m, 3)
        Corners in the target frame, mm.
    K, distortion : camera matrix (3, 3) and OpenCV distortion.
    cam2flange0, target2base0 : ndarray, shape (4, 4)
        Start: the hand-eye result and the board's pose in the base it implies.
    weights : ReprojectionWeights
        The robot's and the corners' uncertainties (default ``ReprojectionWeights()``).

    Returns
    -------
    ReprojectionFit
        ``cam2flange``, ``target2base``, the reprojection error per image through the
        corrected poses (``rms_px``; through the reported ones it is larger: see
        ``robogonio.calib.handeye_report.reprojection_rms``) and the corrections.
    """
    w = weights or ReprojectionWeights()
    model = _board_model(flange2base, corners, board_points, K, distortion, w)
    # First with the robot poses as reported (converges from a degree off), then with the
    # corrections, from there.
    sol = _levenberg_marquardt(
        model, _pack(check_transform(cam2flange0), check_transform(target2base0))
    )
    if w.robot_sigma_mm > 0:
        sol = _levenberg_marquardt(model, np.concatenate([sol.x, np.zeros(6 * len(model.F))]))
    return model.fit(sol)


def refine_reprojection_from(
    fit: ReprojectionFit, flange2base, corners, board_points, K, distortion, weights
) -> ReprojectionFit:
    """``refine_reprojection`` of the same views at other ``weights`` (a robot sigma
    greater than 0), started from an earlier ``fit`` of them, corrections and all: a few
    steps where a fresh start takes many.
    """
    model = _board_model(flange2base, corners, board_points, K, distortion, weights)
    if weights.robot_sigma_mm <= 0:
        raise ValueError("refine_reprojection_from refines the robot's poses: a sigma above 0")
    return model.fit(_levenberg_marquardt(model, fit.unknowns(weights.lever_mm)))


def _board_model(flange2base, corners, board_points, K, distortion, w) -> _BoardViews:
    """The checked views of ``refine_reprojection`` as its model."""
    F = check_transform(flange2base, "flange2base")
    obs = [np.asarray(c, float).reshape(-1, 2) for c in corners]
    if len(obs) != len(F):
        raise ValueError(f"need corners for every pose: {len(obs)} and {len(F)}")
    P = np.asarray(board_points, float)
    if len({len(o) for o in obs}) != 1 or len(obs[0]) != len(P):
        raise ValueError(f"need all {len(P)} board corners in every image")
    sigma_px = w.corner_sigma_px or _corner_sigma(P, obs, K, distortion)
    return _BoardViews(F, obs, P, K, distortion, sigma_px, w)


class _Solution(NamedTuple):
    x: np.ndarray
    fun: np.ndarray
    iterations: int


def _levenberg_marquardt(model, x0, max_iterations: int = 200, rtol: float = 1e-10):
    """Levenberg-Marquardt on the normal equations, scaled by their diagonal (Marquardt's
    ``x_scale="jac"``): ``model.residuals(x)``, ``model.jacobian(x)`` dense.

    SciPy's ``least_squares`` does the same through MINPACK's unblocked QR of the whole
    Jacobian, a second per step at 28 images of 408 corners (23,000 rows by 180 unknowns),
    and its sparse solver (LSMR) crawls along the directions ``X``, ``W`` and the
    corrections share; the 180 x 180 normal equations take a twentieth of that. Stops when
    a step lowers the cost by less than ``rtol`` of it or moves ``x`` by less than ``rtol``
    of its size.
    """
    x, r = np.asarray(x0, float), model.residuals(x0)
    cost, damping = float(r @ r), 1e-3
    for it in range(1, max_iterations + 1):
        J = model.jacobian(x)
        A, g = J.T @ J, J.T @ r
        scale = np.maximum(np.diag(A), 1e-12 * max(np.diag(A).max(), 1e-300))
        while True:
            try:
                step = np.linalg.solve(A + damping * np.diag(scale), -g)
            except np.linalg.LinAlgError:
                step = None
            r_new = model.residuals(x + step) if step is not None else None
            new = float(r_new @ r_new) if r_new is not None else np.inf
            if new <= cost:
                break
            damping *= 10.0
            if damping > 1e16:  # no step lowers the cost: x is the minimum to precision
                return _Solution(x, r, it)
        x, r, gain = x + step, r_new, cost - new
        cost, damping = new, max(damping / 10.0, 1e-12)
        if gain <= rtol * cost or np.linalg.norm(step) <= rtol * (np.linalg.norm(x) + rtol):
            return _Solution(x, r, it)
    return _Solution(x, r, max_iterations)


def consistent_robot_sigma(F, corners, board_points, K, distortion, X0, W0, sigmas):
    """The robot sigma at which the reprojection refinement's corrections are as large as
    the prior holds them to (the prior term's chi-square per degree of freedom is 1): each
    of ``sigmas`` (mm, ascending) is fitted, and the crossing of ``ln(chi2 / dof)`` through
    0 interpolated in ``ln sigma``. Returns ``(sigma, {sigma: chi2 / dof}, edge)``; ``edge``
    names the grid's end when no sigma of it crosses (the sigma is then that end's).
    """
    ratios, fit = {}, None
    for sigma in sigmas:  # each from the last one's fit: a few steps each
        w = ReprojectionWeights(robot_sigma_mm=float(sigma))
        if fit is None:
            fit = refine_reprojection(F, corners, board_points, K, distortion, X0, W0, w)
        else:
            fit = refine_reprojection_from(fit, F, corners, board_points, K, distortion, w)
        ratios[float(sigma)] = fit.prior_chi2_per_dof(w)
    s = np.log(np.array(list(ratios)))
    r = np.log(np.maximum(np.array(list(ratios.values())), 1e-12))
    for k in range(len(s) - 1):
        if r[k] >= 0 >= r[k + 1]:
            t = r[k] / (r[k] - r[k + 1]) if r[k] != r[k + 1] else 0.0
            return float(np.exp(s[k] + t * (s[k + 1] - s[k]))), ratios, None
    if r[-1] > 0:  # corrections larger than every sigma: the robot is worse than the grid
        return float(np.exp(s[-1])), ratios, "largest"
    return float(np.exp(s[0])), ratios, "smallest"


register_hand_eye(HandEyeMethod("liang-mao", "Liang and Mao, on all pairs of poses", _liang_mao))
for _name, _who in (
    ("tsai", "Tsai and Lenz"),
    ("park", "Park and Martin"),
    ("horaud", "Horaud and Dornaika"),
    ("andreff", "Andreff, Horaud and Espiau"),
    ("daniilidis", "Daniilidis (dual quaternions)"),
):
    register_hand_eye(
        HandEyeMethod(_name, f"{_who} (OpenCV)", functools.partial(_opencv, method=_name))
    )
register_hand_eye(
    HandEyeMethod("reprojection", "Liang and Mao refined on the board's corners", start="liang-mao")
)
