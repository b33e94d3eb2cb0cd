"""Kinematics of Universal Robots arms (UR3e, UR5e, UR10e, UR16e ...): the ``ur`` family.

A UR arm is not of the OPW type (its wrist is not spherical, and its shoulder and elbow are
offset sideways), so it has a kinematics of its own behind the same interface
(``robogonio.plan.kinematics.Kinematics``):

- forward kinematics from the maker's standard Denavit-Hartenberg parameters (``d1``,
  ``a2``, ``a3``, ``d4``, ``d5``, ``d6`` in mm; ``alpha = (pi/2, 0, 0, pi/2, -pi/2, 0)``)
  plus joint offsets, so that the twin can perturb them;
- inverse kinematics from ``ur-analytic-ik`` (the analytic solver for the maker's
  parameters), each of its up to eight solutions put in the slot of its configuration
  (``4 shoulder + 2 elbow + wrist``) and checked against the forward kinematics here; an arm
  whose parameters differ from the maker's (a perturbed twin, a calibrated arm) refines each
  solution by Gauss-Newton on its own forward kinematics;
- the singularity margin, an angle: the smallest of the wrist's ``q5`` from 0 or pi, the
  elbow's ``q3`` from 0 or pi (stretched or folded), and the shoulder's half-separation
  ``acos(d4 / rho)`` of its two solutions (``rho``: the wrist point's distance from the J1
  axis; 0 when that point is on the cylinder of radius ``d4`` about it).

Lengths in mm, joints in radians, ``(..., 6)`` arrays.
"""

from __future__ import annotations

import numpy as np

__all__ = ["UR_ALPHA", "URKinematics"]

#: The standard DH twist angles of every UR arm.
UR_ALPHA = (np.pi / 2, 0.0, 0.0, np.pi / 2, -np.pi / 2, 0.0)
#: The DH lengths, in their order.
UR_LENGTHS = ("d1", "a2", "a3", "d4", "d5", "d6")
#: Gauss-Newton refinement of a solution on perturbed parameters: iterations, and the
#: residual (mm, or rad times 1000 mm) below which it stops.
REFINE_ITERATIONS, REFINE_TOL = 12, 1e-10


def _wrap(q):
    return np.pi - np.mod(np.pi - q, 2 * np.pi)


def _dh(theta, d, a, alpha) -> np.ndarray:
    """Standard DH transforms (..., 4, 4) of joint angles ``theta`` (...)."""
    ct, st = np.cos(theta), np.sin(theta)
    ca, sa = np.cos(alpha), np.sin(alpha)
    z, o = np.zeros_like(ct), np.ones_like(ct)
    return np.stack([np.stack([ct, -st * ca, st * sa, a * ct], -1),
                     np.stack([st, ct * ca, -ct * sa, a * st], -1),
                     np.stack([z, z + sa, z + ca, z + d], -1),
                     np.stack([z, z, z, o], -1)], -2)  # fmt: skip


class URKinematics:
    """The kinematics of one UR arm (see the module docstring).

    Parameters
    ----------
    robot : RobotConfig
        The joint limits (and the model's name).
    dh_mm : dict
        The maker's DH lengths ``d1 .. d6``, mm (``robogonio.plan.arms``).
    solver : module
        ``ur_analytic_ik``'s module of this model (``ur_analytic_ik.ur5e``, ...).
    overrides : dict, optional
        Other DH lengths and joint ``offsets`` (radians): the twin's perturbed arm.
    """

    family = "ur"
    n_branches = 8
    #: Joints whose whole turns are kept as separate candidates (base, wrist 1, wrist 3).
    turn_joints = (0, 3, 5)
    #: The parameters the twin perturbs by a length error.
    length_keys = UR_LENGTHS
    #: A stop may give up this much margin for a shorter move.
    margin_slack = np.radians(5.0)
    #: The one configuration a plan uses: the shoulder facing the work (``q1`` near the
    #: wrist point's azimuth), ``q3 < 0`` and ``q5 > 0`` (slot 6). The other shoulder
    #: reaches back over the base; a change of elbow or wrist between neighbouring stops
    #: swings the camera through the table or the stand on its joint-space move (the
    #: default hemisphere at 30, 15 and 7.5 deg plans in this one for the UR5e, UR10e and
    #: UR16e, and fails in several of the others).
    plan_branches = (6,)

    def __init__(self, robot, dh_mm: dict, solver, overrides: dict | None = None):
        self.nominal = {k: float(dh_mm[k]) for k in UR_LENGTHS}
        p = {**self.nominal, "offsets": (0.0,) * 6}
        p.update(overrides or {})
        self.params = p
        self.limits = robot.joint_limits
        self.model = robot.model
        self._solver = solver
        self._robot, self._dh_mm = robot, dict(dh_mm)
        self._offsets = np.asarray(p["offsets"], float)
        self._d = np.array([p["d1"], 0.0, 0.0, p["d4"], p["d5"], p["d6"]])
        self._a = np.array([0.0, p["a2"], p["a3"], 0.0, 0.0, 0.0])
        self._exact = all(p[k] == self.nominal[k] for k in UR_LENGTHS) and not self._offsets.any()

    def with_parameters(self, overrides: dict) -> URKinematics:
        """The same arm with other DH lengths or joint offsets."""
        return URKinematics(self._robot, self._dh_mm, self._solver, overrides)

    @property
    def wrist_mm(self) -> float:
        """From the flange back to the wrist-3 joint's point (``d6``), mm."""
        return float(self.params["d6"])

    @property
    def link_lengths(self) -> tuple:
        """Nominal lengths of the checked links (``link_segments``), mm."""
        p = self.params
        return (abs(p["a2"]), abs(p["a3"]), abs(p["d4"]), abs(p["d5"]))

    #: What each checked link is: its radius is the rig's link or flange radius.
    link_kinds = ("link", "link", "wrist", "wrist")

    def _frames(self, q) -> np.ndarray:
        """Base to each joint frame's DH origin, (..., 7, 4, 4): base, J1 .. flange."""
        q = np.asarray(q, dtype=float)
        if q.shape[-1] != 6:
            raise ValueError(f"joints must have shape (..., 6), got {q.shape}")
        A = _dh(q + self._offsets, self._d, self._a, np.asarray(UR_ALPHA))
        out = [np.broadcast_to(np.eye(4), (*q.shape[:-1], 4, 4))]
        for j in range(6):
            out.append(out[-1] @ A[..., j, :, :])
        return np.stack(out, -3)

    def forward(self, q) -> np.ndarray:
        """Flange poses ``flange2base`` (..., 4, 4) for joints (..., 6), radians."""
        return self._frames(q)[..., 6, :, :]

    def joint_positions(self, q) -> np.ndarray:
        """Origins of the DH frames of J1 .. J5 and the flange, (..., 6, 3), mm."""
        return self._frames(q)[..., 1:, :3, 3]

    def link_segments(self, q) -> np.ndarray:
        """The checked links as segments (..., 4, 2, 3), mm: the upper arm (shoulder to
        elbow), the forearm (elbow to wrist 1), wrist 1 to wrist 2 and wrist 2 to wrist 3.
        """
        o = self._frames(q)[..., :3, 3]  # (..., 7, 3)
        return np.stack([o[..., [1, 2], :], o[..., [2, 3], :], o[..., [3, 4], :],
                         o[..., [4, 5], :]], -3)  # fmt: skip

    def _wrist_point(self, flange2base) -> np.ndarray:
        """The point on the J5 axis ``d6`` behind the flange, (n, 3)."""
        T = np.asarray(flange2base, float)
        return T[..., :3, 3] - self.params["d6"] * T[..., :3, 2]

    def _slots(self, q, flange2base) -> np.ndarray:
        """The configuration slot ``4 shoulder + 2 elbow + wrist`` of solutions (m, 6)."""
        p = self._wrist_point(flange2base)
        psi = np.arctan2(p[..., 1], p[..., 0])
        shoulder = _wrap(q[:, 0] - psi - np.pi / 2) < 0
        return 4 * shoulder + 2 * (_wrap(q[:, 2]) < 0) + (_wrap(q[:, 4]) < 0)

    def branches(self, flange2base) -> np.ndarray:
        """All eight IK solutions of each pose in their configuration's slot, joints
        wrapped to (-pi, pi]: (n, 8, 6), NaN where a configuration does not reach the pose.
        Limits are not applied.
        """
        T = np.asarray(flange2base, dtype=float).reshape(-1, 4, 4)
        out = np.full((len(T), 8, 6), np.nan)
        metres = T.copy()
        metres[:, :3, 3] /= 1000.0
        for i, t in enumerate(metres):
            sols = self._solver.inverse_kinematics(np.ascontiguousarray(t))
            if not sols:
                continue
            q = _wrap(np.asarray(sols, float))
            if not self._exact:
                q = _wrap(self._refine(q, T[i]))
            for k, s in zip(self._slots(q, T[i]), q, strict=True):
                if np.isnan(out[i, k, 0]):
                    out[i, k] = s
        return out

    def _pose_error(self, q, T) -> np.ndarray:
        """Position (mm) and rotation (rad x 1000 mm) error of FK(q) against ``T``, (m, 6)."""
        F = self.forward(q)
        dR = np.einsum("...ji,jk->...ik", F[..., :3, :3], T[:3, :3])
        w = 0.5 * np.stack([dR[..., 2, 1] - dR[..., 1, 2], dR[..., 0, 2] - dR[..., 2, 0],
                            dR[..., 1, 0] - dR[..., 0, 1]], -1)  # fmt: skip
        rot = np.einsum("...ij,...j->...i", F[..., :3, :3], w)
        return np.concatenate([T[:3, 3] - F[..., :3, 3], 1000.0 * rot], -1)

    def _refine(self, q, T) -> np.ndarray:
        """Solutions (m, 6) of the maker's parameters moved onto this arm's pose ``T``."""
        q = q.copy()
        h = 1e-7
        for _ in range(REFINE_ITERATIONS):
            e = self._pose_error(q, T)
            if np.abs(e).max() < REFINE_TOL:
                break
            J = np.stack([(self._pose_error(q + h * np.eye(6)[j], T) - e) / -h
                          for j in range(6)], -1)  # fmt: skip
            q = q + np.stack([np.linalg.lstsq(Jk, ek, rcond=None)[0]
                              for Jk, ek in zip(J, e, strict=True)])  # fmt: skip
        return q

    def singularity_margin(self, q) -> np.ndarray:
        """The smallest of the wrist, elbow and shoulder margins (module docstring), rad."""
        q = np.asarray(q, dtype=float)
        w = np.abs(_wrap(q[..., 4]))
        e = np.abs(_wrap(q[..., 2]))
        p = self._wrist_point(self.forward(q))
        rho = np.hypot(p[..., 0], p[..., 1])
        d4 = abs(self.params["d4"])
        shoulder = np.arccos(np.clip(d4 / np.maximum(rho, 1e-9), -1.0, 1.0))
        return np.minimum.reduce([np.minimum(w, np.pi - w), np.minimum(e, np.pi - e), shoulder])

    def limit_margin(self, q) -> np.ndarray:
        """Smallest distance of any joint to its limits, radians, shape (...)."""
        return self.joint_margins(q).min(axis=-1)

    def joint_margins(self, q) -> np.ndarray:
        """Distance of each joint to its nearer limit, radians, shape (..., 6)."""
        q = np.asarray(q, dtype=float)
        return np.minimum(q - self.limits[:, 0], self.limits[:, 1] - q)
