"""Checks of studies/cpu_round_trip.py: the probe builds and measures where a C compiler and two
CPUs are present, says why not where it cannot, and refuses bad arguments by name."""

from __future__ import annotations

import importlib.util
import math
import os
from pathlib import Path

import pytest

SCRIPT = Path(__file__).resolve().parents[2] / "studies" / "cpu_round_trip.py"
spec = importlib.util.spec_from_file_location("cpu_round_trip", SCRIPT)
crt = importlib.util.module_from_spec(spec)
spec.loader.exec_module(crt)

TWO_CPUS = len(os.sched_getaffinity(0)) >= 2


@pytest.mark.skipif(not TWO_CPUS, reason="needs two CPUs")
def test_the_probe_measures_a_round_trip(tmp_path, monkeypatch):
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    binary, why = crt.probe_binary()
    if binary is None:
        pytest.skip(why)
    out = crt.cpu_round_trip(rounds=2000)
    assert out["available"] and out["batches"] == crt.BATCHES
    # one bounce is at least two memory operations and, on any host, far below a millisecond
    # (a descheduled spinner on a loaded host can cost a time slice, so the bound is loose)
    lo, med = out["round_trip_ns_min"], out["round_trip_ns_median"]
    assert math.isfinite(med) and 1.0 < lo <= med < 1e6
    assert binary.parent == tmp_path / "cohesion-sa"  # compiled once into the cache
    assert crt.probe_binary() == (binary, "")


def test_without_a_compiler_the_figure_is_unavailable_with_the_reason(tmp_path, monkeypatch):
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    monkeypatch.setenv("CC", "")
    monkeypatch.setattr(crt.shutil, "which", lambda name: None)
    assert crt.probe_binary() == (None, "no C compiler (cc, gcc or $CC) found")
    if TWO_CPUS:
        out = crt.cpu_round_trip(rounds=2000)
        assert out["available"] is False and "no C compiler" in out["reason"]


def test_bad_arguments_are_refused_by_name():
    allowed = sorted(os.sched_getaffinity(0))
    with pytest.raises(ValueError, match=r"cpus = \[0, 0\]; allowed: two distinct CPUs"):
        crt.cpu_round_trip([0, 0])
    with pytest.raises(ValueError, match="cpus = "):
        crt.cpu_round_trip([allowed[0], max(allowed) + 1])
    if TWO_CPUS:
        with pytest.raises(ValueError, match="rounds = 10; allowed: an integer >= 100"):
            crt.cpu_round_trip(rounds=10)


def test_a_compiler_given_with_flags_builds_the_probe(tmp_path, monkeypatch):
    gcc = crt.shutil.which("gcc")
    if gcc is None:
        pytest.skip("no gcc")
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    monkeypatch.setenv("CC", f"{gcc} -O1")
    binary, why = crt.probe_binary()
    assert why == "" and binary.is_file()
