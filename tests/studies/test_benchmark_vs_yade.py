"""Checks of studies/benchmark_vs_yade.py: the set-up both codes share, the peer-file readers,
the matched bond law and the no-YADE fallback (end to end on a tiny chain of spheres)."""

from __future__ import annotations

import importlib.util
import json
import math
from pathlib import Path

import numpy as np
import pytest

from reference_dem import write_packing

SCRIPT = Path(__file__).resolve().parents[2] / "studies" / "benchmark_vs_yade.py"
spec = importlib.util.spec_from_file_location("benchmark_vs_yade", SCRIPT)
bvy = importlib.util.module_from_spec(spec)
spec.loader.exec_module(bvy)


def chain(n=10, seed=1):
    """n spheres on the x axis, neighbours 2 % of r_i + r_j apart (bonded at f_ac = 0.05),
    radii uniform in 0.8-1.2 mm: n - 1 bonds."""
    rng = np.random.default_rng(seed)
    r = rng.uniform(0.8e-3, 1.2e-3, n)
    x = np.concatenate([[0.0], np.cumsum(1.02 * (r[1:] + r[:-1]))])
    return np.column_stack([x, np.zeros(n), np.zeros(n)]), r


@pytest.fixture
def peers(tmp_path):
    """A peers folder with the chain packing as N10 and a README table row for 10 spheres."""
    pos, r = chain()
    (tmp_path / "packs").mkdir()
    write_packing(tmp_path / "packs" / "N10.spheres", pos, r)
    (tmp_path / "README.md").write_text(
        "| code | N | threads | bonds | inter | all | steps | wall | us | p-steps/s | x |\n"
        "|---|---|---|---|---|---|---|---|---|---|---|\n"
        "| YADE 2023.02a, bonded | 10 | OpenMP 2 | 9 | 9 | 9 | 5 | 1 | 1 | 9.0e+05 | 1 |\n"
        "| YADE 2023.02a, bonded | 10 | OpenMP 1 | 9 | 9 | 9 | 5 | 1 | 1 | 1.25e+06 | 1 |\n"
    )
    return tmp_path


def test_yade_default_dt_matches_yades_own_value():
    # 0.5 r_min sqrt(rho/E) for r_min = 0.8003 mm; YADE wrote dt=3.25699e-06 in its curve
    # file for this packing (6 digits printed: tolerance 2e-6 relative)
    r = np.array([0.0008003, 0.0011])
    assert bvy.yade_default_dt(r) == pytest.approx(3.25699e-06, rel=2e-6)


def test_grips_follow_yades_rule():
    x = np.linspace(0.0, 1.0, 101)  # centres' span 1: left x < 0.1, right x > 0.9
    left, right = bvy.grips(x)
    assert left.sum() == 10 and right.sum() == 10
    assert x[left].max() < 0.1 and x[right].min() > 0.9


def test_peer_table_rates_reads_the_one_thread_rows(peers, tmp_path):
    assert bvy.peer_table_rates(peers / "README.md") == {10: 1.25e6}
    bad = tmp_path / "empty.md"
    bad.write_text("no table here\n")
    with pytest.raises(ValueError, match="OpenMP 1"):
        bvy.peer_table_rates(bad)


def test_read_yade_curve_converts_to_mm_and_names_bad_lines(tmp_path):
    f = tmp_path / "c.csv"
    f.write_text("# yade_tensile.py MODE=curve N=10 V=0.05 dt=3.25e-06 DAMP=0\n"
                 "iter,time_s,displacement_m,n_bonds,force_N,n_interactions\n"
                 "101,3e-4,1.5e-05,9,0.25,9\n201,6e-4,3.0e-05,9,0.5,9\n")
    curve, dt = bvy.read_yade_curve(f)
    assert dt == 3.25e-06
    np.testing.assert_allclose(curve, [[0.015, 0.25], [0.030, 0.5]])
    f.write_text("iter,displacement_m,force_N\n1,1e-5,0.1\n2,oops,0.2\n")
    with pytest.raises(ValueError, match=r"c\.csv:3"):
        bvy.read_yade_curve(f)


def test_relative_differences():
    a = {"F_max_N": 11.0, "u_peak_mm": 1.0, "stiffness_N_per_mm": math.nan, "energy_J": 2.0}
    b = {"F_max_N": 10.0, "u_peak_mm": 2.0, "stiffness_N_per_mm": 1.0, "energy_J": 0.0}
    d = bvy.relative_differences(a, b)
    assert d["F_max_N"] == pytest.approx(0.1) and d["u_peak_mm"] == pytest.approx(-0.5)
    assert d["stiffness_N_per_mm"] is None and d["energy_J"] is None


def test_matched_variant_has_yades_bond_forces(peers):
    pack = peers / "packs" / "N10.spheres"
    pos, r = chain()
    own, _ = bvy.build_ours(pack, "own", None)
    sim, right = bvy.build_ours(pack, "matched", 3e-6)
    assert sim.n_bonds == own.n_bonds == 9
    assert not sim.bond_params.moments and sim.contact.restitution == 1.0
    assert right.tolist() == [False] * 9 + [True]
    b = sim.bonds()
    area_ours = np.pi * b.radius**2
    area_yade = np.pi * np.minimum(r[b.i], r[b.j]) ** 2
    # K A and the failure forces equal YADE's NS A_yade, NSL A_yade (float rounding only)
    np.testing.assert_allclose(b.k_n * area_ours, bvy.NS * area_yade, rtol=1e-12)
    np.testing.assert_allclose(b.tau_max * area_ours, bvy.TSL * area_yade, rtol=1e-12)
    # own law: harmonic bond radius, so every area is smaller than YADE's (ratio 2.8-4)
    ratio = area_yade / (np.pi * own.bonds().radius ** 2)
    assert np.all((ratio > 2.7) & (ratio <= 4.0))


def test_without_yade_falls_back_to_the_peer_table(peers, monkeypatch, capsys):
    monkeypatch.setattr(bvy, "find_yade", lambda: None)
    bvy.main(["--cases", "10", "--steps", "5", "--warmup", "1", "--core", "-1",
              "--peers", str(peers), "--curve", "none"])
    out, err = capsys.readouterr()
    assert "yade is not installed" in err and len(err.strip().splitlines()) == 1
    line = json.loads(out.strip())
    assert line["yade_source"].startswith("peer README table")
    assert line["yade_particle_steps_per_s"] == 1.25e6 and line["particles"] == 10
    assert line["ratio_ours_over_yade"] == pytest.approx(
        line["ours_particle_steps_per_s"] / 1.25e6)
    # three rounds by default, each listed; the headline is their median
    assert len(line["rounds"]) == 3
    ours = sorted(r["ours"] for r in line["rounds"])
    assert line["ours_particle_steps_per_s"] == pytest.approx(ours[1])
    assert line["ours_best_particle_steps_per_s"] == pytest.approx(ours[2])


def test_paired_rounds_take_medians_of_rates_and_of_the_rounds_ratios():
    rounds = [{"yade": 1.0e6, "ours": 8.0e6}, {"yade": 0.8e6, "ours": 8.0e6},
              {"yade": 1.2e6, "ours": 6.0e6}]
    h = bvy.paired_rounds(rounds)
    assert h["yade_particle_steps_per_s"] == pytest.approx(1.0e6)
    assert h["ours_particle_steps_per_s"] == pytest.approx(8.0e6)
    # the rounds' ratios are 8, 10 and 5: their median, not the ratio of the medians (8)
    assert h["ratio_ours_over_yade"] == pytest.approx(8.0)
    assert (h["ratio_min"], h["ratio_max"]) == pytest.approx((5.0, 10.0))
    assert h["ratio_of_bests"] == pytest.approx(8.0e6 / 1.2e6)
    rounds[2]["ours"] = 12.0e6  # ratio 10: now the median ratio is 10 while the medians give 8
    assert bvy.paired_rounds(rounds)["ratio_ours_over_yade"] == pytest.approx(10.0)


def test_zero_rounds_are_refused():
    with pytest.raises(SystemExit):
        bvy.main(["--rounds", "0"])


def test_bad_dt_is_refused():
    import argparse

    with pytest.raises(argparse.ArgumentTypeError, match="--dt 'fast'"):
        bvy.parse_dt("fast")
    with pytest.raises(argparse.ArgumentTypeError, match="-1"):
        bvy.parse_dt("-1")


def test_zero_warmup_is_refused_before_yade_runs():
    # YADE's O.run(0) never returns: refuse it instead of hanging
    with pytest.raises(ValueError, match="WARMUP = 0"):
        bvy.run_yade("yade-not-called", Path("x.py"), -1, 1, WARMUP=0)
    with pytest.raises(SystemExit):
        bvy.main(["--warmup", "0"])


@pytest.mark.skipif(bvy.find_yade() is None or not (bvy.PEERS / "yade_tensile.py").is_file(),
                    reason="yade or the peer script yade_tensile.py is not here")
def test_yade_bonds_the_same_pairs(peers):
    # both codes read the same file and bond gap < 0.05 (r_i + r_j): 9 bonds on the chain
    y = bvy.run_yade(bvy.find_yade(), bvy.PEERS / "yade_tensile.py", -1, 120, N=10,
                     PACK=peers / "packs" / "N10.spheres", STEPS=5, WARMUP=1)
    sim, right = bvy.build_ours(peers / "packs" / "N10.spheres", "own", None)
    assert y["n_particles"] == 10 and y["n_bonds_initial"] == sim.n_bonds == 9
    assert y["n_right_grip"] == int(right.sum()) == 1
