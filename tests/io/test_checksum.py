import hashlib

import numpy as np
import pytest

from robogonio.io.checksum import (
    FRAME_CHECKSUM,
    algorithm_of,
    checksum,
    file_checksum,
    file_matches,
    matches,
)


def test_checksums_are_the_published_digests():
    # XXH3-128 of the empty input and SHA-256 of "abc" (FIPS 180-2), as published.
    assert checksum(b"") == "xxh3-128:99aa06d3014798d86001c324468d497f"
    sha = "ba7816bf8f01cfea414140de5dae2223b00361a396177a9cb410ff61f20015ad"
    assert checksum(b"abc", "sha256") == sha == hashlib.sha256(b"abc").hexdigest()
    assert FRAME_CHECKSUM == algorithm_of(checksum(b"x"))


def test_a_stored_checksum_names_its_algorithm():
    sha = hashlib.sha256(b"frame").hexdigest()
    assert algorithm_of(sha) == "sha256"  # a session taken before: bare hex
    assert algorithm_of("sha256:" + sha) == "sha256"
    assert algorithm_of(checksum(b"frame")) == "xxh3-128"
    for bad in ("", "xxh3-128:abc", "md5:" + "0" * 32, sha[:-1], sha.upper(), None, 7):
        with pytest.raises(ValueError):
            algorithm_of(bad)


@pytest.mark.parametrize("algorithm", ["xxh3-128", "sha256"])
def test_a_changed_byte_fails_its_checksum(tmp_path, algorithm):
    data = bytearray(range(256)) * 5000
    stored = checksum(bytes(data), algorithm)
    path = tmp_path / "f"
    path.write_bytes(bytes(data))
    assert file_checksum(path, algorithm) == stored  # read in blocks: the same digest
    assert matches(bytes(data), stored) and file_matches(path, stored)
    for at in (0, len(data) // 2, len(data) - 1):
        changed = bytearray(data)
        changed[at] ^= 1
        path.write_bytes(bytes(changed))
        assert not matches(bytes(changed), stored)
        assert not file_matches(path, stored)
    path.write_bytes(bytes(data[:-1]))  # truncated
    assert not file_matches(path, stored)
    assert not file_matches(tmp_path / "missing", stored)
    assert not matches(bytes(data), "not a checksum")


def test_tile_checksums_are_each_tiles_pixels_in_tiff_order():
    import xxhash

    from robogonio.io.checksum import tile_checksums

    img = np.random.default_rng(0).integers(0, 65536, (130, 100, 3)).astype(np.uint16)
    sums = np.frombuffer(tile_checksums(img, (64, 64)), "<u8")
    assert len(sums) == 3 * 2  # rows of tiles, then columns; edge tiles cut to the frame
    edge = np.ascontiguousarray(img[128:130, 64:100]).astype("<u2").tobytes()
    assert sums[5] == xxhash.xxh3_64_intdigest(edge)
    assert sums[1] == xxhash.xxh3_64_intdigest(np.ascontiguousarray(img[0:64, 64:100]).tobytes())
    swapped = img.astype(">u2")  # the same pixels in the other byte order
    assert tile_checksums(swapped, (64, 64)) == tile_checksums(img, (64, 64))


def test_a_checksum_with_its_tiles_part():
    from robogonio.io.checksum import tile_layout, tiles_part, with_tiles

    whole, layout = checksum(b"frame"), tile_layout((676, 844, 3), np.uint16, (64, 64))
    assert layout == b"676x844x3:u2:64x64"
    stored = with_tiles(whole, b"tile sums", layout)
    assert stored.startswith(whole + ";tiles=") and algorithm_of(stored) == "xxh3-128"
    assert tiles_part(stored) != tiles_part(with_tiles(whole, b"tile sumz", layout))
    other = tile_layout((676, 844, 1), np.uint16, (64, 64))  # the header's channels changed
    assert tiles_part(stored) != tiles_part(with_tiles(whole, b"tile sums", other))
    assert tiles_part(whole) is None
    assert matches(b"frame", stored) and not matches(b"framf", stored)
    for bad in (whole + ";tiles=12", whole + ";tiles=" + "g" * 32):
        with pytest.raises(ValueError):
            tiles_part(bad)
