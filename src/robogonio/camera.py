"""The camera as the instrument models it, and the region of interest it sees.

``CameraModel`` is one value for what the reduction, the acquisition and the calibration pass
between them: the intrinsic matrix, OpenCV's distortion (k1, k2, p1, p2, k3) and the camera's
pose on the flange. It is built from the rig's nominal camera (``CameraModel.nominal``) or from
a calibration. ``roi_window`` projects the disk of the region of interest (the sample's centre,
``targets.ROI_RADIUS_MM``) into an image, and ``plane_points`` takes pixels back to the sample
plane: the two directions of the same camera model.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from robogonio.frames import invert_transform, transform_points

#: Points on the region of interest's rim used to find its window in the image.
RIM_POINTS = 64


@dataclass(frozen=True)
class CameraModel:
    """A pinhole camera with OpenCV distortion, mounted on the flange.

    Attributes
    ----------
    K : ndarray (3, 3)
        Intrinsic matrix for the images it describes, px.
    distortion : ndarray (n,)
        OpenCV distortion coefficients (k1, k2, p1, p2[, k3, ...]).
    cam2flange : ndarray (4, 4)
        The camera's pose in the flange frame, mm.
    """

    K: np.ndarray
    distortion: np.ndarray
    cam2flange: np.ndarray

    def __post_init__(self):
        K = np.asarray(self.K, float)
        dist = np.asarray(self.distortion, float).ravel()
        X = np.asarray(self.cam2flange, float)
        if K.shape != (3, 3) or not np.all(np.isfinite(K)) or K[0, 0] <= 0 or K[1, 1] <= 0:
            raise ValueError(
                f"camera matrix must be a finite (3, 3) with positive focal lengths: {K.tolist()}"
            )
        if dist.size not in (4, 5, 8, 12, 14) or not np.all(np.isfinite(dist)):
            raise ValueError(
                f"distortion must hold 4, 5, 8, 12 or 14 finite coefficients, got {dist.size}"
            )
        if X.shape != (4, 4) or not np.all(np.isfinite(X)):
            raise ValueError(f"cam2flange must be a finite (4, 4) transform, got shape {X.shape}")
        object.__setattr__(self, "K", K)
        object.__setattr__(self, "distortion", dist)
        object.__setattr__(self, "cam2flange", X)

    @classmethod
    def nominal(cls, camera, image_shape) -> CameraModel:
        """The rig's nominal camera (``[camera]`` section) for images of ``image_shape``."""
        return cls(camera.K_for(image_shape), np.array(camera.distortion), camera.cam2flange)

    def cam2base(self, flange2base) -> np.ndarray:
        """The camera's pose (4, 4) in the base frame for a flange pose."""
        return np.asarray(flange2base, float) @ self.cam2flange

    def project(self, points_cam) -> np.ndarray:
        """Pixel positions (..., 2) of points (..., 3) in the camera frame, mm."""
        import cv2

        p = np.asarray(points_cam, float)
        uv, _ = cv2.projectPoints(
            p.reshape(-1, 1, 3), np.zeros(3), np.zeros(3), self.K, self.distortion
        )
        return uv.reshape(*p.shape[:-1], 2)

    def rays(self, uv) -> np.ndarray:
        """Directions (..., 3) in the camera frame, z = 1, of the pixels ``uv`` (..., 2)."""
        import cv2

        uv = np.asarray(uv, float)
        xy = cv2.undistortPoints(uv.reshape(-1, 1, 2), self.K, self.distortion).reshape(-1, 2)
        return np.column_stack([xy, np.ones(len(xy))]).reshape(*uv.shape[:-1], 3)


def plane_points(camera: CameraModel, cam2sample, uv) -> np.ndarray:
    """Where the rays of pixels ``uv`` (m, 2) meet the sample plane z = 0: (m, 2), mm."""
    cam2sample = np.asarray(cam2sample, float)
    rays = camera.rays(uv).reshape(-1, 3) @ cam2sample[:3, :3].T
    o = cam2sample[:3, 3]
    return (o - (o[2] / rays[:, 2])[:, None] * rays)[:, :2]


def roi_window(camera: CameraModel, shape, cam2sample, radius_mm: float):
    """The disk of ``radius_mm`` about the sample centre as the smallest window of an image
    of ``shape`` (h, w) that holds it, seen from the camera pose ``cam2sample``.

    Returns
    -------
    window : tuple of slice
        ``(rows, columns)`` of the image that hold the disk.
    mask : ndarray of bool
        The disk's pixels inside that window (empty when the disk is out of view).
    """
    import cv2

    h, w = shape[:2]
    ang = np.linspace(0, 2 * np.pi, RIM_POINTS, endpoint=False)
    disk = np.stack([radius_mm * np.cos(ang), radius_mm * np.sin(ang), np.zeros_like(ang)], -1)
    p_cam = transform_points(invert_transform(np.asarray(cam2sample, float)), disk)
    if np.any(p_cam[:, 2] <= 0):
        raise ValueError("the region of interest is behind the camera")
    poly = np.round(camera.project(p_cam)).astype(np.int64)
    x0, y0 = (int(np.clip(v, 0, n)) for v, n in zip(poly.min(axis=0), (w, h), strict=True))
    x1, y1 = (int(np.clip(v + 1, 0, n)) for v, n in zip(poly.max(axis=0), (w, h), strict=True))
    mask = np.zeros((max(y1 - y0, 0), max(x1 - x0, 0)), np.uint8)
    if mask.size:
        cv2.fillPoly(mask, [(poly - [x0, y0]).astype(np.int32)], 1)
    return (slice(y0, y1), slice(x0, x1)), mask.astype(bool)


def roi_mask(camera: CameraModel, shape, cam2sample, radius_mm: float) -> np.ndarray:
    """Pixels (h, w) of the region of interest (``roi_window``) in the whole image."""
    window, inside = roi_window(camera, shape, cam2sample, radius_mm)
    mask = np.zeros(shape[:2], bool)
    mask[window] = inside
    return mask
