"""Benchmark: a session against crashes, corruption and a second process.

Run:  .venv/bin/python benchmarks/bench_crash.py [--kills 10] [--races 5]

On the twin (a 30 deg material scan and its Spectralon scan, small images):

- kills: a scan SIGKILLed at random journaled counts (three times per trial), resumed to the
  end, and compared frame by frame with the uninterrupted scan: captures lost or taken twice;
- corruption: on copies of the finished pair, a truncated frame, a flipped byte in a frame
  and in a dark frame, an emptied, deleted and corrupt journal, a truncated session.json;
  each is reduced (a reduction that succeeds must give the samples of the sound pair, else
  it is a silently wrong result), then resumed (and repaired where the resume refuses), and
  the session compared with the sound one: measurements lost;
- races: two scans started at once on one folder, and a resume while a scan runs: how many
  of the second processes are refused.

Goals: 0 measurements lost, 0 silently wrong samples, every concurrent second run refused.
Writes benchmarks/results/crash.json.
"""

from __future__ import annotations

import argparse
import hashlib
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from _results import save_results
from robogonio.acquire.session import journaled_captures

ARGS = ["--step-deg", "30", "--scale", "0.03", "--seed", "11", "--json"]
MATERIAL = ["--kind", "material", "--material", "plastic"]


def run(*argv, check=True, timeout=600):
    r = subprocess.run(
        [sys.executable, "-m", "robogonio", *argv], capture_output=True, text=True, timeout=timeout
    )
    if check and r.returncode != 0:
        raise RuntimeError(f"robogonio {' '.join(argv)}: {r.stderr}")
    return r


def frames(root: Path) -> dict:
    return {
        str(p.relative_to(root)): hashlib.sha256(p.read_bytes()).hexdigest()
        for sub in ("images", "darks")
        for p in sorted((root / sub).glob("*.tiff"))
    }


def kill_trial(work: Path, ref: dict, total: int, rng) -> dict:
    out = work / "killed"
    cmd = [sys.executable, "-m", "robogonio", "acquire", "--out", str(out), *MATERIAL, *ARGS]
    for k, target in enumerate(np.sort(rng.choice(np.arange(3, total - 3), 3, replace=False))):
        p = subprocess.Popen(
            cmd + (["--resume"] if k else []), stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL
        )
        while p.poll() is None and journaled_captures(out) < target:
            time.sleep(0.002)
        p.send_signal(signal.SIGKILL)
        p.wait()
    run("acquire", "--out", str(out), *MATERIAL, *ARGS, "--resume")
    got = frames(out)
    lost = sum(1 for f, h in ref.items() if got.get(f) != h)
    shutil.rmtree(out)
    return {"frames_lost_or_changed": lost, "extra_frames": len(set(got) - set(ref))}


def flip(path: Path) -> Path:
    data = bytearray(path.read_bytes())
    data[len(data) // 2] ^= 0xFF
    path.write_bytes(bytes(data))
    return path


def truncate(path: Path) -> Path:
    path.write_bytes(path.read_bytes()[:2000])
    return path


#: Each damage, and the frame it destroys (None: the frame data are intact).
DAMAGE = {
    "truncated frame": lambda m: truncate(sorted((m / "images").glob("*.tiff"))[7]),
    "flipped byte in a frame": lambda m: flip(sorted((m / "images").glob("*.tiff"))[11]),
    "flipped byte in a dark": lambda m: flip(sorted((m / "darks").glob("*.tiff"))[0]),
    "emptied journal": lambda m: (m / "journal.sqlite").write_bytes(b""),
    "deleted journal": lambda m: (m / "journal.sqlite").unlink(),
    "corrupt journal": lambda m: (m / "journal.sqlite").write_bytes(b"\0garbage" * 512),
    "truncated session.json": lambda m: (m / "session.json").write_text('{"kind": "mat'),
}


def _sound(root: Path) -> set:
    """The frames of a session that its journal holds with a matching checksum."""
    from robogonio.acquire.session import Session
    from robogonio.io.checksum import file_matches

    with Session.open(root) as s:
        files = [(p, h) for c in s.captures() for p, h in zip(c.images, c.checksums, strict=True)]
        files += list(s.darks().values())
    return {p for p, h in files if file_matches(root / p, h)}


def corruption_trial(name, work: Path, mat: Path, spec: Path, ref_frames, ref_samples) -> dict:
    m = work / "m"
    shutil.copytree(mat, m)
    for suffix in ("-wal", "-shm"):
        (m / f"journal.sqlite{suffix}").unlink(missing_ok=True)
    destroyed = DAMAGE[name](m)
    destroyed = str(destroyed.relative_to(m)) if isinstance(destroyed, Path) else None
    red = run("reduce", str(m), "--reference", str(spec), "--out", str(work / "s.csv"), check=False)
    wrong = False
    if red.returncode == 0:
        wrong = (work / "s.csv").read_bytes() != ref_samples
    resume = run("acquire", "--out", str(m), *MATERIAL, *ARGS, "--resume", check=False)
    repaired = False
    if resume.returncode != 0 and "session repair" in resume.stderr:
        run("session", "repair", str(m), check=False)
        repaired = True
        resume = run("acquire", "--out", str(m), *MATERIAL, *ARGS, "--resume", check=False)
    if name == "truncated session.json":  # the description is not in the frames: restore it
        shutil.copy(mat / "session.json", m / "session.json")
        resume = run("acquire", "--out", str(m), *MATERIAL, *ARGS, "--resume", check=False)
    # Lost: a frame that was sound and is not the same now, or the destroyed one not taken
    # again (a retaken frame is a new measurement of the same capture, sound by its checksum).
    got, sound = frames(m), _sound(m)
    lost = sum(1 for f, h in ref_frames.items() if f != destroyed and got.get(f) != h)
    lost += destroyed is not None and destroyed not in sound
    retaken = destroyed is not None and destroyed in sound
    shutil.rmtree(m)
    return {
        "damage": name,
        "retaken": bool(retaken),
        "reduce_exit": red.returncode,
        "silently_wrong": wrong,
        "repaired": repaired,
        "resume_exit": resume.returncode,
        "frames_lost": lost,
        "reduce_said": red.stderr.strip()[:160],
    }


def race_trials(work: Path, n: int) -> dict:
    refused = 0
    for k in range(n):
        out = work / f"race{k}"
        cmd = [sys.executable, "-m", "robogonio", "acquire", "--out", str(out), *MATERIAL, *ARGS]
        procs = [
            subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
            for _ in range(2)
        ]
        codes = [p.wait() for p in procs]
        for p in procs:
            p.stderr.close()
        refused += codes.count(2) == 1 and codes.count(0) == 1
        shutil.rmtree(out, ignore_errors=True)
    held = 0
    for k in range(n):
        out = work / f"held{k}"
        cmd = [sys.executable, "-m", "robogonio", "acquire", "--out", str(out), *MATERIAL, *ARGS]
        p = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        while p.poll() is None and journaled_captures(out) < 5:
            time.sleep(0.002)
        second = run("acquire", "--out", str(out), *MATERIAL, *ARGS, "--resume", check=False)
        held += second.returncode == 2 and "being written by" in second.stderr
        p.wait()
        shutil.rmtree(out)
    return {
        "races": n,
        "race_loser_refused": int(refused),
        "resumes_while_running": n,
        "resume_refused": int(held),
    }


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--kills", type=int, default=10)
    ap.add_argument("--races", type=int, default=5)
    args = ap.parse_args()
    rng = np.random.default_rng(20261215)
    with tempfile.TemporaryDirectory() as d:
        work = Path(d)
        mat, spec = work / "ref_m", work / "ref_s"
        run("acquire", "--out", str(mat), *MATERIAL, *ARGS)
        run("acquire", "--out", str(spec), "--kind", "spectralon", *ARGS)
        run("reduce", str(mat), "--reference", str(spec), "--out", str(work / "ref.csv"))
        ref_frames, ref_samples = frames(mat), (work / "ref.csv").read_bytes()
        total = journaled_captures(mat)
        kills = [kill_trial(work, ref_frames, total, rng) for _ in range(args.kills)]
        damage = [corruption_trial(n, work, mat, spec, ref_frames, ref_samples) for n in DAMAGE]
        races = race_trials(work, args.races)
    lost = sum(k["frames_lost_or_changed"] for k in kills) + sum(c["frames_lost"] for c in damage)
    wrong = sum(c["silently_wrong"] for c in damage)
    print(
        f"kills: {args.kills} trials x 3 SIGKILLs of a {total}-capture scan: frames lost or "
        f"changed {sum(k['frames_lost_or_changed'] for k in kills)}, extra "
        f"{sum(k['extra_frames'] for k in kills)}"
    )
    print(
        f"{'damage':26s} {'reduce':>6s} {'wrong':>6s} {'repair':>6s} {'resume':>6s} "
        f"{'retaken':>7s} {'lost':>5s}"
    )
    for c in damage:
        print(
            f"{c['damage']:26s} {c['reduce_exit']:6d} {int(c['silently_wrong']):6d} "
            f"{int(c['repaired']):6d} {c['resume_exit']:6d} {int(c['retaken']):7d} "
            f"{c['frames_lost']:5d}"
        )
    print(
        f"races: {races['race_loser_refused']} of {races['races']} second scans refused; "
        f"{races['resume_refused']} of {races['resumes_while_running']} resumes during a scan "
        "refused"
    )
    print(f"measurements lost {lost} (goal 0), silently wrong samples {wrong} (goal 0)")
    save_results(
        "crash",
        {
            "args": vars(args),
            "captures": total,
            "kills": kills,
            "damage": damage,
            "races": races,
            "measurements_lost": lost,
            "silently_wrong": wrong,
        },
    )


if __name__ == "__main__":
    main()
