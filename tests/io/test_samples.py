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
    with pytest.raises(ValueError, match=r"row 2, column 'g': 'x' is not a number"):
        read_samples(p)
    p.write_text("theta_i_deg,phi_i_deg,theta_o_deg,phi_o_deg,r,g,b\n30,90,45,0,0.1\n")
    with pytest.raises(ValueError, match=r"row 2, column 'g': nothing"):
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
