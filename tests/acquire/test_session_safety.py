"""Nothing lost, nothing silently wrong: the session folder against the mistakes of a lab.

One writer at a time (a second process is refused, naming the first; SIGKILL frees the
lock); a journal that was emptied, deleted, corrupted or damaged in one row is refused
before a frame is taken again, and rebuilt from the frames by ``repair_session``; frames
are never written over; dark frames are verified and taken again on resume; a damaged
``session.json`` is one clear error.
"""

import json
import signal
import sqlite3
import subprocess
import sys

import pytest

from robogonio.acquire import AcquireOptions, acquire_twin
from robogonio.acquire.repair import check_session, repair_session
from robogonio.acquire.session import Session, SessionBusy, SessionDamaged
from robogonio.cli import main
from robogonio.io.checksum import file_checksum
from robogonio.rig.sim.twin import TwinParams

#: One worker runs this module: its module fixtures are built once.
pytestmark = pytest.mark.xdist_group("test_session_safety")

QUIET = AcquireOptions(progress=False)
RESUME = AcquireOptions(progress=False, resume=True)
TINY = TwinParams(scale=0.03)
ARGS = ["--kind", "spectralon", "--step-deg", "30", "--scale", "0.03", "--json"]


def scan(plan, out, options=QUIET, seed=2):
    return acquire_twin(plan, "spectralon", out, seed=seed, params=TINY, options=options)


def frames(out) -> dict:
    """Every frame file of a session and its checksum."""
    return {
        str(p.relative_to(out)): file_checksum(p)
        for sub in ("images", "darks")
        for p in sorted((out / sub).glob("*.tiff"))
    }


@pytest.fixture(scope="module")
def done(coarse_plan, tmp_path_factory):
    """A complete session, copied by each test that damages one."""
    out = tmp_path_factory.mktemp("done") / "s"
    scan(coarse_plan, out)
    return out


@pytest.fixture
def session(done, tmp_path):
    import shutil

    out = tmp_path / "s"
    shutil.copytree(done, out)
    return out


def test_a_session_being_written_refuses_a_second_writer_in_process(session):
    with Session.open(session, write=True):
        with pytest.raises(SessionBusy, match=r"being written by process \d+"):
            Session.open(session, write=True)
        with Session.open(session) as reader:  # reading stays possible
            assert reader.captures()
    with Session.open(session, write=True):  # released on close
        pass


def test_a_second_process_is_refused_and_sigkill_frees_the_lock(session, coarse_plan):
    holder = subprocess.Popen(
        [
            sys.executable,
            "-c",
            "import sys, time; from robogonio.acquire.session import Session;"
            f" s = Session.open({str(session)!r}, write=True); print('held', flush=True);"
            " time.sleep(600)",
        ],
        stdout=subprocess.PIPE,
        text=True,
    )
    try:
        assert holder.stdout.readline().strip() == "held"
        cmd = [sys.executable, "-m", "robogonio", "acquire", "--out", str(session), *ARGS]
        cmd += ["--seed", "2"]
        r = subprocess.run([*cmd, "--resume"], capture_output=True, text=True, timeout=120)
        assert r.returncode == 2, r.stderr
        assert f"being written by process {holder.pid}" in r.stderr
        assert "Traceback" not in r.stderr and len(r.stderr.strip().splitlines()) == 1
    finally:
        holder.send_signal(signal.SIGKILL)
        holder.wait(timeout=30)
        holder.stdout.close()
    r = subprocess.run([*cmd, "--resume"], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    assert json.loads(r.stdout)["acquired"] == 0


def test_two_new_scans_racing_for_one_folder(tmp_path):
    out = tmp_path / "race"
    procs = [
        subprocess.Popen(
            [
                sys.executable,
                "-m",
                "robogonio",
                "acquire",
                "--out",
                str(out),
                *ARGS,
                "--seed",
                str(seed),
            ],
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        for seed in (1, 2)
    ]
    results = [(p.wait(timeout=300), *p.communicate()) for p in procs]
    codes = sorted(r[0] for r in results)
    assert codes == [0, 2], results
    winner = next(seed for seed, r in zip((1, 2), results, strict=True) if r[0] == 0)
    loser = next(r for r in results if r[0] == 2)
    assert "already holds a session" in loser[2] or "being written by" in loser[2]
    assert json.loads((out / "session.json").read_text())["device"]["seed"] == winner


@pytest.mark.parametrize("damage", ["emptied", "deleted"])
def test_a_lost_journal_is_refused_then_rebuilt_from_the_frames(damage, session, coarse_plan):
    before = frames(session)
    with Session.open(session) as s:
        rows = {c.capture: (c.checksums, c.exposures_s, c.stop, c.light) for c in s.captures()}
    db = session / "journal.sqlite"
    for suffix in ("-wal", "-shm"):
        (session / f"journal.sqlite{suffix}").unlink(missing_ok=True)
    db.write_bytes(b"") if damage == "emptied" else db.unlink()
    with pytest.raises(SessionDamaged, match="robogonio session repair"):
        scan(coarse_plan, session, RESUME)
    assert frames(session) == before  # nothing taken again over the originals
    assert not check_session(session).ok
    report = repair_session(session)
    assert report.ok and report.counts["rebuilt"] == len(rows)
    with Session.open(session) as s:
        assert {
            c.capture: (c.checksums, c.exposures_s, c.stop, c.light) for c in s.captures()
        } == rows
    assert scan(coarse_plan, session, RESUME)["acquired"] == 0
    assert frames(session) == before
    assert check_session(session).ok


def test_a_corrupt_journal_is_one_clear_error(session, coarse_plan, capsys):
    (session / "journal.sqlite").write_bytes(b"this is not a database" * 100)
    for suffix in ("-wal", "-shm"):
        (session / f"journal.sqlite{suffix}").unlink(missing_ok=True)
    with pytest.raises(SessionDamaged, match="not a readable journal"):
        scan(coarse_plan, session, RESUME)
    assert main(["session", "check", str(session)]) == 2
    out = capsys.readouterr().out
    assert "not a readable journal" in out and "Traceback" not in out
    assert main(["session", "repair", str(session)]) == 0
    assert check_session(session).ok


def test_a_damaged_row_names_its_capture(session):
    db = sqlite3.connect(session / "journal.sqlite")
    db.execute("UPDATE captures SET flange2base = '[1, 2' WHERE capture = 3")
    db.commit()
    db.close()
    with Session.open(session) as s, pytest.raises(SessionDamaged, match="capture 3"):
        s.captures()


@pytest.mark.parametrize("text", ['{"kind": "spectr', "[1, 2, 3]"])
def test_a_damaged_session_description_is_one_clear_error(text, session, coarse_plan, capsys):
    (session / "session.json").write_text(text)
    with pytest.raises(SessionDamaged, match=r"session\.json"):
        scan(coarse_plan, session, RESUME)
    cmd = ["acquire", "--out", str(session), *ARGS, "--seed", "2", "--resume"]
    assert main(cmd) == 2
    err = capsys.readouterr().err
    assert "session.json" in err and len(err.strip().splitlines()) == 1


def test_deleted_and_damaged_darks_are_taken_again_on_resume(session, coarse_plan):
    darks = sorted((session / "darks").glob("*.tiff"))
    darks[0].unlink()
    data = bytearray(darks[1].read_bytes())
    data[-10] ^= 0xFF
    darks[1].write_bytes(bytes(data))
    assert not check_session(session).ok
    assert scan(coarse_plan, session, RESUME)["acquired"] == 0
    assert check_session(session).ok
    assert list((session / "set_aside").glob("*dark*"))  # the damaged one kept, not lost


def test_a_frame_is_never_written_over(session, coarse_plan):
    with Session.open(session) as s:
        rec = s.captures()[5]
    path = session / rec.images[0]
    data = bytearray(path.read_bytes())
    data[-10] ^= 0xFF
    path.write_bytes(bytes(data))
    damaged = file_checksum(path)
    assert scan(coarse_plan, session, RESUME)["acquired"] == 1
    kept = [p for p in (session / "set_aside").iterdir() if p.name.endswith(path.name)]
    assert [file_checksum(p) for p in kept] == [damaged]
    with Session.open(session) as s:
        assert any("set aside" in m for _, _, m in s.events())


def test_a_frame_in_flight_is_set_aside_not_overwritten(session, coarse_plan):
    """The capture in flight when a run stopped: its file without a row is kept aside and
    the capture is taken again; a second unjournaled capture would refuse the resume.
    """
    db = sqlite3.connect(session / "journal.sqlite")
    db.execute("DELETE FROM captures WHERE capture = (SELECT MAX(capture) FROM captures)")
    db.commit()
    db.close()
    assert scan(coarse_plan, session, RESUME)["acquired"] == 1
    assert list((session / "set_aside").glob("*.tiff"))
    db = sqlite3.connect(session / "journal.sqlite")
    db.execute("DELETE FROM captures WHERE capture IN (0, 1)")
    db.commit()
    db.close()
    with pytest.raises(SessionDamaged, match="2 more"):
        scan(coarse_plan, session, RESUME)


def test_an_unfinished_write_is_set_aside_on_resume(session, coarse_plan):
    """A run killed while writing a frame leaves its temporary file: the resume moves it into
    set_aside/, where nothing is lost and nothing is mistaken for a frame.
    """
    tmp = session / "images" / ".c00003_e0.tiff.999.tmp"
    tmp.write_bytes(b"half a frame")
    assert scan(coarse_plan, session, RESUME)["acquired"] == 0
    assert not tmp.exists()
    kept = [p for p in (session / "set_aside").iterdir() if p.name.endswith(".999.tmp")]
    assert [p.read_bytes() for p in kept] == [b"half a frame"]


def _rewrite(path, image_of):
    """Rewrite a frame's pixels through ``image_of(image)``, its metadata kept."""
    import tifffile

    from robogonio.acquire.session import read_image, write_image_atomic

    with tifffile.TiffFile(path) as tif:
        meta = tif.shaped_metadata[0]
    write_image_atomic(path, image_of(read_image(path)), meta)


def _damage_and_repair(session, coarse_plan, says):
    """Check names the damaged frame, repair sets it aside, resume takes it again."""
    report = check_session(session)
    assert not report.ok and any(says in line for line in report.lines()), report.lines()
    repaired = repair_session(session)
    assert repaired.counts["set_aside"] == 1 and any(says in x for x in repaired.lines())
    assert check_session(session).ok  # sound, the capture left to take again
    assert scan(coarse_plan, session, RESUME)["acquired"] == 1
    assert check_session(session).ok


def test_a_frame_whose_pixels_changed_is_told_and_set_aside(done, session, coarse_plan):
    frame = session / "images" / "c00003_e0.tiff"
    _rewrite(frame, lambda img: (img // 2).astype(img.dtype))  # the metadata kept
    _damage_and_repair(session, coarse_plan, "its pixels are not the frame that was taken")
    assert file_checksum(frame) == file_checksum(done / "images" / "c00003_e0.tiff")


def test_a_frame_of_another_capture_or_scan_is_told_and_set_aside(session, coarse_plan, tmp_path):
    import shutil

    images = session / "images"
    shutil.copy(images / "c00002_e0.tiff", images / "c00003_e0.tiff")
    _damage_and_repair(session, coarse_plan, "holds the frame of capture 2")
    other = tmp_path / "checkerboard"  # another kind of scan of the same plan (a quick one)
    acquire_twin(coarse_plan, "checkerboard", other, seed=2, params=TINY, options=QUIET)
    shutil.copy(other / "images" / "c00004_e0.tiff", images / "c00004_e0.tiff")
    _damage_and_repair(session, coarse_plan, "a frame of another session (its kind 'checkerboard'")
