"""``cohesion-sa run`` / ``status`` on a small study file."""

import json
import subprocess
import sys
import textwrap

import pandas as pd

from cohesion_sa.cli import main

STUDY = """
[model]
name = "sobol_g"
config = { a = [0.0, 1.0, 9.0] }
[space]
preset = "model"
[design]
scheme = "sobol_qmc"
size = 8
seed = 2
[run]
backend = "serial"
[store]
path = "runs"
"""


def _study(tmp_path, text=STUDY):
    p = tmp_path / "g.toml"
    p.write_text(textwrap.dedent(text))
    return p


def _json(capsys):
    return json.loads(capsys.readouterr().out)


def test_run_then_status_then_rerun(tmp_path, capsys):
    p = _study(tmp_path)
    assert main(["status", str(p), "--json"]) == 0
    assert _json(capsys) == {"study": "g", "store": str(tmp_path / "runs"), "total": 8,
                             "done": 0, "failed": 0, "missing": 8}
    assert main(["run", str(p), "--no-progress", "--json"]) == 0
    first = _json(capsys)
    assert (first["total"], first["computed"], first["cached"], first["failed"]) == (8, 8, 0, 0)
    table = pd.read_parquet(first["table"])
    assert list(table.columns[:5]) == ["point", "replicate", "x1", "x2", "x3"]
    assert len(table) == 8 and (table.status == "ok").all()
    assert main(["status", str(p)]) == 0
    assert capsys.readouterr().out.startswith("g: 8 done, 0 failed, 0 missing of 8 runs")
    # rerun with local worker processes: everything is reused, nothing recomputed
    assert main(["run", str(p), "--no-progress", "--backend", "local", "-w", "2"]) == 0
    assert capsys.readouterr().out.startswith("g: 8 runs (8 reused, 0 computed), 8 ok, 0 failed")


def test_malformed_study_gives_one_error_line(tmp_path, capsys):
    p = _study(tmp_path, STUDY.replace("size = 8", "size = 0"))
    assert main(["run", str(p), "--no-progress"]) == 2
    err = capsys.readouterr().err
    assert err == f"error: {p}: [design] size = 0: must be >= 1\n"
    assert main(["status", str(tmp_path / "absent.toml")]) == 2
    assert "absent.toml" in capsys.readouterr().err


def test_cli_in_a_fresh_process(tmp_path):
    p = _study(tmp_path)
    code = "import sys; from cohesion_sa.cli import main; sys.exit(main(sys.argv[1:]))"
    out = subprocess.run([sys.executable, "-c", code, "status", str(p), "--json"],
                         capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    assert json.loads(out.stdout)["missing"] == 8
