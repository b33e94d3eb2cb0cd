"""Direction conventions and the Rusinkiewicz half/difference parameterisation.

Directions are unit vectors in the local (sample) frame, z the surface normal,
pointing away from the surface: ``wi`` toward the light, ``wo`` toward the
camera, shape (..., 3).

The half vector ``h = normalize(wi + wo)`` has angles ``(theta_h, phi_h)``;
the difference vector ``d`` is ``wi`` expressed in the frame where ``h`` is the
pole: ``d = R_y(-theta_h) R_z(-phi_h) wi``, with angles ``(theta_d, phi_d)``.
"""

from __future__ import annotations

import numpy as np

from robogonio.frames import check_points, rotate_about_z

__all__ = ["half_diff_from_in_out", "in_out_from_half_diff", "normalize"]


def normalize(v) -> np.ndarray:
    """Unit vectors along ``v`` (..., 3); a zero vector is an error."""
    v = check_points(v, "vector")
    n = np.linalg.norm(v, axis=-1, keepdims=True)
    if np.any(n == 0):
        raise ValueError("cannot normalise a zero vector")
    return v / n


_rot_z = rotate_about_z


def _rot_y(v, a):
    c, s = np.cos(a), np.sin(a)
    return np.stack([c * v[..., 0] + s * v[..., 2], v[..., 1], -s * v[..., 0] + c * v[..., 2]], -1)


def half_diff_from_in_out(wi, wo):
    """Rusinkiewicz angles of direction pairs.

    Parameters
    ----------
    wi, wo : ndarray, shape (..., 3)
        Unit vectors toward the light and the camera, local frame.

    Returns
    -------
    theta_h, phi_h, theta_d, phi_d : ndarray, shape (...)
        Radians; ``theta_h`` in [0, pi], ``phi_h`` and ``phi_d`` in (-pi, pi].
    """
    wi = check_points(wi, "wi")
    wo = check_points(wo, "wo")
    h = wi + wo
    n = np.linalg.norm(h, axis=-1, keepdims=True)
    h = np.where(n > 1e-12, h / np.where(n > 1e-12, n, 1.0), np.array([0.0, 0.0, 1.0]))
    theta_h = np.arccos(np.clip(h[..., 2], -1.0, 1.0))
    phi_h = np.arctan2(h[..., 1], h[..., 0])
    d = _rot_y(_rot_z(wi, -phi_h), -theta_h)
    theta_d = np.arccos(np.clip(d[..., 2], -1.0, 1.0))
    phi_d = np.arctan2(d[..., 1], d[..., 0])
    return theta_h, phi_h, theta_d, phi_d


def in_out_from_half_diff(theta_h, phi_h, theta_d, phi_d):
    """Direction pairs ``(wi, wo)`` (..., 3) from Rusinkiewicz angles (the inverse)."""
    th, ph, td, pd = np.broadcast_arrays(
        *(np.asarray(a, float) for a in (theta_h, phi_h, theta_d, phi_d))
    )
    d = np.stack([np.sin(td) * np.cos(pd), np.sin(td) * np.sin(pd), np.cos(td)], -1)
    h = np.stack([np.sin(th) * np.cos(ph), np.sin(th) * np.sin(ph), np.cos(th)], -1)
    wi = _rot_z(_rot_y(d, th), ph)
    wo = 2.0 * np.sum(wi * h, axis=-1, keepdims=True) * h - wi
    return wi, wo
