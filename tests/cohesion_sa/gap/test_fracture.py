"""Where the specimen broke: the optional observable that tells a flaw from a weaker bond.

The test double: the analytic curve family of :mod:`tests.cohesion_sa.gap.test_diagnose`, plus a
fracture offset. The baseline breaks near mid-length (mean offset 3 mm); a ``flaw`` lowers the
peak by 30 % of its magnitude -- which the baseline imitates exactly with a lower F_p, so on the
curves alone the flaw cannot be seen -- and moves the rupture to the flaw (offset 3 + 4.5 a mm).
With the lab's fracture positions the diagnosis must see the gap, place it in the "rupture"
region, name the flaw, and answer "unexplained" when the flaw is not in the library.
"""

import json

import numpy as np
import pytest

from cohesion_sa.gap.diagnose import diagnose
from cohesion_sa.gap.features import (
    FEATURES,
    FRACTURE,
    REGION_OF,
    curve_features,
    feature_matrix,
    fracture_offset,
    run_fracture_offset,
)
from cohesion_sa.gap.synth import (
    Noise,
    fractures_path,
    read_fractures,
    read_lab,
    synth_case,
    write_case,
    write_fractures,
)
from cohesion_sa.space import Parameter, ParameterSpace

from .test_diagnose import BASE, GRID, family, family_curve

FLAW = Parameter("a", 0.0, 1.0)
ROUNDING = Parameter("r", 0.0, 1.0)
BASE_OFFSET, FLAW_SHIFT, OFFSET_SD = 3.0, 4.5, 1.5


class FlawEmulator:
    """Exact features of the family with a fracture offset; ``effect``: None, "flaw" (weaker
    peak, rupture at the flaw) or "rounding" (a bent rise, as in test_diagnose)."""

    replicate_sd = None

    def __init__(self, effect=None):
        self.effect = effect
        extra = {"flaw": (FLAW,), "rounding": (ROUNDING,)}.get(effect, ())
        self.space = ParameterSpace(BASE + extra)

    def predict_features(self, X):
        X = np.atleast_2d(X)
        rows = []
        for row in X:
            k, f_p, soft = row[:3]
            a = row[3] if self.effect == "flaw" else 0.0
            bend = row[3] if self.effect == "rounding" else 0.0
            curve = family_curve(k, f_p * (1 - 0.3 * a), soft, a=bend)
            rows.append(curve_features(curve, BASE_OFFSET + FLAW_SHIFT * a))
        F = np.vstack(rows)
        return F, np.zeros_like(F)


def flaw_lab(seed, a=0.0, k_rep=5):
    """Replicate curves (5 % scatter in k and F_p, 10 % in soft, 0.1 N noise) and fracture
    offsets (sd 1.5 mm about 3 + 4.5 a, folded at 0)."""
    rng = np.random.default_rng(seed)
    u = np.linspace(0, 4.0, 200)
    curves, fractures = {}, {}
    for r in range(k_rep):
        f = family(u, 10 * (1 + 0.05 * rng.standard_normal()),
                   15 * (1 - 0.3 * a) * (1 + 0.05 * rng.standard_normal()),
                   0.4 * (1 + 0.1 * rng.standard_normal()))
        curves[f"rep{r}"] = np.column_stack([u, f + 0.1 * rng.standard_normal(u.size)])
        fractures[f"rep{r}"] = abs(BASE_OFFSET + FLAW_SHIFT * a
                                   + OFFSET_SD * rng.standard_normal())
    return curves, fractures


CANDIDATES = {"flaw": FlawEmulator("flaw"), "rounding": FlawEmulator("rounding")}


def test_the_feature_is_the_unsigned_distance_from_mid_length():
    assert FEATURES[-1] == FRACTURE and REGION_OF[FRACTURE] == "rupture"
    assert fracture_offset(18.0, 50.0) == fracture_offset(32.0, 50.0) == pytest.approx(7.0)
    assert np.isnan(fracture_offset(None, 50.0)) and np.isnan(fracture_offset(20.0, None))
    assert run_fracture_offset({"fracture_x_mm": 20.0, "length_m": 0.05}) == pytest.approx(5.0)
    assert np.isnan(run_fracture_offset({"fracture_x_mm": None, "length_m": 0.05}))
    curve = np.column_stack([GRID, family(GRID, 10.0, 15.0, 0.4)])
    assert np.isnan(curve_features(curve)[-1]) and curve_features(curve, 4.0)[-1] == 4.0
    np.testing.assert_array_equal(curve_features(curve)[:-1], curve_features(curve, 4.0)[:-1])
    with pytest.raises(ValueError, match="2 curves but 1 fracture offsets"):
        feature_matrix([curve, curve], [1.0])


def test_a_flaw_the_curves_cannot_show_is_found_by_where_the_specimens_broke():
    curves, fractures = flaw_lab(11, a=0.8)
    blind = diagnose(curves, FlawEmulator(), CANDIDATES, seed=0)
    # the baseline imitates the weaker peak with a lower F_p: on the curves alone, no gap
    assert blind.verdict == "no_gap", blind.to_dict()
    assert FRACTURE not in blind.baseline.features
    seen = diagnose(curves, FlawEmulator(), CANDIDATES, seed=0, fractures=fractures)
    assert seen.verdict == "explained" and seen.best == "flaw", seen.to_dict()
    assert seen.baseline.regions["rupture"] == [FRACTURE]
    got = seen.best_candidate.calibration.params["a"]
    # five offsets of sd 1.5 mm pin a = (offset - 3) / 4.5 to about 0.3 (two standard errors)
    assert abs(got - 0.8) < 0.3
    assert seen.shrink > 0.8
    # without the flaw in the library the rupture gap is one no candidate explains
    rest = diagnose(curves, FlawEmulator(), {"rounding": CANDIDATES["rounding"]}, seed=0,
                    fractures=fractures)
    assert rest.verdict == "unexplained", rest.to_dict()


def test_fracture_positions_of_flaw_free_specimens_raise_no_alarm():
    alarms = 0
    for seed in range(20, 26):
        curves, fractures = flaw_lab(seed)
        alarms += diagnose(curves, FlawEmulator(), CANDIDATES, seed=0,
                           fractures=fractures).verdict != "no_gap"
    # the gap is declared at 1 %: six effect-free labs give one alarm with probability ~0.06,
    # two with ~0.0015 (a fracture feature whose null were wrong would alarm on most)
    assert alarms <= 1


class CurvesOnly(FlawEmulator):
    """The same model, emulated without the fracture offset (as a library trained without it)."""

    def predict_features(self, X):
        F, sd = super().predict_features(X)
        F[:, -1] = np.nan
        return F, sd


def test_an_emulator_without_the_feature_leaves_the_labs_positions_out():
    curves, fractures = flaw_lab(11, a=0.8)
    d = diagnose(curves, CurvesOnly(), {"flaw": CurvesOnly("flaw")}, seed=0,
                 fractures=fractures)
    assert FRACTURE not in d.baseline.features and d.verdict == "no_gap"
    # ...exactly as if the lab had given none
    blind = diagnose(curves, CurvesOnly(), {"flaw": CurvesOnly("flaw")}, seed=0)
    assert json.dumps(d.to_dict(), default=float) == json.dumps(blind.to_dict(), default=float)
    # one candidate without the feature: every model is judged without it (like with like)
    mixed = diagnose(curves, FlawEmulator(), {"flaw": CurvesOnly("flaw")}, seed=0,
                     fractures=fractures)
    assert FRACTURE not in mixed.baseline.features
    assert not mixed.baseline.calibration.mask[-1] and not mixed.candidates[0].calibration.mask[-1]


def test_separation_leaves_out_what_either_model_does_not_emulate():
    from cohesion_sa.gap.identifiability import separation

    sc = np.array([0.05, 0.02, 0.3, 0.05, 0.08, 0.3, 1.5])
    x = np.array([[10.0, 15.0, 0.4, 0.8]])
    flaw = CANDIDATES["flaw"]
    full = separation(FlawEmulator(), flaw, x, scatter=sc)[0]
    curves_only = separation(FlawEmulator(), flaw, x, scatter=np.append(sc[:-1], np.inf))[0]
    assert separation(CurvesOnly(), flaw, x, scatter=sc)[0] == pytest.approx(curves_only)
    # on the curves the baseline imitates the flaw; the rupture 3.6 mm off adds (3.6/1.5)^2
    assert curves_only < 0.05
    assert full == pytest.approx(curves_only + (FLAW_SHIFT * 0.8 / 1.5) ** 2, rel=0.02)


def test_fracture_file_round_trip_and_errors_name_the_line(tmp_path):
    path = write_fractures(tmp_path / "lab.fractures.csv", {"A": 3.5, "B": float("nan"),
                                                            "C": 0.0})
    got = read_fractures(path, ["A", "B", "C"])
    assert list(got) == ["A", "B", "C"] and got["A"] == 3.5 and np.isnan(got["B"])
    bad = tmp_path / "bad.csv"
    cases = [
        ("replicate,fracture_offset_mm\nA,1.0\nB,x\n", "line 3: fracture_offset_mm = 'x'"),
        ("replicate,fracture_offset_mm\nA,1.0\nB,-2\n", "line 3: .*allowed: a distance >= 0"),
        ("A,1.0\nA,2.0\n", "line 2: replicate 'A' appears twice"),
        ("A,1.0\nZ,2.0\n", "line 2: replicate 'Z' is not in the curve file"),
        ("A,1.0,3\n", "line 1: 3 fields; expected 2"),
        ("replicate,position\nA,1\n", "line 1: second column 'position'"),
        ("A,1.0\nB,2.0\n", "no line for replicate\\(s\\) C"),
        ("# nothing\n", "no data lines"),
    ]
    for text, message in cases:
        bad.write_text(text)
        with pytest.raises(ValueError, match=message):
            read_fractures(bad, ["A", "B", "C"])
    with pytest.raises(FileNotFoundError, match="not found"):
        read_fractures(tmp_path / "none.csv")


class MetaRunner:
    """A runner that reports where each specimen broke, as the DEM runner does."""

    def __init__(self, x_mm=20.0, with_meta=True):
        self.x_mm, self.with_meta = x_mm, with_meta
        self.last_meta = None

    def __call__(self, params, config, seed, effects):
        if self.with_meta:
            self.last_meta = {"fracture_x_mm": self.x_mm + 0.1 * seed, "length_m": 0.05}
        return np.column_stack([GRID, family(GRID, 10.0, 15.0, 0.4)])


def test_a_synthetic_case_records_where_each_specimen_broke(tmp_path):
    case = synth_case(replicates=4, seed=7, runner=MetaRunner())
    exact = synth_case(replicates=4, seed=7, runner=MetaRunner(),
                       noise=Noise(fracture_noise=0.0))
    plain = synth_case(replicates=4, seed=7, runner=MetaRunner(with_meta=False))
    assert plain.fractures is None
    # the reading's noise has a stream of its own: the curves are the same with or without it
    for r in plain.curves:
        np.testing.assert_array_equal(case.curves[r], plain.curves[r])
    np.testing.assert_allclose(list(exact.fractures.values()),
                               [abs(20.0 + 0.1 * (7 + r) - 25.0) for r in range(4)])
    diff = np.array(list(case.fractures.values())) - np.array(list(exact.fractures.values()))
    assert 0 < np.abs(diff).max() < 5.0  # N(0, 1 mm) reading errors
    csv, _ = write_case(tmp_path / "c.csv", case)
    curves, fractures = read_lab(csv)
    assert fractures == pytest.approx(case.fractures) and list(curves) == list(fractures)
    # a case without positions removes a stale file from an earlier case of that name
    write_case(tmp_path / "c.csv", plain)
    assert not fractures_path(csv).exists() and read_lab(csv)[1] is None
    with pytest.raises(ValueError, match="fracture_noise = 20"):
        Noise(fracture_noise=20.0)


def test_diagnose_lab_reads_the_positions_beside_the_lab_file(tmp_path):
    from cohesion_sa.gap.pipeline import EmulatorLibrary, diagnose_lab
    from reference_dem.tensile.curves import write_curves

    curves, fractures = flaw_lab(11, a=0.8)
    csv = write_curves(tmp_path / "lab.csv", curves)
    lib = EmulatorLibrary("analytic", FlawEmulator(), dict(CANDIDATES))
    off = diagnose_lab(csv, lib, confirm_runs=False)
    assert off["verdict"] == "no_gap" and off["fractures_used"] is False
    write_fractures(fractures_path(csv), fractures)
    on = diagnose_lab(csv, lib, confirm_runs=False, out_dir=tmp_path / "out")
    assert on["verdict"] == "explained" and on["best"] == "flaw" and on["fractures_used"]
    report = (tmp_path / "out" / "report.md").read_text()
    assert "| fracture_offset | rupture |" in report
    assert json.loads((tmp_path / "out" / "diagnosis.json").read_text())["fractures_used"]
    assert diagnose_lab(csv, lib, confirm_runs=False, use_fractures=False)["verdict"] == "no_gap"
    # an explicit file wins over the one beside the lab
    other = write_fractures(tmp_path / "other.csv", {k: 3.0 for k in curves})
    assert diagnose_lab(csv, lib, confirm_runs=False, fractures=other)["verdict"] == "no_gap"


def test_a_feature_emulator_fits_the_positions_only_where_enough_runs_recorded_one():
    from cohesion_sa.gap.emulators import GPFeatureEmulator

    space = ParameterSpace(BASE)
    X = space.to_physical(space.from_unit(np.random.default_rng(0).random((16, 3))))
    curves = [np.column_stack([GRID, family(GRID, *x)]) + [0.0, 0.05 * i % 0.2]
              for i, x in enumerate(X)]
    few = [3.0] * 5 + [np.nan] * 11  # 5 < 2 d = 6 runs with a position: not emulated
    em = GPFeatureEmulator.fit(space, X, curves, few, n_restarts_optimizer=0)
    mu, sd = em.predict_features(X[:2])
    assert np.isnan(mu[:, -1]).all() and np.isnan(sd[:, -1]).all()
    assert np.isnan(em.replicate_sd[-1]) and np.all(np.isfinite(mu[:, :-1]))
    offsets = 2.0 + 0.2 * X[:, 0]  # k from 5 to 20 N/mm: 3 to 6 mm
    em = GPFeatureEmulator.fit(space, X, curves, offsets, n_restarts_optimizer=0)
    mu, _ = em.predict_features(X)
    np.testing.assert_allclose(mu[:, -1], offsets, atol=0.3)


def test_diagnose_lab_judges_only_the_features_it_is_given(tmp_path):
    """Naming the curve features alone leaves the positions out as --no-fractures does, and
    the answer records what it judged."""
    from cohesion_sa.gap.features import CURVE_FEATURES
    from cohesion_sa.gap.pipeline import EmulatorLibrary, diagnose_lab
    from reference_dem.tensile.curves import write_curves

    curves, fractures = flaw_lab(11, a=0.8)
    csv = write_curves(tmp_path / "lab.csv", curves)
    write_fractures(fractures_path(csv), fractures)
    lib = EmulatorLibrary("analytic", FlawEmulator(), dict(CANDIDATES))
    on = diagnose_lab(csv, lib, confirm_runs=False)
    assert on["best"] == "flaw" and on["features_used"][-1] == "fracture_offset"
    curves_only = diagnose_lab(csv, lib, confirm_runs=False, features=list(CURVE_FEATURES))
    assert curves_only["verdict"] == "no_gap" and not curves_only["fractures_used"]
    assert curves_only["features_used"] == list(CURVE_FEATURES)
    fewer = diagnose_lab(csv, lib, confirm_runs=False,
                         features=[f for f in CURVE_FEATURES if f != "drops"])
    assert "left out of the judgement: drops" in fewer["summary"]


def test_the_overlay_shows_where_the_lab_and_model_specimens_broke(tmp_path):
    """The rupture panel's rows: the lab's offsets as recorded; with a DEM check, each model's
    runs' offsets; without one, the calibrated models' emulated mean and the replicate sd the
    test judged by; none where the positions were not judged."""
    import matplotlib

    matplotlib.use("Agg")
    import cohesion_sa.gap.pipeline as pl

    curves, fractures = flaw_lab(11, a=0.8)
    seen = diagnose(curves, FlawEmulator(), CANDIDATES, seed=0, fractures=fractures)
    blind = diagnose(curves, FlawEmulator(), CANDIDATES, seed=0)
    assert pl.rupture_rows(blind, None) == []
    emulated = pl.rupture_rows(seen, None)
    assert [r["label"] for r in emulated] == ["lab (5)", "baseline (emulated)",
                                              "+ flaw (emulated)"]
    np.testing.assert_allclose(emulated[0]["values"], list(fractures.values()))
    j = FEATURES.index(FRACTURE)
    cal = seen.best_candidate.calibration
    assert emulated[2]["mean"] == pytest.approx(cal.features[j])
    assert emulated[2]["sd"] == pytest.approx(np.sqrt(cal.covariance[j, j]))
    F_base = np.zeros((6, len(FEATURES)))
    F_base[:, j] = [1.0, 2.0, 3.0, np.nan, 4.0, 5.0]  # a run that recorded no rupture: left out
    F_ext = np.zeros((6, len(FEATURES)))
    F_ext[:, j] = 7.0
    conf = pl.Confirmation((8, 9), [], 1.0, [], 0.1, baseline_features=F_base,
                           extended_features=F_ext)
    dem = pl.rupture_rows(seen, conf, "flaw")
    assert [r["label"] for r in dem] == ["lab (5)", "baseline DEM (5 of 6)", "+ flaw DEM (6)"]
    np.testing.assert_allclose(dem[1]["values"], [1.0, 2.0, 3.0, 4.0, 5.0])
    assert dem[1]["mean"] == pytest.approx(3.0) and dem[2]["mean"] == pytest.approx(7.0)
    assert [r["label"] for r in pl.rupture_rows(seen, conf)] == ["lab (5)",
                                                                 "baseline DEM (5 of 6)"]
    # runs the DEM set aside are labelled so, as in the curve panel
    assert pl.rupture_rows(seen, conf, "flaw", "refuted")[2]["label"] == "+ flaw DEM (6, refuted)"
    curve = np.column_stack([GRID, family(GRID, 10.0, 15.0, 0.4)])
    conf_c = pl.Confirmation((8, 9), [curve], 1.0, [curve], 0.1, baseline_features=F_base,
                             extended_features=F_ext)
    for diag, c in ((seen, conf_c), (seen, None), (blind, None)):
        path = pl.overlay_plot(tmp_path / "o.png", curves, diag, c)
        assert path.stat().st_size > 10_000
