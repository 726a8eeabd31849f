"""The emulators of the diagnosis, trained on runs of the analytic family
(tests/cohesion_sa/gap/test_diagnose.py) with specimen scatter, as the DEM-trained ones are."""

import numpy as np
import pytest

from cohesion_sa import designs
from cohesion_sa.gap.diagnose import diagnose
from cohesion_sa.gap.emulators import GPFeatureEmulator, ModelEmulator, SurrogateEmulator
from cohesion_sa.gap.features import FEATURES

from .test_diagnose import GRID, FamilyEmulator, lab

F_SCATTER = 0.05
"""Specimen scatter put into the training runs: F_p of each run times (1 + 0.05 z)."""


def runs(effect, n, seed=0):
    """One run per design point, each a different 'specimen' (F_p scattered by 5 %)."""
    exact = FamilyEmulator(effect)
    d = designs.lhs(exact.space, n, seed=seed)
    rng = np.random.default_rng(seed)
    X = d.X.copy()
    X_specimen = X.copy()
    X_specimen[:, 1] *= 1 + F_SCATTER * rng.standard_normal(n)
    mean, _ = exact.predict_curves(X_specimen, GRID)
    return exact, X, [np.column_stack([GRID, f]) for f in mean]


def test_surrogate_emulator_reproduces_held_out_curves():
    exact, X, _ = runs(None, 60)
    mean, _ = exact.predict_curves(X, GRID)
    curves = [np.column_stack([GRID, f]) for f in mean]
    # six components keep the test fast and hold >99 % of the curves' variance for this family
    emu = SurrogateEmulator.fit(exact.space, X, curves, n_grid=120, n_components=6)
    test = designs.lhs(exact.space, 10, seed=9)
    grid = np.linspace(0, 4.0, 200)
    got, sd = emu.predict_curves(test.X, grid)
    want, _ = exact.predict_curves(test.X, grid)
    # Piecewise-linear curves with a moving kink are hard for a PCA basis: accept 8 % of the
    # peak force as RMS error.
    rel = np.sqrt(np.mean((got - want) ** 2, axis=1)) / want.max(axis=1)
    assert np.median(rel) < 0.08, rel
    assert np.all(sd >= 0)


def test_feature_emulator_learns_the_mean_and_the_specimen_scatter():
    exact, X, curves = runs(None, 80)
    emu = GPFeatureEmulator.fit(exact.space, X, curves)
    j = FEATURES.index("log_F_max")
    # ln(F_p (1 + 0.05 z)) scatters by 0.05 (to 1e-3): the fitted noise sd recovers it to 25 %
    # (80 runs estimate a variance to ~16 %, and the GP's mean absorbs a little of it)
    assert emu.replicate_sd[j] == pytest.approx(F_SCATTER, rel=0.25)
    test = designs.lhs(exact.space, 20, seed=4)
    mu, sd = emu.predict_features(test.X)
    want, _ = exact.predict_features(test.X)
    # the specimen-averaged mean: within 3 sd of the emulator's own uncertainty for 90 % of
    # the held-out points, and within a third of the specimen scatter in RMS
    err = mu[:, j] - want[:, j]
    assert np.mean(np.abs(err) <= 3 * sd[:, j]) >= 0.9
    assert np.sqrt(np.mean(err**2)) < F_SCATTER / 3


def test_a_feature_emulator_never_fits_less_scatter_than_the_floor():
    """Runs without specimen scatter: every GP could fit them exactly (noise 0, the collapse
    session 24 found in a DEM-trained emulator); the fitted noise stops at NOISE_FLOOR."""
    from cohesion_sa.gap.emulators import NOISE_FLOOR, noise_bounds

    exact = FamilyEmulator(None)
    X = designs.lhs(exact.space, 40, seed=3).X
    mean, _ = exact.predict_curves(X, GRID)
    emu = GPFeatureEmulator.fit(exact.space, X, [np.column_stack([GRID, f]) for f in mean],
                                n_restarts_optimizer=0)
    emulated = np.isfinite(emu.replicate_sd)
    assert emulated[: len(FEATURES) - 1].all()
    # the optimiser ends at the bound, to its tolerance
    assert np.all(emu.replicate_sd[emulated] >= NOISE_FLOOR[emulated] * (1 - 1e-6))
    # bounds in units of the training values' variance; values spread less than the floor
    # keep ordered bounds
    assert noise_bounds([0.0, 0.2], 0.01) == pytest.approx((0.01, 1.0))
    lo, hi = noise_bounds([1.0, 1.0], 0.25)
    assert lo == pytest.approx(0.0625) and hi >= lo


@pytest.mark.slow  # about 60 s (three feature-emulator fits, the diagnosis)
def test_diagnosis_through_emulators_finds_the_residual_effect():
    def model(effect, n):
        exact, X, curves = runs(effect, n, seed=1)
        return ModelEmulator(GPFeatureEmulator.fit(exact.space, X, curves))

    base = model(None, 60)
    cands = {"residual": model("residual", 80), "rounding": model("rounding", 80)}
    d = diagnose(lab(5, c=0.25), base, cands, seed=0)
    assert d.verdict == "explained", d.to_dict()
    assert d.best == "residual"
    assert d.shrink > 0.5
    # the GP misfit is smooth: the Laplace interval of the magnitude exists and holds the truth
    lo, hi = d.best_candidate.fit.to_dict()["params_interval"]["c"]
    assert lo <= 0.25 <= hi and hi - lo < 0.3


def test_a_no_gap_answer_says_what_it_rules_out(tmp_path):
    """diagnose_lab adds the candidates' detection limits to a "no gap" answer."""
    from cohesion_sa.gap.pipeline import EmulatorLibrary, diagnose_lab
    from reference_dem.tensile.curves import write_curves

    def model(effect, n):
        exact, X, curves = runs(effect, n, seed=2)
        return ModelEmulator(GPFeatureEmulator.fit(exact.space, X, curves,
                                                   n_restarts_optimizer=0))

    lib = EmulatorLibrary("analytic", model(None, 40), {"residual": model("residual", 50)})
    case = write_curves(tmp_path / "case.csv", lab(3))
    result = diagnose_lab(case, lib, confirm_runs=False)
    assert result["verdict"] == "no_gap", result["summary"]
    lim = result["detection_limits"]["residual"]
    assert lim["parameter"] == "c"
    # a residual force of c F_p shows once it keeps the record above 0.2 F_max after the peak
    # (the ductility jumps): five replicates see it from there, not far below
    assert lim["limit"] is not None and 0.1 <= lim["limit"] <= 0.4
    assert "would have been seen" in result["summary"]
    # measured in the scatter the test judges by: the lab's replicates pooled with the model's
    import cohesion_sa.gap.identifiability as idf
    from cohesion_sa.gap.diagnose import diagnose as diagnose_curves
    from cohesion_sa.gap.synth import read_lab_curves

    seen = {}
    real = idf.detection_limit

    def spy(*args, **kw):
        seen["scatter"] = kw.get("scatter")
        return real(*args, **kw)

    idf.detection_limit = spy
    try:
        again = diagnose_lab(case, lib, confirm_runs=False)
    finally:
        idf.detection_limit = real
    assert again["detection_limits"] == result["detection_limits"]
    cal = diagnose_curves(read_lab_curves(case), lib.baseline, lib.candidates,
                          seed=0).baseline.calibration
    np.testing.assert_allclose(seen["scatter"][cal.mask],
                               np.sqrt(np.diag(cal.covariance))[cal.mask])
    assert np.all(np.isinf(seen["scatter"][~cal.mask]))


def test_conditioning_on_runs_is_bayes_rule_at_their_physical_point():
    """ModelEmulator.with_runs on a space like the DEM's (YM 20-60 MPa linear, NS 1e8-1e10
    log10): at the runs' physical point each feature's latent mean moves by k0/(k0 + s²/m) of
    the runs' mean offset and its variance becomes k0 (s²/m)/(k0 + s²/m), exactly as Bayes' rule
    for m replicates at one point (so the runs are placed where they were made: a physical or
    unit-cube mapping dropped anywhere would put them elsewhere and break the identity). A
    feature NaN on every run is left as it was; the curve emulator and the specimen scatter are
    kept. Tolerance 1e-6 relative: the GP's jitter and round-off."""
    from cohesion_sa.gap.features import FEATURES
    from cohesion_sa.space import Parameter, ParameterSpace
    from cohesion_sa.surrogates import GPSurrogate

    space = ParameterSpace((Parameter("YM", 20.0, 60.0), Parameter("NS", 1e8, 1e10,
                                                                   scale="log10")))
    rng = np.random.default_rng(11)
    Xd = space.design_bounds[:, 0] + rng.random((40, 2)) * np.ptp(space.design_bounds, axis=1)
    p = len(FEATURES)
    slope = rng.normal(size=(2, p))
    F = Xd @ (slope / np.array([[40.0], [2.0]])) + 0.05 * rng.standard_normal((40, p))
    gps = [GPSurrogate(bounds=space.design_bounds, noise=True, n_restarts_optimizer=0,
                       random_state=0).fit(Xd, F[:, j]) for j in range(p)]
    fe = GPFeatureEmulator(space, gps, np.array([np.sqrt(g.noise_variance_) for g in gps]))
    em = ModelEmulator(fe, curves=None)
    x0 = np.array([[31.0, 3.0e9]])  # physical
    mu0, sd0 = em.predict_features(x0)
    m = 6
    runs = mu0 + 0.3 + 0.05 * rng.standard_normal((m, p))
    runs[:, 2] = np.nan
    up = em.with_runs(np.repeat(x0, m, axis=0), runs)
    mu1, sd1 = up.predict_features(x0)
    k0, s2m = sd0[0] ** 2, fe.replicate_sd ** 2 / m
    used = np.arange(p) != 2
    np.testing.assert_allclose(mu1[0, used], (mu0[0] + k0 * (runs.mean(axis=0) - mu0[0])
                                              / (k0 + s2m))[used], rtol=1e-6)
    np.testing.assert_allclose(sd1[0, used] ** 2, (k0 * s2m / (k0 + s2m))[used], rtol=1e-6)
    assert mu1[0, 2] == mu0[0, 2] and sd1[0, 2] == sd0[0, 2]
    assert up.curves is None and up.replicate_sd is fe.replicate_sd
