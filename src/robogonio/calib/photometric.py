"""Photometric refinement of the camera's optical axis (paper sec. 5.1).

Capture a checkerboard with the camera at a pose ``C``; roll the camera by
90 deg about its estimated optical axis (through the current camera-to-flange
estimate) and capture again; counter-rotate the second image digitally by
90 deg about the estimated principal point. If the estimate is right, the
camera turned about its true optical axis and the two images agree; the
energy ``E`` (mean absolute difference over a square crop) measures how far
off it is.

Only four parameters of camera-to-flange are observable this way: the two
tilts of the optical axis and its two lateral offsets. The roll about the axis
and the offset along it leave ``E`` unchanged, so they are kept from the
hand-eye calibration. Seen at a single distance ``Z`` a planar board cannot
tell a tilt ``t`` of the axis from a lateral offset ``t Z`` (both shift the
rolled image alike), so the pairs are taken at two or more distances.

The refinement runs in two stages:

1. *Shift stage.* Each pair's misalignment is, to first order, a translation
   of the counter-rotated image; phase correlation measures it to a hundredth
   of a pixel. A model of the roll (pinhole camera, board plane at the known
   distance) predicts that translation from the four parameters, and a
   least-squares fit of the model to the measured translations gives the
   correction in one step. Two or three such steps (each two captures per
   distance) converge. This stage is not in the paper; it makes the search
   robust to the sensor noise that defeats finite differences on ``E``.
2. *Energy stage* (the paper's): BFGS on ``E`` over the four parameters from
   the shift-stage result, every evaluation driving the rig.

One energy is minimised and compared: the mean squared difference (the paper's ``E``, the
mean absolute difference, is reported beside it). The estimate moves on only where the
energy drops by more than its own noise: the shift stage's result is evaluated
``AxisStages.repeats`` more times, the spread of those evaluations is the energy's noise
``sigma_E``, and a later estimate replaces an earlier one only when its energy lies
``NOISE_MARGIN sigma_E`` below (the start against the shift stage's result, that against the
energy stage's best). A minimum of noisy evaluations otherwise chases the noise (and the
robot's pose errors) away from the axis.

The stated standard errors combine the shift model's (image noise) with the robot's pose
error between the two rolls (``robot_deg``, ``robot_mm``: a rotation of the flange between
the rolls turns the rolled image like a tilt of the axis, a translation shifts it like an
offset), which no number of images averages away.

Images are undistorted with the calibrated intrinsics before they are
compared, so that the counter-rotation is a rigid turn of a pinhole image.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.optimize import least_squares, minimize
from scipy.spatial.transform import Rotation

from robogonio.frames import check_transform, invert_transform, transform_from_rotation
from robogonio.plan.kinematics import roll_about_z

__all__ = [
    "AxisRefinement",
    "AxisStages",
    "axis_delta",
    "axis_error",
    "counter_rotate",
    "predicted_displacement",
    "refine_optical_axis",
    "roll_crops",
    "roll_displacement",
    "roll_energy",
    "roll_pair_poses",
]


def _rotation_matrix(pp):
    import cv2

    return cv2.getRotationMatrix2D((float(pp[0]), float(pp[1])), -90.0, 1.0)


def counter_rotate(image, pp) -> np.ndarray:
    """``image`` (h, w) turned by -90 deg in the image plane about the point ``pp`` (u, v),
    undoing a +90 deg roll of the camera about its optical axis.
    """
    import cv2

    h, w = image.shape[:2]
    return cv2.warpAffine(
        np.asarray(image, np.float32),
        _rotation_matrix(pp),
        (w, h),
        flags=cv2.INTER_LINEAR,
        borderMode=cv2.BORDER_CONSTANT,
        borderValue=np.nan,
    )


def roll_crops(m0, m90, pp, half_crop):
    """The square crops of side ``2 half_crop`` about ``pp`` of ``m0`` and of the
    counter-rotated ``m90``; a ``ValueError`` if the crop leaves the image.
    """
    r = counter_rotate(m90, pp)
    u, v = round(float(pp[0])), round(float(pp[1]))
    a = np.asarray(m0, float)[v - half_crop : v + half_crop, u - half_crop : u + half_crop]
    b = r[v - half_crop : v + half_crop, u - half_crop : u + half_crop].astype(float)
    if a.shape != (2 * half_crop, 2 * half_crop) or np.isnan(b).any():
        raise ValueError("the crop leaves the image; choose a smaller half_crop")
    return a, b


def roll_energy(m0, m90, pp, half_crop: int, norm: str = "l1") -> float:
    """Mean absolute (``norm="l1"``, the paper's E) or squared (``"l2"``) difference of ``m0``
    and the counter-rotated ``m90`` in a square crop of side ``2 half_crop`` about ``pp``.
    """
    a, b = roll_crops(m0, m90, pp, half_crop)
    d = a - b
    return float(np.mean(np.abs(d)) if norm == "l1" else np.mean(d * d))


def roll_displacement(m0, m90, pp, board) -> tuple[np.ndarray, np.ndarray]:
    """Board corners in ``m0`` (n, 2) and their displacement (n, 2) px to the same corners in
    the counter-rotated ``m90``.

    Corners identify the translation without the ambiguity of a periodic pattern (image
    correlation of a checkerboard locks onto the wrong square whenever the translation
    exceeds half a square). Of the orderings the board's symmetry allows for the second
    image, the one nearest the first is taken.

    Raises
    ------
    ValueError
        If the board is not found in either image.
    """
    from robogonio.calib.intrinsics import detect_corners

    c0 = detect_corners(m0, board)
    c1 = detect_corners(m90, board)
    if c0 is None or c1 is None:
        which = "first" if c0 is None else "rolled"
        raise ValueError(
            f"the checkerboard is not found in the {which} image of a roll pair; "
            "check the exposure and that the whole board is in view at this distance"
        )
    M = _rotation_matrix(pp)
    c1 = (c1 @ M[:, :2].T + M[:, 2]).reshape(board.rows, board.cols, 2)
    options = [c1, c1[::-1, ::-1], c1[::-1, :], c1[:, ::-1]]
    if board.rows == board.cols:
        options += [np.rot90(o, 1) for o in list(options)]
    ref = c0.reshape(board.rows, board.cols, 2)
    c1 = min(options, key=lambda o: float(np.mean(np.sum((o - ref) ** 2, axis=-1))))
    return c0, c1.reshape(-1, 2) - c0


def axis_delta(p) -> np.ndarray:
    """Correction of camera-to-flange, in the camera frame, from the four observable parameters
    ``p = (tilt about x, tilt about y (deg), offset along x, offset along y (mm))``.
    """
    p = np.asarray(p, float)
    R = Rotation.from_rotvec(np.radians([p[0], p[1], 0.0]))
    return transform_from_rotation(R, [p[2], p[3], 0.0])


def predicted_displacement(p, K, board2cam, pixels) -> np.ndarray:
    """Model of ``roll_displacement``: the displacement (n, 2) px of the points seen at
    ``pixels`` (n, 2) in the first image when the true mounting is the estimate followed by
    ``axis_delta(p)``, for the board plane (z = 0 of ``board2cam``, given in the frame of the
    commanded camera pose ``C``).

    The commanded poses put the estimated camera at ``C`` and ``C roll(90)``; the true camera is
    then at ``C E`` and ``C roll(90) E``. Each pixel of the first image is cast onto the board,
    projected into the second image and counter-rotated.
    """
    K = np.asarray(K, float)
    E = axis_delta(p)
    pp = K[:2, 2]
    u = np.asarray(pixels, float).reshape(-1, 2)
    rays = np.column_stack([u, np.ones(len(u))]) @ np.linalg.inv(K).T
    d = rays @ E[:3, :3].T  # in C
    o = E[:3, 3]
    B = np.asarray(board2cam, float)
    n, b = B[:3, 2], B[:3, 3]
    P = o + d * (((b - o) @ n) / (d @ n))[:, None]
    cam1 = roll_about_z(np.pi / 2) @ E
    q = (P - cam1[:3, 3]) @ cam1[:3, :3]  # in the second camera
    u1 = (q[:, :2] / q[:, 2:]) * [K[0, 0], K[1, 1]] + pp
    M = _rotation_matrix(pp)
    return u1 @ M[:, :2].T + M[:, 2] - u


def axis_error(cam2flange, true_cam2flange) -> tuple[float, float]:
    """Optical-axis error of an estimate against the truth: the angle between the optical axes
    (deg) and the lateral offset of the estimated optical centre from the true axis (mm).
    """
    a, b = np.asarray(cam2flange)[:3, 2], np.asarray(true_cam2flange)[:3, 2]
    ang = float(np.degrees(np.arccos(np.clip(a @ b, -1.0, 1.0))))
    d = np.asarray(cam2flange)[:3, 3] - np.asarray(true_cam2flange)[:3, 3]
    return ang, float(np.linalg.norm(d - (d @ b) * b))


def roll_pair_poses(cam2base, cam2flange):
    """Flange poses (2, 4, 4) putting the camera (per the estimate) at ``cam2base`` and at
    ``cam2base`` rolled by +90 deg about its optical axis.
    """
    flange2cam = invert_transform(cam2flange)
    return np.stack([cam2base @ flange2cam, cam2base @ roll_about_z(np.pi / 2) @ flange2cam])


@dataclass
class AxisRefinement:
    """Result of ``refine_optical_axis``.

    ``history`` holds one entry per rig evaluation: stage, parameters, energy
    (mean absolute difference, DN, and ``energy_l2``, the mean squared one that is
    minimised and compared) and, in the shift stage, the mean corner displacement (px) per
    view. ``shift_residual_px`` is the rms misfit of the displacement model at the last
    shift step; ``tilt_std_deg`` (x, y) and ``offset_std_mm`` (x, y) the standard errors of
    the four parameters (the model's and the robot's between the rolls). ``chosen``: which
    estimate was kept (``"start"``, ``"shift"`` or ``"energy"``); ``energy_noise``: the
    squared energy's noise, DN^2.
    """

    cam2flange: np.ndarray
    energy_before: float
    energy_after: float
    evaluations: int
    images_before: list
    images_after: list
    history: list = field(default_factory=list)
    shift_residual_px: float = float("nan")
    tilt_std_deg: np.ndarray = field(default_factory=lambda: np.full(2, np.nan))
    offset_std_mm: np.ndarray = field(default_factory=lambda: np.full(2, np.nan))
    chosen: str = "start"
    energy_noise: float = float("nan")

    @property
    def improved(self) -> bool:
        """Whether the refinement moved off the starting estimate (its energy dropped by more
        than the energy's noise).
        """
        return self.chosen != "start"

    def to_dict(self) -> dict:
        """The result as JSON-ready values (``photometric.json``)."""
        return {
            "cam2flange": np.asarray(self.cam2flange).tolist(),
            "method": "photometric",
            "energy_before": self.energy_before,
            "energy_after": self.energy_after,
            "improved": self.improved,
            "chosen": self.chosen,
            "energy_noise_l2": self.energy_noise,
            "evaluations": self.evaluations,
            "shift_residual_px": self.shift_residual_px,
            "std": dict(
                zip(
                    ("tilt_x_deg", "tilt_y_deg", "offset_x_mm", "offset_y_mm"),
                    [*np.asarray(self.tilt_std_deg), *np.asarray(self.offset_std_mm)],
                    strict=True,
                )
            ),
            "history": self.history,
        }


@dataclass(frozen=True)
class AxisStages:
    """How far each stage of ``refine_optical_axis`` may go.

    Attributes
    ----------
    shift_steps : int
        Rig evaluations of the shift stage (the model of the rolled image's translation).
    bfgs_maxiter : int
        BFGS iterations of the energy stage (0 skips it).
    max_evaluations : int
        The energy stage's budget of rig evaluations (each two captures per view).
    eps : float
        BFGS finite-difference step (deg for tilts, mm for offsets).
    repeats : int
        Further evaluations of the shift stage's result that measure the energy's noise.
    """

    shift_steps: int = 3
    bfgs_maxiter: int = 6
    max_evaluations: int = 24
    eps: float = 0.02
    repeats: int = 2

    @property
    def budget(self) -> int:
        """The rig evaluations of both stages at most."""
        return self.shift_steps + self.max_evaluations + self.repeats


class _RollEvaluations:
    """The rig's evaluations of axis corrections ``p`` (tilt x, y in deg; offset x, y in
    mm): each drives the roll pairs and records the energy (and, in the shift stage, the
    board corners' displacement).
    """

    def __init__(self, capture_pairs, X0, pp, half_crop, board, n_views):
        self.capture_pairs, self.X0, self.pp, self.half_crop = capture_pairs, X0, pp, half_crop
        self.board, self.n_views = board, n_views
        self.history, self.images, self.corners = [], {}, {}

    def __call__(self, p, stage: str) -> float:
        pairs = self.capture_pairs(self.X0 @ axis_delta(p))
        if len(pairs) != self.n_views:
            raise ValueError(
                f"capture_pairs returned {len(pairs)} pairs for {self.n_views} distances"
            )
        pp, hc = self.pp, self.half_crop
        e = float(np.mean([roll_energy(a, b, pp, hc) for a, b in pairs]))
        e2 = float(np.mean([roll_energy(a, b, pp, hc, "l2") for a, b in pairs]))
        rec = {"stage": stage, "params": np.round(p, 6).tolist(), "energy": e, "energy_l2": e2}
        if stage == "shift":
            found = [roll_displacement(a, b, pp, self.board) for a, b in pairs]
            self.corners[len(self.history)] = found
            rec["shift_px"] = [d.mean(axis=0).round(4).tolist() for _, d in found]
        self.history.append(rec)
        self.images[len(self.history) - 1] = pairs[0]
        return e2


def _shift_stage(evaluate: _RollEvaluations, K, views, steps: int):
    """Fit the model of the rolled image's translation to the corners' displacement, step by
    step; the correction, the model's rms misfit (px) and the covariance of the correction.
    """
    p = np.zeros(4)
    residual, cov = float("nan"), np.full((4, 4), np.nan)
    for _ in range(max(1, steps)):
        evaluate(p, "shift")
        found = evaluate.corners[len(evaluate.history) - 1]

        def misfit(dp, found=found):
            return np.concatenate(
                [
                    (predicted_displacement(dp, K, v, c) - d).ravel()
                    for v, (c, d) in zip(views, found, strict=True)
                ]
            )

        # The displacements measured are those of the current estimate: find the correction
        # that explains them (corrections this small compose by addition to 1e-5 deg).
        sol = least_squares(misfit, np.zeros(4), x_scale=[0.1, 0.1, 1.0, 1.0])
        residual = float(np.sqrt(np.mean(sol.fun**2)))
        dof = max(1, sol.fun.size - 4)
        cov = np.linalg.pinv(sol.jac.T @ sol.jac) * float(sol.fun @ sol.fun) / dof
        p = p + sol.x
    return p, residual, cov


class _Budget(Exception):
    """The energy stage spent its rig evaluations."""


def _energy_stage(evaluate: _RollEvaluations, p, stages: AxisStages) -> None:
    """The paper's energy, minimised by BFGS from ``p`` within the budget of evaluations
    (every evaluation is kept in the history; the best is chosen from there).
    """
    cache = {}

    def energy(x):
        key = tuple(np.round(x, 9))
        if key not in cache:
            if len(cache) >= max(1, stages.max_evaluations):
                raise _Budget
            cache[key] = evaluate(x, "energy")
        return cache[key]

    scale = energy(p)
    for _ in range(max(0, stages.repeats)):  # the energy's noise, at the same estimate
        evaluate(p, "repeat")
    if stages.bfgs_maxiter > 0:
        options = {"eps": stages.eps, "maxiter": stages.bfgs_maxiter, "gtol": 1e-8}
        try:
            minimize(lambda x: energy(x) / scale, p, method="BFGS", options=options)
        except _Budget:
            pass


def refine_optical_axis(
    capture_pairs,
    cam2flange0,
    K,
    boards2cam,
    half_crop: int,
    board=None,
    stages: AxisStages | None = None,
    robot_error=(0.0, 0.0),
) -> AxisRefinement:
    """Refine the optical axis of camera-to-flange (shift stage, then BFGS on the energy).

    Parameters
    ----------
    capture_pairs : callable
        ``capture_pairs(cam2flange) -> [(m0, m90), ...]``: drives the rig to the two poses of
        ``roll_pair_poses`` for that estimate at each camera pose ``C`` of the views (in order)
        and returns undistorted linear images (h, w), black removed.
    cam2flange0 : ndarray, shape (4, 4)
        Starting estimate (hand-eye calibration).
    K : ndarray, shape (3, 3)
        Calibrated camera matrix of the images (the principal point is the turning centre).
    boards2cam : sequence of ndarray, shape (4, 4)
        The board's pose in each commanded camera pose ``C`` (as planned): two or more views
        at distances at least 20 % apart.
    half_crop : int
        Half the side of the square crop about the principal point, px.
    board : Board
        The checkerboard (default ``Board()``); the whole board must be in view.
    stages : AxisStages
        The evaluations each stage may take (default ``AxisStages()``).
    robot_error : (float, float)
        The robot's pose error between the two rolls, per axis: rotation (deg) and
        translation (mm), added to the stated standard errors.
    """
    from robogonio.calib.intrinsics import Board

    X0 = check_transform(cam2flange0, "cam2flange0")
    K = np.asarray(K, float)
    stages = stages or AxisStages()
    views = [check_transform(b, "board2cam") for b in boards2cam]
    Z = np.array([b[2, 3] for b in views])
    if len(Z) < 2 or np.ptp(Z) < 0.2 * Z.min():
        raise ValueError(
            "the optical axis needs roll pairs at two or more distances at least 20 % apart "
            f"(a tilt and an offset look alike at one distance), got {Z.round(1).tolist()} mm"
        )
    robot_deg, robot_mm = (float(v) for v in robot_error)
    evaluate = _RollEvaluations(capture_pairs, X0, K[:2, 2], half_crop, board or Board(), len(Z))
    p, residual, cov = _shift_stage(evaluate, K, views, stages.shift_steps)
    _energy_stage(evaluate, p, stages)
    history = evaluate.history
    best, chosen, noise = _choose(history)
    p_best = np.array(history[best]["params"])
    sd = np.sqrt(np.diag(cov) + np.array([robot_deg, robot_deg, robot_mm, robot_mm]) ** 2)
    return AxisRefinement(
        cam2flange=X0 @ axis_delta(p_best),
        energy_before=history[0]["energy"],
        energy_after=history[best]["energy"],
        evaluations=len(history),
        images_before=list(evaluate.images[0]),
        images_after=list(evaluate.images[best]),
        history=history,
        shift_residual_px=residual,
        tilt_std_deg=sd[:2],
        offset_std_mm=sd[2:],
        chosen=chosen,
        energy_noise=noise,
    )


#: How many of its own noise's standard deviations an energy must drop by to move on.
NOISE_MARGIN = 2.0


def _choose(history) -> tuple[int, str, float]:
    """The evaluation kept (index), which stage it is of, and the squared energy's noise:
    the start, unless the shift stage's result lies ``NOISE_MARGIN`` noise below it, and
    that, unless the energy stage's best lies as far below it.
    """
    kinds = [h["stage"] for h in history]
    e = np.array([h["energy_l2"] for h in history])
    at_shift = [i for i, k in enumerate(kinds) if k in ("energy", "repeat")][:1] + [
        i for i, k in enumerate(kinds) if k == "repeat"
    ]
    if not at_shift:  # no energy stage: the shift stage's last evaluation stands for it
        return (len(e) - 1, "shift", float("nan")) if len(e) > 1 else (0, "start", float("nan"))
    shift = at_shift[0]
    noise = float(np.std(e[at_shift], ddof=1)) if len(at_shift) > 1 else 0.0
    mean_shift = float(np.mean(e[at_shift]))
    gap = NOISE_MARGIN * noise
    if not mean_shift < e[0] - gap:
        return 0, "start", noise
    energy = [i for i, k in enumerate(kinds) if k == "energy" and i != shift]
    if energy:
        best = energy[int(np.argmin(e[energy]))]
        if e[best] < mean_shift - gap:
            return best, "energy", noise
    return shift, "shift", noise
