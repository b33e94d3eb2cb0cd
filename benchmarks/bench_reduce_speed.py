"""Benchmark: reduction speed against the raw read speed of its files, at the real sensor's size.

Run:  .venv/bin/python benchmarks/bench_reduce_speed.py [--scale 0.5] [--step-deg 30]
                                                        [--sessions DIR] [--repeats 3]

Acquires a material and a Spectralon session on the twin at ``--scale`` (0.5: the real
camera 2 x 2 binned, 1688 x 1352 px) into DIR (kept, so a second run reuses it), then
times, each from a cold page cache (the files' cached pages dropped with
``posix_fadvise``; how cold that is depends on the disk's own cache) and with every file in
the page cache:

- the raw read: every frame and dark frame of both sessions read whole with ``read()``;
- the reduction (``reduce_sessions``, measured reference), which reads each frame's header
  and the tiles its region of interest's disk crosses (each checked against its checksum),
  after one untimed reduction (the imports and models a process loads once); wall and CPU
  time, the median of ``--repeats``, and the bytes it read (``/proc/self/io``).

Goal (issue 12): the reduction at no less than 0.8x the raw read speed of its files, that
is its time at most 1.25x the raw read's. Also states the disk per session and, scaled by
captures, per scan of the default 7.5 deg plan. Writes
benchmarks/results/reduce_speed_scale{SCALE}.json.
"""

from __future__ import annotations

import argparse
import os
import time
from pathlib import Path

import numpy as np

from _results import save_results
from robogonio.acquire import AcquireOptions, acquire_twin
from robogonio.acquire.session import Session
from robogonio.config import default_config
from robogonio.plan import make_plan
from robogonio.rig.sim.twin import TwinParams
from robogonio.workflows.reduce import reduce_sessions


def session_files(root: Path) -> list[Path]:
    with Session.open(root) as s:
        files = [root / p for c in s.captures() for p in c.images]
        files += [root / v[0] for v in s.darks().values()]
    return files


def drop_cache(files) -> None:
    for p in files:
        fd = os.open(p, os.O_RDONLY)
        try:
            os.fdatasync(fd)
            os.posix_fadvise(fd, 0, 0, os.POSIX_FADV_DONTNEED)
        finally:
            os.close(fd)


def raw_read(files) -> int:
    n = 0
    for p in files:
        with open(p, "rb") as f:
            n += len(f.read())
    return n


def timed(fn):
    t0 = time.perf_counter()
    out = fn()
    return time.perf_counter() - t0, out


def bytes_read() -> int | None:
    """The bytes this process has read through system calls so far (Linux), or None."""
    try:
        for line in Path("/proc/self/io").read_text().splitlines():
            if line.startswith("rchar:"):
                return int(line.split()[1])
    except OSError:
        return None
    return None


def du(root: Path) -> int:
    return sum(p.stat().st_size for p in root.rglob("*") if p.is_file())


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scale", type=float, default=0.5)
    ap.add_argument("--step-deg", type=float, default=30.0)
    ap.add_argument("--material", default="merl/gold-metallic-paint")
    ap.add_argument("--sessions", type=Path, default=Path("out/bench_reduce_speed"))
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args()
    cfg = default_config()
    plan = make_plan(cfg, step_deg=args.step_deg)
    d = args.sessions / f"scale{args.scale:g}_step{args.step_deg:g}"
    m, s = d / "material", d / "spectralon"
    params = TwinParams(scale=args.scale)
    if not (s / "session.json").exists():
        d.mkdir(parents=True, exist_ok=True)
        t0 = time.perf_counter()
        acquire_twin(
            plan,
            "material",
            m,
            material=args.material,
            seed=3,
            params=params,
            options=AcquireOptions(resume=(m / "session.json").exists(), progress=False),
        )
        acquire_twin(
            plan, "spectralon", s, seed=3, params=params, options=AcquireOptions(progress=False)
        )
        print(f"acquired both sessions in {time.perf_counter() - t0:.0f} s")
    files = session_files(m) + session_files(s)
    res = {"scale": args.scale, "step_deg": args.step_deg, "files": len(files),
           "repeats": args.repeats, "load_at_start": os.getloadavg()[0]}  # fmt: skip
    reduce_sessions(m, s, corrected_reference=True)  # the imports and models, once
    for cache in ("cold", "warm"):
        raws, reds = [], []
        for _ in range(args.repeats):
            if cache == "cold":
                drop_cache(files)
            else:
                raw_read(files)  # every file in the page cache
            t_raw, nbytes = timed(lambda: raw_read(files))
            if cache == "cold":
                drop_cache(files)
            c0, b0 = time.process_time(), bytes_read()
            t_red, (samples, _) = timed(lambda: reduce_sessions(m, s, corrected_reference=True))
            raws.append(t_raw)
            reds.append((t_red, time.process_time() - c0))
            read = None if b0 is None else bytes_read() - b0
        t_raw = float(np.median(raws))
        t_red, cpu = (float(v) for v in np.median(reds, axis=0))
        res[cache] = {
            "raw_read_s": round(t_raw, 3),
            "raw_read_mb_s": round(nbytes / 1e6 / t_raw, 1),
            "reduce_s": round(t_red, 3),
            "reduce_cpu_s": round(cpu, 3),
            "speed_vs_raw_read": round(t_raw / t_red, 2),
            "reduce_read_gb": None if read is None else round(read / 1e9, 3),
        }
        print(
            f"{cache:5s} cache (median of {args.repeats}): raw read of {len(files)} files "
            f"({nbytes / 1e9:.2f} GB) {t_raw:.2f} s ({nbytes / 1e6 / t_raw:.0f} MB/s); "
            f"reduction of {len(samples)} samples {t_red:.2f} s ({cpu:.2f} s of CPU): "
            f"{t_raw / t_red:.2f}x the raw read speed (goal 0.8x)"
            + ("" if read is None else f"; it read {read / 1e9:.2f} GB of the files")
        )
    with Session.open(m) as sm:
        captures = len(sm.captures())
    per_capture = (du(m) + du(s)) / captures
    full = make_plan(cfg)
    full_captures = int(full.keep.sum())
    res.update(
        material_session_gb=round(du(m) / 1e9, 3),
        spectralon_session_gb=round(du(s) / 1e9, 3),
        bytes_per_capture_pair=int(per_capture),
        default_plan_captures=full_captures,
        default_plan_scan_pair_gb=round(per_capture * full_captures / 1e9, 1),
    )
    print(
        f"disk: material {res['material_session_gb']} GB + Spectralon "
        f"{res['spectralon_session_gb']} GB for {captures} captures; the default 7.5 deg plan "
        f"({full_captures} captures) needs about {res['default_plan_scan_pair_gb']} GB per "
        "material and reference pair"
    )
    save_results(f"reduce_speed_scale{args.scale:g}", res)


if __name__ == "__main__":
    main()
