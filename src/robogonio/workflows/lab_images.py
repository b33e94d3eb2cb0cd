"""Calibration from a lab's own images: intrinsics from a folder of board images, hand-eye
from images with the robot poses they were taken at, or from a file of pose pairs.

Every image stays tied to its robot pose; images where the board is not found, or whose
pose disagrees with the rest, are listed with the reason and left out.
"""

from __future__ import annotations

import copy
import dataclasses
import functools
import os
from pathlib import Path

import numpy as np

from robogonio.calib.handeye import hand_eye, hand_eye_method
from robogonio.calib.intrinsics import (
    Board,
    board_poses,
    calibrate_intrinsics,
    check_plausible,
    detect_corners,
    why_not_found,
)
from robogonio.io.atomic import check_output, write_json
from robogonio.io.calibration import (
    read_intrinsics,
    read_pose_pairs,
    write_intrinsics,
)

__all__ = [
    "IMAGE_SUFFIXES",
    "ROBOT_SIGMAS_MM",
    "HandEyeOptions",
    "calibrate_images",
    "detect_images",
    "grey8",
    "handeye_from_images",
    "handeye_from_pose_file",
    "image_files",
]


#: The image files ``calibrate intrinsics --images`` reads from a folder.
IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".tif", ".tiff", ".bmp", ".pgm")


def image_files(images) -> list[Path]:
    """The images a glob pattern or a folder names (or a list of files), in name order."""
    import glob

    if isinstance(images, list | tuple):
        return [Path(f) for f in images]
    p = Path(images)
    files = (
        sorted(f for f in p.iterdir() if f.suffix.lower() in IMAGE_SUFFIXES)
        if p.is_dir()
        else sorted(Path(f) for f in glob.glob(str(images)))
    )
    if not files:
        raise ValueError(f"--images {images}: no image files")
    return files


def grey8(img) -> np.ndarray:
    """A lab image as 8-bit grey for the corner detector: luminance of a colour image (BGR,
    as OpenCV reads it), an 8-bit grey image as it is, deeper images scaled.
    """
    import cv2

    from robogonio.calib.intrinsics import to_gray8

    if img.ndim == 3:
        img = cv2.cvtColor(img[..., :3], cv2.COLOR_BGR2GRAY)
    return img if img.dtype == np.uint8 else to_gray8(img)


def _read_and_detect(f, board):
    """One image file: its image (None if OpenCV cannot read it) and the board's corners.
    A file seen before in this process, unchanged (its size and modification time), is not
    read again: the hand-eye and intrinsics commands run on the same folder of images.
    """
    try:
        st = Path(f).stat()
    except OSError:
        return _detect(str(f), board)
    img, c = _detect_once(str(Path(f).resolve()), st.st_size, st.st_mtime_ns, board)
    return img, copy.deepcopy(c)  # the callers' own corners, to refine as they like


@functools.lru_cache(maxsize=64)
def _detect_once(path: str, size: int, mtime_ns: int, board: Board):
    return _detect(path, board)


def _detect(path: str, board: Board):
    import cv2

    img = cv2.imread(path, cv2.IMREAD_UNCHANGED)
    return img, (None if img is None else detect_corners(grey8(img), board))


def detect_images(files, board: Board, progress=None):
    """The board's corners in each of a lab's image files (None where not found), why each
    image without them was not used, and the image size (w, h) they share: the size most of
    the readable images have (an image of another size is not used). The detector
    (sub-pixel, about a second on a 2-megapixel image) runs on every core.
    """
    from collections import Counter
    from concurrent.futures import ThreadPoolExecutor

    results = []
    with ThreadPoolExecutor(max_workers=os.cpu_count() or 1) as pool:
        jobs = [pool.submit(_read_and_detect, f, board) for f in files]
        for n, job in enumerate(jobs):
            results.append(job.result())
            if progress:
                progress(n + 1, len(files))
    sizes = Counter(img.shape[1::-1] for img, _ in results if img is not None)
    if not sizes:
        raise ValueError(f"{files[0].parent}: none of the image files is an image OpenCV reads")
    size = sizes.most_common(1)[0][0]
    corners, not_used = [], {}
    for f, (img, c) in zip(files, results, strict=True):
        if img is None:
            not_used[f.name] = "not an image OpenCV reads"
        elif img.shape[1::-1] != size:
            c = None
            not_used[f.name] = (
                f"{img.shape[1]} x {img.shape[0]} px, the others {size[0]} x {size[1]}"
            )
        elif c is None:
            not_used[f.name] = f"board not found: {why_not_found(img, board)}"
        corners.append(c)
    return corners, not_used, size


def calibrate_images(images, board: Board, out=None, progress=None):
    """Zhang on a lab's own images of a checkerboard (``image_files``); written to ``out``
    (``.json``, or ``.yml``/``.yaml`` in OpenCV's FileStorage format) when given.

    Returns the ``CameraIntrinsics`` and the record written: ``K``, ``dist`` (OpenCV order),
    ``image_size`` [w, h], ``rms_px``, the error of each image used, and each image not used
    with the reason.
    """
    files = image_files(images)
    corners, not_used, size = detect_images(files, board, progress)
    return _intrinsics_record(files, corners, not_used, size, board, out)


def _not_used_summary(not_used: dict) -> str:
    """Why images were not used, grouped: ``"10 of another size (844 x 676 px, the others
    422 x 338), 1 board not found (im_03.png: ...)"``.
    """
    groups: dict[str, list[str]] = {}
    for name, why in not_used.items():
        kind = (
            "of another size" if "the others" in why
            else "board not found" if why.startswith("board not found")
            else why
        )  # fmt: skip
        detail = why[len(kind) :].lstrip(": ") if why.startswith(kind) else why
        groups.setdefault(kind, []).append(f"{name}: {detail}" if detail else name)
    return ", ".join(f"{len(v)} {k} ({v[0]})" for k, v in groups.items())


def _intrinsics_record(files, corners, not_used, size, board, out):
    """Zhang on detected corners: the intrinsics and their record, written to ``out``."""
    try:
        intr = calibrate_intrinsics(corners, size, board)
    except ValueError as exc:
        if not not_used:
            raise
        raise ValueError(f"{exc}; not used: {_not_used_summary(not_used)}") from None
    check_plausible(intr)  # no nominal camera for a lab's images: the residuals only
    used = [files[i].name for i in intr.used]
    record = {
        **intr.to_dict(),
        "K": intr.K.tolist(),
        "dist": intr.distortion.tolist(),
        "image_size": list(size),
        "rms_px": intr.rms_px,
        "board": {"cols": board.cols, "rows": board.rows, "square_mm": board.square_mm},
        "images": dict(zip(used, np.asarray(intr.per_image_rms_px).tolist(), strict=True)),
        "not_used": not_used,
    }
    if out is not None:
        out = check_output(out, *files)
        out.parent.mkdir(parents=True, exist_ok=True)
        if out.suffix.lower() in (".yml", ".yaml"):
            write_intrinsics(out, intr)
        else:
            write_json(out, record, indent=2)
    return intr, record


def _pair_images(files, flange2base, names) -> tuple[list, np.ndarray, dict]:
    """Images and robot poses paired: by name when the pose file names its lines, else by
    order. Returns the paired files, their poses and the images left out (why).
    """
    if all(n is not None for n in names):
        by_name = {}
        for n, T in zip(names, flange2base, strict=True):
            by_name[n] = by_name[Path(n).stem] = T
        paired = [f for f in files if f.name in by_name or f.stem in by_name]
        left = {f.name: "no robot pose of that name" for f in files if f not in paired}
        if not paired:
            raise ValueError("no image is named in the robot pose file")
        return paired, np.array([by_name.get(f.name, by_name.get(f.stem)) for f in paired]), left
    if len(files) != len(flange2base):
        raise ValueError(
            f"{len(files)} images and {len(flange2base)} robot poses: pairing by order needs as "
            "many of each (or name each pose's image at the start of its line)"
        )
    return list(files), np.asarray(flange2base), {}


#: The robot uncertainties the reprojection refinement is tried with, mm, from an ABB's
#: repeatability to a robot's absolute accuracy; the one its corrections are consistent with
#: is taken (cross-validation picked the smallest: a held-out image's reprojection cannot
#: use a correction, so it always prefers the prior that allows none).
ROBOT_SIGMAS_MM = (0.01, 0.02, 0.05, 0.1, 0.2, 0.5, 1.0, 2.0)


def _board_views(files, F, board, intrinsics, left, progress=None):
    """Corners, board poses and robot poses of the images where the board is found, the
    corners detected once (Zhang on them unless ``intrinsics`` names a file).
    """
    found, not_used, size = detect_images(files, board, progress)
    left.update(not_used)
    if intrinsics:
        intr = read_intrinsics(intrinsics)
    else:
        intr = _intrinsics_record(files, found, not_used, size, board, None)[0]
    used = [i for i, c in enumerate(found) if c is not None]
    corners = [found[i] for i in used]
    return [files[i] for i in used], F[used], board_poses(corners, intr, board), corners, intr


def _best_reprojection(F, T, corners, board, intr, sigma_mm, folds):
    """The reprojection refinement with the given robot sigma, or the one consistent with
    its own corrections (``robogonio.calib.handeye.consistent_robot_sigma`` over
    ``ROBOT_SIGMAS_MM``); its quality and what the choice saw.
    """
    from robogonio.calib.handeye import ReprojectionWeights, consistent_robot_sigma
    from robogonio.calib.handeye_report import board_in_base, quality

    trials: dict = {}
    if sigma_mm is None:
        X0 = hand_eye(F, T, "liang-mao").cam2flange
        W0, _, _ = board_in_base(F, T, X0)
        K, dist = np.asarray(intr.K, float), np.asarray(intr.distortion, float)
        sigma_mm, ratios, edge = consistent_robot_sigma(
            F, corners, board.points, K, dist, X0, W0, ROBOT_SIGMAS_MM
        )
        trials["prior_chi2_per_dof_by_sigma"] = {k: round(v, 4) for k, v in ratios.items()}
        if edge:
            trials["edge"] = (
                f"the corrections are consistent with no robot sigma of {ROBOT_SIGMAS_MM} mm: "
                f"the {edge} is taken"
            )
    w = ReprojectionWeights(robot_sigma_mm=float(sigma_mm))
    q = quality(F, T, corners, board, intr, "reprojection", folds, w)
    trials["cross_validated_px"] = round(q["cross_validated_px_mean"], 4)
    return q, round(float(sigma_mm), 5), trials


@dataclasses.dataclass(frozen=True)
class HandEyeOptions:
    """How ``handeye_from_images`` solves.

    ``method``: any of ``robogonio.calib.handeye.HAND_EYE_METHODS``. ``robot_sigma_mm``: the
    reprojection refinement's robot uncertainty (None: the one its own corrections are
    consistent with, ``robogonio.calib.handeye.consistent_robot_sigma``). ``folds``: of the
    cross-validation.
    ``drop_outliers``: solve again without the images the quality report flags as outlier
    poses (they are named in the result's ``not_used``). ``accept_poor_fit``: poses that do
    not fit together as on a real cell (noisy robot or camera poses) are solved all the same,
    the diagnosis written in the result (``diagnosis``) instead of refusing them.
    """

    method: str = "liang-mao"
    robot_sigma_mm: float | None = None
    folds: int = 4
    drop_outliers: bool = False
    accept_poor_fit: bool = False

    def __post_init__(self):
        hand_eye_method(self.method)  # a registered one, or the names are listed
        if self.robot_sigma_mm is not None and not self.robot_sigma_mm > 0:
            raise ValueError(f"--robot-sigma-mm must be positive, got {self.robot_sigma_mm}")
        if int(self.folds) < 2:
            raise ValueError(f"cross-validation needs 2 folds or more, got {self.folds}")


def _solve_images(F, T, corners, board, intr, o: HandEyeOptions) -> tuple[dict, dict]:
    """The quality record of the chosen method (``reprojection``: only where it generalises
    no worse than Liang and Mao) and what the refinement's trials showed.
    """
    from robogonio.calib.handeye_report import quality

    q = quality(F, T, corners, board, intr, hand_eye_method(o.method).base, o.folds)
    if hand_eye_method(o.method).start is None:
        return q, {}
    r, sigma, seen = _best_reprojection(F, T, corners, board, intr, o.robot_sigma_mm, o.folds)
    trials = {"robot_sigma_mm": sigma, **seen}
    if r["cross_validated_px_mean"] <= q["cross_validated_px_mean"]:
        return r, trials
    trials["not_used"] = (
        "generalises worse than Liang and Mao on held-out images "
        f"({r['cross_validated_px_mean']:.3f} px against "
        f"{q['cross_validated_px_mean']:.3f} px): Liang and Mao's result kept"
    )
    return q, trials


def _without(views, drop):
    """``_board_views``' result without the views of these indices."""
    used, F, T, corners, intr = views
    keep = [i for i in range(len(used)) if i not in set(drop)]
    return [used[i] for i in keep], F[keep], T[keep], [corners[i] for i in keep], intr


def _diagnosed(views, o: HandEyeOptions, left: dict):
    """``diagnose`` on the views; with ``o.drop_outliers`` a pose it finds alone not to fit
    is left out (named in ``left``) and the rest tried again. Returns the ``HandEye``, the
    views kept and the image files left out.
    """
    from robogonio.calib.handeye import PoorFit, PoseOutlier, diagnose

    dropped = []
    while True:
        used = views[0]
        try:
            return diagnose(views[1], views[2], hand_eye_method(o.method).base), views, dropped
        except PoseOutlier as exc:
            name = used[exc.index].name
            if not o.drop_outliers:
                if o.accept_poor_fit:
                    left["(diagnosis)"] = f"{name}: {exc}"
                    return exc.handeye, views, dropped
                raise PoseOutlier(f"{name}: {exc}", exc.index, exc.handeye) from None
            left[name] = f"outlier pose: {exc}"
            dropped.append(used[exc.index])
            views = _without(views, [exc.index])
        except PoorFit as exc:
            if not o.accept_poor_fit:
                raise
            left["(diagnosis)"] = str(exc)
            return exc.handeye, views, dropped


def handeye_from_images(
    images, robot_poses, board, intrinsics=None, out=None, options=None, progress=None
):
    """Camera-to-flange from a lab's own board images and robot poses, without a session.

    ``robot_poses``: ``(flange2base (n, 4, 4) mm, names)`` as ``robogonio.io.poses.
    read_robot_poses`` gives them, paired with the images by name or by order.
    ``intrinsics``: an intrinsics file; by default Zhang on the same images. ``options``: a
    ``HandEyeOptions``. The poses are first checked to fit together (``diagnose``, which
    names the likely mistake). A reprojection refinement that generalises worse than Liang
    and Mao is not used, and the result says so. The record holds the quality figures of
    ``robogonio.calib.handeye_report`` (outlier poses named, or left out on request).
    ``progress(done, total)`` follows the corner detection.
    """
    o = options or HandEyeOptions()
    hand_eye_method(o.method, board)
    files, F, left = _pair_images(image_files(images), *robot_poses)
    views = _board_views(files, F, board, intrinsics, left, progress)
    he, views, dropped = _diagnosed(views, o, left)
    used, F, T, corners, intr = views
    q, trials = _solve_images(F, T, corners, board, intr, o)
    if o.drop_outliers and q["outlier_images"]:
        med = q["reprojection_px_median"]
        for i in q["outlier_images"]:
            left[used[i].name] = f"outlier pose (flagged at median {med:.3f} px), left out"
        dropped += [used[i] for i in q["outlier_images"]]
        views = _without(views, q["outlier_images"])
        he, views, _ = _diagnosed(views, o, left)
        used, F, T, corners, intr = views
        q, trials = _solve_images(F, T, corners, board, intr, o)
    diagnosis = left.pop("(diagnosis)", None)
    record = {
        "method": q["method"],
        "units": "mm",
        **({"diagnosis": f"accepted a poor fit: {diagnosis}"} if diagnosis else {}),
        "images": [f.name for f in used],
        "not_used": left,
        "dropped_outliers": [f.name for f in dropped],
        "intrinsics": str(intrinsics or "Zhang on the same images"),
        "residuals": he.to_dict()["residuals"],
        "cam2flange": q.pop("cam2flange"),
        "quality": q,
        "outlier_images": [used[i].name for i in q["outlier_images"]],
    }
    if trials:
        record["reprojection"] = trials
    if out is not None:
        write_json(check_output(out, *files), record, indent=2)
    return record


def handeye_from_pose_file(path, method: str = "liang-mao", out=None, accept_poor_fit=False):
    """Hand-eye from a pose file (``robogonio.io.calibration.read_pose_pairs``) without a
    session, by a pose-based method, refused with the likely mistake when the poses do not
    fit together (``robogonio.calib.handeye.diagnose``) unless ``accept_poor_fit`` (then the
    diagnosis is written in the result as ``diagnosis``); written to ``out`` (default
    ``handeye.json`` beside it, never over the pose file). Returns the ``HandEye``, the
    file written and the diagnosis (None for a sound fit).
    """
    from robogonio.calib.handeye import PoorFit, diagnose, pose_methods

    if method not in pose_methods():
        raise ValueError(
            f"a pose file is solved by a pose-based method {pose_methods()}, not {method!r}"
        )
    F, T = read_pose_pairs(path)
    diagnosis = None
    try:
        he = diagnose(F, T, method)
    except PoorFit as exc:
        if not accept_poor_fit or exc.handeye is None:
            raise
        he, diagnosis = exc.handeye, f"accepted a poor fit: {exc}"
    out = Path(out) if out is not None else Path(path).with_name("handeye.json")
    if out.exists() and out.resolve() == Path(path).resolve():
        out = Path(path).with_name("handeye_result.json")  # never over the input
    record = he.to_dict() | ({"diagnosis": diagnosis} if diagnosis else {})
    write_json(check_output(out, path), record, indent=2)
    return he, out, diagnosis
