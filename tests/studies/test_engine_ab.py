"""Checks of studies/engine_ab.py: an old engine is installed once under a name of its own (from
a directory or a git revision), bad arguments are refused by name, and (slow: it compiles a
copy of the engine) the comparison of HEAD with itself on a clean tree is bit for bit."""

from __future__ import annotations

import importlib.util
import json
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
SCRIPT = ROOT / "studies" / "engine_ab.py"
spec = importlib.util.spec_from_file_location("engine_ab", SCRIPT)
ab = importlib.util.module_from_spec(spec)
spec.loader.exec_module(ab)


def _fake_engine(tmp_path, text="VALUE = 1\n"):
    pkg = tmp_path / "checkout" / "reference_dem"
    pkg.mkdir(parents=True)
    (pkg / "__init__.py").write_text(text)
    (pkg / "__pycache__").mkdir()
    (pkg / "__pycache__" / "stale.nbi").write_text("not copied")
    return pkg.parent


def test_an_old_engine_from_a_directory_is_installed_once_under_its_digest(tmp_path, monkeypatch):
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "cache"))
    checkout = _fake_engine(tmp_path)
    name = ab.old_engine(None, checkout)
    dest = tmp_path / "cache" / "cohesion-sa" / "engine_ab" / name
    assert name.startswith("reference_dem_ab_")
    assert (dest / "__init__.py").read_text() == "VALUE = 1\n"
    assert not (dest / "__pycache__").exists()  # the old numba cache stays behind
    assert ab.old_engine(None, checkout) == name  # same sources: the same installed copy
    (checkout / "reference_dem" / "__init__.py").write_text("VALUE = 2\n")
    assert ab.old_engine(None, checkout) != name  # changed sources: a copy of their own


def test_a_directory_without_the_engine_is_refused_by_name(tmp_path, monkeypatch):
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "cache"))
    with pytest.raises(ValueError, match=r"--old-dir = .*no reference_dem/__init__.py"):
        ab.old_engine(None, tmp_path)


def test_an_unknown_revision_is_refused_by_name(tmp_path, monkeypatch):
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "cache"))
    with pytest.raises(ValueError, match=r"--old-rev = 'no-such-rev-20': git archive failed"):
        ab.old_engine("no-such-rev-20", None)


def test_a_revision_is_installed_as_its_engine(tmp_path, monkeypatch):
    if subprocess.run(["git", "-C", str(ROOT), "rev-parse", "HEAD"],
                      capture_output=True).returncode != 0:
        pytest.skip("not a git checkout")
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "cache"))
    name = ab.old_engine("HEAD", None)
    dest = tmp_path / "cache" / "cohesion-sa" / "engine_ab" / name
    head = subprocess.run(["git", "-C", str(ROOT), "show", "HEAD:reference_dem/bondforce.py"],
                          capture_output=True, check=True).stdout
    assert (dest / "bondforce.py").read_bytes() == head


@pytest.mark.parametrize("args, what", [(["--rounds", "0"], "--rounds = 0"),
                                        (["--steps", "-1"], "--steps = -1"),
                                        (["--warmup", "-5"], "--warmup = -5"),
                                        (["--cases", "2k"], "--cases = '2k'")])
def test_bad_arguments_are_refused_by_name(args, what, capsys):
    with pytest.raises(SystemExit):
        ab.main(args)
    assert what in capsys.readouterr().err


@pytest.mark.slow
def test_head_against_itself_is_bit_identical(tmp_path, monkeypatch, capsys):
    if subprocess.run(["git", "-C", str(ROOT), "diff", "--quiet", "HEAD", "--", "reference_dem"]
                      ).returncode != 0:
        pytest.skip("the working tree's engine differs from HEAD")
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "cache"))
    assert ab.main(["--rounds", "2", "--steps", "20", "--warmup", "10"]) == 0
    out = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert out["bit_identical"] and out["case"] == "N2000" and out["rounds"] == 2
    assert out["old_us_median"] > 0 and out["new_us_median"] > 0
