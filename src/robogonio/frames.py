"""Rigid transforms and spherical coordinates.

Conventions (docs/conventions.md):

- A transform is a 4x4 homogeneous matrix named ``A2B``; it maps points given
  in frame A to frame B, ``p_B = A2B @ p_A``, and transforms compose as their
  names read: ``cam2base = flange2base @ cam2flange``.
- Lengths in mm, angles in radians. Batches of transforms have shape
  ``(..., 4, 4)``, batches of points or directions ``(..., 3)``.
- Spherical coordinates ``(r, theta, phi)``: ``theta`` is the inclination from
  +z, ``phi`` the azimuth from +x toward +y.
- Quaternions are scalar-last ``(x, y, z, w)``, as in scipy.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

__all__ = [
    "POSE_COV_ORDER",
    "cartesian_from_spherical",
    "check_points",
    "check_pose_cov",
    "check_transform",
    "invert_transform",
    "look_at",
    "pq_from_transform",
    "rotate_about_z",
    "rotation_angle_between",
    "spherical_basis",
    "spherical_from_cartesian",
    "transform_from_pq",
    "transform_from_rotation",
    "transform_points",
    "translation",
]

#: Tolerance on ``R^T R - I`` and ``det R - 1`` accepted as a rotation.
ORTHONORMAL_TOL = 1e-6

#: The order of a camera pose's covariance (6, 6) in the sample frame: the rotation that
#: takes the estimated pose to the true one, about the sample's x, y and z (rad, applied on
#: the left of ``cam2sample``: ``R_true = exp([omega]x) R_est``), then the true camera
#: centre's offset from the estimated one along x, y and z (mm).
POSE_COV_ORDER = ("rx_rad", "ry_rad", "rz_rad", "cx_mm", "cy_mm", "cz_mm")


def check_pose_cov(cov, name: str = "pose covariance") -> np.ndarray:
    """A camera pose's covariance (``POSE_COV_ORDER``): (6, 6), finite, symmetric and
    positive semi-definite (within rounding); returned as an array.
    """
    c = np.asarray(cov, float)
    if c.shape != (6, 6) or not np.all(np.isfinite(c)):
        raise ValueError(f"{name} must be a finite 6 x 6 matrix {POSE_COV_ORDER}")
    scale = max(float(np.abs(c).max()), 1e-300)
    u = c / scale
    if np.abs(u - u.T).max() > 1e-9:
        raise ValueError(f"{name} is not symmetric")
    if np.linalg.eigvalsh(0.5 * (u + u.T)).min() < -1e-9:
        raise ValueError(f"{name} is not positive semi-definite (a negative variance)")
    return 0.5 * (c + c.T)


def check_transform(A2B, name: str = "A2B", tol: float = ORTHONORMAL_TOL) -> np.ndarray:
    """Validate a rigid transform or a batch of them.

    Parameters
    ----------
    A2B : array_like, shape (..., 4, 4)
        Homogeneous transforms: rotation block orthonormal with determinant +1,
        last row ``(0, 0, 0, 1)``, finite entries.
    name : str
        Name used in the error message.
    tol : float
        Accepted deviation from orthonormality.

    Returns
    -------
    A2B : ndarray, shape (..., 4, 4), float64
        The same transforms as a float array (a copy; the input is not touched).

    Raises
    ------
    ValueError
        Naming the transform and what is wrong with it.
    """
    T = np.array(A2B, dtype=float)
    if T.ndim < 2 or T.shape[-2:] != (4, 4):
        raise ValueError(f"{name} must have shape (..., 4, 4), got {T.shape}")
    if not np.all(np.isfinite(T)):
        raise ValueError(f"{name} contains non-finite values")
    last = T[..., 3, :]
    if not np.allclose(last, [0.0, 0.0, 0.0, 1.0], atol=tol):
        raise ValueError(f"{name} last row must be (0, 0, 0, 1), got {last.reshape(-1, 4)[0]}")
    R = T[..., :3, :3]
    err = np.abs(np.swapaxes(R, -1, -2) @ R - np.eye(3)).max(axis=(-2, -1))
    if np.any(err > tol):
        raise ValueError(
            f"{name} rotation block is not orthonormal (max |R^T R - I| = {err.max():.3g})"
        )
    det = np.linalg.det(R)
    if np.any(det < 0):
        raise ValueError(f"{name} rotation block is a reflection (det = {det.min():.3g})")
    return T


def check_points(p, name: str = "points") -> np.ndarray:
    """Validate points or directions of shape ``(..., 3)``; return them as float64."""
    a = np.array(p, dtype=float)
    if a.ndim < 1 or a.shape[-1] != 3:
        raise ValueError(f"{name} must have shape (..., 3), got {a.shape}")
    if not np.all(np.isfinite(a)):
        raise ValueError(f"{name} contains non-finite values")
    return a


def transform_from_rotation(R, p=None) -> np.ndarray:
    """Build ``A2B`` from a rotation and a translation.

    Parameters
    ----------
    R : ndarray, shape (..., 3, 3), or scipy Rotation
        Rotation of frame A's axes expressed in frame B (columns are A's axes).
    p : array_like, shape (..., 3), optional
        Origin of frame A in frame B, mm. Zero when omitted.

    Returns
    -------
    A2B : ndarray, shape (..., 4, 4)
    """
    if isinstance(R, Rotation):
        R = R.as_matrix()
    R = np.asarray(R, dtype=float)
    p = np.zeros((*R.shape[:-2], 3)) if p is None else np.asarray(p, dtype=float)
    shape = np.broadcast_shapes(R.shape[:-2], p.shape[:-1])
    T = np.zeros((*shape, 4, 4))
    T[..., :3, :3] = R
    T[..., :3, 3] = p
    T[..., 3, 3] = 1.0
    return T


def translation(p) -> np.ndarray:
    """Pure translation by ``p`` (shape (..., 3), mm) as a transform (..., 4, 4)."""
    p = check_points(p, "translation")
    return transform_from_rotation(np.broadcast_to(np.eye(3), (*p.shape[:-1], 3, 3)), p)


def invert_transform(A2B) -> np.ndarray:
    """Invert rigid transforms: ``B2A`` from ``A2B``, shape (..., 4, 4).

    Uses the rigid structure (``R^T``, ``-R^T t``) rather than a general inverse.
    """
    T = check_transform(A2B)
    Rt = np.swapaxes(T[..., :3, :3], -1, -2)
    return transform_from_rotation(Rt, -(Rt @ T[..., :3, 3:4])[..., 0])


def transform_points(A2B, p_A) -> np.ndarray:
    """Map points from frame A to frame B.

    Parameters
    ----------
    A2B : ndarray, shape (..., 4, 4)
    p_A : ndarray, shape (..., 3)
        Points in frame A, mm. Batch shapes broadcast.

    Returns
    -------
    p_B : ndarray, shape (..., 3)
    """
    T = np.asarray(A2B, dtype=float)
    p = check_points(p_A, "p_A")
    return np.einsum("...ij,...j->...i", T[..., :3, :3], p) + T[..., :3, 3]


def pq_from_transform(A2B) -> tuple[np.ndarray, np.ndarray]:
    """Split transforms into position (..., 3) and scalar-last quaternion (..., 4).

    The quaternion is made canonical with ``w >= 0``.
    """
    T = check_transform(A2B)
    flat = T.reshape(-1, 4, 4)
    q = Rotation.from_matrix(flat[:, :3, :3]).as_quat(canonical=True)
    return T[..., :3, 3].copy(), q.reshape((*T.shape[:-2], 4))


def transform_from_pq(p, q_xyzw) -> np.ndarray:
    """Build transforms from positions (..., 3) and scalar-last quaternions (..., 4).

    The quaternions are normalised; a zero quaternion is an error.
    """
    p = check_points(p, "p")
    q = np.asarray(q_xyzw, dtype=float)
    if q.shape[-1] != 4:
        raise ValueError(f"quaternion must have shape (..., 4), got {q.shape}")
    n = np.linalg.norm(q, axis=-1)
    if np.any(n < 1e-12):
        raise ValueError("quaternion of zero norm")
    R = Rotation.from_quat(q.reshape(-1, 4)).as_matrix().reshape((*q.shape[:-1], 3, 3))
    return transform_from_rotation(R, p)


def cartesian_from_spherical(r, theta, phi) -> np.ndarray:
    """Cartesian points from spherical coordinates.

    Parameters
    ----------
    r : array_like
        Radius, mm (or 1 for directions).
    theta : array_like
        Inclination from +z, radians.
    phi : array_like
        Azimuth from +x toward +y, radians.

    Returns
    -------
    xyz : ndarray, shape (..., 3)
    """
    r, theta, phi = np.broadcast_arrays(*(np.asarray(a, dtype=float) for a in (r, theta, phi)))
    st = np.sin(theta)
    return np.stack([r * st * np.cos(phi), r * st * np.sin(phi), r * np.cos(theta)], axis=-1)


def spherical_from_cartesian(xyz) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Spherical coordinates ``(r, theta, phi)`` of points (..., 3).

    ``theta`` in [0, pi], ``phi`` in (-pi, pi]; ``phi`` is 0 on the z axis.
    """
    p = check_points(xyz, "xyz")
    r = np.linalg.norm(p, axis=-1)
    with np.errstate(invalid="ignore", divide="ignore"):
        theta = np.arccos(np.clip(np.where(r > 0, p[..., 2] / np.where(r > 0, r, 1.0), 1.0), -1, 1))
    phi = np.arctan2(p[..., 1], p[..., 0])
    return r, theta, phi


def spherical_basis(theta, phi) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Right-handed local basis ``(e_r, e_theta, e_phi)`` at ``(theta, phi)``.

    ``e_r`` points outward, ``e_theta`` toward increasing inclination (down the
    meridian), ``e_phi`` toward increasing azimuth; ``e_r x e_theta = e_phi``.
    Each has shape (..., 3).
    """
    theta, phi = np.broadcast_arrays(np.asarray(theta, float), np.asarray(phi, float))
    st, ct, sp, cp = np.sin(theta), np.cos(theta), np.sin(phi), np.cos(phi)
    e_r = np.stack([st * cp, st * sp, ct], axis=-1)
    e_theta = np.stack([ct * cp, ct * sp, -st], axis=-1)
    e_phi = np.stack([-sp, cp, np.zeros_like(phi)], axis=-1)
    return e_r, e_theta, e_phi


def look_at(eye, target, down) -> np.ndarray:
    """Camera-to-world transforms of cameras at ``eye`` looking at ``target``.

    OpenCV camera convention: +z along the optical axis (toward the target), +y
    is the image's "down", +x its "right".

    Parameters
    ----------
    eye : array_like, shape (..., 3)
        Optical centres in the world frame, mm.
    target : array_like, shape (..., 3)
        Points the optical axes pass through, world frame, mm.
    down : array_like, shape (..., 3)
        World direction that should appear as image "down"; only its component
        perpendicular to the optical axis is used.

    Returns
    -------
    cam2world : ndarray, shape (..., 4, 4)

    Raises
    ------
    ValueError
        If ``eye`` equals ``target`` or ``down`` is parallel to the optical axis.
    """
    eye = check_points(eye, "eye")
    target = check_points(target, "target")
    down = check_points(down, "down")
    z = target - eye
    nz = np.linalg.norm(z, axis=-1, keepdims=True)
    if np.any(nz < 1e-9):
        raise ValueError("look_at: eye and target coincide")
    z = z / nz
    z, down = np.broadcast_arrays(z, down)
    y = down - np.sum(down * z, axis=-1, keepdims=True) * z
    ny = np.linalg.norm(y, axis=-1, keepdims=True)
    if np.any(ny < 1e-9):
        raise ValueError("look_at: 'down' is parallel to the optical axis")
    y = y / ny
    x = np.cross(y, z)
    R = np.stack([x, y, z], axis=-1)
    return transform_from_rotation(R, np.broadcast_to(eye, z.shape))


def rotation_angle_between(A2B, C2B) -> np.ndarray:
    """Angle (radians) of the relative rotation between two batches of transforms.

    Taken from the rotation vector of ``R_A^T R_C``, which keeps its precision for small
    angles (an arccos of the trace reads 1e-8 rad as 0).
    """
    Ra = np.asarray(A2B, float)[..., :3, :3]
    Rc = np.asarray(C2B, float)[..., :3, :3]
    rel = np.swapaxes(Ra, -1, -2) @ Rc
    ang = Rotation.from_matrix(rel.reshape(-1, 3, 3)).magnitude()
    return ang.reshape(rel.shape[:-2]) if rel.ndim > 2 else ang[0]


def rotate_about_z(v, angle) -> np.ndarray:
    """Directions or points ``v`` (..., 3) rotated by ``angle`` (radians, broadcast against
    ``v[..., 0]``) about +z, counter-clockwise seen from +z.
    """
    v = np.asarray(v, float)
    c, s = np.cos(angle), np.sin(angle)
    return np.stack([c * v[..., 0] - s * v[..., 1], s * v[..., 0] + c * v[..., 1], v[..., 2]], -1)
