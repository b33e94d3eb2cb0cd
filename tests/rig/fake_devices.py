"""Stand-ins for the cell's devices at their protocol boundaries, shared by the driver tests:
a motion-program client and RWS (``FakeController``), a controller running ``scan.mod``
(``ModuleController``), a serial port replaying command/response pairs (``Replay``), an
emulated relay board (``Board``), and a GenICam acquirer with the full feature set
(``FakeAcquirer``, ``FakeHarvester``).
"""

import os
from contextlib import contextmanager
from types import SimpleNamespace

import numpy as np
from scipy.spatial.transform import Rotation


def viky_cti() -> str | None:
    """The simulated GenTL producer that ships with the genicam wheel, if any."""
    try:
        import genicam
    except ImportError:
        return None
    cti = os.path.join(os.path.dirname(genicam.__file__), "viky.cti")
    return cti if os.path.exists(cti) else None


class FakeController:
    """Executes MoveAbsJ instantly (or never), reports joints and the flange pose."""

    def __init__(self, kin, offset_deg=0.0, stuck=False, start_deg=None):
        self.kin, self.offset, self.stuck = kin, offset_deg, stuck
        self.q_deg = np.zeros(6) if start_deg is None else np.asarray(start_deg, float)
        self.programs, self.stopped = [], False

    # MotionProgramExecClient
    def execute_motion_program(self, mp, wait=True):
        self.programs.append(mp)
        cmd = mp._commands[-1] if hasattr(mp, "_commands") else None
        self.q_deg = np.array(cmd.to_joint_pos.robax, float) + self.offset

    def is_motion_program_running(self):
        return self.stuck

    def stop_motion_program(self):
        self.stopped = True

    # RWS
    def get_jointtarget(self):
        return SimpleNamespace(robax=self.q_deg.tolist(), extax=[0] * 6)

    def get_robtarget(self, tool="tool0", wobj="wobj0", coordinate="Base"):
        T = self.kin.forward(np.radians(self.q_deg))
        x, y, z, w = Rotation.from_matrix(T[:3, :3]).as_quat()
        return SimpleNamespace(trans=T[:3, 3].tolist(), rot=[w, x, y, z], robconf=None, extax=None)


class ModuleController(FakeController):
    """A controller running scan.mod: at each stop it raises doInPosition and waits."""

    def __init__(self, kin, stops_deg):
        super().__init__(kin)
        self.stops, self.k, self.di = list(stops_deg), -1, 0
        self._next()

    def _next(self):
        self.k += 1
        self.do = 1 if self.k < len(self.stops) else 0
        if self.do:
            self.q_deg = np.asarray(self.stops[self.k], float)

    def get_digital_io(self, signal, network="Local", unit="DRV_1"):
        return self.do if signal == "doInPosition" else self.di

    def set_digital_io(self, signal, value, network="Local", unit="DRV_1"):
        assert signal == "diCaptureDone"
        self.di = int(value)
        if self.di == 1 and self.do == 1:
            self.do = 0
        elif self.di == 0 and self.do == 0:
            self._next()


class Replay:
    """A serial port that expects exactly these writes and answers each with its reply."""

    def __init__(self, pairs):
        self.pairs = list(pairs)
        self.out = b""
        self.closed = False

    def reset_input_buffer(self):
        self.out = b""

    def write(self, data):
        assert self.pairs, f"unexpected write {data!r}"
        want, reply = self.pairs.pop(0)
        assert data == want, f"wrote {data!r}, expected {want!r}"
        self.out += reply

    def read(self, n):
        chunk, self.out = self.out[:n], self.out[n:]
        return chunk

    def close(self):
        self.closed = True


class Board(Replay):
    """An emulated Numato-style board: echo, answer, prompt; ``lie`` misreports the mask."""

    def __init__(self, lie=False):
        super().__init__([])
        self.mask, self.lie, self.log = 0, lie, []

    def write(self, data):
        cmd = data.decode().strip()
        self.log.append(cmd)
        ans = ""
        if cmd.startswith("relay writeall "):
            self.mask = int(cmd.split()[-1], 16)
        elif cmd == "relay readall":
            ans = f"{(self.mask | 1) if self.lie else self.mask:04x}\n\r"
        self.out += f"{cmd}\n\r{ans}>".encode()


class Node(SimpleNamespace):
    def execute(self):
        self.executed = getattr(self, "executed", 0) + 1
        if getattr(self, "on_execute", None):
            self.on_execute()


class FakeAcquirer:
    """A camera with the full feature set: Bayer RG 16, 14-bit data left-aligned."""

    def __init__(self, frames, fail=None):
        self.frames, self.fail, self.fetched = list(frames), fail, 0
        nm = SimpleNamespace(
            Width=Node(value=8),
            Height=Node(value=6),
            PixelFormat=Node(value="Mono8", symbolics=("Mono8", "BayerRG16")),
            ExposureAuto=Node(value="Continuous"),
            GainAuto=Node(value="Continuous"),
            Gain=Node(value=3.0),
            GammaEnable=Node(value=True),
            TriggerMode=Node(value="Off"),
            TriggerSource=Node(value="Line0"),
            TriggerSoftware=Node(),
            ExposureTime=Node(value=1000.0),
        )
        self.remote_device = SimpleNamespace(node_map=nm)

    def start(self):
        pass

    def stop(self):
        pass

    def destroy(self):
        pass

    @contextmanager
    def _buf(self, data):
        comp = SimpleNamespace(height=6, width=8, data=data, data_format="BayerRG16")
        yield SimpleNamespace(payload=SimpleNamespace(components=[comp]), timestamp=self.fetched)

    def fetch(self, timeout):
        self.fetched += 1
        self.timeouts = [*getattr(self, "timeouts", []), timeout]
        if self.fail == "timeout":
            raise TimeoutError("no buffer")
        data = self.frames.pop(0)
        if self.fail == "short":
            data = data[:10]
        return self._buf(data)


class FakeHarvester:
    def __init__(self, ia):
        self.ia, self.device_info_list = ia, []

    def add_file(self, path):
        self.device_info_list = [{"serial_number": "1"}]

    def update(self):
        pass

    def create(self, key):
        return self.ia

    def reset(self):
        pass


def bayer_frame(value):
    return (np.full(48, value, np.uint16) << 2).ravel()  # 14-bit data in the top bits


# The twin behind the real drivers' boundaries: the drivers run unchanged, the twin is the
# physics (where the robot is, which bulb burns, what the sensor sees).


class TwinController(FakeController):
    """Motion program client and RWS reads of a robot that is the twin's robot."""

    def __init__(self, twin):
        self.twin = twin
        super().__init__(twin.robot.nominal, start_deg=np.degrees(twin.robot.joints()))

    def execute_motion_program(self, mp, wait=True):
        self.programs.append(mp)
        self.twin.robot.move_to_joints(np.radians(np.asarray(mp._commands[-1].to_joint_pos.robax)))
        self.q_deg = np.degrees(self.twin.robot.joints())

    def get_robtarget(self, tool="tool0", wobj="wobj0", coordinate="Base"):
        T = self.twin.robot.flange_pose()
        x, y, z, w = Rotation.from_matrix(T[:3, :3]).as_quat()
        return SimpleNamespace(trans=T[:3, 3].tolist(), rot=[w, x, y, z], robconf=None, extax=None)


class TwinModuleController(TwinController):
    """A controller running the acquisition's RAPID module on the twin's robot: it moves to
    each visit in turn (from ``first``, 0-based) and hands over through the two signals.
    """

    def __init__(self, twin, visits, first=0):
        super().__init__(twin)
        self.visits, self.k, self.di, self.do = np.asarray(visits), first - 1, 0, 0
        self._next()

    def _next(self):
        self.k += 1
        self.do = 1 if self.k < len(self.visits) else 0
        if self.do:
            self.twin.robot.move_to_joints(self.visits[self.k])
            self.q_deg = np.degrees(self.twin.robot.joints())

    get_digital_io = ModuleController.get_digital_io
    set_digital_io = ModuleController.set_digital_io


class TwinBoard(Board):
    """A relay board whose relays switch the twin's bulbs (bulb i on relay ``channels[i]``)."""

    def __init__(self, lights, channels=None):
        super().__init__()
        self.lights = lights
        self.channels = list(range(lights.count)) if channels is None else list(channels)

    def write(self, data):
        super().write(data)
        if self.mask == 0:
            self.lights.all_off()
        else:
            self.lights.on(self.channels.index(self.mask.bit_length() - 1))


class TwinAcquirer(FakeAcquirer):
    """A GenICam acquirer whose sensor is the twin's camera, mosaicked to Bayer RG with 14-bit
    data left-aligned in 16 bits (each 2x2 cell holds one RGB pixel of the twin).
    """

    def __init__(self, camera):
        super().__init__([])
        self.camera = camera
        h, w = camera.shape
        nm = self.remote_device.node_map
        nm.Width.value, nm.Height.value = 2 * w, 2 * h
        nm.TriggerSoftware.on_execute = self._expose  # the frame is exposed at the trigger
        self.pending = []

    def _expose(self):
        self.camera.set_exposure(self.remote_device.node_map.ExposureTime.value * 1e-6)
        self.camera.trigger()
        self.pending.append(self.camera.fetch().image)

    @contextmanager
    def _buf(self, data):
        h, w = self.camera.shape
        comp = SimpleNamespace(height=2 * h, width=2 * w, data=data, data_format="BayerRG16")
        yield SimpleNamespace(payload=SimpleNamespace(components=[comp]), timestamp=self.fetched)

    def fetch(self, timeout):
        self.fetched += 1
        if not self.pending:
            raise TimeoutError("no buffer: nothing was triggered")
        rgb = self.pending.pop(0)
        h, w = rgb.shape[:2]
        raw = np.empty((2 * h, 2 * w), np.uint16)
        raw[0::2, 0::2], raw[0::2, 1::2] = rgb[..., 0], rgb[..., 1]
        raw[1::2, 0::2], raw[1::2, 1::2] = rgb[..., 1], rgb[..., 2]
        return self._buf((raw << 2).ravel())
