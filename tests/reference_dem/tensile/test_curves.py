"""Curve CSV round trips and line-numbered errors for malformed files."""

import numpy as np
import pytest

from reference_dem.tensile.curves import read_curves, write_curves


def test_round_trip_single_and_replicates(tmp_path):
    rng = np.random.default_rng(0)
    c = np.column_stack([np.linspace(0, 3, 50), rng.normal(5, 1, 50)])
    write_curves(tmp_path / "one.csv", c, meta={"source": "test"})
    back = read_curves(tmp_path / "one.csv")
    assert list(back) == ["0"]
    np.testing.assert_array_equal(back["0"], c)  # repr() of floats round-trips exactly
    reps = {"A": c, "B": c[:10] * 2}
    write_curves(tmp_path / "reps.csv", reps)
    back = read_curves(tmp_path / "reps.csv")
    assert list(back) == ["A", "B"]
    np.testing.assert_array_equal(back["B"], c[:10] * 2)


def test_lab_style_header_and_no_header(tmp_path):
    p = tmp_path / "lab.csv"
    p.write_text("# lab: Suchdol\nDisplacement (mm), Force (N), replicate\n0, 0, r1\n1, 2.5, r1\n")
    assert read_curves(p)["r1"].tolist() == [[0.0, 0.0], [1.0, 2.5]]
    p.write_text("0,0\n0.5,1\n")
    assert read_curves(p)["0"].shape == (2, 2)


@pytest.mark.parametrize(
    "text, match",
    [
        ("displacement_mm,force_N\n0,0\n1,x\n", "line 3: not a number"),
        ("displacement_mm,force_N\n0,0\n1,2,3,4\n", "line 3: 4 fields; expected 2"),
        ("displacement_m,force_N\n0,0\n1,1\n", "line 1: .*must be in mm"),
        ("displacement_mm,force_kN\n0,0\n1,1\n", "line 1: .*must be in N"),
        ("time,force_N\n0,0\n1,1\n", "line 1: column 'time' should be 'displacement'"),
        ("displacement_mm,force_N,replicate\n0,0,a\n1,inf,a\n", "line 3: non-finite"),
        ("displacement_mm,force_N,replicate\n0,0,a\n1,1,\n", "line 3: empty replicate"),
        ("# nothing\n", "no data lines"),
        ("displacement_mm,force_N,replicate\n0,0,a\n1,1,b\n", "replicate 'a' has 1 point"),
    ],
)
def test_malformed_files_name_the_line(tmp_path, text, match):
    p = tmp_path / "bad.csv"
    p.write_text(text)
    with pytest.raises(ValueError, match=match):
        read_curves(p)


def test_missing_file_and_bad_curve(tmp_path):
    with pytest.raises(FileNotFoundError, match="not found"):
        read_curves(tmp_path / "nope.csv")
    with pytest.raises(ValueError, match="shape"):
        write_curves(tmp_path / "x.csv", np.zeros((3, 3)))
