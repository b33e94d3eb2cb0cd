import json

import pytest

from robogonio.io.atomic import atomic_write, write_json


def test_a_failed_write_leaves_the_old_file_and_no_temporary(tmp_path):
    p = tmp_path / "a.json"
    write_json(p, {"v": 1})
    with pytest.raises(RuntimeError), atomic_write(p, "w") as f:
        f.write('{"v": 2')  # half written when the error comes
        raise RuntimeError("disk full")
    assert json.loads(p.read_text()) == {"v": 1}
    assert [q.name for q in tmp_path.iterdir()] == ["a.json"]
    write_json(p, {"v": 3})
    assert json.loads(p.read_text()) == {"v": 3}
    with pytest.raises(ValueError, match="mode"), atomic_write(p, "r"):
        pass


def test_an_error_names_the_file_asked_for_not_the_temporary_one(tmp_path):
    from robogonio.io.atomic import atomic_write

    target = tmp_path / "no-such-folder" / "x.binary"
    with pytest.raises(FileNotFoundError) as err:
        with atomic_write(target) as f:
            f.write(b"never")
    assert err.value.filename == str(target) and ".tmp" not in str(err.value)
    assert not target.parent.exists()


def test_files_written_together_land_all_or_none(tmp_path):
    """The second of a pair fails as on a full disk: both keep their old contents, no
    temporary file stays, and the error names the file asked for.
    """
    import errno

    from robogonio.io.atomic import write_together

    a, b = tmp_path / "samples.csv", tmp_path / "samples_budget.csv"
    a.write_text("old table")
    b.write_text("old budget")

    def full_disk(p):
        p.write_text("half")
        raise OSError(errno.ENOSPC, "No space left on device", str(p))

    with pytest.raises(OSError) as err:
        write_together({a: lambda p: p.write_text("new table"), b: full_disk})
    assert err.value.errno == errno.ENOSPC and err.value.filename == str(b)
    assert a.read_text() == "old table" and b.read_text() == "old budget"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["samples.csv", "samples_budget.csv"]
    assert write_together(
        {a: lambda p: p.write_text("new table"), b: lambda p: p.write_text("new budget")}
    ) == [a, b]
    assert a.read_text() == "new table" and b.read_text() == "new budget"
