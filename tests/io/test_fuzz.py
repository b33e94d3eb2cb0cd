"""Property-based fuzzing of the file readers: whatever the bytes, a reader returns what it
promises or raises ``ValueError`` (which the command line turns into exit 2 and one line);
never another exception, never a silently wrong value.
"""

import json

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from robogonio.acquire.session import SessionDamaged, open_image
from robogonio.config import load_config
from robogonio.io.calibration import read_calibration
from robogonio.io.merl import FILE_BYTES, MERL_SHAPE, read_merl
from robogonio.io.samples import read_samples

FUZZ = settings(
    max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
#: A whole MERL file (35 MB) is written and read per example: fewer of them.
FUZZ_MERL = settings(FUZZ, max_examples=20)
CSV_HEAD = "theta_i_deg,phi_i_deg,theta_o_deg,phi_o_deg,r,g,b"
cells = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True).map(repr),
    st.integers(-(10**9), 10**9).map(str),
    st.sampled_from(["", " ", "nan", "inf", "-inf", "x", "1e400", "0x10", '"', "1,2"]),
    st.text(max_size=8),
)


@FUZZ
@given(rows=st.lists(st.lists(cells, min_size=0, max_size=9), max_size=6))
def test_samples_csv(tmp_path, rows):
    p = tmp_path / "s.csv"
    p.write_text(CSV_HEAD + "\n" + "\n".join(",".join(r) for r in rows) + "\n")
    try:
        s = read_samples(p)
    except ValueError:
        return
    theta = np.degrees(np.arccos(np.clip(np.concatenate([s.wi[:, 2], s.wo[:, 2]]), -1, 1)))
    assert (theta <= 90 + 1e-9).all()
    assert np.isfinite(s.values[s.valid]).all() and (s.values[s.valid] >= 0).all()


@FUZZ
@given(data=st.binary(max_size=600))
def test_samples_csv_bytes(tmp_path, data):
    p = tmp_path / "s.csv"
    p.write_bytes(data)
    try:
        read_samples(p)
    except ValueError:
        pass


json_values = st.recursive(
    st.none() | st.booleans() | st.floats() | st.integers() | st.text(max_size=6),
    lambda inner: (
        st.lists(inner, max_size=5) | st.dictionaries(st.text(max_size=6), inner, max_size=5)
    ),
    max_leaves=30,
)
calibration_keys = st.sampled_from(
    [
        "K",
        "distortion",
        "cam2flange",
        "sample2base",
        "bulbs_sample_mm",
        "stop_cam2sample",
        "stop_cam2sample_plan_digest",
        "stop_pose_cov",
        "sources",
    ]
)


@FUZZ
@given(doc=st.one_of(json_values, st.dictionaries(calibration_keys, json_values, max_size=4)))
def test_calibration_json(tmp_path, doc):
    p = tmp_path / "c.json"
    p.write_text(json.dumps(doc))
    try:
        cal = read_calibration(p)
    except ValueError:
        return
    if cal.K is not None:
        assert cal.K[0, 0] > 0 and cal.K[1, 1] > 0


@FUZZ
@given(data=st.binary(max_size=300))
def test_calibration_json_bytes(tmp_path, data):
    p = tmp_path / "c.json"
    p.write_bytes(data)
    try:
        read_calibration(p)
    except ValueError:
        pass


toml_values = st.one_of(
    st.integers(-(10**6), 10**6).map(str),
    st.floats(allow_nan=True).map(repr),
    st.sampled_from(['"x"', "true", "[1, 2]", "[]", '"per-light"', "-1", "0", "1e9"]),
)
toml_keys = st.sampled_from(
    [
        "hemisphere.radius_mm",
        "hemisphere.step_elevation_deg",
        "lights.count",
        "lights.radius_mm",
        "camera.width_px",
        "camera.fx_px",
        "robot.speed_fraction",
        "schedule.order",
        "capture.exposure_s",
        "safety.margin_mm",
        "nothing.here",
        "hemisphere.bogus",
    ]
)


@FUZZ
@given(items=st.dictionaries(toml_keys, toml_values, max_size=4))
def test_rig_toml(tmp_path, items):
    sections: dict = {}
    for key, value in items.items():
        sec, name = key.split(".")
        sections.setdefault(sec, []).append(f"{name} = {value}")
    text = "\n".join(f"[{s}]\n" + "\n".join(v) for s, v in sections.items())
    p = tmp_path / "rig.toml"
    p.write_text(text)
    try:
        load_config(p)
    except ValueError:
        pass


@FUZZ
@given(size=st.integers(0, 40), head=st.lists(st.integers(-5, 200), min_size=3, max_size=3))
def test_merl_headers_and_sizes(tmp_path, size, head):
    p = tmp_path / "m.binary"
    p.write_bytes(np.array(head, "<i4").tobytes()[: min(size, 12)] + bytes(max(0, size - 12)))
    with pytest.raises(ValueError):
        read_merl(p)


@FUZZ_MERL
@given(
    values=st.lists(
        st.floats(allow_nan=True, allow_infinity=True, width=64), min_size=1, max_size=5
    )
)
def test_merl_values(tmp_path, values):
    p = tmp_path / "m.binary"
    data = np.full(3 * 90 * 90 * 180, 1.0)
    data[: len(values)] = values
    p.write_bytes(np.array(MERL_SHAPE, "<i4").tobytes() + data.astype("<f8").tobytes())
    assert p.stat().st_size == FILE_BYTES
    try:
        cube = read_merl(p)
    except ValueError:
        return
    assert not np.isinf(cube).any()


@FUZZ
@given(data=st.binary(max_size=400), cut=st.integers(0, 2000))
def test_frames(tmp_path, data, cut):
    import tifffile

    p = tmp_path / "f.tiff"
    tifffile.imwrite(p, np.zeros((20, 30, 3), np.uint16))
    _damaged_or_whole(p, data, cut)


def _damaged_or_whole(p, data, cut):
    """A frame file cut at ``cut`` and followed by ``data`` is refused as damaged, or what
    opens can be read whole.
    """
    raw = p.read_bytes()
    p.write_bytes(raw[: cut % (len(raw) + 1)] + data)
    try:
        img = open_image(p)
    except SessionDamaged:
        return
    assert int(np.asarray(img, np.int64).sum()) >= 0


@FUZZ
@given(data=st.binary(max_size=400), cut=st.integers(0, 4000))
def test_compressed_frames(tmp_path, data, cut):
    from robogonio.acquire.session import write_image_atomic

    p = tmp_path / "f.tiff"
    g = np.random.default_rng(0)
    write_image_atomic(p, g.integers(0, 16000, (20, 30, 3)).astype(np.uint16))
    _damaged_or_whole(p, data, cut)


@FUZZ
@given(flips=st.lists(st.tuples(st.integers(0, 10**6), st.integers(1, 255)), max_size=6),
       rows=st.tuples(st.integers(0, 149), st.integers(1, 150)),
       cols=st.tuples(st.integers(0, 199), st.integers(1, 200)))  # fmt: skip
def test_a_damaged_tiled_frame_is_refused_or_read_by_windows(tmp_path, flips, rows, cols):
    # Bytes changed after the checksum was taken anew (so it passes): a window is refused as
    # damaged, or comes out with the window's shape, as it always must.
    from robogonio.acquire.session import VerifiedFrame, write_image_atomic
    from robogonio.io.checksum import checksum

    p = tmp_path / "f.tiff"
    g = np.random.default_rng(0)
    write_image_atomic(p, g.integers(0, 16000, (150, 200, 3)).astype(np.uint16))
    raw = bytearray(p.read_bytes())
    for at, x in flips:
        raw[at % len(raw)] ^= x
    p.write_bytes(bytes(raw))
    window = (slice(min(rows), max(rows)), slice(min(cols), max(cols)))
    try:
        out = VerifiedFrame(p, checksum(bytes(raw))).window(window)
    except SessionDamaged:
        return
    assert out.shape[:2] == (max(rows) - min(rows), max(cols) - min(cols))


@FUZZ
@given(flips=st.lists(st.tuples(st.integers(0, 10**6), st.integers(1, 255)), min_size=1,
                      max_size=4),
       rows=st.tuples(st.integers(0, 149), st.integers(1, 150)),
       cols=st.tuples(st.integers(0, 199), st.integers(1, 200)))  # fmt: skip
def test_a_damaged_frame_read_by_tiles_is_refused_or_exact(tmp_path, flips, rows, cols):
    # Bytes changed after the frame was journaled (its checksum with its tiles' part kept):
    # a window read tile by tile is refused as damaged, or holds exactly the pixels taken.
    from robogonio.acquire.session import VerifiedFrame, write_image_atomic

    p = tmp_path / "f.tiff"
    img = np.random.default_rng(0).integers(0, 16000, (150, 200, 3)).astype(np.uint16)
    stored = write_image_atomic(p, img)
    raw = bytearray(p.read_bytes())
    for at, x in flips:
        raw[at % len(raw)] ^= x
    p.write_bytes(bytes(raw))
    window = (slice(min(rows), max(rows)), slice(min(cols), max(cols)))
    try:
        out = VerifiedFrame(p, stored).window(window)
    except SessionDamaged:
        return
    np.testing.assert_array_equal(out, img[window])
