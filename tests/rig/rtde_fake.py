"""A Universal Robots controller behind ur-rtde's two interfaces, for the UR driver's tests.

``TwinRTDE`` answers ``RTDEControlInterface`` and ``RTDEReceiveInterface`` calls by the
names, arguments and return values of ur-rtde's documented API (not recorded from a
controller: none is here), backed by the twin's robot: a ``moveJ`` moves it, the progress
reads count down, the TCP pose is its reported flange pose times the TCP set. Every call is
recorded (``calls``) so that a test can check the exchange. Faults: ``refuse_pose`` (the
controller's safety limits refuse every pose), ``protective_at`` (a protective stop during
that 0-based move), ``lost_at`` (the connection drops during that move), ``off_deg`` (the
reported joints lie that far from the target after each move).
"""

import numpy as np
from scipy.spatial.transform import Rotation


def _pose(T):
    return [*(T[:3, 3] / 1000.0).tolist(), *Rotation.from_matrix(T[:3, :3]).as_rotvec().tolist()]


def _matrix(p):
    T = np.eye(4)
    T[:3, :3] = Rotation.from_rotvec(p[3:6]).as_matrix()
    T[:3, 3] = np.asarray(p[:3]) * 1000.0
    return T


class TwinRTDE:
    """Both interfaces (``control``, ``receive``) of one simulated UR controller."""

    def __init__(self, twin, refuse_pose=False, protective_at=None, lost_at=None, off_deg=0.0,
                 polls=3):  # fmt: skip
        self.twin, self.calls = twin, []
        self.refuse_pose, self.protective_at, self.lost_at = refuse_pose, protective_at, lost_at
        self.off, self.polls = np.radians(off_deg), polls
        self.moves, self._left, self.tcp, self.protective = 0, -1, np.eye(4), False
        self.control, self.receive = _Side(self, "control"), _Side(self, "receive")

    def call(self, side, name, *args):
        self.calls.append((side, name, args))
        return getattr(self, f"_{name}")(*args)

    # control ----------------------------------------------------------------------------
    def _setTcp(self, pose):
        self.tcp = _matrix(pose)
        return True

    def _setPayload(self, mass, cog):
        return True

    def _isJointsWithinSafetyLimits(self, q):
        return True

    def _isPoseWithinSafetyLimits(self, pose):
        return not self.refuse_pose

    def _moveJ(self, q, speed, accel, asynchronous):
        self.target, self._left = np.asarray(q, float), self.polls
        return True

    def _getAsyncOperationProgress(self):
        if self._left < 0:
            return -1
        if self.moves == self.lost_at:
            raise RuntimeError("RTDE: connection to the controller lost")
        if self.moves == self.protective_at and self._left == 1:
            self.protective = True
        self._left -= 1
        if self._left < 0:
            if not self.protective:
                self.twin.robot.move_to_joints(self.target)
            self.moves += 1
            return -1
        return 0

    def _stopJ(self, a):
        self._left = -1
        return True

    def _freedriveMode(self):
        return True

    def _endFreedriveMode(self):
        return True

    def _disconnect(self):
        return None

    # receive ----------------------------------------------------------------------------
    def _getActualQ(self):
        return (self.twin.robot.joints() + self.off).tolist()

    def _getActualTCPPose(self):
        return _pose(self.twin.robot.flange_pose() @ self.tcp)

    def _isProtectiveStopped(self):
        return self.protective

    def _isEmergencyStopped(self):
        return False

    def named(self, name):
        """The arguments of every call of ``name``, in order."""
        return [a for _, n, a in self.calls if n == name]


class _Side:
    def __init__(self, ctl, side):
        self._ctl, self._side = ctl, side

    def __getattr__(self, name):
        return lambda *args: self._ctl.call(self._side, name, *args)
