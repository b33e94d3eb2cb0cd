import json

import numpy as np
import pytest

from robogonio.acquire import AcquireOptions, Session, SessionMismatch, acquire_twin
from robogonio.acquire.exposure import ExposurePolicy
from robogonio.acquire.runner import kind_schedule


def test_scan_journals_every_capture(cfg, coarse_plan, tiny, tmp_path):
    out = tmp_path / "s"
    r = acquire_twin(
        coarse_plan,
        "material",
        out,
        material="plastic",
        seed=1,
        params=tiny,
        options=AcquireOptions(progress=False),
    )
    stops, lights = kind_schedule(coarse_plan, "material")
    assert r["captures"] == r["acquired"] == len(stops)
    with Session.open(out) as s:
        recs = s.captures()
        assert [c.capture for c in recs] == list(range(len(stops)))
        assert all(
            c.stop == st and c.light == li for c, st, li in zip(recs, stops, lights, strict=True)
        )
        assert s.verified_captures() == set(range(len(stops)))
        # Reported pose is the controller's nominal pose of the planned joints.
        for c in recs[:5]:
            np.testing.assert_allclose(c.joints, coarse_plan.ik.joints[c.stop])
            np.testing.assert_allclose(c.flange2base, coarse_plan.ik.flange2base[c.stop], atol=1e-9)
        assert len(s.darks()) >= 1
        assert all(len(c.exposures_s) == len(c.images) for c in recs)
    assert len(list((out / "previews").glob("*.png"))) >= 5
    assert (out / "truth" / "truth.json").exists()
    lines = (out / "truth" / "captures.jsonl").read_text().splitlines()
    assert len(lines) == len(stops)


def test_exposure_control_keeps_roi_in_range(coarse_plan, tiny, tmp_path):
    out = tmp_path / "s"
    acquire_twin(
        coarse_plan, "spectralon", out, seed=2, params=tiny, options=AcquireOptions(progress=False)
    )
    with Session.open(out) as s:
        for c in s.captures():
            top = max(c.roi_mean_dn[0])
            assert top < 16383 * 0.9  # not saturated on average
            assert top > 100 or c.exposures_s[-1] >= 4.0 - 1e-9


def test_new_session_refuses_existing_and_resume_refuses_other_rig(coarse_plan, tiny, tmp_path):
    out = tmp_path / "s"
    acquire_twin(
        coarse_plan, "spectralon", out, seed=2, params=tiny, options=AcquireOptions(progress=False)
    )
    with pytest.raises(FileExistsError, match="--resume"):
        acquire_twin(
            coarse_plan,
            "spectralon",
            out,
            seed=2,
            params=tiny,
            options=AcquireOptions(progress=False),
        )
    with pytest.raises(SessionMismatch, match="kind"):
        acquire_twin(
            coarse_plan,
            "material",
            out,
            seed=2,
            params=tiny,
            options=AcquireOptions(resume=True, progress=False),
        )
    with pytest.raises(SessionMismatch, match="device"):
        acquire_twin(
            coarse_plan,
            "spectralon",
            out,
            seed=3,
            params=tiny,
            options=AcquireOptions(resume=True, progress=False),
        )


def test_corrupted_image_is_taken_again_on_resume(coarse_plan, tiny, tmp_path):
    out = tmp_path / "s"
    acquire_twin(
        coarse_plan, "spectralon", out, seed=2, params=tiny, options=AcquireOptions(progress=False)
    )
    with Session.open(out) as s:
        rec = s.captures()[7]
        sha = rec.checksums[0]
    path = out / rec.images[0]
    data = bytearray(path.read_bytes())
    data[-10] ^= 0xFF
    path.write_bytes(bytes(data))
    r = acquire_twin(
        coarse_plan,
        "spectralon",
        out,
        seed=2,
        params=tiny,
        options=AcquireOptions(resume=True, progress=False),
    )
    assert r["acquired"] == 1
    with Session.open(out) as s:
        assert s.captures()[7].checksums[0] == sha


def test_kinds_schedules(coarse_plan):
    s, k = kind_schedule(coarse_plan, "checkerboard")
    assert len(s) == len(coarse_plan.stops) and set(k) == {12}
    s, k = kind_schedule(coarse_plan, "mirror")
    assert len(s) > 0
    with pytest.raises(ValueError, match="kind"):
        kind_schedule(coarse_plan, "teapot")


def test_every_kept_exposure_has_its_dark_frame(coarse_plan, tiny, tmp_path):
    out = tmp_path / "s"
    acquire_twin(
        coarse_plan,
        "material",
        out,
        material="merl/black-obsidian",
        seed=5,
        params=tiny,
        # A target that the darkest channel meets only with a longer bracket.
        options=AcquireOptions(progress=False, exposure=ExposurePolicy(mean_rel_unc=1e-4)),
    )
    with Session.open(out) as s:
        darks = {round(e, 12) for e in s.darks()}
        used = {round(e, 12) for c in s.captures() for e in c.exposures_s}
        assert any(len(c.exposures_s) > 1 for c in s.captures())
    assert used <= darks


def test_resume_refuses_a_session_of_another_capture_order(coarse_plan, tiny, tmp_path):
    """A session begun by a version that ordered each stop's bulbs otherwise maps its
    capture indices to other (stop, bulb) pairs: resuming it would take some twice and
    miss others.
    """
    import sqlite3

    out = tmp_path / "s"
    opts = AcquireOptions(progress=False)
    acquire_twin(coarse_plan, "spectralon", out, seed=2, params=tiny, options=opts)
    stops, lights = kind_schedule(coarse_plan, "spectralon")
    assert stops[0] == stops[1] and lights[0] != lights[1]
    with sqlite3.connect(out / "journal.sqlite") as db:  # the two captures' bulbs swapped
        db.execute("UPDATE captures SET light = ? WHERE capture = 0", (int(lights[1]),))
        db.execute("UPDATE captures SET light = ? WHERE capture = 1", (int(lights[0]),))
    resume = AcquireOptions(resume=True, progress=False)
    with pytest.raises(SessionMismatch, match=r"capture 0 is journaled at stop \d+ with bulb"):
        acquire_twin(coarse_plan, "spectralon", out, seed=2, params=tiny, options=resume)


def test_a_deleted_session_json_is_restored_from_the_journal(coarse_plan, tiny, tmp_path):
    """The journal keeps the session's description: without session.json every command
    names the way out, repair restores it, and the session is sound and resumable again.
    """
    from robogonio.acquire.repair import check_session, repair_session
    from robogonio.acquire.session import SessionDamaged

    out = tmp_path / "s"
    opts = AcquireOptions(progress=False)
    acquire_twin(coarse_plan, "spectralon", out, seed=2, params=tiny, options=opts)
    original = (out / "session.json").read_text()
    (out / "session.json").unlink()
    with pytest.raises(SessionDamaged, match=r"session repair .* restores it from the journal"):
        Session.open(out)
    report = check_session(out)
    assert not report.ok and "restores it from the journal" in " ".join(report.lines())
    assert repair_session(out).ok
    assert (out / "session.json").read_text() == original
    assert check_session(out).ok
    (out / "session.json").unlink()  # the rebuilt journal keeps it too
    assert repair_session(out).ok and (out / "session.json").read_text() == original
    resume = AcquireOptions(progress=False, resume=True)
    r = acquire_twin(coarse_plan, "spectralon", out, seed=2, params=tiny, options=resume)
    assert r["acquired"] == 0 and r["already_done"] == r["captures"]


def test_a_deleted_plan_folder_is_named_and_restored_from_the_journal(coarse_plan, tiny, tmp_path):
    import shutil

    from robogonio.acquire.repair import check_session, repair_session

    out = tmp_path / "s"
    acquire_twin(
        coarse_plan, "spectralon", out, seed=2, params=tiny, options=AcquireOptions(progress=False)
    )
    kept = {n: (out / "plan" / n).read_text() for n in ("plan.json", "rig.toml")}
    assert check_session(out).ok
    shutil.rmtree(out / "plan")
    said = " ".join(check_session(out).lines())
    assert not check_session(out).ok and "plan/rig.toml is gone" in said and "repair" in said
    assert repair_session(out).ok
    assert {n: (out / "plan" / n).read_text() for n in kept} == kept and check_session(out).ok
    (out / "plan" / "plan.json").write_text('{"digest": "of another plan"}')
    assert "not the plan this session was taken along" in " ".join(check_session(out).lines())


def test_a_session_journaled_with_sha256_reads_checks_and_resumes(coarse_plan, tiny, tmp_path):
    """A session taken before the frames' checksums were XXH3 (bare SHA-256 digests, in
    columns named ``sha256``) is verified with SHA-256; a frame taken again gets XXH3.
    """
    import hashlib
    import sqlite3

    from robogonio.acquire.session import read_verified_window

    out = tmp_path / "s"
    opts = AcquireOptions(progress=False)
    acquire_twin(coarse_plan, "spectralon", out, seed=4, params=tiny, options=opts)
    sha = lambda rel: hashlib.sha256((out / rel).read_bytes()).hexdigest()  # noqa: E731
    con = sqlite3.connect(out / "journal.sqlite")
    with con:
        for c, images in con.execute("SELECT capture, images FROM captures").fetchall():
            old = json.dumps([sha(r) for r in json.loads(images)])
            con.execute("UPDATE captures SET checksums = ? WHERE capture = ?", (old, c))
        for e, image in con.execute("SELECT exposure_s, image FROM darks").fetchall():
            con.execute("UPDATE darks SET checksum = ? WHERE exposure_s = ?", (sha(image), e))
        con.execute("ALTER TABLE captures RENAME COLUMN checksums TO sha256")
        con.execute("ALTER TABLE darks RENAME COLUMN checksum TO sha256")
    con.close()
    with Session.open(out) as s:
        recs = s.captures()
        assert s.verified_captures() == {r.capture for r in recs}
        assert all(len(v[1]) == 64 for v in s.darks().values())
    rec = recs[5]
    window = (slice(10, 40), slice(5, 30))
    assert read_verified_window(out / rec.images[0], window, rec.checksums[0]).shape[:2] == (30, 25)
    path = out / rec.images[0]
    data = bytearray(path.read_bytes())
    data[-10] ^= 0xFF
    path.write_bytes(bytes(data))
    with Session.open(out) as s:
        assert rec.capture not in s.verified_captures()
    r = acquire_twin(
        coarse_plan,
        "spectralon",
        out,
        seed=4,
        params=tiny,
        options=AcquireOptions(resume=True, progress=False),
    )
    assert r["acquired"] == 1
    with Session.open(out) as s:
        again = s.captures()[5]
        assert again.checksums[0].startswith("xxh3-128:")
        assert s.verified_captures() == {r.capture for r in recs}


def _snapshot(root):
    """Every file under ``root`` with its size and modification time."""
    return {
        str(p.relative_to(root)): (p.stat().st_size, p.stat().st_mtime_ns)
        for p in sorted(root.rglob("*"))
        if p.is_file()
    }


def test_reading_and_checking_a_session_write_nothing_in_its_folder(coarse_plan, tiny, tmp_path):
    """A session on a read-only mount or in an archive must read and check as it does at
    home: no journal -wal or -shm file, no lock or owner file, nothing changed.
    """
    from robogonio.acquire.repair import check_session
    from robogonio.acquire.session import journal_text, journaled_captures
    from robogonio.cli import main

    out = tmp_path / "s"
    opts = AcquireOptions(progress=False)
    acquire_twin(coarse_plan, "spectralon", out, seed=1, params=tiny, options=opts)
    (out / "session.lock").unlink()  # as copied from another machine
    before = _snapshot(out)
    with Session.open(out) as s:
        n = len(s.captures())
        assert s.verified_captures() == set(range(n))
    assert journaled_captures(out) == n and "spectralon" in journal_text(out, "session.json")
    assert check_session(out).ok
    assert main(["session", "check", str(out)]) == 0
    assert _snapshot(out) == before
    # While a writer holds the session, a reader still reads it, and check names the writer.
    with Session.open(out, write=True):
        assert journaled_captures(out) == n
        assert any("being written" in line for line in check_session(out).lines())


@pytest.mark.parametrize("shape", [(300, 260, 3), (90, 70, 6), (130, 90)])
def test_a_frames_window_is_read_once_decoded_in_part_and_verified(shape, tmp_path):
    import tifffile

    from robogonio.acquire.session import (
        SessionDamaged,
        read_image,
        read_verified_window,
        write_image_atomic,
    )

    img = np.random.default_rng(1).integers(0, 16000, shape).astype(np.uint16)
    path = tmp_path / "f.tiff"
    sha = write_image_atomic(path, img)
    whole = read_image(path)
    for rows, cols in [
        (slice(40, 77), slice(10, 50)),
        (slice(0, None), slice(None)),
        (slice(shape[0] - 3, shape[0]), slice(1, 2)),
        (slice(24, 26), slice(3, 9)),
    ]:
        np.testing.assert_array_equal(read_verified_window(path, (rows, cols), sha),
                                      whole[rows, cols])  # fmt: skip
    with pytest.raises(SessionDamaged, match="fails its checksum"):
        read_verified_window(path, (slice(0, 5), slice(0, 5)), "0" * 64)
    data = bytearray(path.read_bytes())
    data[-200] ^= 0xFF  # a flipped byte in a tile's data
    path.write_bytes(bytes(data))
    with pytest.raises(SessionDamaged, match=r"fails its checksum|not a readable frame"):
        read_verified_window(path, (slice(None), slice(None)), sha)  # every tile
    with tifffile.TiffFile(path) as tif:
        assert len(tif.pages) == 1 and tif.pages[0].is_tiled  # one page of C samples, tiled
    first = (slice(0, 5), slice(0, 5))  # the first tile, away from the damage
    np.testing.assert_array_equal(read_verified_window(path, first, sha), whole[first])
    with pytest.raises(SessionDamaged, match="fails its checksum"):  # the whole file's
        read_verified_window(path, (slice(0, 5), slice(0, 5)), sha.split(";")[0])
    with pytest.raises(SessionDamaged, match="is missing"):
        read_verified_window(tmp_path / "none.tiff", (slice(0, 5), slice(0, 5)), sha)


def test_a_frame_whose_tiles_were_swapped_is_refused_where_they_are_read(tmp_path):
    # Two tiles' offsets swapped in the header: each stream still inflates, into the other
    # tile's pixels. Only the tiles' own checksums can tell.
    import struct

    import tifffile

    from robogonio.acquire.session import SessionDamaged, VerifiedFrame, write_image_atomic

    img = np.random.default_rng(5).integers(0, 16000, (200, 200, 3)).astype(np.uint16)
    path = tmp_path / "f.tiff"
    stored = write_image_atomic(path, img)
    data = bytearray(path.read_bytes())
    with tifffile.TiffFile(path) as tif:
        for name in ("TileOffsets", "TileByteCounts"):
            tag = tif.pages[0].tags[name]
            code = {3: "H", 4: "I"}[int(tag.dtype)]  # SHORT or LONG
            v = list(tag.value)
            v[0], v[1] = v[1], v[0]
            data[tag.valueoffset : tag.valueoffset + struct.calcsize(f"<{len(v)}{code}")] = (
                struct.pack(f"<{len(v)}{code}", *v)
            )
    path.write_bytes(bytes(data))
    frame = VerifiedFrame(path, stored)
    far = (slice(130, 200), slice(130, 200))  # tiles untouched
    np.testing.assert_array_equal(frame.window(far), img[far])
    with pytest.raises(SessionDamaged, match="tile 0 fails its checksum"):
        frame.window((slice(0, 10), slice(0, 10)))


@pytest.mark.parametrize("byteorder", ["<", ">"])
def test_tiles_decode_as_tifffile_reads_them_in_either_byte_order(byteorder, tmp_path):
    import tifffile

    from robogonio.acquire.frames import FRAME_COMPRESSION, VerifiedFrame
    from robogonio.io.checksum import file_checksum

    img = np.random.default_rng(3).integers(0, 65536, (203, 141, 3)).astype(np.uint16)
    img[:40] = np.arange(141, dtype=np.uint16)[:, None] * 400  # wraps in the predictor
    path = tmp_path / "f.tiff"
    tifffile.imwrite(path, img, byteorder=byteorder, **FRAME_COMPRESSION)
    frame = VerifiedFrame(path, file_checksum(path))
    for window in [(slice(0, 203), slice(0, 141)), (slice(60, 131), slice(63, 140))]:
        np.testing.assert_array_equal(frame.window(window), tifffile.imread(path)[window])


def test_a_window_decodes_only_the_tiles_it_crosses(tmp_path):
    # A tile far from the window is destroyed (its checksum then taken anew): a window
    # away from it still reads, one over it is refused as damaged. A frame decoded whole
    # would fail both.
    import hashlib

    import tifffile

    from robogonio.acquire.session import SessionDamaged, VerifiedFrame, write_image_atomic

    img = np.random.default_rng(2).integers(0, 16000, (300, 400, 3)).astype(np.uint16)
    path = tmp_path / "f.tiff"
    write_image_atomic(path, img)
    with tifffile.TiffFile(path) as tif:
        page = tif.pages[0]
        assert page.is_tiled  # how frames are stored
        last = len(page.dataoffsets) - 1  # the bottom right tile
        start, count = page.dataoffsets[last], page.databytecounts[last]
    data = bytearray(path.read_bytes())
    data[start : start + count] = bytes(count)
    path.write_bytes(bytes(data))
    frame = VerifiedFrame(path, hashlib.sha256(bytes(data)).hexdigest())
    near = (slice(10, 120), slice(20, 150))
    np.testing.assert_array_equal(frame.window(near), img[near])
    np.testing.assert_array_equal(frame.window(near), img[near])  # its tiles, kept
    with pytest.raises(SessionDamaged, match="not a readable frame"):
        frame.window((slice(290, 300), slice(390, 400)))
    with pytest.raises(SessionDamaged, match="not a frame of this session's camera"):
        frame.window((slice(250, 310), slice(0, 10)))  # a frame smaller than the window
    # A window over the destroyed tile, whose disk does not reach it (the tile holds only
    # the window's corner): the disk's pixels read, the tile is not decoded.
    corner = (slice(200, 300), slice(300, 400))
    yy, xx = np.mgrid[0:100, 0:100]
    disk = (yy - 40) ** 2 + (xx - 40) ** 2 < 35**2  # rows and columns under 75
    np.testing.assert_array_equal(frame.window(corner, disk)[disk], img[corner][disk])
    with pytest.raises(SessionDamaged, match="not a readable frame"):
        frame.window(corner)
    with pytest.raises(SessionDamaged, match="not a readable frame"):
        frame.window(corner, np.ones((100, 100), bool))
