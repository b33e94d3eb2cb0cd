"""Replay of a Robot Web Services (RobotWare 6) exchange over real HTTP.

``ReplayController`` serves a script of request/response pairs on a local port, in order,
below the ABB client libraries: the driver, ``abb-motion-program-exec`` and
``abb-robot-client`` run unchanged and talk HTTP to it. A request that is not the next one
of the script gets a 500 and is recorded in ``errors``; ``check()`` asserts that the whole
script was played and nothing else was asked. The first request is answered with an HTTP
digest challenge, and every later one must carry a valid digest response for the
configured user and password.

The response bodies follow the RWS 1.0 JSON representation (``?json=1``) of RobotWare 6:
``{"_links": ..., "_embedded": {"_state": [...]}}`` with every value a string.
"""

from __future__ import annotations

import hashlib
import io
import json
import re
import struct
import threading
import time
from dataclasses import dataclass, field
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from urllib.parse import unquote

import numpy as np
from scipy.spatial.transform import Rotation

REALM = "validusers@robapi.abb"
NONCE = "8a7c0e1f3b"


@dataclass
class Exchange:
    """One request the script expects and the answer it gives.

    ``path`` is compared after percent-decoding, without the ``json=1`` the client adds.
    ``times``: how many identical requests it answers; None: any number (one or more)
    until a request of the next exchange comes.
    """

    method: str
    path: str
    status: int = 200
    body: dict | None = None
    times: int | None = 1


@dataclass
class Request:
    method: str
    path: str
    body: bytes
    headers: dict = field(default_factory=dict)


def state(*items, title="") -> dict:
    return {
        "_links": {"base": {"href": "http://127.0.0.1/"}},
        "_embedded": {"_type": title, "_state": list(items)},
    }


def _md5(text: str) -> str:
    return hashlib.md5(text.encode()).hexdigest()


class ReplayController:
    def __init__(self, script, user="robogonio", password="s3cret", latency_s=0.0):
        self.script = list(script)
        self.latency_s = float(latency_s)  # the controller's answer time per request
        self.user, self.password = user, password
        self.k, self._served = 0, 0
        self.requests: list[Request] = []
        self.errors: list[str] = []
        self._challenged = False
        self._lock = threading.Lock()
        owner = self

        class Handler(BaseHTTPRequestHandler):
            protocol_version = "HTTP/1.1"
            disable_nagle_algorithm = True  # headers and body go out as two writes

            def log_message(self, *args):  # quiet
                pass

            def _serve(self):
                n = int(self.headers.get("Content-Length") or 0)
                body = self.rfile.read(n) if n else b""
                if owner.latency_s:
                    time.sleep(owner.latency_s)
                status, payload, extra = owner._answer(self.command, self.path, body, self.headers)
                data = b"" if payload is None else json.dumps(payload).encode()
                self.send_response(status)
                for k, v in extra.items():
                    self.send_header(k, v)
                self.send_header("Content-Type", "application/json")
                self.send_header("Content-Length", str(len(data)))
                self.end_headers()
                self.wfile.write(data)

            do_GET = do_POST = do_PUT = do_DELETE = _serve

        self.server = ThreadingHTTPServer(("127.0.0.1", 0), Handler)
        self.url = f"http://127.0.0.1:{self.server.server_address[1]}"
        self._thread = threading.Thread(target=self.server.serve_forever, args=(0.02,), daemon=True)

    def __enter__(self):
        self._thread.start()
        return self

    def __exit__(self, *exc):
        self.close()

    def close(self):
        self.server.shutdown()
        self.server.server_close()

    # --------------------------------------------------------------------------------

    def _authorised(self, method, raw_path, headers) -> bool:
        h = headers.get("Authorization", "")
        if not h.startswith("Digest "):
            return False
        f = dict(re.findall(r'(\w+)="?([^",]*)"?', h[7:]))
        if f.get("username") != self.user or f.get("realm") != REALM:
            return False
        ha1 = _md5(f"{self.user}:{REALM}:{self.password}")
        ha2 = _md5(f"{method}:{f.get('uri')}")
        want = _md5(f"{ha1}:{f.get('nonce')}:{f.get('nc')}:{f.get('cnonce')}:{f.get('qop')}:{ha2}")
        return f.get("response") == want and f.get("uri") == raw_path

    def _answer(self, method, raw_path, body, headers):
        with self._lock:
            if not self._authorised(method, raw_path, headers):
                if self._challenged:
                    self.errors.append(f"{method} {raw_path}: no valid digest credentials")
                self._challenged = True
                challenge = f'Digest realm="{REALM}", nonce="{NONCE}", qop="auth"'
                return 401, None, {"WWW-Authenticate": challenge}
            path = unquote(raw_path)
            path = re.sub(r"[?&]json=1$", "", path)
            self.requests.append(Request(method, path, body, dict(headers)))
            for _ in range(2):
                if self.k >= len(self.script):
                    break
                ex = self.script[self.k]
                if (ex.method, ex.path) == (method, path):
                    self._served += 1
                    if ex.times is not None and self._served >= ex.times:
                        self.k, self._served = self.k + 1, 0
                    return ex.status, ex.body, {}
                if ex.times is None and self._served and self.k + 1 < len(self.script):
                    self.k, self._served = self.k + 1, 0  # "any number" ends here
                    continue
                break
            want = self.script[self.k] if self.k < len(self.script) else None
            self.errors.append(
                f"{method} {path}: expected "
                + (f"{want.method} {want.path}" if want else "nothing more")
            )
            return 500, None, {}

    def check(self):
        """Assert the script was played to its end and nothing else was asked."""
        assert not self.errors, self.errors
        rest = self.script[self.k :]
        open_ended = len(rest) == 1 and rest[0].times is None and self._served
        assert not rest or open_ended, (
            f"not played to the end: next {rest[0].method} {rest[0].path}"
        )

    def uploads(self, suffix=".bin") -> list[bytes]:
        return [r.body for r in self.requests if r.method == "PUT" and r.path.endswith(suffix)]


# RobotWare 6 bodies --------------------------------------------------------------------


def execution(ctrlexecstate: str) -> dict:
    return state(
        {
            "_type": "rap-execution",
            "_title": "execution",
            "ctrlexecstate": ctrlexecstate,
            "cycle": "once",
        }
    )


def ctrlstate(value: str = "motoron") -> dict:
    return state({"_type": "pnl-ctrlstate", "_title": "ctrlstate", "ctrlstate": value})


def event_log(seqnum: int = 4711) -> dict:
    return state(
        {
            "_type": "elog-message-li",
            "_title": f"/rw/elog/0/{seqnum}",
            "msgtype": "1",
            "code": "10002",
            "tstamp": "2026-12-12 T  18:00:00",
            "title": "Program pointer has been reset",
            "desc": "",
            "conseqs": "",
            "causes": "",
            "actions": "",
            "argc": "0",
        }
    )


def tasks() -> dict:
    return state(
        {
            "_type": "rap-task-li",
            "_title": "T_ROB1",
            "name": "T_ROB1",
            "type": "normal",
            "taskstate": "linked",
            "excstate": "ready",
            "active": "On",
            "motiontask": "TRUE",
        }
    )


def jointtarget(q_deg) -> dict:
    d = {"_type": "ms-jointtarget", "_title": "ROB_1"}
    d.update({f"rax_{i + 1}": f"{v:.6f}" for i, v in enumerate(q_deg)})
    d.update({f"eax_{c}": "9E+09" for c in "abcdef"})
    return state(d)


def robtarget(flange2base) -> dict:
    T = np.asarray(flange2base, float)
    x, y, z, w = Rotation.from_matrix(T[:3, :3]).as_quat()
    d = {"_type": "ms-robtargets", "_title": "ROB_1"}
    d.update({k: f"{v:.6f}" for k, v in zip("xyz", T[:3, 3], strict=True)})
    d.update({f"q{i + 1}": f"{v:.9f}" for i, v in enumerate((w, x, y, z))})
    d.update({"cf1": "0", "cf4": "-1", "cf6": "0", "cfx": "1"})
    d.update({f"eax{c}": "9E+09" for c in "abcdef"})
    return state(d)


def signal(name: str, value: int) -> dict:
    return state({"_type": "ios-signal", "_title": name, "name": name, "lvalue": str(value)})


RAMDISK = "$TEMP"
PROGRAM = f"/fileservice/{RAMDISK}/motion_program.bin"


def motion_start(ctrl: str = "motoron") -> list[Exchange]:
    """What ``MotionProgramExecClient.execute_motion_program(wait=False)`` asks, up to the
    start of the RAPID task (all of it when the controller is in ``motoron``).
    """
    head = [
        Exchange("GET", "/ctrl/$RAMDISK", body=state({"_title": "$RAMDISK", "_value": RAMDISK})),
        Exchange("GET", "/rw/rapid/execution", body=execution("stopped")),
        Exchange("GET", "/rw/panel/ctrlstate", body=ctrlstate(ctrl)),
    ]
    if ctrl != "motoron":
        return head
    return [
        *head,
        Exchange("GET", "/rw/elog/0/?lang=en", body=event_log()),
        Exchange("POST", "/rw/rapid/execution?action=resetpp", status=204),
        Exchange("PUT", PROGRAM, status=201),
        Exchange("GET", "/rw/rapid/tasks", body=tasks()),
        Exchange("POST", "/rw/rapid/execution?action=start", status=204),
    ]


def reads(q_deg, flange2base) -> list[Exchange]:
    return [
        Exchange("GET", "/rw/motionsystem/mechunits/ROB_1/jointtarget", body=jointtarget(q_deg)),
        Exchange(
            "GET",
            "/rw/motionsystem/mechunits/ROB_1/robtarget?tool=tool0&wobj=wobj0&coordinate=Base",
            body=robtarget(flange2base),
        ),
    ]


def decode_move_abs_j(program: bytes):
    """(joints deg (6,), speeddata (4,), fine) of the single MoveAbsJ in an uploaded motion
    program, read with the library's own layout: header, then command number, opcode,
    jointtarget (12 float32), speeddata (4), zonedata (7).
    """
    from abb_motion_program_exec import MotionProgram

    header = len(MotionProgram(timestamp="2026-12-12-18-00-00-0000").get_program_bytes())
    f = io.BytesIO(program[header:])
    cmd_num, opcode = struct.unpack("<2f", f.read(8))
    assert (cmd_num, opcode) == (1.0, 1.0), "not a single MoveAbsJ program"
    joints = np.array(struct.unpack("<12f", f.read(48))[:6])
    speed = np.array(struct.unpack("<4f", f.read(16)))
    zone = struct.unpack("<7f", f.read(28))
    assert not f.read(), "more than one command in the program"
    return joints, speed, zone[0] == 1.0
