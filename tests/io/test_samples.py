import numpy as np
import pytest

from robogonio.io.samples import read_samples


def test_a_table_from_another_instrument_needs_only_angles_and_values(tmp_path):
    p = tmp_path / "other.csv"
    p.write_text(
        "theta_i_deg,phi_i_deg,theta_o_deg,phi_o_deg,r,g,b\n"
        "30,90,45,0,0.1,0.2,0.3\n"
        "0,0,60,-90,0.05,nan,0.07\n"
    )
    s = read_samples(p)
    # Independent construction of the first pair from the spherical angles.
    np.testing.assert_allclose(s.wi[0], [0, np.sin(np.pi / 6), np.cos(np.pi / 6)], atol=1e-12)
    np.testing.assert_allclose(s.wo[0], [np.sin(np.pi / 4), 0, np.cos(np.pi / 4)], atol=1e-12)
    assert s.valid.tolist() == [[True, True, True], [True, False, True]]
    assert (s.capture == -1).all() and (s.rel_unc == 0).all()


def test_bad_tables_name_the_row_and_column(tmp_path):
    p = tmp_path / "bad.csv"
    p.write_text("theta_i_deg,phi_i_deg,theta_o_deg,phi_o_deg,r,g,b\n30,90,45,0,0.1,x,0.3\n")
    with pytest.raises(ValueError, match=r"line 2, column 'g': 'x' is not a number"):
        read_samples(p)
    p.write_text("theta_i_deg,phi_i_deg,theta_o_deg,phi_o_deg,r,g,b\n30,90,45,0,0.1\n")
    with pytest.raises(ValueError, match=r"line 2 has 5 fields, the header 7"):
        read_samples(p)
    p.write_text("theta_i_deg,phi_i_deg,r,g,b\n")
    with pytest.raises(ValueError, match=r"missing column.*theta_o_deg"):
        read_samples(p)


def test_fill_takes_the_minimal_table(tmp_path, capsys):
    from robogonio.cli import main
    from robogonio.io.merl import read_merl

    rng = np.random.default_rng(0)
    rows = ["theta_i_deg,phi_i_deg,theta_o_deg,phi_o_deg,r,g,b"]
    for _ in range(200):
        ti, to = rng.uniform(0, 80, 2)
        pi, po = rng.uniform(-180, 180, 2)
        rows.append(f"{ti},{pi},{to},{po},0.2,0.2,0.2")
    (tmp_path / "s.csv").write_text("\n".join(rows) + "\n")
    out = tmp_path / "b.binary"
    assert main(["fill", str(tmp_path / "s.csv"), "--method", "nearest", "--out", str(out)]) == 0
    cube = read_merl(out)
    assert np.nanmax(np.abs(cube - 0.2)) < 1e-12 and "200 samples" in capsys.readouterr().out


HEAD = "theta_i_deg,phi_i_deg,theta_o_deg,phi_o_deg,r,g,b"
FULL = "capture,stop,light," + HEAD + ",valid_r,valid_g,valid_b,rel_unc_r,rel_unc_g,rel_unc_b"
BAD_TABLES = {
    "theta above 90": (f"{HEAD}\n95,90,45,0,0.1,0.1,0.1\n", r"line 2, column 'theta_i_deg'"),
    "negative theta": (
        f"{HEAD}\n30,90,-5,0,0.1,0.1,0.1\n",
        r"column 'theta_o_deg': -5 .*\[0, 90\]",
    ),
    "phi of 1e6": (f"{HEAD}\n30,1e6,45,0,0.1,0.1,0.1\n", r"column 'phi_i_deg'.*azimuth"),
    "inf marked valid": (f"{FULL}\n0,0,0,30,90,45,0,inf,0.1,0.1,1,1,1,0,0,0\n", r"column 'r'"),
    "nan marked valid": (f"{FULL}\n0,0,0,30,90,45,0,0.1,nan,0.1,1,1,1,0,0,0\n", r"column 'g'"),
    "valid = 7": (f"{FULL}\n0,0,0,30,90,45,0,0.1,0.1,0.1,7,1,1,0,0,0\n", r"'valid_r'.*0 or 1"),
    "capture = 1.5": (f"{FULL}\n1.5,0,0,30,90,45,0,0.1,0.1,0.1,1,1,1,0,0,0\n", r"'capture'"),
    "1e300": (f"{HEAD}\n30,90,45,0,1e300,0.1,0.1\n", r"column 'r'.*BRDF value"),
    "negative uncertainty": (
        f"{FULL}\n0,0,0,30,90,45,0,0.1,0.1,0.1,1,1,1,-1,0,0\n",
        r"'rel_unc_r'",
    ),
    "conflicting duplicates": (
        f"{HEAD}\n30,90,45,0,0.1,0.1,0.1\n30,90,45,0,8.6,0.1,0.1\n",
        r"lines 2 and 3 hold the same directions",
    ),
    "header only": (f"{HEAD}\n", r"no samples"),
    "a column twice": (f"{HEAD},r\n30,90,45,0,0.1,0.1,0.1,0.2\n", r"appear twice"),
    "not text": ("\xff\xfe\x00garbage", r"not a text CSV|missing column"),
}


@pytest.mark.parametrize("case", sorted(BAD_TABLES))
def test_every_bad_value_names_its_line_and_column(case, tmp_path):
    text, message = BAD_TABLES[case]
    p = tmp_path / "bad.csv"
    p.write_bytes(text.encode("latin-1"))
    with pytest.raises(ValueError, match=message):
        read_samples(p)


def test_a_byte_order_mark_and_blank_lines_are_read(tmp_path):
    p = tmp_path / "bom.csv"
    p.write_bytes(("\ufeff" + HEAD + "\n\n30,90,45,0,0.1,0.2,0.3\n\n").encode("utf-8"))
    s = read_samples(p)
    assert len(s) == 1 and s.values[0].tolist() == [0.1, 0.2, 0.3]


def test_a_huge_field_is_an_error_not_a_traceback(tmp_path):
    p = tmp_path / "huge.csv"
    p.write_text(HEAD + "\n" + "1" * 200_000 + ",0,0,0,0,0,0\n")
    with pytest.raises(ValueError, match=r"not a CSV row"):
        read_samples(p)


def test_a_reduced_table_with_a_masked_channel_reads_back(tmp_path):
    # The reduction writes NaN value and uncertainty for a masked channel.
    from robogonio.brdf.samples import Samples
    from robogonio.io.samples import read_samples, write_samples

    wo = np.array([[0, 0.6, 0.8], [0.6, 0, 0.8]])
    s = Samples.from_arrays(
        np.array([[0, 0, 1.0]] * 2),
        wo,
        [[0.1, np.nan, 0.1], [0.1, 0.1, 0.1]],
        valid=[[1, 0, 1], [1, 1, 1]],
        rel_unc=[[0.01, np.nan, 0.01], [0.01] * 3],
    )
    back = read_samples(write_samples(tmp_path / "s.csv", s))
    np.testing.assert_array_equal(back.valid, s.valid)
    np.testing.assert_allclose(back.rel_unc, s.rel_unc)  # NaN where masked
    bad = (tmp_path / "s.csv").read_text().replace("1,1,1,0.01,0.01,0.01", "1,1,1,0.01,nan,0.01")
    (tmp_path / "bad.csv").write_text(bad)
    with pytest.raises(ValueError, match="rel_unc_g"):  # a valid value needs its uncertainty
        read_samples(tmp_path / "bad.csv")


def test_a_table_longer_than_the_limit_is_refused_before_it_is_parsed(tmp_path, monkeypatch):
    import robogonio.io.samples as S

    monkeypatch.setattr(S, "MAX_ROWS", 5)
    head = "theta_i_deg,phi_i_deg,theta_o_deg,phi_o_deg,r,g,b\n"
    rows = [f"30,0,{40 + k},180,0.1,0.1,0.1\n" for k in range(6)]
    (tmp_path / "ok.csv").write_text(head + "".join(rows[:5]))
    assert len(S.read_samples(tmp_path / "ok.csv")) == 5
    (tmp_path / "long.csv").write_text(head + "".join(rows))
    with pytest.raises(ValueError, match="more than 5 samples"):
        S.read_samples(tmp_path / "long.csv")
