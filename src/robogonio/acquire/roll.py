"""The rig driven for the photometric refinement of the optical axis (``calib.photometric``):
checked moves to each roll pair of views, one bulb on, frames averaged and undistorted; and
an exposure that keeps the board in range.
"""

from __future__ import annotations

import numpy as np

from robogonio.frames import check_transform

__all__ = ["RollRig", "board_exposure"]


def board_exposure(robot, camera, lights, cfg, cam2base, cam2flange) -> float:
    """An exposure that puts the board's white squares at about half the range (farthest view)."""
    from robogonio.calib.photometric import roll_pair_poses
    from robogonio.plan.arms import kinematics_for
    from robogonio.plan.motion import move_checked

    kin = kinematics_for(cfg.robot)
    move_checked(robot, kin, cfg, roll_pair_poses(cam2base, cam2flange)[0])
    lights.on(cfg.lights.top_bulb)
    e = 0.01
    for _ in range(8):
        camera.set_exposure(e)
        f = camera.capture()
        top = float(np.percentile(f.image, 99.5)) - f.black_level_dn
        if 0.3 < top / (f.saturation - f.black_level_dn) < 0.8:
            break
        e *= 0.55 / max(top / (f.saturation - f.black_level_dn), 1e-3)
        e = float(np.clip(e, 1e-4, 10.0))
    return e


class RollRig:
    """Drives a rig for ``refine_optical_axis``: checked moves, one bulb, averaged frames.

    Parameters
    ----------
    devices : Devices
        ``(robot, camera, lights)``, the Protocols of ``robogonio.rig``.
    cfg : RigConfig
    intrinsics : CameraIntrinsics
        Used to undistort every frame.
    cams2base : sequence of ndarray (4, 4)
        Camera poses facing the board, one per distance.
    bulb : int
        The bulb that lights the board.
    exposure_s : float
    frames : int
        Frames averaged per image (sensor noise falls as 1/sqrt(frames)).
    """

    def __init__(self, devices, cfg, intrinsics, cams2base, bulb, exposure_s, frames=2):
        from robogonio.plan.arms import kinematics_for

        #: ``progress(evaluations, budget)`` after each evaluation, when set.
        self.progress, self.budget = None, 0

        self.robot, self.camera, self.lights = devices
        self.cfg = cfg
        self.intr = intrinsics
        self.cams2base = [check_transform(c, "cam2base") for c in cams2base]
        self.bulb, self.exposure_s, self.frames = int(bulb), float(exposure_s), int(frames)
        self.kin = kinematics_for(cfg.robot)
        self.moves = 0
        #: The joints (6,) of every move, in order (for the time model).
        self.path: list = []

    def _image(self):
        import cv2

        acc = None
        for _ in range(self.frames):
            f = self.camera.capture()
            img = np.asarray(f.image, float)
            img = img.mean(axis=2) if img.ndim == 3 else img
            if np.mean(img >= f.saturation) > 1e-3:
                raise ValueError(
                    "the board image saturates; lower the exposure of the photometric refinement"
                )
            acc = img - f.black_level_dn if acc is None else acc + img - f.black_level_dn
        img = (acc / self.frames).astype(np.float32)
        return cv2.undistort(img, self.intr.K, self.intr.distortion)

    def robot_s(self) -> float:
        """The modeled robot time of the moves made so far and their frames, s."""
        from robogonio.plan.schedule import path_duration_s

        t = path_duration_s(self.path, self.cfg, self.frames, self.exposure_s)
        return float(t["total_s"])

    def __call__(self, cam2flange):
        """The roll pairs ``[(m0, m90), ...]`` of every view for a camera-to-flange estimate."""
        from robogonio.calib.photometric import roll_pair_poses
        from robogonio.plan.motion import move_checked

        self.lights.on(self.bulb)
        self.camera.set_exposure(self.exposure_s)
        pairs = []
        for C in self.cams2base:
            pair = []
            for F in roll_pair_poses(C, cam2flange):
                self.path.append(move_checked(self.robot, self.kin, self.cfg, F))
                self.moves += 1
                pair.append(self._image())
            pairs.append(tuple(pair))
        self.evaluations = getattr(self, "evaluations", 0) + 1
        if self.progress:
            self.progress(min(self.evaluations, self.budget), self.budget)
        return pairs
