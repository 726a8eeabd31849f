"""The ``cohesion-sa tensile`` command and the TensileModel wrapper."""

import json

import pytest

from cohesion_sa.cli import main
from cohesion_sa.dem_model import TensileModel
from cohesion_sa.model import Model


def test_bad_parameter_is_one_line_error(capsys):
    assert main(["tensile", "--config", "quick", "--NSL", "5e5", "--seed", "0"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("error: parameter NSL = 500000.0 kPa") and "\n" not in err
    assert main(["tensile", "--config", "huge"]) == 2
    assert "config = 'huge'" in capsys.readouterr().err


def test_model_protocol_and_refusals():
    m = TensileModel(config="quick")
    assert isinstance(m, Model)
    assert m.name == "dem_tensile" and m.response_names == ("F_max", "energy", "stiffness")
    assert m.config()["config"] == "quick"
    assert json.dumps(m.config())  # JSON-able, part of the store key
    with pytest.raises(ValueError, match="unknown parameter"):
        m.evaluate({"YM": 40, "NS": 1e9, "NSL": 500, "TS": 1e9, "TSL": 500, "XX": 1}, 0)
    with pytest.raises(ValueError, match="config = 'big'"):
        TensileModel(config="big")


@pytest.mark.slow
def test_cli_writes_curve_pictures_and_vtk(tmp_path, capsys):
    out = tmp_path / "run"
    assert main(["tensile", "--config", "quick", "--seed", "0", "--out", str(out), "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["responses"]["F_max"] > 0
    names = {p.name for p in out.iterdir()}
    assert {"curve.csv", "curve.png", "sample.png", "end_bonds.vtu", "peak_particles.vtu"} <= names
