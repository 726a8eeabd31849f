"""The diagnose command's path (lab CSV -> library -> diagnosis -> report) with the analytic
family as the library's emulators; the DEM-trained library is exercised by the slow test."""

import json

import numpy as np
import pytest

from cohesion_sa.cli import main
from cohesion_sa.gap import dem_check, dem_rules, directed_dem
from cohesion_sa.gap.pipeline import EmulatorLibrary, calibration_space, diagnose_lab
from reference_dem.tensile.curves import write_curves

from .test_diagnose import FamilyEmulator, lab

B = 41
"""The base :func:`pinned_packings` gives every lab: not 8 (up to session 32 every lab's), so a
block numbered from 8 instead of from the lab's base fails the tests that use it."""


@pytest.fixture
def pinned_packings(monkeypatch):
    """Every lab's packings from :data:`B` on, so that a test of the order of the blocks (the
    check's B..B+9, the refined runs' B+10..B+19, a third block's B+20..B+29) can name them; the
    draw itself: test_a_labs_packings_are_a_window_of_the_model_pool_drawn_from_its_own_data."""
    import cohesion_sa.gap.pipeline as pl

    monkeypatch.setattr(pl, "lab_packing_base", lambda curves, m: B)


@pytest.fixture
def library(tmp_path):
    lib = EmulatorLibrary("analytic", FamilyEmulator(),
                          {"residual": FamilyEmulator("residual"),
                           "rounding": FamilyEmulator("rounding")})
    return lib.save(tmp_path / "lib.joblib")


def test_diagnose_command_reads_a_lab_file_and_writes_its_report(tmp_path, library, capsys):
    case = write_curves(tmp_path / "case.csv", lab(7, c=0.25))
    rc = main(["diagnose", str(case), "--library", str(library), "--no-confirm",
               "--out", str(tmp_path / "report"), "--json"])
    assert rc == 0
    result = json.loads(capsys.readouterr().out)
    assert result["verdict"] == "explained" and result["best"] == "residual"
    assert (tmp_path / "report" / "overlay.png").stat().st_size > 10_000
    assert json.loads((tmp_path / "report" / "diagnosis.json").read_text())["best"] == "residual"
    report = (tmp_path / "report" / "report.md").read_text()
    assert "| log_ductility | softening |" in report and "| residual |" in report
    # --effects restricts the library: without the true effect the answer is "unexplained"
    rc = main(["diagnose", str(case), "--library", str(library), "--no-confirm",
               "--effects", "rounding", "--out", str(tmp_path / "r2"), "--json"])
    assert rc == 0
    assert json.loads(capsys.readouterr().out)["verdict"] == "unexplained"


def test_diagnose_command_prints_a_summary(tmp_path, library, capsys):
    case = write_curves(tmp_path / "case.csv", lab(7, c=0.25))
    assert main(["diagnose", str(case), "--library", str(library), "--no-confirm",
                 "--out", str(tmp_path / "report")]) == 0
    out = capsys.readouterr().out
    assert out.startswith("verdict: explained (residual)")
    assert "softening (log_ductility)" in out
    assert "residual" in out and "LR" in out and "report.md" in out


def test_bad_inputs_are_one_clear_line(tmp_path, library, capsys):
    case = write_curves(tmp_path / "case.csv", lab(7))
    assert main(["diagnose", str(case), "--library", str(library), "--no-confirm",
                 "--effects", "gravity"]) == 2
    assert "not in the emulator library" in capsys.readouterr().err
    assert main(["diagnose", str(case), "--library", str(tmp_path / "none.joblib"),
                 "--no-build-library"]) == 2
    assert "does not exist" in capsys.readouterr().err
    bad = tmp_path / "bad.csv"
    bad.write_text("displacement_mm,force_N,replicate\n0,0,a\n0.1,x,a\n")
    assert main(["diagnose", str(bad), "--library", str(library), "--no-confirm"]) == 2
    assert "line 3" in capsys.readouterr().err
    assert main(["diagnose", str(case), "--library", str(library), "--no-confirm",
                 "--features", "log_F_max,peak_force"]) == 2
    err = capsys.readouterr().err
    assert "unknown 'peak_force'" in err and "log_ductility" in err
    # a level correction is a step of building a library: an existing one is not rebuilt
    assert main(["diagnose", str(case), "--library", str(library), "--no-confirm",
                 "--level-runs", "50"]) == 2
    err = capsys.readouterr().err
    assert "--level-runs 50 applies to a new library" in err and "not level-corrected" in err


def test_the_diagnose_command_runs_the_configuration_the_blind_checks_score(tmp_path, library,
                                                                         monkeypatch, capsys):
    """A new library is level-corrected on 100 runs a model (shifted, not refitted) and a "no
    gap" gets the directed test deciding, unless asked otherwise; an existing library is used
    as it was built."""
    import cohesion_sa.gap.pipeline as pl

    seen = []

    def build(config, effects, **kw):
        seen.append(("build", kw["level_runs"], kw["level_refit"]))
        return EmulatorLibrary("analytic", FamilyEmulator(),
                               {"residual": FamilyEmulator("residual")})

    def run(lab_path, lib, **kw):
        seen.append(("diagnose", kw["directed"], lib.level_runs))
        return {"summary": "verdict: no_gap"}

    monkeypatch.setattr(pl, "build_library", build)
    monkeypatch.setattr(pl, "diagnose_lab", run)
    case = write_curves(tmp_path / "case.csv", lab(7))
    assert main(["diagnose", str(case), "--library", str(tmp_path / "new.joblib")]) == 0
    assert seen == [("build", 100, False), ("diagnose", "decide", 0)]
    assert (tmp_path / "new.joblib").is_file()
    seen.clear()
    assert main(["diagnose", str(case), "--library", str(tmp_path / "none.joblib"),
                 "--level-runs", "0", "--directed", "off"]) == 0
    assert seen == [("build", 0, False), ("diagnose", "off", 0)]
    seen.clear()
    assert main(["diagnose", str(case), "--library", str(tmp_path / "refit.joblib"),
                 "--level-refit"]) == 0
    assert seen == [("build", 100, True), ("diagnose", "decide", 0)]
    seen.clear()
    assert main(["diagnose", str(case), "--library", str(tmp_path / "bad.joblib"),
                 "--level-runs", "0", "--level-refit"]) == 2
    assert "--level-refit needs level runs" in capsys.readouterr().err
    assert seen == [] and not (tmp_path / "bad.joblib").exists()
    # the raw library of the fixture: used as it is, no level asked of it
    assert main(["diagnose", str(case), "--library", str(library)]) == 0
    assert seen == [("diagnose", "decide", 0)]
    seen.clear()
    assert main(["diagnose", str(case), "--library", str(library), "--level-refit"]) == 2
    err = capsys.readouterr().err
    assert "--level-refit applies to a new library" in err and "not level-corrected" in err
    assert seen == []


def test_the_python_api_runs_the_configuration_the_command_runs(monkeypatch, tmp_path):
    """``build_library()`` levels a new library on the runs the command asks (shifted, not
    refitted) and ``diagnose_lab()`` lets the directed test decide, as ``cohesion-sa diagnose``
    and studies/blind_check.py do; ``level_runs=0`` builds the raw library."""
    import importlib.util
    import inspect
    import sys
    from pathlib import Path

    import cohesion_sa.gap.level as level
    import cohesion_sa.gap.library as library_mod
    from cohesion_sa.cli.gap import diagnose as diagnose_command
    from cohesion_sa.gap.pipeline import build_library

    seen = []
    monkeypatch.setattr(library_mod, "_train", lambda config, effect, *a: (
        FamilyEmulator(effect), {"runs": 0}))

    def levelled(lib, runs, **kw):
        seen.append((runs, kw["refit"]))
        return lib

    monkeypatch.setattr(level, "level_library", levelled)
    build_library("quick", ("residual",), store=tmp_path)
    assert seen == [(level.LEVEL_RUNS, False)]
    seen.clear()
    build_library("quick", ("residual",), store=tmp_path, level_runs=0)
    assert seen == []
    command = inspect.signature(diagnose_command).parameters["directed"].default
    assert inspect.signature(diagnose_lab).parameters["directed"].default == command == "decide"
    root = Path(__file__).resolve().parents[3]
    spec = importlib.util.spec_from_file_location("_blind_check_defaults",
                                                  root / "studies" / "blind_check.py")
    blind = importlib.util.module_from_spec(spec)
    monkeypatch.setitem(sys.modules, "_blind_check_defaults", blind)
    spec.loader.exec_module(blind)
    assert blind.parser().parse_args([]).directed == "decide"


@pytest.mark.parametrize("runs", [5, 101, -1, 2.5, True])
def test_build_library_refuses_a_level_run_count_outside_its_range(runs, tmp_path):
    from cohesion_sa.gap.pipeline import build_library

    with pytest.raises(ValueError, match=r"level_runs = .*allowed: 0 .* from 10 to 100"):
        build_library("quick", (), store=tmp_path, level_runs=runs)
    assert not any(tmp_path.iterdir())  # refused before any run


@pytest.mark.parametrize("refit, runs", [(True, 0), (1, 100), ("yes", 100)])
def test_build_library_refuses_a_refit_without_level_runs_or_not_a_bool(refit, runs, tmp_path):
    from cohesion_sa.gap.pipeline import build_library

    with pytest.raises(ValueError, match=r"level_refit = .*allowed: True or False, and True "
                                         r"only with level runs"):
        build_library("quick", (), store=tmp_path, level_runs=runs, level_refit=refit)
    assert not any(tmp_path.iterdir())  # refused before any run


def diagnosed_with_level(level, tmp_path, capsys):
    """The diagnose command's JSON for a residual lab, with a library of that ``level`` meta."""
    lib = EmulatorLibrary("analytic", FamilyEmulator(), {"residual": FamilyEmulator("residual")},
                          {"level": level})
    path = lib.save(tmp_path / "lib.joblib")
    case = write_curves(tmp_path / "case.csv", lab(7, c=0.25))
    assert main(["diagnose", str(case), "--library", str(path), "--no-confirm",
                 "--out", str(tmp_path / "report"), "--json"]) == 0
    return lib, json.loads(capsys.readouterr().out)


def test_a_refitted_library_says_so(tmp_path, capsys):
    lib, result = diagnosed_with_level({"runs": 100, "refit": True}, tmp_path, capsys)
    assert lib.level_refit and lib.gap_level == 0.05
    assert result["library_level_runs"] == 100 and result["library_level_refit"] is True
    assert "emulators refitted on their training runs and 100 runs a model" in result["summary"]


def test_a_level_corrected_library_says_so(tmp_path, capsys):
    _, result = diagnosed_with_level({"runs": 100}, tmp_path, capsys)
    assert result["library_level_runs"] == 100 and result["library_level_refit"] is False
    assert "emulators level-corrected on 100 runs a model" in result["summary"]
    # its emulated test runs at its nominal size, so a gap is declared at 5 % (diagnose.py)
    assert result["baseline"]["level"] == 0.05
    assert "(a gap below 0.05)" in result["summary"]


def test_the_gap_level_follows_the_librarys_level_correction():
    from cohesion_sa.gap.diagnose import GAP_LEVEL, LEVELLED_GAP_LEVEL

    raw = EmulatorLibrary("analytic", FamilyEmulator(), {})
    assert raw.gap_level == GAP_LEVEL == 0.01
    assert EmulatorLibrary("analytic", FamilyEmulator(), {}, {"level": {"runs": 0}}).gap_level \
        == GAP_LEVEL
    levelled = EmulatorLibrary("analytic", FamilyEmulator(), {}, {"level": {"runs": 10}})
    assert levelled.gap_level == LEVELLED_GAP_LEVEL == 0.05


def test_diagnose_command_judges_the_features_named(tmp_path, library, capsys):
    """Without log_ductility the residual's 25 % tail is no longer read in the softening."""
    case = write_curves(tmp_path / "case.csv", lab(7, c=0.25))
    keep = "log_stiffness,nonlinearity,drops,log_F_max,log_energy"
    assert main(["diagnose", str(case), "--library", str(library), "--no-confirm",
                 "--features", keep, "--out", str(tmp_path / "r"), "--json"]) == 0
    result = json.loads(capsys.readouterr().out)
    assert result["features_used"] == keep.split(",")
    assert not result["baseline"]["regions"]["softening"]
    assert "left out of the judgement: log_ductility" in result["summary"]


def test_calibration_space_holds_tangential_parameters_fixed():
    space = calibration_space()
    assert space.names == ("YM", "NS", "NSL")
    assert space.fixed == {"TS": 1e9, "TSL": 500.0}


@pytest.mark.slow  # DEM runs: a tiny library (8 runs per model) and one confirmation
def test_dem_library_round_trip_and_confirmation(tmp_path):
    from cohesion_sa.gap.pipeline import build_library, confirm_seeds, lab_packing_base
    from cohesion_sa.gap.synth import read_lab_curves

    lib = build_library("quick", ("compliance",), n_baseline=8, n_effect=8, level_runs=0,
                        store=tmp_path / "store", backend="serial", progress=False)
    path = lib.save(tmp_path / "lib.joblib")
    again = EmulatorLibrary.load(path)
    grid = np.linspace(0, 3, 50)
    X = calibration_space().to_physical(calibration_space().from_unit([[0.5, 0.5, 0.5]]))
    np.testing.assert_allclose(again.baseline.predict_curves(X, grid)[0],
                               lib.baseline.predict_curves(X, grid)[0])
    np.testing.assert_allclose(again.baseline.predict_features(X)[0],
                               lib.baseline.predict_features(X)[0])
    # the analytic family's curves are nothing like the quick bar's: a gap, measured by the DEM
    case = write_curves(tmp_path / "case.csv", lab(1))
    result = diagnose_lab(case, again, confirm_runs=True, out_dir=tmp_path / "out")
    base = lab_packing_base(read_lab_curves(case), 10)  # 5 replicates: 10 packings
    assert result["packing_base"] == base
    assert result["dem_confirmation"]["seeds"] == list(confirm_seeds(5, base))
    assert result["dem_confirmation"]["gap_before"] > 1.0
    assert result["dem_confirmation"]["p_before"] < 0.01  # the DEM confirms it: no veto
    assert result["verdict"] != "no_gap"
    assert "dem_veto" not in result


@pytest.mark.parametrize(
    "verdict, baseline_p, dem_p, want",
    [
        ("explained", 0.001, 0.30, "no_gap"),     # emulated gap, DEM sees none: vetoed
        ("unexplained", 0.001, 0.30, "no_gap"),
        ("explained", 0.001, 0.02, "explained"),  # the DEM confirms it
        ("explained", 0.50, 0.30, "explained"),   # strong evidence while the baseline fits
        ("no_gap", 0.50, 0.001, "no_gap"),        # the veto only removes gaps
    ],
)
def test_dem_veto(verdict, baseline_p, dem_p, want, monkeypatch):
    from cohesion_sa.gap.diagnose import Diagnosis, ModelFit
    from cohesion_sa.gap.pipeline import CONFIRM_LEVEL, Confirmation, dem_veto

    base = ModelFit("baseline", None, baseline_p, {}, 0.5)
    d = Diagnosis(verdict, "weibull" if verdict == "explained" else None, base)
    conf = Confirmation((0, 1), [], 0.4, None, None, dem_p)
    assert conf.confirms_gap == (dem_p < CONFIRM_LEVEL)
    monkeypatch.setattr(dem_rules, "veto_power", lambda *a, **k: 0.95)  # a check that sees the gap
    out = dem_veto(d, conf)
    assert out.verdict == want
    assert (out.best is None) == (want != "explained")
    assert dem_veto(d, None) is d  # no DEM runs: the emulated answer stands
    # a check too weak to have seen the emulated gap says nothing when it misses it
    monkeypatch.setattr(dem_rules, "veto_power", lambda *a, **k: 0.85)
    assert dem_veto(d, conf) is d


def test_dem_check_power_against_its_noncentral_chi2_and_the_real_test():
    """The closed form (noncentral chi2 of T²) against a simulation of that statistic, and as
    an upper bound of the real test's power (two_sample_p_value re-estimates the covariance
    from K replicates)."""
    from types import SimpleNamespace

    from cohesion_sa.gap.calibrate import LabFeatures, two_sample_p_value
    from cohesion_sa.gap.features import FEATURES
    from cohesion_sa.gap.pipeline import CONFIRM_LEVEL, dem_check_power

    p = len(FEATURES)
    assert dem_check_power(0.0, 5, 10, p) == pytest.approx(CONFIRM_LEVEL)
    assert dem_check_power(3.0, 20, 24, p) > 0.999
    # more lab replicates or more DEM specimens: more power for the same gap
    assert dem_check_power(0.6, 5, 10, p) < dem_check_power(0.6, 10, 20, p) < \
        dem_check_power(0.6, 20, 24, p)
    with pytest.raises(ValueError, match="gap = -0.1"):
        dem_check_power(-0.1, 5, 10, p)
    k, m, gap = 5, 10, 0.6
    rng = np.random.default_rng(3)
    scale = 1 / k + 1 / m
    delta = np.full(p, gap)  # unit covariance: p gap^2 = |delta|^2
    from scipy.stats import chi2

    r = delta + np.sqrt(scale) * rng.standard_normal((20000, p))
    sim = np.mean((r**2).sum(axis=1) / scale > chi2.ppf(1 - CONFIRM_LEVEL, p))
    want = dem_check_power(gap, k, m, p)
    # 20,000 draws: binomial sd <= 0.0035; 0.012 is 3.4 sd
    assert sim == pytest.approx(want, abs=0.012)
    # the real test on 120 simulated labs (unit sd, no correlation, floors below the scatter)
    sd = np.ones(p)
    hits = 0
    for i in range(120):
        lab = LabFeatures(delta + rng.standard_normal((k, p)), tuple(f"r{j}" for j in range(k)))
        cal = SimpleNamespace(covariance=np.eye(p), mask=np.ones(p, bool))
        runs = rng.standard_normal((m, p))
        hits += two_sample_p_value(lab, runs, cal, sd, n=400, seed=i) < CONFIRM_LEVEL
    # its power lies below the closed form's (binomial sd of 120 labs <= 0.046)
    assert hits / 120 < want + 0.1


def test_summary_puts_a_veto_under_the_verdict():
    from cohesion_sa.gap.pipeline import summary_text

    result = {"verdict": "no_gap", "best": None, "alternatives": [], "gap_before": 0.8,
              "baseline": {"p_value": 0.0005, "regions": {"softening": ["log_ductility"]}},
              "candidates": [], "dem_confirmation": {"seeds": [0, 1, 2, 3, 4, 5],
                                                     "gap_before": 0.71, "p_before": 0.125,
                                                     "gap_after": None, "shrink": 0.0},
              "dem_veto": {"emulated_verdict": "explained", "emulated_best": "compliance",
                           "p_before": 0.125, "level": 0.1}}
    lines = summary_text(result).splitlines()
    assert lines[0] == "verdict: no_gap"
    assert "explained: compliance" in lines[1] and "p = 0.125 >= 0.1" in lines[1]
    assert "DEM check (packings 0-5, 6 specimens): gap before 0.71 (p = 0.125)" in lines[-1]
    # with the check's power recorded, both lines say it
    result["dem_check_power"] = result["dem_veto"]["power"] = 0.934
    lines = summary_text(result).splitlines()
    assert "p = 0.125 >= 0.1, with power 0.93 to see it)" in lines[1]
    assert "(p = 0.125; power 0.93 to see the emulated gap)" in lines[-1]



def test_summary_gives_the_dem_p_values_before_and_after():
    from cohesion_sa.gap.pipeline import summary_text

    result = {"verdict": "explained", "best": "viscosity", "alternatives": [], "gap_before": 1.3,
              "baseline": {"p_value": 0.0005, "regions": {"peak": ["log_F_max"]}},
              "candidates": [], "dem_confirmation": {"seeds": [0, 1, 2, 3, 4, 5],
                                                     "gap_before": 1.2, "p_before": 0.002,
                                                     "gap_after": 0.9, "p_after": 0.004,
                                                     "shrink": 0.25}}
    lines = summary_text(result).splitlines()
    assert lines[0] == "verdict: explained (viscosity)"
    assert lines[-1] == ("DEM check (packings 0-5, 6 specimens): gap before 1.20 (p = 0.002), "
                         "after 0.90 (p = 0.004, shrink 25%)")


def test_confirmation_runs_through_a_store_are_the_direct_runs_and_are_reused(tmp_path):
    from cohesion_sa.gap.dem_check import _dem_runs

    params = calibration_space().point({"YM": 40.0, "NS": 1e9, "NSL": 500.0})
    direct, direct_fx = _dem_runs("quick", None, params, (0, 1))
    stored, stored_fx = _dem_runs("quick", None, params, (0, 1), store=tmp_path / "store")
    for a, b in zip(direct, stored, strict=True):
        np.testing.assert_array_equal(a, b)  # the store keeps the curves exactly
    # ...and where each specimen broke (from the run's meta): a finite offset within the bar
    assert direct_fx == stored_fx and all(0.0 <= f < 25.0 for f in direct_fx)
    runs = lambda: sorted((tmp_path / "store" / "runs").rglob("*.json"))  # noqa: E731
    first = runs()
    assert len(first) == 2
    again, _ = _dem_runs("quick", None, params, (0, 1), store=tmp_path / "store")
    assert runs() == first and [f.stat().st_mtime for f in runs()] == [
        f.stat().st_mtime for f in first]  # reused, not run again
    for a, b in zip(direct, again, strict=True):
        np.testing.assert_array_equal(a, b)


@pytest.mark.parametrize(
    "verdict, baseline_p, dem_p, before, after, p_after, want",
    [
        ("explained", 0.001, 0.005, 1.24, 2.90, 0.0002, "unexplained"),  # worse, misses the lab
        ("explained", 0.001, 0.005, 1.24, 1.60, 0.30, "explained"),  # worse but still fits
        ("explained", 0.001, 0.005, 1.24, 0.30, 0.60, "explained"),    # it shrinks: it stands
        ("explained", 0.001, 0.005, 1.24, 1.24, 0.001, "explained"),   # no worse: it stands
        ("explained", 0.50, 0.40, 0.20, 0.90, 0.002, "no_gap"),  # no gap anywhere but its own
        ("explained", 0.50, 0.02, 0.80, 1.50, 0.001, "unexplained"),   # the DEM shows a gap
        ("explained", 0.001, 0.50, 0.30, 0.90, 0.001, "unexplained"),  # the emulators do
        ("unexplained", 0.001, 0.005, 1.24, None, None, "unexplained"),
    ],
)
def test_dem_refutation(verdict, baseline_p, dem_p, before, after, p_after, want):
    from cohesion_sa.gap.diagnose import Diagnosis, ModelFit
    from cohesion_sa.gap.pipeline import Confirmation, dem_refute

    base = ModelFit("baseline", None, baseline_p, {}, 0.5)
    d = Diagnosis(verdict, "compliance" if verdict == "explained" else None, base)
    conf = Confirmation((0, 1), [], before, [] if after is not None else None, after, dem_p,
                        float("nan") if p_after is None else p_after)
    out = dem_refute(d, conf)
    assert out.verdict == want
    assert (out.best is None) == (want != "explained")
    assert (out is d) == (want == verdict)
    assert dem_refute(d, None) is d


def test_diagnose_lab_refutes_a_named_effect_its_dem_runs_contradict(tmp_path, library,
                                                                     monkeypatch):
    """The wiring: veto, then refutation, the record, the summary line and the overlay (the
    DEM check stubbed: its runs say the named effect misses the lab by more than the
    baseline)."""
    import cohesion_sa.gap.pipeline as pl

    case = write_curves(tmp_path / "case.csv", lab(7, c=0.25))
    curves = [np.column_stack([np.linspace(0, 2, 50), np.linspace(0, 10, 50)])] * 2
    stub = pl.Confirmation((0, 1), curves, 1.24, curves, 2.9, 0.005, 0.0002)
    monkeypatch.setattr(pl, "confirm", lambda *a, **k: stub)
    result = diagnose_lab(case, EmulatorLibrary.load(library), confirm_runs=True,
                          out_dir=tmp_path / "out")
    assert result["verdict"] == "unexplained" and result["best"] is None
    # the record says whether the refuted magnitude was against its range's end as
    # magnitude_at_bound rules on the candidate's own point and interval (the rule itself:
    # test_at_range_bound_reads_the_magnitudes_interval). Its point is inside (c ~ 0.2); its
    # interval depends on where the family's kinked misfit (the tail crosses 0.2 F_max at
    # c = 0.2) left the optimiser: spanning the range with the ductility floor at 1e-4, NaN
    # (Hessian not positive) at 0.01, so the test reads the rule rather than one outcome
    from cohesion_sa.gap.pipeline import magnitude_at_bound

    refuted = next(c for c in result["candidates"] if c["name"] == "residual")
    assert 0.05 < refuted["params"]["c"] < 0.35
    pinned = magnitude_at_bound(FamilyEmulator("residual").space["c"], refuted["params"]["c"],
                                refuted["params_interval"]["c"])
    assert result["dem_refuted"] == {"emulated_best": "residual", "gap_before": 1.24,
                                     "gap_after": 2.9, "p_after": 0.0002,
                                     "at_range_bound": pinned}
    assert "the emulators named residual" in result["summary"].splitlines()[1]
    # the candidate lines and the report's table say which emulated "closes gap" the DEM refuted
    named = [ln for ln in result["summary"].splitlines() if ln.strip().startswith("residual ")]
    assert len(named) == 1 and named[0].endswith("(refuted by its DEM runs)")
    others = [ln for ln in result["summary"].splitlines() if "LR" in ln and ln not in named]
    assert others and not any("refuted" in ln for ln in others)
    report = (tmp_path / "out" / "report.md").read_text()
    assert "| closes gap (emulated) |" in report
    rows = [ln for ln in report.splitlines() if ln.startswith("| ") and "|---" not in ln]
    marked = [ln for ln in rows if "(refuted by its DEM runs)" in ln]
    assert len(marked) == 1 and marked[0].startswith("| residual |")
    assert (tmp_path / "out" / "overlay.png").stat().st_size > 10_000
    # the same DEM runs, shrinking the gap: the named effect stands
    stub2 = pl.Confirmation((0, 1), curves, 1.24, curves, 0.2, 0.005, 0.5)
    monkeypatch.setattr(pl, "confirm", lambda *a, **k: stub2)
    again = diagnose_lab(case, EmulatorLibrary.load(library), confirm_runs=True)
    assert again["verdict"] == "explained" and "dem_refuted" not in again


@pytest.mark.parametrize("shrink, refined, want", [
    (0.19, None, False), (0.2, None, True), (-0.5, 0.25, True), (0.05, 0.1, False),
    (None, None, True), (float("nan"), 0.1, False), (-1.0, float("nan"), False)])
def test_the_shrink_bar_asks_a_fifth_of_the_gap_by_either_run(shrink, refined, want):
    from cohesion_sa.gap.pipeline import SHRINK_BAR, closes_enough

    assert SHRINK_BAR == 0.2
    assert closes_enough(shrink, refined) is want


@pytest.mark.parametrize("after, refined_after, want", [
    (1.1, None, "unexplained"), (1.1, 0.6, "explained"), (0.9, None, "explained"),
    (1.1, 1.05, "unexplained")])
def test_diagnose_lab_sets_aside_an_effect_whose_dem_runs_close_too_little(
        tmp_path, library, monkeypatch, after, refined_after, want):
    """pipeline.closes_enough, wired: the DEM check (stubbed) says the named effect's runs come
    out nearer the lab than the baseline's (gap 1.24 -> ``after``) but still miss it (p 0.02:
    no refutation, which needs p < 0.01 or a larger gap); its refined runs (stubbed; None: not
    run) close ``refined_after`` of the refined baseline's 1.2. Below a fifth by both, the
    named effect is no explanation: "unexplained" (the baseline's runs miss the lab), with the
    record, the summary line and the marks in the candidate lines and the report."""
    import cohesion_sa.gap.pipeline as pl

    case = write_curves(tmp_path / "case.csv", lab(7, c=0.25))
    curves = [np.column_stack([np.linspace(0, 2, 50), np.linspace(0, 10, 50)])] * 2
    monkeypatch.setattr(pl, "confirm", lambda *a, **k: pl.Confirmation(
        (0, 1), curves, 1.24, curves, after, 0.001, 0.02))
    refined = (None if refined_after is None else pl.Refinement(
        (2, 3), {}, {}, curves, curves, 1.2, refined_after, 0.001, 0.3))
    monkeypatch.setattr(pl, "refine", lambda *a, **k: refined)
    result = diagnose_lab(case, EmulatorLibrary.load(library), confirm_runs=True,
                          out_dir=tmp_path / "out")
    assert result["verdict"] == want
    assert "dem_refuted" not in result and "dem_refined_clearance" not in result
    if want == "explained":
        assert result["best"] == "residual" and "dem_shrink_bar" not in result
        assert "close too little" not in result["summary"]
        return
    bar = result["dem_shrink_bar"]
    assert bar["emulated_best"] == "residual" and bar["bar"] == pl.SHRINK_BAR
    assert bar["shrink"] == pytest.approx(1 - after / 1.24)
    assert bar["shrink_refined"] == (None if refined is None else pytest.approx(refined.shrink))
    assert result["best"] is None
    line = result["summary"].splitlines()[1]
    assert line.startswith("residual was named, but its DEM runs close")
    assert "no explanation" in line
    named = [ln for ln in result["summary"].splitlines() if ln.startswith("  residual ")]
    assert len(named) == 1 and named[0].endswith("(its DEM runs close too little of the gap)")
    report = (tmp_path / "out" / "report.md").read_text()
    assert sum("close too little" in ln for ln in report.splitlines()
               if ln.startswith("| residual |")) == 1
    assert (tmp_path / "out" / "overlay.png").stat().st_size > 10_000


def test_overlay_cuts_off_only_a_recoil_after_the_peak():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from cohesion_sa.gap.report import _recoil_only_below

    x = np.linspace(0, 1, 11)
    snap = np.array([0, 2, 4, 6, 8, 10, 9, -20, 0.5, np.nan, np.inf])  # recoil after the peak
    offset = np.array([-5, 2, 4, 6, 8, 10, 9, 5, 0.5, 0, 0])  # below the axis before the peak
    for ys, want in (([snap], True), ([snap, offset], False), ([np.full(11, np.nan)], False),
                     ([np.abs(snap[:7])], False)):
        fig, ax = plt.subplots()
        for y in ys:
            ax.plot(x[: len(y)], y)
        assert _recoil_only_below(ax, 0.1) == want
        plt.close(fig)


def test_summary_puts_a_refutation_under_the_verdict():
    from cohesion_sa.gap.pipeline import summary_text

    result = {"verdict": "unexplained", "best": None, "alternatives": [], "gap_before": 1.8,
              "baseline": {"p_value": 0.0002, "regions": {"pre_peak": ["drops"]}},
              "candidates": [], "dem_confirmation": {"seeds": [0, 1, 2, 3, 4, 5],
                                                     "gap_before": 1.24, "p_before": 0.006,
                                                     "gap_after": 2.9, "p_after": 0.0002,
                                                     "shrink": -1.34},
              "dem_refuted": {"emulated_best": "compliance", "gap_before": 1.24,
                              "gap_after": 2.9}}
    lines = summary_text(result).splitlines()
    assert lines[0] == "verdict: unexplained"
    assert lines[1] == ("the emulators named compliance, but its DEM runs miss the lab by more "
                        "than the baseline's (gap 1.24 -> 2.90): refuted, not an explanation")


def test_summary_puts_a_second_look_under_the_unsupported_arbiters_line():
    from cohesion_sa.gap.pipeline import summary_text

    result = {"verdict": "explained", "best": "viscosity", "alternatives": [], "gap_before": 0.5,
              "baseline": {"p_value": 0.03, "level": 0.05, "regions": {}}, "candidates": [],
              "dem_arbiter": {"candidate": "viscosity", "unsupported": True, "evidence_p": 0.036,
                              "emulated_p": 0.22, "gap_before": 0.57, "gap_after": 0.67,
                              "p_after": 0.10, "level": 0.05, "explains": False},
              "dem_second_look": {"rule": "arbiter", "candidate": "viscosity", "seeds": [0] * 10,
                                  "gap_before": 0.52, "gap_after": 0.40, "p_after": 0.31,
                                  "overturns": True}}
    lines = summary_text(result).splitlines()
    assert lines[1].startswith("no candidate has the evidence to be named (the top-ranked, "
                               "viscosity, at likelihood-ratio p = 0.036)")
    assert lines[2].startswith("second look at viscosity")


@pytest.mark.parametrize("k, m", [(1, 6), (3, 6), (5, 10), (10, 20), (12, 24), (40, 24)])
def test_dem_check_runs_twice_the_labs_replicates_within_its_bounds(k, m):
    from cohesion_sa.gap.pipeline import CONFIRM_SPECIMENS, TRAINING_SEEDS, confirm_seeds

    assert confirm_seeds(k) == tuple(range(8, 8 + m))
    assert not set(confirm_seeds(k)) & set(TRAINING_SEEDS)  # never an emulator's packing
    assert CONFIRM_SPECIMENS[0] <= len(confirm_seeds(k)) <= CONFIRM_SPECIMENS[1]


@pytest.mark.parametrize("k", [0, -2, 2.5, True, "5"])
def test_dem_check_seed_rule_rejects_a_bad_replicate_count(k):
    from cohesion_sa.gap.pipeline import confirm_seeds

    with pytest.raises(ValueError, match="k = "):
        confirm_seeds(k)


def test_diagnose_lab_sizes_the_dem_check_by_the_lab(tmp_path, library, monkeypatch):
    """The DEM check runs each model on confirm_seeds(K) packings (or on ``dem_specimens``),
    and its p-value counts them: the same model mean (the DEM runs stubbed: every specimen is
    the lab family's mean curve with 3 % more force) judged on more specimens is less likely
    under the null, p strictly falling with m."""
    import cohesion_sa.gap.pipeline as pl
    from cohesion_sa.gap.synth import read_lab_curves

    from .test_diagnose import family

    seen = []

    def runs(config, effect, params, seeds, store=None):
        seen.append(tuple(seeds))
        u = np.linspace(0, 4.0, 200)
        curve = np.column_stack([u, family(u, 10.0, 15.0 * 1.03, 0.4, c=0.25)])
        return [curve] * len(seeds), [float("nan")] * len(seeds)

    monkeypatch.setattr(dem_check, "_dem_runs", runs)
    lib = EmulatorLibrary.load(library)
    case = write_curves(tmp_path / "case.csv", lab(7, c=0.25))  # 5 replicates
    default = diagnose_lab(case, lib, confirm_runs=True, directed="off")
    curves = read_lab_curves(case)
    b = pl.lab_packing_base(curves, 10)  # past the emulators' training packings 0..7
    assert set(seen) == {tuple(range(b, b + 10))} and default["packing_base"] == b
    assert default["dem_confirmation"]["seeds"] == list(range(b, b + 10))
    p = {}
    for m in (3, 30):
        seen.clear()
        r = diagnose_lab(case, lib, confirm_runs=True, dem_specimens=m, directed="off")
        b = pl.lab_packing_base(curves, m)
        assert r["packing_base"] == b and 8 <= b <= 100 - pl.packing_window(m)
        want = tuple(range(b, b + m))
        assert set(seen) == {want} and r["dem_confirmation"]["seeds"] == list(want)
        p[m] = r["dem_confirmation"]["p_before"]
    assert p[3] > default["dem_confirmation"]["p_before"] > p[30] > 0.1  # near the lab: no gap
    for bad in (1, 0, 2.5, True, 31):  # 31: three blocks of 31 do not fit the model's 92
        with pytest.raises(ValueError, match="dem_specimens"):
            diagnose_lab(case, lib, confirm_runs=True, directed="off", dem_specimens=bad)
    seen.clear()
    # given: taken as it is
    r = diagnose_lab(case, lib, confirm_runs=True, directed="off", packing_base=40)
    assert set(seen) == {tuple(range(40, 50))} and r["packing_base"] == 40
    assert "DEM check (packings 40-49, 10 specimens)" in r["summary"]
    # the last that fits
    r = diagnose_lab(case, lib, confirm_runs=True, directed="off", packing_base=np.int64(70))
    assert r["packing_base"] == 70 and type(r["packing_base"]) is int
    for bad in (7, 0, 71, 2.5, True, "9"):  # 71: its window of 30 would pass seed 99
        with pytest.raises(ValueError, match="packing_base"):
            diagnose_lab(case, lib, confirm_runs=True, directed="off", packing_base=bad)


def test_a_labs_packings_are_a_window_of_the_model_pool_drawn_from_its_own_data():
    """Each lab's DEM runs take a window of the model's packings 8..99 (MODEL_PACKINGS) from a
    base drawn from a digest of its curves: the same curves always the same base (the full and
    the removed diagnoses of a blind case share their runs), a changed value another, and over
    many labs the bases spread over every window that fits (up to session 32 every lab took
    8..27, so the mean of those twenty packings' offsets was every lab's)."""
    from cohesion_sa.gap.pipeline import (
        CHECK_SEED_BASE,
        MODEL_PACKINGS,
        TRAINING_SEEDS,
        lab_packing_base,
        packing_window,
    )

    assert MODEL_PACKINGS[0] == CHECK_SEED_BASE > max(TRAINING_SEEDS)
    assert packing_window(10) == 30 and packing_window(3) == 20 and packing_window(24) == 72
    rng = np.random.default_rng(11)

    def curves():
        return {f"r{i}": np.column_stack([np.linspace(0, 1, 30), rng.random(30)])
                for i in range(5)}

    one = curves()
    base = lab_packing_base(one, 10)
    assert base == lab_packing_base({r: c.copy() for r, c in one.items()}, 10)
    moved = {r: c.copy() for r, c in one.items()}
    moved["r2"][7, 1] += 1e-9
    renamed = {f"s{i}": c for i, c in enumerate(one.values())}
    # another value, another replicate name: another draw (each of these seeded ones differs)
    assert lab_packing_base(moved, 10) != base and lab_packing_base(renamed, 10) != base
    lo, hi = MODEL_PACKINGS
    for m in (10, 24):
        bases = np.array([lab_packing_base(curves(), m) for _ in range(400)])
        n = hi - lo - packing_window(m) + 1  # windows that fit: 63 at m = 10, 21 at m = 24
        assert bases.min() >= lo and bases.max() + packing_window(m) <= hi
        # 400 uniform draws over n bases: nearly every base seen (at n = 63 about
        # 63 (62/63)^400 ~ 0.1 bases missed, so at least 58 of them; none missed at n = 21), the
        # mean within 4 se of the middle
        assert len(set(bases)) >= (58 if n == 63 else n)
        se = np.sqrt((n ** 2 - 1) / 12.0 / len(bases))
        assert abs(bases.mean() - (lo + (n - 1) / 2.0)) < 4 * se
    assert lab_packing_base(one, 30) + packing_window(30) <= hi  # three blocks of 30: 90 fit
    with pytest.raises(ValueError, match="m = 31"):
        lab_packing_base(one, 31)  # 93 do not


def test_every_model_packing_a_diagnosis_can_take_is_in_git():
    """The pool's packings (the quick preset's) are compacted once and kept in data/packings,
    so no diagnosis at quick compacts a specimen of the model as it runs (its windows stay in
    the pool: dem_specimens at most 30, packing_base inside it)."""
    from cohesion_sa.gap.pipeline import MODEL_PACKINGS
    from reference_dem.tensile.config import get_config
    from reference_dem.tensile.packing import PackingCache

    cache, config = PackingCache(), get_config("quick")
    missing = [s for s in range(*MODEL_PACKINGS) if not cache.path(config, s).is_file()]
    assert not missing, f"packings {missing} are not in {cache.folder}"


def test_a_larger_training_design_keeps_the_smaller_ones_points():
    """Training designs grow in Latin-hypercube batches, so a library of more runs reuses every
    stored run of a smaller one (and 128 or fewer points are the one Latin hypercube)."""
    from cohesion_sa import designs
    from cohesion_sa.gap.pipeline import TRAINING_BATCH, training_design

    space = calibration_space()
    small = training_design(space, TRAINING_BATCH, 5).X
    np.testing.assert_array_equal(small, designs.lhs(space, TRAINING_BATCH, seed=5).X)
    np.testing.assert_array_equal(training_design(space, 8, 5).X,
                                  designs.lhs(space, 8, seed=5).X)
    big = training_design(space, 2 * TRAINING_BATCH + 10, 5).X
    assert big.shape == (2 * TRAINING_BATCH + 10, 3)
    np.testing.assert_array_equal(big[:TRAINING_BATCH], small)
    assert len(np.unique(big, axis=0)) == len(big)  # the batches are different hypercubes
    # each batch is a Latin hypercube: one point in each of its n strata per dimension
    u = space.to_unit(space.to_design(big[TRAINING_BATCH:2 * TRAINING_BATCH]))
    for d in range(u.shape[1]):
        assert len(np.unique(np.floor(u[:, d] * TRAINING_BATCH))) == TRAINING_BATCH
    for bad in (0, -1, 2.5, True):
        with pytest.raises(ValueError, match="n="):
            training_design(space, bad, 5)


@pytest.mark.parametrize(
    "after, p_after, saturated, want",
    [
        (0.90, 0.005, True, "unexplained"),  # at its range's end, its DEM runs miss the lab
        (0.90, 0.005, False, "explained"),   # interior: may be calibrated off, it shrinks
        (0.90, 0.02, True, "explained"),     # at the end but its runs are within the gap level
        (2.90, 0.0002, False, "unexplained"),  # worse and missing: refuted either way
    ],
)
def test_a_candidate_at_its_ranges_end_whose_dem_runs_miss_is_refuted(after, p_after,
                                                                      saturated, want):
    from cohesion_sa.gap.diagnose import Diagnosis, ModelFit
    from cohesion_sa.gap.pipeline import Confirmation, dem_refute

    d = Diagnosis("explained", "residual", ModelFit("baseline", None, 0.001, {}, 0.5))
    conf = Confirmation((0, 1), [], 1.24, [], after, 0.005, p_after)
    out = dem_refute(d, conf, saturated)
    assert out.verdict == want and (out.best is None) == (want != "explained")


def _candidate(name, p_value, evidence_p=1e-4, unit=0.5, interval=(0.2, 0.3)):
    """A CandidateResult over YM, NS, NSL + residual_fraction (0 - 0.5) with the magnitude's
    unit point and 95 % interval given."""
    from cohesion_sa.gap.calibrate import Calibration
    from cohesion_sa.gap.diagnose import CandidateResult, ModelFit

    iv = np.array([[30.0, 40.0], [4e8, 6e8], [400.0, 600.0], list(interval)])
    u = np.array([0.5, 0.5, 0.5, unit])
    x = np.array([35.0, 5e8, 500.0, 0.5 * unit])
    cal = Calibration({}, 1.0, 1.0, 4, iv, x, u, np.zeros(7), np.zeros(7), np.eye(7), 4.0,
                      np.ones(7, bool))
    return CandidateResult(ModelFit(name, cal, p_value, {}, 0.3), 10.0, evidence_p)


@pytest.mark.parametrize(
    "unit, interval, want",
    [
        (0.5, (0.2, 0.3), False),             # interior
        (0.96, (0.36, 0.5), True),            # reaches the upper bound
        (0.04, (0.0, 0.1), True),             # reaches the lower bound: none of it is needed
        (0.9, (0.36, 0.4999), False),         # close to it, not at it
        (0.9995, (np.nan, np.nan), True),     # no interval (flat misfit): the point decides
        (0.9995, (0.49, 0.4999), True),       # on the bound, a narrow interval taken inside
        (0.5, (np.nan, np.nan), False),
    ],
)
def test_at_range_bound_reads_the_magnitudes_interval(unit, interval, want):
    from cohesion_sa.gap.pipeline import at_range_bound
    from cohesion_sa.space import Parameter

    space = calibration_space().with_parameters([Parameter("residual_fraction", 0.0, 0.5)])
    cand = _candidate("residual", 0.3, unit=unit, interval=interval)
    assert at_range_bound(cand, space, ("YM", "NS", "NSL")) is want


def test_the_dem_arbitrates_an_unexplained_verdict_in_the_grey_band_first():
    from cohesion_sa.gap.diagnose import Diagnosis, ModelFit
    from cohesion_sa.gap.pipeline import arbitrated_candidate, dem_settles

    base = ModelFit("baseline", None, 0.001, {}, 0.9)
    ranked = [_candidate("weibull", 0.0002),                  # supported, leaves a gap
              _candidate("compliance", 0.03, evidence_p=0.5),  # in the band, not supported
              _candidate("viscosity", 0.03),                  # the one the DEM judges
              _candidate("residual", 0.04)]
    d = Diagnosis("unexplained", None, base, ranked)
    assert arbitrated_candidate(d).name == "viscosity"  # the band's, not weibull below it
    # no supported candidate in the band: the best-ranked supported one below it
    assert arbitrated_candidate(Diagnosis("unexplained", None, base, ranked[:2])).name == "weibull"
    below = [_candidate("residual", 0.002, evidence_p=0.5), _candidate("weibull", 0.0002),
             _candidate("compliance", 0.001)]
    assert arbitrated_candidate(Diagnosis("unexplained", None, base, below)).name == "weibull"
    # none supported at all: the top-ranked one (as detection_candidate for a DEM-seen gap)
    assert arbitrated_candidate(Diagnosis("unexplained", None, base, below[:1])).name == \
        "residual"
    free = [_candidate("weak_plane", 0.37, evidence_p=0.013),
            _candidate("weibull", 0.21, evidence_p=0.06)]
    assert arbitrated_candidate(Diagnosis("unexplained", None, base, free)).name == "weak_plane"
    assert arbitrated_candidate(Diagnosis("unexplained", None, base, [])) is None
    assert arbitrated_candidate(Diagnosis("explained", "weibull", base, ranked)) is None
    assert arbitrated_candidate(Diagnosis("no_gap", None, base, ranked)) is None
    # the band's edges: GAP_LEVEL in, CLOSE_LEVEL out (there the emulators close the gap)
    edge = [_candidate("viscosity", 0.01), _candidate("residual", 0.05)]
    assert arbitrated_candidate(Diagnosis("unexplained", None, base, edge)).name == "viscosity"
    assert arbitrated_candidate(Diagnosis("unexplained", None, base, edge[1:])) is None
    # it explains when its DEM runs fit the lab at the closing level and shrink the gap
    assert dem_settles(0.86, 0.37, 0.14)
    assert not dem_settles(0.86, 0.37, 0.04)   # its runs miss the lab
    assert not dem_settles(0.86, 0.90, 0.20)   # fits, but no nearer than the baseline
    assert not dem_settles(0.86, None, None)


def _unexplained_with(real, name, p_value):
    """``real`` (pipeline.diagnose) with its verdict made "unexplained" and candidate ``name``'s
    recalibrated misfit p set to ``p_value``."""
    import dataclasses

    def moved(*a, **k):
        d = real(*a, **k)
        cands = [dataclasses.replace(c, fit=dataclasses.replace(c.fit, p_value=p_value))
                 if c.name == name else c for c in d.candidates]
        return dataclasses.replace(d, verdict="unexplained", best=None, candidates=cands)
    return moved


def test_diagnose_lab_lets_the_dem_decide_a_candidate_in_the_grey_band(tmp_path, library,
                                                                       monkeypatch):
    """The wiring: an emulated "unexplained" whose supported candidate misses the closing level
    narrowly gets its DEM runs in the one confirmation; they fit -> "explained" by the DEM,
    they miss -> "unexplained" with no gap after reported and the runs drawn set aside."""
    import cohesion_sa.gap.pipeline as pl

    # the real diagnosis, with residual's misfit p moved into the band
    monkeypatch.setattr(pl, "diagnose", _unexplained_with(pl.diagnose, "residual", 0.03))
    case = write_curves(tmp_path / "case.csv", lab(7, c=0.25))
    curves = [np.column_stack([np.linspace(0, 2, 50), np.linspace(0, 10, 50)])] * 2
    judged = []

    def stub(conf):
        def run(diagnosis, *a, **k):
            judged.append((diagnosis.verdict, diagnosis.best))
            return conf
        return run

    monkeypatch.setattr(pl, "confirm", stub(pl.Confirmation((0, 1), curves, 1.2, curves, 0.3,
                                                            0.001, 0.4)))
    lib = EmulatorLibrary.load(library)
    result = diagnose_lab(case, lib, confirm_runs=True, out_dir=tmp_path / "fit")
    assert judged == [("explained", "residual")]  # the candidate's runs went with the baseline's
    assert result["verdict"] == "explained" and result["best"] == "residual"
    assert result["dem_arbiter"]["explains"] is True
    assert result["dem_confirmation"]["gap_after"] == 0.3
    assert "so its DEM runs decide: they fit the lab" in result["summary"].splitlines()[1]
    monkeypatch.setattr(pl, "confirm", stub(pl.Confirmation((0, 1), curves, 1.2, curves, 1.5,
                                                            0.001, 0.002)))
    result = diagnose_lab(case, lib, confirm_runs=True, out_dir=tmp_path / "miss")
    assert result["verdict"] == "unexplained" and result["best"] is None
    assert result["dem_arbiter"]["explains"] is False and result["dem_arbiter"]["p_after"] == 0.002
    assert result["dem_confirmation"]["gap_after"] is None
    assert "they do not (p = 0.002" in result["summary"].splitlines()[1]
    assert (tmp_path / "miss" / "overlay.png").stat().st_size > 10_000
    # the arbiter's runs fit closing a third of the DEM gap, but the baseline's do not miss the
    # lab (p 0.4): the veto has the last word, and its record keeps what the emulators said
    # ("unexplained"), not the arbiter
    monkeypatch.setattr(pl, "confirm", stub(pl.Confirmation((0, 1), curves, 0.3, curves, 0.2,
                                                            0.4, 0.8)))
    monkeypatch.setattr(pl, "veto_power", lambda *a, **k: 0.95)  # a check that could see it
    result = diagnose_lab(case, lib, confirm_runs=True)
    assert result["verdict"] == "no_gap" and result["dem_arbiter"]["explains"] is True
    assert result["dem_veto"]["emulated_verdict"] == "unexplained"
    assert result["dem_veto"]["emulated_best"] is None and "dem_overrule" not in result
    # closing two thirds of it, they overrule the veto (effect_runs_overrule)
    monkeypatch.setattr(pl, "confirm", stub(pl.Confirmation((0, 1), curves, 0.3, curves, 0.1,
                                                            0.4, 0.8)))
    result = diagnose_lab(case, lib, confirm_runs=True, refine_runs=False)
    assert result["verdict"] == "explained" and result["best"] == "residual"
    assert "dem_veto" not in result and result["dem_overrule"]["rule"] == "veto"
    assert result["dem_overrule"]["shrink"] == pytest.approx(2 / 3)
    assert "they overrule the veto" in result["summary"]
    # without the DEM check nothing is arbitrated: the emulated answer stands
    result = diagnose_lab(case, lib, confirm_runs=False)
    assert result["verdict"] == "unexplained" and "dem_arbiter" not in result


def test_the_dem_decides_the_top_ranked_candidate_of_a_gap_none_has_support_for(
        tmp_path, library, monkeypatch):
    """An emulated gap with no candidate supported (each ratio's p 0.5): the top-ranked
    candidate's DEM runs go with the baseline's and decide, and the record and the summary say
    that it was not supported."""
    import dataclasses

    import cohesion_sa.gap.pipeline as pl

    real = pl.diagnose

    def unsupported(*a, **k):
        d = real(*a, **k)
        cands = [dataclasses.replace(c, evidence_p=0.5) for c in d.candidates]
        return dataclasses.replace(d, verdict="unexplained", best=None, candidates=cands)

    monkeypatch.setattr(pl, "diagnose", unsupported)
    case = write_curves(tmp_path / "case.csv", lab(7, c=0.25))
    curves = [np.column_stack([np.linspace(0, 2, 50), np.linspace(0, 10, 50)])] * 2
    judged = []

    def run(diagnosis, *a, **k):
        judged.append((diagnosis.verdict, diagnosis.best))
        return pl.Confirmation((0, 1), curves, 1.2, curves, 0.3, 0.001, 0.4)

    monkeypatch.setattr(pl, "confirm", run)
    lib = EmulatorLibrary.load(library)
    result = diagnose_lab(case, lib, confirm_runs=True, refine_runs=False,
                          out_dir=tmp_path / "fit")
    top = result["candidates"][0]["name"]
    assert judged == [("explained", top)]
    assert result["verdict"] == "explained" and result["best"] == top
    assert result["dem_arbiter"]["unsupported"] is True
    assert result["dem_arbiter"]["evidence_p"] == 0.5
    assert (f"no candidate has the evidence to be named (the top-ranked, {top}, at "
            "likelihood-ratio p = 0.5), so its DEM runs decide: they fit the lab"
            in result["summary"].splitlines()[1])


@pytest.mark.parametrize("fit", [True, False])
def test_the_dem_decides_a_supported_candidate_below_the_grey_band(tmp_path, library,
                                                                   monkeypatch, fit):
    """The wiring below the band: an emulated "unexplained" whose only supported candidate
    misses the lab by its emulator (misfit p 0.003 < GAP_LEVEL) gets its DEM runs as the grey
    band's candidate would; runs that fit and shrink the gap name it, runs that miss leave
    "unexplained"."""
    import cohesion_sa.gap.pipeline as pl

    # the real diagnosis, with residual's misfit p moved below the band
    monkeypatch.setattr(pl, "diagnose", _unexplained_with(pl.diagnose, "residual", 0.003))
    monkeypatch.setattr(pl, "refine", lambda *a, **k: None)  # no second look to stub
    case = write_curves(tmp_path / "case.csv", lab(7, c=0.25))
    curves = [np.column_stack([np.linspace(0, 2, 50), np.linspace(0, 10, 50)])] * 2
    conf = pl.Confirmation((0, 1), curves, 1.2, curves, 0.3 if fit else 1.1, 0.001,
                           0.4 if fit else 0.002)
    monkeypatch.setattr(pl, "confirm", lambda *a, **k: conf)
    result = diagnose_lab(case, EmulatorLibrary.load(library), confirm_runs=True)
    arb = result["dem_arbiter"]
    assert arb["candidate"] == "residual" and arb["emulated_p"] == 0.003
    assert arb["explains"] is fit
    assert (result["verdict"], result["best"]) == (("explained", "residual") if fit
                                                   else ("unexplained", None))


def stub_dem(seen, force):
    """A stand-in for ``dem_check._dem_runs``: the curve ``force(effect, params, u)`` on every
    packing asked for, (effect, packings) of each call appended to ``seen``."""
    def runs(config, effect, params, seeds, store=None):
        seen.append((effect, tuple(seeds)))
        u = np.linspace(0, 4.0, 200)
        curve = np.column_stack([u, force(effect, params, u)])
        return [curve] * len(seeds), [float("nan")] * len(seeds)
    return runs


@pytest.mark.parametrize("vetoed", [False, True])
@pytest.mark.usefixtures("pinned_packings")
def test_the_arbiters_no_gets_a_second_look_unless_the_veto_takes_the_gap(
        tmp_path, library, monkeypatch, vetoed):
    """A grey-band residual candidate (as above) whose stub DEM runs carry 20 % more force than
    its emulator says: the arbiter's first runs miss (p_after < 0.05), the refined runs on
    packings B+10..B+19 fit and are nearer than the refined baseline's, so residual is named, the
    first check's answer ("unexplained") kept beside it. Where the veto would take the gap
    away whatever the candidate's runs (``vetoes`` patched), no second look is run."""
    import dataclasses

    import cohesion_sa.gap.pipeline as pl

    from .test_diagnose import family

    real = pl.diagnose

    def grey(*a, **k):
        d = real(*a, **k)
        cands = [dataclasses.replace(c, fit=dataclasses.replace(c.fit, p_value=0.03))
                 if c.name == "residual" else c for c in d.candidates]
        return dataclasses.replace(d, verdict="unexplained", best=None, candidates=cands)

    def force(effect, p, u):
        return (family(u, p["k"], p["F_p"], p["soft"]) if effect is None
                else 1.2 * family(u, p["k"], p["F_p"], p["soft"], c=p["c"]))

    seen = []
    monkeypatch.setattr(pl, "diagnose", grey)
    monkeypatch.setattr(dem_check, "_dem_runs", stub_dem(seen, force))
    if vetoed:
        monkeypatch.setattr(dem_rules, "vetoes", lambda *a, **k: True)
    case = write_curves(tmp_path / "case.csv", lab(7, c=0.25))
    result = diagnose_lab(case, EmulatorLibrary.load(library), confirm_runs=True, directed="off")
    arb = result["dem_arbiter"]
    assert arb["candidate"] == "residual" and arb["explains"] is False
    assert arb["p_after"] < pl.CLOSE_LEVEL  # the first runs miss
    if vetoed:
        assert result["verdict"] == "no_gap" and "dem_second_look" not in result
        assert not any(s == tuple(range(B + 10, B + 20)) for _, s in seen)  # no refined runs at all
        assert result["dem_confirmation"]["gap_after"] is None
        return
    look = result["dem_second_look"]
    assert look["rule"] == "arbiter" and look["overturns"] is True
    assert look["seeds"] == list(range(B + 10, B + 20)) and look["p_after"] >= pl.CLOSE_LEVEL
    assert look["gap_after"] < look["gap_before"]
    assert result["verdict"] == "explained" and result["best"] == "residual"
    assert result["first_check"] == {"verdict": "unexplained", "best": None}
    assert result["dem_refined"]["p_after"] == look["p_after"]
    assert "second look at residual" in result["summary"]


def test_diagnose_lab_refutes_a_candidate_pinned_at_its_ranges_end(tmp_path, library,
                                                                   monkeypatch):
    """The wiring of the saturation part: the named effect's DEM runs shrink the gap but miss the
    lab (p 0.005) with its magnitude calibrated against an end of its range -> "unexplained",
    recorded and said so; interior, the same runs let it stand."""
    import cohesion_sa.gap.pipeline as pl

    case = write_curves(tmp_path / "case.csv", lab(7, c=0.25))
    curves = [np.column_stack([np.linspace(0, 2, 50), np.linspace(0, 10, 50)])] * 2
    monkeypatch.setattr(pl, "confirm", lambda *a, **k: pl.Confirmation(
        (0, 1), curves, 0.65, curves, 0.49, 0.0003, 0.005))
    lib = EmulatorLibrary.load(library)
    monkeypatch.setattr(pl, "at_range_bound", lambda *a: True)
    result = diagnose_lab(case, lib, confirm_runs=True)
    assert result["verdict"] == "unexplained" and result["best"] is None
    assert result["dem_refuted"]["at_range_bound"] is True
    assert "calibrated against an end of its range" in result["summary"].splitlines()[1]
    monkeypatch.setattr(pl, "at_range_bound", lambda *a: False)
    result = diagnose_lab(case, lib, confirm_runs=True)
    assert result["verdict"] == "explained" and "dem_refuted" not in result


@pytest.mark.parametrize("candidate_runs, overturns", [("scaled", True), ("inert", False)])
@pytest.mark.usefixtures("pinned_packings")
def test_a_refutation_by_the_first_runs_gets_a_second_look(tmp_path, library, monkeypatch,
                                                           candidate_runs, overturns):
    """The emulators name residual cohesion for a lab with a residual tail, and its magnitude
    is taken as pinned at its range's end (at_range_bound patched), so a first check whose runs
    miss the lab refutes it. Its stub DEM runs carry 20 % more force than the emulators say
    ("scaled": an error the recalibration absorbs; the refined runs on packings B+10..B+19 fit, the
    refutation is overturned and residual stands, with the refinement that decided reported) or
    no residual tail at all whatever the magnitude ("inert": the refined runs miss too, the
    refutation stands, the second look recorded with it). The first check's own answer is kept
    beside the final one."""
    import cohesion_sa.gap.pipeline as pl
    from cohesion_sa.gap.diagnose import GAP_LEVEL

    from .test_diagnose import family

    def force(effect, p, u):
        if effect is None or candidate_runs == "inert":
            return family(u, p["k"], p["F_p"], p["soft"])
        return 1.2 * family(u, p["k"], p["F_p"], p["soft"], c=p["c"])

    seen = []
    monkeypatch.setattr(dem_check, "_dem_runs", stub_dem(seen, force))
    monkeypatch.setattr(pl, "at_range_bound", lambda *a: True)
    case = write_curves(tmp_path / "case.csv", lab(7, c=0.25))
    result = diagnose_lab(case, EmulatorLibrary.load(library), confirm_runs=True,
                          out_dir=tmp_path / "out")
    conf, look = result["dem_confirmation"], result["dem_second_look"]
    assert conf["p_after"] < GAP_LEVEL  # the first runs refute it
    assert result["first_check"] == {"verdict": "unexplained", "best": None}
    assert look["rule"] == "refutation" and look["candidate"] == "residual"
    assert look["seeds"] == list(range(B + 10, B + 20)) and look["overturns"] is overturns
    assert ("residual", tuple(range(B + 10, B + 20))) in seen
    if overturns:
        assert result["verdict"] == "explained" and result["best"] == "residual"
        assert "dem_refuted" not in result and not pl.second_look_refutes(
            pl.Refinement(tuple(look["seeds"]), {}, {}, [], [], look["gap_before"],
                          look["gap_after"], look["p_before"], look["p_after"],
                          look["extended_at_bound"]))
        assert result["dem_refined"]["p_after"] == look["p_after"]
        assert seen.count(("residual", tuple(range(B + 10, B + 20)))) == 1  # not run twice
        assert "the first miss was the emulator's error" in result["summary"]
    else:
        assert result["verdict"] == "unexplained" and result["dem_refuted"]
        assert "dem_refined" not in result and look["p_after"] < GAP_LEVEL
        assert "do not fit it either" in result["summary"]
    assert (tmp_path / "out" / "overlay.png").stat().st_size > 10_000
    plain = diagnose_lab(case, EmulatorLibrary.load(library), confirm_runs=True,
                         refine_runs=False)
    assert plain["verdict"] == "unexplained" and "dem_second_look" not in plain


@pytest.mark.usefixtures("pinned_packings")
def test_diagnose_lab_refines_an_explained_answer_on_fresh_packings(tmp_path, library,
                                                                   monkeypatch):
    """The DEM-corrected recalibration (pipeline.refine), wired: the "DEM" is the emulators'
    own family with 4 % more force, an error the parameters can absorb (a 4 % lower slope and
    peak), so the refined calibrations land about 4 % lower in k and F_p and their fresh runs
    (packings B+10..B+19 after the check's B..B+9) fit the lab better than the check's did."""

    from .test_diagnose import family

    seen = []

    def runs(config, effect, params, seeds, store=None):
        seen.append((effect, tuple(seeds)))
        u = np.linspace(0, 4.0, 200)
        f = 1.04 * family(u, params["k"], params["F_p"], params["soft"], c=params.get("c", 0.0))
        return [np.column_stack([u, f])] * len(seeds), [float("nan")] * len(seeds)

    monkeypatch.setattr(dem_check, "_dem_runs", runs)
    lib = EmulatorLibrary.load(library)
    case = write_curves(tmp_path / "case.csv", lab(7, c=0.25))
    result = diagnose_lab(case, lib, confirm_runs=True, out_dir=tmp_path / "out")
    assert result["verdict"] == "explained" and result["best"] == "residual"
    assert (tmp_path / "out" / "overlay.png").stat().st_size > 10_000  # refined gaps in legend
    ref = result["dem_refined"]
    assert ref["seeds"] == list(range(B + 10, B + 20))
    check, fresh = tuple(range(B, B + 10)), tuple(range(B + 10, B + 20))
    assert set(seen) == {(None, check), ("residual", check), (None, fresh), ("residual", fresh)}
    conf = result["dem_confirmation"]
    assert ref["gap_after"] < 0.5 * conf["gap_after"] and ref["p_after"] > conf["p_after"]
    best = next(c for c in result["candidates"] if c["name"] == "residual")
    for name in ("k", "F_p"):
        ratio = ref["extended_params"][name] / best["params"][name]
        assert ratio == pytest.approx(1 / 1.04, rel=0.02), name
    assert "DEM-refined calibrations (10 fresh specimens each" in result["summary"]
    seen.clear()
    plain = diagnose_lab(case, lib, confirm_runs=True, refine_runs=False)
    assert "dem_refined" not in plain and set(seen) == {(None, tuple(range(B, B + 10))),
                                                        ("residual", tuple(range(B, B + 10)))}


def test_the_named_effects_dem_runs_overrule_a_veto_only_where_they_fit_closing_half_the_gap():
    """effect_runs_overrule on the figures of the blind sets: 2071 case018 (viscosity, DEM gap
    0.61 -> 0.00, p 0.93) and 2069 case023 (0.45 -> 0.18, p 0.50: 60 %) overrule; a false alarm
    of 2055 - 2057 whose named effect's runs closed 8 % does not, nor runs that close the gap
    but miss the lab (p < CLOSE_LEVEL), nor an answer that names nothing or has no runs after.
    (Mutants: the bar at 0.6 or above fails 2069 case023; no p asked fails the third.)"""
    from cohesion_sa.gap.diagnose import Diagnosis, ModelFit
    from cohesion_sa.gap.pipeline import OVERRULE_SHRINK, Confirmation, effect_runs_overrule

    assert OVERRULE_SHRINK == 0.5
    d = Diagnosis("explained", "viscosity", ModelFit("baseline", None, 0.001, {}, 0.9), [])

    def conf(before, after, p_after):
        return Confirmation((8, 9), [], before, [], after, 0.13, p_after)

    assert effect_runs_overrule(d, conf(0.612, 0.0, 0.932))
    assert effect_runs_overrule(d, conf(0.449, 0.180, 0.495))
    assert not effect_runs_overrule(d, conf(0.50, 0.46, 0.30))
    assert not effect_runs_overrule(d, conf(0.9, 0.1, 0.04))
    assert not effect_runs_overrule(d, conf(0.5, None, float("nan")))
    assert not effect_runs_overrule(d, None)
    import dataclasses

    assert not effect_runs_overrule(dataclasses.replace(d, verdict="unexplained", best=None),
                                    conf(0.612, 0.0, 0.932))


@pytest.mark.parametrize("overrule", [False, True])
@pytest.mark.usefixtures("pinned_packings")
def test_an_explained_gap_whose_refined_baseline_fits_the_lab_is_no_gap(tmp_path, library,
                                                                         monkeypatch, overrule):
    """pipeline.refined_clearance, wired: the lab carries a residual tail, the emulators name
    residual and the DEM check's baseline runs (packings B..B+9) miss the lab, but the
    baseline's runs on the refinement's fresh packings (B+10..B+19) fit it (the stub gives them the
    lab's own curve): the gap was the first runs' error, so the answer is "no gap", with the
    clearance in the report and the detection limits of a "no gap" -- with the overrule's bar
    set out of reach. residual's own check runs carry the tail and fit the lab, closing the
    DEM gap: at the bar of 0.5 they overrule the clearance (effect_runs_overrule) and residual
    stands. Where the refined baseline misses too, the answer stands
    (test_diagnose_lab_refines_an_explained_answer_on_fresh_packings)."""
    import cohesion_sa.gap.pipeline as pl

    from .test_diagnose import family

    def runs(config, effect, params, seeds, store=None):
        u = np.linspace(0, 4.0, 200)
        if effect is None and min(seeds) >= B + 10:  # the refined baseline: the lab's own curve
            f = family(u, 10.0, 15.0, 0.4, c=0.25)
        else:
            f = family(u, params["k"], params["F_p"], params["soft"], c=params.get("c", 0.0))
        return [np.column_stack([u, f])] * len(seeds), [float("nan")] * len(seeds)

    monkeypatch.setattr(dem_check, "_dem_runs", runs)
    if not overrule:
        monkeypatch.setattr(dem_rules, "OVERRULE_SHRINK", 1.01)  # no runs close more than the gap
    case = write_curves(tmp_path / "case.csv", lab(7, c=0.25))
    result = diagnose_lab(case, EmulatorLibrary.load(library), confirm_runs=True,
                          out_dir=tmp_path / "out")
    assert result["first_check"] == {"verdict": "explained", "best": "residual"}
    assert result["dem_confirmation"]["p_before"] < pl.CONFIRM_LEVEL  # the check saw the gap
    if overrule:
        over = result["dem_overrule"]
        assert over["rule"] == "refined clearance" and over["p_before_refined"] >= 0.1
        assert over["shrink"] >= pl.OVERRULE_SHRINK and over["p_after"] >= pl.CLOSE_LEVEL
        assert "dem_refined_clearance" not in result
        assert result["verdict"] == "explained" and result["best"] == "residual"
        assert "they overrule the refined clearance" in result["summary"]
        return
    clear = result["dem_refined_clearance"]
    assert clear["emulated_best"] == "residual" and clear["p_before_refined"] >= pl.CONFIRM_LEVEL
    assert clear["overruled"] is False and "dem_overrule" not in result
    assert result["dem_refined"]["p_before"] == clear["p_before_refined"]
    assert result["verdict"] == "no_gap" and result["best"] is None
    assert "detection_limits" in result and "dem_refuted" not in result
    line = result["summary"].splitlines()[1]
    assert line.startswith("the emulators named residual") and "not a gap" in line
    assert (tmp_path / "out" / "overlay.png").stat().st_size > 10_000
    # the rule itself: only an "explained" answer, only a refined baseline that fits, and not
    # a gap the DEM alone found (its own refined runs decided it)
    d = type("D", (), {"verdict": "explained", "best": "residual"})()
    r = type("R", (), {"p_before": 0.2, "gap_before": 0.1})()
    assert pl.refined_clearance(d, r) is not None
    assert pl.refined_clearance(d, r, {"detects": True}) is None
    assert pl.refined_clearance(d, type("R", (), {"p_before": 0.01, "gap_before": 1.0})()) is None
    assert pl.refined_clearance(d, None) is None
    d.verdict = "unexplained"
    assert pl.refined_clearance(d, r) is None


@pytest.mark.parametrize("dem, detects", [("scaled", False), ("tail", True)])
@pytest.mark.usefixtures("pinned_packings")
def test_a_gap_only_the_dem_sees_stands_if_its_refined_runs_miss_too(tmp_path, library,
                                                                     monkeypatch, dem, detects):
    """An effect-free lab, so the emulators (the exact family) see no gap. The stubbed DEM
    misses it at the emulated calibration either way: by 8 % more force ("scaled", an error
    the parameters absorb: the DEM-refined baseline on fresh packings fits, "no gap" stands) or
    by a residual tail at 30 % of the peak that no baseline parameter makes ("tail": the refined
    runs miss too, a gap the emulators missed; no candidate is supported, so the top-ranked one
    is tried (detection_candidate), and its runs -- the stub's tail whatever the model -- do not
    fit it, first or refined: "unexplained")."""
    import cohesion_sa.gap.pipeline as pl

    from .test_diagnose import family

    def runs(config, effect, params, seeds, store=None):
        u = np.linspace(0, 4.0, 200)
        k, f_p, soft = params["k"], params["F_p"], params["soft"]
        f = (1.08 * family(u, k, f_p, soft) if dem == "scaled"
             else family(u, k, f_p, soft, c=0.3))
        return [np.column_stack([u, f])] * len(seeds), [float("nan")] * len(seeds)

    monkeypatch.setattr(dem_check, "_dem_runs", runs)
    case = write_curves(tmp_path / "case.csv", lab(0))
    result = diagnose_lab(case, EmulatorLibrary.load(library), confirm_runs=True,
                          directed="off")
    det = result["dem_detection"]
    assert det["p_before"] < pl.DEM_GAP_LEVEL and det["seeds"] == list(range(B + 10, B + 20))
    assert det["detects"] is detects and (det["p_refined"] < pl.DEM_GAP_LEVEL) is detects
    line = result["summary"].splitlines()[1]
    if detects:
        assert result["verdict"] == "unexplained" and result["best"] is None
        assert not any(c["supported"] for c in result["candidates"])
        assert det["unsupported"] and det["candidate"] == result["candidates"][0]["name"]
        assert det["explains"] is False
        assert result["dem_second_look"]["overturns"] is False
        assert "a gap the emulators missed" in line and "none supported" in line
    else:
        assert result["verdict"] == "no_gap" and "the emulators' calibration error" in line
    plain = diagnose_lab(case, EmulatorLibrary.load(library), confirm_runs=True,
                         refine_runs=False, directed="off")
    assert plain["verdict"] == "no_gap" and "dem_detection" not in plain


@pytest.mark.parametrize("candidate_runs, explains, overturns",
                         [("fit", True, None), ("scaled", False, True), ("inert", False, False)])
@pytest.mark.usefixtures("pinned_packings")
def test_a_dem_detected_gap_is_explained_only_if_its_candidates_dem_runs_fit(
        tmp_path, library, monkeypatch, candidate_runs, explains, overturns):
    """A DEM-detected gap (the baseline's stub DEM runs carry a tail no parameter makes) with a
    candidate the emulators support at the closed-testing level (its evidence p set to 0.005):
    it is named only if its own DEM runs fit the lab (as the arbiter decides), and the refined
    shrink is then measured on a third block of packings (B+20..B+29), not on the runs that decided
    the gap stands (B+10..B+19). Runs that miss at first get a second look on that third block:
    30 % more force ("scaled") is an emulator-sized error the recalibration absorbs, so the
    refined runs fit and the candidate stands; a candidate whose DEM runs carry the baseline's
    tail whatever its magnitude ("inert") misses there too and the gap stays unexplained."""
    import dataclasses

    import cohesion_sa.gap.pipeline as pl

    from .test_diagnose import family

    real = pl.diagnose

    def diagnose(*a, **k):
        d = real(*a, **k)
        top = dataclasses.replace(d.candidates[0], evidence_p=0.005)
        return dataclasses.replace(d, candidates=[top, *d.candidates[1:]])

    def force(effect, p, u):
        if effect is None or candidate_runs == "inert":
            return family(u, p["k"], p["F_p"], p["soft"], c=0.3)
        kw = {"c": p["c"]} if "c" in p else {"a": p["a"]}
        return family(u, p["k"], p["F_p"], p["soft"], **kw) * (
            1.0 if candidate_runs == "fit" else 1.3)

    seen = []
    monkeypatch.setattr(pl, "diagnose", diagnose)
    monkeypatch.setattr(dem_check, "_dem_runs", stub_dem(seen, force))
    case = write_curves(tmp_path / "case.csv", lab(0))
    result = diagnose_lab(case, EmulatorLibrary.load(library), confirm_runs=True,
                          directed="off")
    det = result["dem_detection"]
    top = result["candidates"][0]["name"]
    assert det["detects"] and det["candidate"] == top and det["explains"] is explains
    assert (top, tuple(range(B, B + 10))) in seen  # the candidate ran on the check's packings
    # every block in the lab's window: the check's, the refined runs', the third block
    assert all(B <= x < B + pl.packing_window(10) for _, run in seen for x in run)
    look = result.get("dem_second_look")
    if explains:
        assert look is None and result["first_check"] == {"verdict": "explained", "best": top}
    else:
        assert look["rule"] == "detection" and look["candidate"] == top
        assert look["seeds"] == list(range(B + 20, B + 30)) and look["overturns"] is overturns
        assert result["first_check"] == {"verdict": "unexplained", "best": None}
        assert "second look at " + top in result["summary"]
    if explains or overturns:
        assert result["verdict"] == "explained" and result["best"] == top
        assert result["dem_refined"]["seeds"] == list(range(B + 20, B + 30))
        third = tuple(range(B + 20, B + 30))
        assert (None, third) in seen and (top, third) in seen
        assert f"{top}'s DEM runs " + ("fit it" if explains else "do not fit it") in (
            result["summary"])
    if overturns:  # the refinement that decided is the one reported, not run again
        assert result["dem_refined"]["gap_after"] == look["gap_after"]
        assert look["p_after"] >= pl.CLOSE_LEVEL and "stands" in result["summary"]
        assert seen.count((top, tuple(range(B + 20, B + 30)))) == 1
    if not (explains or overturns):
        assert result["verdict"] == "unexplained" and "dem_refined" not in result
        assert f"{top}'s DEM runs do not fit it" in result["summary"]
        assert "do not fit it either" in result["summary"]


@pytest.mark.parametrize("candidate_runs", ["fit", "inert"])
@pytest.mark.usefixtures("pinned_packings")
def test_a_dem_detected_gap_without_a_supported_candidate_tries_the_top_ranked_one(
        tmp_path, library, monkeypatch, candidate_runs):
    """As above, but no candidate's evidence is set: none is supported (the emulators fit the
    lab with the baseline), so the top-ranked candidate's DEM runs decide
    (detection_candidate): where they fit the lab it is named, where they carry the baseline's
    tail whatever its magnitude ("inert") the gap stays unexplained; the rule itself names no
    one where the detected diagnosis names a candidate already, has none, or holds a supported
    one that does not close. (Mutants: the
    rule left out fails "fit"; the candidate named without its runs deciding fails
    "inert".)"""
    import dataclasses

    import cohesion_sa.gap.pipeline as pl

    from .test_diagnose import family

    def force(effect, p, u):
        if effect is None or candidate_runs == "inert":
            return family(u, p["k"], p["F_p"], p["soft"], c=0.3)
        kw = {"c": p["c"]} if "c" in p else {"a": p["a"]}
        return family(u, p["k"], p["F_p"], p["soft"], **kw)

    seen = []
    monkeypatch.setattr(dem_check, "_dem_runs", stub_dem(seen, force))
    case = write_curves(tmp_path / "case.csv", lab(0))
    result = diagnose_lab(case, EmulatorLibrary.load(library), confirm_runs=True,
                          directed="off")
    det = result["dem_detection"]
    top = result["candidates"][0]["name"]
    assert det["detects"] and not any(c["supported"] for c in result["candidates"])
    assert det["unsupported"] and det["candidate"] == top
    assert (top, tuple(range(B, B + 10))) in seen
    if candidate_runs == "fit":
        assert det["explains"] and result["verdict"] == "explained" and result["best"] == top
    else:
        assert not det["explains"] and result["verdict"] == "unexplained"
        assert result["best"] is None
    d = pl.dem_detected(pl.diagnose(*_args_of(case, library)))
    assert d.best is None and not any(c.supported for c in d.candidates)
    assert pl.detection_candidate(d) is d.candidates[0]
    assert pl.detection_candidate(dataclasses.replace(d, best=top)) is None
    assert pl.detection_candidate(dataclasses.replace(d, candidates=[])) is None
    # a supported candidate that does not close: not this rule's case (none supported)
    held = [dataclasses.replace(d.candidates[-1], evidence_p=0.001,
                                fit=dataclasses.replace(d.candidates[-1].fit, p_value=0.001)),
            *d.candidates[:-1]]
    assert held[0].supported and pl.detection_candidate(
        dataclasses.replace(d, candidates=held)) is None


def _args_of(case, library):
    """(lab features, baseline emulator, candidate emulators) as diagnose_lab passes them."""
    from cohesion_sa.gap.synth import read_lab

    lib = EmulatorLibrary.load(library)
    curves, offsets = read_lab(case, None)
    return curves, lib.baseline, dict(lib.candidates)


def test_a_dem_check_on_the_emulators_training_packings_is_refused():
    """Their packings' offsets are in the emulators' means (confirm_seeds says why): a check
    or a refinement given such seeds is an error that names them."""
    from types import SimpleNamespace

    from cohesion_sa.gap.packings import _not_training
    from cohesion_sa.gap.pipeline import check_seeds, confirm

    with pytest.raises(ValueError, match=r"seeds \[6, 7\] are training packings"):
        confirm(SimpleNamespace(lab=None), "quick", seeds=(6, 7, 8, 9))
    with pytest.raises(ValueError, match="refine: seeds"):
        _not_training((0, 20), "refine")
    _not_training(check_seeds(24), "confirm")  # the rule's own packings pass


def test_the_overlay_names_the_refined_baseline_that_decided():
    """The baseline runs' legend carries the refined baseline's gap where one was run: an
    explained answer's refinement, or a DEM detection's refined runs (which decide its "no
    gap"; drawn beside the first check's gap, they say why a near miss is not a gap)."""
    import cohesion_sa.gap.pipeline as pl

    curves = [np.column_stack([np.linspace(0, 2, 5), np.linspace(0, 1, 5)])]
    conf = pl.Confirmation((8, 9), curves, 0.55, None, None, 0.029, float("nan"))
    assert pl.baseline_label(conf) == "baseline DEM (gap 0.55)"
    det = {"gap_refined": 0.0, "p_refined": 0.49}
    assert pl.baseline_label(conf, detection=det) == (
        "baseline DEM (gap 0.55; refined 0.00, p 0.49)")
    ref = pl.Refinement((10, 11), {}, {}, curves, curves, 0.3, 0.1, 0.2, 0.6)
    assert pl.baseline_label(conf, ref, det) == "baseline DEM (gap 0.55; refined 0.30)"


def _ranked(*rows):
    """CandidateResults from (name, misfit p, likelihood ratio, evidence p) rows."""
    import dataclasses

    return [dataclasses.replace(_candidate(n, p, evidence_p=ev), likelihood_ratio=lr)
            for n, p, lr, ev in rows]


def test_runoff_rivals_are_the_closing_candidates_near_the_named_ones_ratio():
    from cohesion_sa.gap.diagnose import AMBIGUITY, Diagnosis, ModelFit
    from cohesion_sa.gap.pipeline import runoff_rivals

    base = ModelFit("baseline", None, 0.001, {}, 0.9)
    ranked = _ranked(("viscosity", 0.35, 9.2, 0.0095),   # named
                     ("weak_plane", 0.47, 8.5, 0.012),   # closes, within 2, unsupported: a rival
                     ("weibull", 0.30, 9.2 - AMBIGUITY, 0.02),  # on the margin: a rival
                     ("residual", 0.04, 9.0, 0.005),     # near, but leaves a gap
                     ("compliance", 0.60, 7.1, 0.03))    # closes, beyond the margin
    d = Diagnosis("explained", "viscosity", base, ranked)
    assert [c.name for c in runoff_rivals(d)] == ["weak_plane", "weibull"]
    alone = [ranked[0], ranked[3], ranked[4]]  # near ones leave a gap, closing ones are far
    assert runoff_rivals(Diagnosis("explained", "viscosity", base, alone)) == []
    # the named one need not rank first: a closing candidate above it is a rival too
    assert [c.name for c in runoff_rivals(Diagnosis("explained", "compliance", base,
                                                    ranked))] == ["viscosity", "weak_plane",
                                                                  "weibull"]
    assert runoff_rivals(Diagnosis("unexplained", None, base, ranked)) == []
    assert runoff_rivals(Diagnosis("no_gap", None, base, ranked)) == []


@pytest.mark.parametrize("truth", ["residual", "rounding", "neither"])
def test_the_dem_runoff_names_the_tied_candidate_whose_runs_fit(tmp_path, library, monkeypatch,
                                                                 truth):
    """The emulators name residual with rounding tied (its ratio moved to within AMBIGUITY, its
    misfit closing); the stub DEM runs of the ``truth`` effect carry the lab's own residual curve
    and the other's 15 % less force: the runoff names ``truth`` either way, its runs are the
    check's "after", and the summary says so; with ``neither`` (residual's runs 20 % short,
    rounding's 10 %) rounding's runs are the nearer but miss the lab, so residual stays named
    for the refutation to judge; without the tie no rival is run. (Mutants: the runoff keeping
    the emulated best, or taking the larger gap, fail the ``rounding`` case; one that takes a
    nearer rival that does not settle fails ``neither``.)"""
    import dataclasses

    import cohesion_sa.gap.pipeline as pl

    from .test_diagnose import family

    real = pl.diagnose
    tie = {"on": True}

    def tied(*a, **k):
        d = real(*a, **k)
        res = next(c for c in d.candidates if c.name == "residual")
        lr = res.likelihood_ratio - (0.5 if tie["on"] else 5.0)
        cands = [dataclasses.replace(c, likelihood_ratio=lr,
                                     fit=dataclasses.replace(c.fit, p_value=0.3))
                 if c.name == "rounding" else c for c in d.candidates]
        return dataclasses.replace(d, candidates=sorted(cands, key=lambda c: -c.likelihood_ratio))

    def force(effect, p, u):
        if effect is None:
            return family(u, p["k"], p["F_p"], p["soft"])
        lab_like = family(u, 10.0, 15.0, 0.4, c=0.25)  # the lab's mean curve
        if truth == "neither":
            return (0.8 if effect == "residual" else 0.9) * lab_like
        return lab_like if effect == truth else 0.85 * lab_like

    seen = []
    monkeypatch.setattr(pl, "diagnose", tied)
    monkeypatch.setattr(dem_check, "_dem_runs", stub_dem(seen, force))
    case = write_curves(tmp_path / "case.csv", lab(7, c=0.25))
    lib = EmulatorLibrary.load(library)
    result = diagnose_lab(case, lib, confirm_runs=True, refine_runs=False)
    run = result["dem_runoff"]
    assert [r["candidate"] for r in run["runs"]] == ["residual", "rounding"]
    gaps = {r["candidate"]: r["gap_after"] for r in run["runs"]}
    if truth == "neither":
        assert gaps["rounding"] < gaps["residual"]
        assert run["runs"][1]["p_after"] < pl.CLOSE_LEVEL
        assert run["winner"] == "residual" and result["best"] != "rounding"
        assert "nearest" not in result["summary"] and "kept" in result["summary"]
        return
    assert run["emulated_best"] == "residual" and run["winner"] == truth
    assert gaps[truth] < gaps[next(n for n in gaps if n != truth)]
    assert result["verdict"] == "explained" and result["best"] == truth
    assert result["dem_confirmation"]["gap_after"] == gaps[truth]
    assert seen.count(("rounding", tuple(result["dem_confirmation"]["seeds"]))) == 1
    assert result["alternatives"] == []  # the runs told the two apart
    assert result["summary"].splitlines()[1].startswith(
        "the emulators could not tell residual from rounding")
    assert f"nearest: {truth}" in result["summary"]
    tie["on"] = False
    seen.clear()
    result = diagnose_lab(case, lib, confirm_runs=True, refine_runs=False)
    assert "dem_runoff" not in result
    # residual's own runs then judge it alone: with the lab's curve it stands; 15 % short of
    # the lab's force it is refuted where dem_refute's rule says so -- whether its magnitude
    # counts as at its range's end reads the test family's kinked optimiser outcome (its
    # interval spanned the range with the ductility floor at 1e-4, is NaN at 0.01), so the
    # answer is checked against the record, the rule against its own tests
    if truth == "residual":
        assert result["best"] == "residual" and "dem_refuted" not in result
    else:
        assert (result["best"] is None) == ("dem_refuted" in result)
        assert result["best"] in (None, "residual")
    assert all(effect != "rounding" for effect, _ in seen)


def _runner(name, gap, p, refined_gap=None, refined_p=None):
    r = {"candidate": name, "gap_after": gap, "p_after": p}
    if refined_gap is not None:
        r.update(refined_gap_after=refined_gap, refined_p_after=refined_p)
    return r


def test_the_refined_runoff_names_the_nearest_runner_that_closes_half_the_refined_gap():
    """Figures of the stored runoffs (docs/results/blind_check_s27/refined_runoff_probe.jsonl):
    the right weak planes the first runs named viscosity take the name by their refined runs
    (2065 case022: refined 0.00 p 0.49 against 0.86 p 0.015, refined baseline 1.23; 2067
    case007: 0.46 p 0.28 against 0.50 p 0.25, baseline 0.98 -- closing 53 % against 49.5 %);
    the imitator that settles closing 28 % of the gap does not (2066 case011 removed:
    viscosity 0.63 p 0.10, baseline 0.87), so the first runs decide and the named one stays;
    where no runner is refined, or none settles, the first runs' rule stands as it was; among
    eligible runners both blocks of runs rank them. (Mutants: a bar of 0.25, refined runs
    ignored, the larger gap taken, or the refined runs alone ranking.)"""
    from cohesion_sa.gap.pipeline import RUNOFF_REFINED_SHRINK, runoff_winner

    assert RUNOFF_REFINED_SHRINK == 0.5
    R = _runner
    # (runners as (name, gap after, p, refined gap after, refined p), the check's gap before,
    # the refined baseline's gap, the answer)
    table = [
        # the weak planes the first runs lost (2065 case022, 2067 case007)
        ([R("viscosity", 0.913, 0.0097, 0.862, 0.0145), R("weak_plane", 1.232, 0.0015, 0.0,
                                                          0.4936)], 1.30, 1.234,
         ("weak_plane", "refined")),
        ([R("viscosity", 0.824, 0.0545, 0.496, 0.2499), R("weak_plane", 1.243, 0.0035, 0.459,
                                                          0.2802)], 1.0, 0.983,
         ("weak_plane", "refined")),
        # the imitator that settles closing 28 % (2066 case011 removed)
        ([R("weibull", 1.114, 0.0060, 1.004, 0.0120), R("viscosity", 1.006, 0.0115, 0.625,
                                                        0.1007)], 1.2, 0.871,
         ("weibull", "check")),
        # both settle and close half: the nearer by both blocks of runs (2064 case016: residual
        # 0.83 + 0.14 against the Weibull's 1.14 + 0.66) -- the named one's too, either order
        ([R("residual", 0.830, 0.0957, 0.140, 0.5459), R("weibull", 1.144, 0.0205, 0.656,
                                                         0.1767)], 1.5, 2.882,
         ("residual", "refined")),
        # refined runs alike, first runs apart: the first runs count too (2074 case009:
        # viscosity 0.35 + 0.47 against the weak plane's 0.74 + 0.46), either order
        ([R("viscosity", 0.35, 0.342, 0.47, 0.233), R("weak_plane", 0.74, 0.0712, 0.46, 0.239)],
         0.92, 1.12, ("viscosity", "refined")),
        # closing more than half but missing the lab (p < CLOSE_LEVEL) is no refined answer
        ([R("viscosity", 0.5, 0.2, 0.9, 0.2), R("weak_plane", 0.4, 0.3, 0.2, 0.04)], 1.0, 1.0,
         ("weak_plane", "check")),
        # the first runs' rule without refined figures: a nearer rival must settle the gap
        ([R("viscosity", 0.6, 0.03), R("weak_plane", 0.4, 0.04)], 1.0, None,
         ("viscosity", "check")),
        ([R("viscosity", 0.6, 0.03), R("weak_plane", 0.4, 0.06)], 1.0, None,
         ("weak_plane", "check")),
        # no refined gap to close (a refined baseline that fits): the first runs decide
        ([R("viscosity", 0.0, 0.67, 0.222, 0.40), R("weak_plane", 0.3, 0.34, 0.401, 0.24)],
         0.9, 0.0, ("viscosity", "check")),
    ]
    for runs, before, refined_before, want in table:
        assert runoff_winner(runs, before, refined_before) == want
        if want[0] == runs[0]["candidate"] and want[1] == "refined":
            assert runoff_winner(runs[::-1], before, refined_before) == want


@pytest.mark.usefixtures("pinned_packings")
def test_the_refined_runoff_names_the_runner_whose_refined_runs_fit(tmp_path, library,
                                                                    monkeypatch):
    """The emulators name residual with rounding tied (as in the runoff test above). The stub
    DEM runs of residual carry the lab's curve on the check's packings and 15 % less force on
    the refined ones; rounding's the other way round (its emulator off at its first point, as
    the weak planes the first runs lost were). With the refinement the runoff names rounding
    by its refined runs (``decided_by`` "refined"), the refined baseline run once for both
    runners, and the winner's refinement is the one the later rules read and report, not run
    again; with ``refine_runs=False`` the first runs keep residual. (Mutants: refined figures
    ignored; the winner's refinement run a second time.)"""
    import dataclasses

    import cohesion_sa.gap.pipeline as pl

    from .test_diagnose import family

    real = pl.diagnose

    def tied(*a, **k):
        d = real(*a, **k)
        res = next(c for c in d.candidates if c.name == "residual")
        cands = [dataclasses.replace(c, likelihood_ratio=res.likelihood_ratio - 0.5,
                                     fit=dataclasses.replace(c.fit, p_value=0.3))
                 if c.name == "rounding" else c for c in d.candidates]
        return dataclasses.replace(d, candidates=sorted(cands, key=lambda c: -c.likelihood_ratio))

    seen = []

    def runs(config, effect, params, seeds, store=None):
        seen.append((effect, tuple(seeds)))
        u = np.linspace(0, 4.0, 200)
        if effect is None:
            f = family(u, params["k"], params["F_p"], params["soft"])
        else:
            refined = min(seeds) > B
            lab_like = family(u, 10.0, 15.0, 0.4, c=0.25)
            f = lab_like if (effect == "rounding") == refined else 0.85 * lab_like
        return [np.column_stack([u, f])] * len(seeds), [float("nan")] * len(seeds)

    monkeypatch.setattr(pl, "diagnose", tied)
    monkeypatch.setattr(dem_check, "_dem_runs", runs)
    case = write_curves(tmp_path / "case.csv", lab(7, c=0.25))
    lib = EmulatorLibrary.load(library)
    result = diagnose_lab(case, lib, confirm_runs=True, refine_runs=True)
    run = result["dem_runoff"]
    assert "refinements" not in run  # the Refinement object is not in the record
    json.dumps(result)
    check, refined = tuple(result["dem_confirmation"]["seeds"]), tuple(run["refined_seeds"])
    assert min(refined) == max(check) + 1
    by = {r["candidate"]: r for r in run["runs"]}
    assert by["rounding"]["gap_after"] > by["residual"]["gap_after"]  # the first runs' pick
    assert by["rounding"]["refined_gap_after"] < by["residual"]["refined_gap_after"]
    assert by["rounding"]["refined_shrink"] >= pl.RUNOFF_REFINED_SHRINK
    assert run["winner"] == "rounding" and run["decided_by"] == "refined"
    assert run["nearest"] == "residual" and run["refined_nearest"] == "rounding"
    assert result["verdict"] == "explained" and result["best"] == "rounding"
    assert result["dem_refined"]["gap_after"] == by["rounding"]["refined_gap_after"]
    assert result["dem_refined"]["seeds"] == list(refined)
    assert seen.count((None, refined)) == 1
    assert seen.count(("rounding", refined)) == 1 and seen.count(("residual", refined)) == 1
    assert "rounding's refined runs fit the lab closing at least 50%" in result["summary"]
    seen.clear()
    plain = diagnose_lab(case, lib, confirm_runs=True, refine_runs=False)
    assert plain["dem_runoff"]["decided_by"] == "check"
    assert plain["dem_runoff"]["winner"] == "residual"
    assert all(s == check for _, s in seen)


@pytest.mark.parametrize("p_after, stands", [(0.0145, True), (0.034, True), (0.0499, True),
                                             (0.05, False), (0.32, False)])
def test_a_refutation_is_overturned_only_by_refined_runs_that_fit_at_the_closing_level(
        p_after, stands):
    """The second look's bar is SECOND_LOOK_LEVEL = CLOSE_LEVEL (0.05; 0.01 before session 26:
    the imitators it let through sat at refined p 0.015 - 0.048)."""
    from types import SimpleNamespace

    from cohesion_sa.gap.pipeline import CLOSE_LEVEL, SECOND_LOOK_LEVEL, second_look_refutes

    assert SECOND_LOOK_LEVEL == CLOSE_LEVEL
    assert second_look_refutes(SimpleNamespace(p_after=p_after)) is stands


def test_the_clearance_line_says_whether_the_dem_check_confirmed_the_gap():
    """The refined clearance's summary line: "confirmed" where the check's baseline p was below
    CONFIRM_LEVEL; otherwise the check did not rule the gap out, too weak (power < 0.9) for the
    veto (2071 case010: p 0.32)."""
    from cohesion_sa.gap.pipeline import clearance_line

    clear = {"emulated_best": "viscosity", "p_before_refined": 0.233, "level": 0.1,
             "gap_before_refined": 0.39}
    assert "the DEM check confirmed, but" in clearance_line(clear, 0.02)
    line = clearance_line(clear, 0.322)
    assert "did not rule out (p = 0.322, too weak a check to veto it)" in line
    assert line.endswith("not a gap") and "p = 0.233 >= 0.1" in line


def test_a_no_gap_lab_gets_the_directed_test_reported_beside_its_verdict(tmp_path, library,
                                                                         monkeypatch):
    """``directed="report"``: an effect-free lab left at "no gap" gets the DEM test aimed at each
    candidate -- the baseline's check runs reused, each candidate run on the same packings at
    half its parameter's range (residual c = 0.2, rounding a = 0.5) -- reported as
    ``dem_directed`` and in the summary's last line; the verdict and every other record are
    those of the diagnosis without it. Off by default: no candidate runs at all."""
    import cohesion_sa.gap.pipeline as pl

    from .test_diagnose import family

    def force(effect, p, u):
        extra = ({"c": p["c"]} if effect == "residual" else
                 {"a": p["a"]} if effect == "rounding" else {})
        return family(u, p["k"], p["F_p"], p["soft"], **extra)

    seen, params = [], []
    stub = stub_dem(seen, force)

    def runs(config, effect, p, seeds, store=None):
        params.append((effect, dict(p)))
        curves, fr = stub(config, effect, p, seeds, store)
        # each packing's force a little higher than the one before (0.01 % a seed, far below
        # the features' 1 % floor), so the runs' rows show the packings' order
        return [c * [1.0, 1.0 + 1e-4 * s] for c, s in zip(curves, seeds, strict=True)], fr

    import cohesion_sa.gap.directed as dt

    tests = []
    real_run = dt.run_directed

    def run_directed(*a, **k):
        tests.append(real_run(*a, **k))
        return tests[-1]

    monkeypatch.setattr(dem_check, "_dem_runs", runs)
    monkeypatch.setattr(dt, "run_directed", run_directed)
    case = write_curves(tmp_path / "case.csv", lab(0))
    lib = EmulatorLibrary.load(library)
    # the stand-in emulators have no specimen scatter, so no detection limit of their own:
    # residual's given at a quarter of its range, rounding's none (the whole range missed)
    par = {c: lib.candidates[c].space.parameters[-1] for c in ("residual", "rounding")}
    limits = {"residual": {"parameter": par["residual"].name, "limit": par["residual"].low
                           + 0.25 * (par["residual"].high - par["residual"].low)},
              "rounding": {"parameter": par["rounding"].name, "limit": None}}
    monkeypatch.setattr(pl, "detection_limits", lambda *a, **k: limits)
    plain = diagnose_lab(case, lib, confirm_runs=True, directed="off")
    assert plain["verdict"] == "no_gap" and "dem_directed" not in plain
    assert not any(e is not None for e, _ in seen)
    seen.clear()
    params.clear()
    result = diagnose_lab(case, lib, confirm_runs=True, directed="report")
    aimed = result["dem_directed"]
    check = tuple(result["dem_confirmation"]["seeds"])
    # the check's packings and the ones after them, DIRECTED_PACKINGS in all: the baseline runs
    # on the new ones only (its check runs reused), each candidate on all
    packs = pl.directed_seeds(check)
    assert len(packs) == 20 and packs[: len(check)] == check
    assert [(e, s) for e, s in seen if e is not None] == [("residual", packs),
                                                         ("rounding", packs)]
    assert [s for e, s in seen if e is None][-1] == packs[len(check):]
    ran = {e: p for e, p in params if e is not None}
    assert ran["residual"]["c"] == pytest.approx(0.2) and ran["rounding"]["a"] == pytest.approx(0.5)
    assert aimed["magnitudes"] == {"residual": pytest.approx(0.2), "rounding": pytest.approx(0.5)}
    assert set(aimed["z"]) == {"residual", "rounding"} and aimed["seeds"] == list(packs)
    # the baseline's rows in the packings' order: the check's reused runs, then the new ones
    from cohesion_sa.gap.features import FEATURES

    f_max = FEATURES.index("log_F_max")
    for rows in (tests[-1].runs["baseline"], *tests[-1].runs["candidates"].values()):
        assert np.all(np.diff(rows[:, f_max]) > 0)
    # beside it, what the check's packings alone say (session 30's ten-packing test)
    block = aimed["check_block"]
    assert block["packings"] == len(check) and set(block["z"]) == {"residual", "rounding"}
    assert all(block["thresholds"][c] > aimed["thresholds"][c] for c in aimed["z"])
    # each candidate's share of the level: its range's part below its detection limit,
    # normalised -- 0.25 and 1 of the range: 0.2 and 0.8 -- and its point t(19)'s at 1 % of it
    from scipy.stats import t

    assert result["detection_limits"] == limits
    assert aimed["shares"] == pytest.approx({"residual": 0.2, "rounding": 0.8})
    assert aimed["thresholds"] == pytest.approx({"residual": t.isf(0.002, 19),
                                                 "rounding": t.isf(0.008, 19)})
    assert aimed["dof"] == 19
    last = result["summary"].splitlines()[-1]
    assert f"residual {aimed['z']['residual']:.1f} ({t.isf(0.002, 19):.2f})" in last
    # the stub's runs are the lab's own family without noise: no direction stands out
    assert aimed["seen"] is False and aimed["pointed"] is None
    assert all(abs(z) < aimed["thresholds"][c] for c, z in aimed["z"].items() if np.isfinite(z))
    assert result["summary"].splitlines()[-1].startswith("DEM test aimed at each candidate")
    assert (result["directed"], plain["directed"]) == ("report", "off")
    keep = {k: v for k, v in result.items()
            if k not in ("dem_directed", "summary", "seconds", "directed")}
    # compared as JSON text (a record's NaN is unequal to itself as a float)
    assert (json.dumps(keep, sort_keys=True, default=float) == json.dumps(
        {k: v for k, v in plain.items() if k not in ("summary", "seconds", "directed")},
        sort_keys=True, default=float))


def test_the_directed_tests_packings_follow_the_checks():
    """The directed test's packings: the check's, then the ones after its last, up to the
    number asked; a check with as many or more is kept as it is; fewer than two refused."""
    from cohesion_sa.gap.directed import DIRECTED_PACKINGS
    from cohesion_sa.gap.pipeline import directed_seeds

    check = tuple(range(8, 18))
    assert directed_seeds(check) == tuple(range(8, 8 + DIRECTED_PACKINGS))
    assert directed_seeds(check, 12) == tuple(range(8, 20))
    assert directed_seeds(check, 10) == check and directed_seeds(check, 4) == check
    assert directed_seeds((3, 9, 5), 5) == (3, 9, 5, 10, 11)
    with pytest.raises(ValueError, match="packings = 1"):
        directed_seeds(check, 1)


@pytest.mark.parametrize("accounts, p_after, explains", [(True, 0.5, True),
                                                         (False, 0.5, False),
                                                         (True, 0.01, False)])
def test_the_directed_test_decides_a_no_gap_where_it_sees_a_gap(tmp_path, library, monkeypatch,
                                                                accounts, p_after, explains):
    """``directed="decide"``: where the test aimed at each candidate sees a gap (here a stand-in
    detection: the lab lies 4 sd of log_energy along residual's direction from the baseline's
    runs), the candidate it points to is run at its calibrated point on the check's packings
    (``confirm`` of the trial "explained"), and decides: runs that sit where the lab is and fit
    it (p 0.5) -> "explained (residual)"; runs that sit where the baseline's do, or that sit
    where the lab is but miss it overall (p 0.01) -> "unexplained". The record carries the
    decision and the summary says it."""
    import cohesion_sa.gap.pipeline as pl
    from cohesion_sa.gap import directed as dt
    from cohesion_sa.gap.calibrate import LabFeatures
    from cohesion_sa.gap.synth import read_lab_curves

    from .test_diagnose import family

    case = write_curves(tmp_path / "case.csv", lab(0))
    values = LabFeatures.from_curves(read_lab_curves(case)).values
    rng = np.random.default_rng(5)
    p = values.shape[1]
    cols = np.all(np.isfinite(values), axis=0)
    delta = np.zeros(p)
    delta[4] = 0.05  # log_energy, 5 sd of the runs' 1 % scatter
    base_runs = values.mean(axis=0) - 4 * delta + 0.01 * rng.standard_normal((10, p))
    base_runs[:, ~cols] = np.nan
    cand = {"residual": base_runs + delta, "rounding": base_runs + np.roll(delta, 1)}
    det = dt.directed_detection(values, base_runs, cand, np.zeros((p, 3)),
                                {"residual": 0.2, "rounding": 0.5}, range(8, 18))
    assert det.pointed == "residual"
    monkeypatch.setattr(pl, "directed_check", lambda *a, **k: det)
    real_confirm = pl.confirm
    tried = []

    def confirm(diagnosis, *a, **k):
        conf = real_confirm(diagnosis, *a, **k)
        if diagnosis.best is None:
            return conf
        tried.append((diagnosis.verdict, diagnosis.best, tuple(k["seeds"])))
        where = values.mean(axis=0) if accounts else base_runs.mean(axis=0)
        runs = where + 0.01 * rng.standard_normal((10, p))
        return pl.Confirmation(conf.seeds, conf.baseline_curves, conf.gap_before,
                               conf.baseline_curves, 0.1, conf.p_before, p_after,
                               conf.baseline_features, runs)

    seen = []
    monkeypatch.setattr(dem_check, "_dem_runs", stub_dem(seen, lambda e, q, u: family(
        u, q["k"], q["F_p"], q["soft"])))
    monkeypatch.setattr(pl, "confirm", confirm)
    monkeypatch.setattr(directed_dem, "confirm", confirm)  # the decision's own runs
    result = diagnose_lab(case, EmulatorLibrary.load(library), confirm_runs=True,
                          directed="decide")
    check = tuple(result["dem_confirmation"]["seeds"])
    assert tried == [("explained", "residual", check)]
    dec = result["dem_directed"]["decision"]
    assert dec["candidate"] == "residual" and dec["accounts"] is accounts
    # the confirmation the verdict's rules read, kept with the decision (no candidate ran)
    assert dec["confirmation_before"]["seeds"] == list(check)
    assert dec["confirmation_before"]["gap_after"] is None
    assert dec["explains"] is explains and dec["p_after"] == p_after
    if explains:
        assert (result["verdict"], result["best"]) == ("explained", "residual")
        assert "it explains the gap" in result["summary"].splitlines()[-1]
    else:
        assert (result["verdict"], result["best"]) == ("unexplained", None)
        assert "do not account for it: unexplained" in result["summary"].splitlines()[-1]
    with pytest.raises(ValueError, match="directed"):
        diagnose_lab(case, EmulatorLibrary.load(library), confirm_runs=True, directed="yes")


def _globals_read(fn) -> set:
    """The global names ``fn``'s code reads, its nested functions' included."""
    names, codes = set(), [fn.__code__]
    while codes:
        code = codes.pop()
        names |= set(code.co_names)
        codes += [c for c in code.co_consts if hasattr(c, "co_names")]
    return names


@pytest.mark.parametrize("module, caller, stubbed", [
    ("pipeline", "diagnose_lab", ("diagnose", "lab_packing_base")),
    # diagnose_lab's stages
    ("pipeline", "_LabCheck.dem_check", ("confirm",)),
    ("pipeline", "_refinement_of", ("refine",)),
    ("pipeline", "_detection", ("refine",)),
    ("pipeline", "_arbiter", ("refine",)),
    ("pipeline", "_directed", ("directed_check", "detection_limits")),
    ("pipeline", "_veto_and_refute", ("veto_power", "at_range_bound")),
    ("dem_check", "_dem_check", ("_dem_runs",)),
    ("dem_rules", "dem_veto", ("vetoes", "veto_power")),
    ("dem_rules", "overrules", ("OVERRULE_SHRINK",)),
    ("directed_dem", "directed_decision", ("confirm",)),
])
def test_the_names_the_tests_stub_are_read_where_they_are_stubbed(module, caller, stubbed):
    """These tests stub a function (monkeypatch.setattr) in the module whose code calls it:
    pipeline re-exports every part's names, and a stand-in set on a re-export that nothing in
    pipeline reads would not take (the run would reach the DEM). Each stubbed name is read by
    the caller the tests mean it for, in that module, so moving a caller to another module
    fails here instead of running unstubbed."""
    import importlib

    mod = importlib.import_module(f"cohesion_sa.gap.{module}")
    fn = mod
    for part in caller.split("."):
        fn = getattr(fn, part)
    read = _globals_read(fn)
    assert set(stubbed) <= read, sorted(set(stubbed) - read)
    assert all(hasattr(mod, n) for n in stubbed)
