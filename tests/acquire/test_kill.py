"""Kill a scan with SIGKILL at random points, resume, and end with the captures of an
uninterrupted scan: none lost, none twice, byte for byte.
"""

import signal
import subprocess
import sys
import time

import numpy as np

from robogonio.acquire import AcquireOptions, Session, acquire_twin
from robogonio.acquire.session import journaled_captures
from robogonio.config import default_config
from robogonio.plan import make_plan
from robogonio.rig.sim.twin import TwinParams

KILLS = 3
ARGS = [
    "--kind",
    "material",
    "--material",
    "plastic",
    "--seed",
    "11",
    "--step-deg",
    "30",
    "--scale",
    "0.03",
    "--json",
]


def test_sigkill_then_resume_equals_uninterrupted(tmp_path):
    plan = make_plan(default_config(), step_deg=30.0)
    ref = tmp_path / "ref"
    acquire_twin(
        plan,
        "material",
        ref,
        material="plastic",
        seed=11,
        params=TwinParams(scale=0.03),
        options=AcquireOptions(progress=False),
    )
    with Session.open(ref) as s:
        expect = {c.capture: (c.checksums, c.exposures_s) for c in s.captures()}
    total = len(expect)

    out = tmp_path / "killed"
    rng = np.random.default_rng(20261212)
    targets = np.sort(rng.choice(np.arange(5, total - 5), KILLS, replace=False))
    cmd = [sys.executable, "-m", "robogonio", "acquire", "--out", str(out), *ARGS]
    for k, target in enumerate(targets):
        proc = subprocess.Popen(
            cmd + (["--resume"] if k else []), stdout=subprocess.DEVNULL, stderr=subprocess.PIPE
        )
        killed = False
        deadline = time.monotonic() + 120
        while proc.poll() is None and time.monotonic() < deadline:
            if journaled_captures(out) >= target:
                proc.send_signal(signal.SIGKILL)
                killed = True
                break
            time.sleep(0.005)
        proc.wait(timeout=60)
        err = proc.stderr.read().decode()
        proc.stderr.close()
        assert killed, err
        assert proc.returncode == -signal.SIGKILL
        n = journaled_captures(out)
        assert target <= n < total
    done = subprocess.run([*cmd, "--resume"], capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    with Session.open(out) as s:
        got = {c.capture: (c.checksums, c.exposures_s) for c in s.captures()}
        assert s.verified_captures() == set(range(total))
        journaled_images = {p for c in s.captures() for p in c.images}
    assert got == expect
    # The unfinished writes of the killed runs are kept aside, none left among the frames.
    assert not [p for p in out.rglob("*.tmp") if "set_aside" not in p.relative_to(out).parts]
    on_disk = {str(p.relative_to(out)) for p in (out / "images").iterdir()}
    assert on_disk == journaled_images


def test_sigterm_stops_cleanly_and_resumes(tmp_path):
    """SIGTERM (a closed terminal, a batch system) runs the cleanup: the scan stops with exit
    143, says so in the session's events, and a resume completes it.
    """
    out = tmp_path / "term"
    cmd = [sys.executable, "-m", "robogonio", "acquire", "--out", str(out), *ARGS]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    deadline = time.monotonic() + 120
    while proc.poll() is None and time.monotonic() < deadline and journaled_captures(out) < 10:
        time.sleep(0.005)
    proc.send_signal(signal.SIGTERM)
    proc.wait(timeout=60)
    proc.stderr.close()
    assert proc.returncode == 128 + signal.SIGTERM
    with Session.open(out) as s:
        events = [m for _, level, m in s.events() if level == "warning"]
    assert any(m.startswith("interrupted (SystemExit)") for m in events), events
    done = subprocess.run([*cmd, "--resume"], capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    with Session.open(out) as s:
        assert s.verified_captures() == set(range(s.info["captures"]))
