"""The level correction (cohesion_sa/gap/level.py): an emulator trained on a few packings moved
to the mean of a population of them, checked on a model whose packings shift its features by a
known amount."""

import numpy as np
import pytest

from cohesion_sa import designs
from cohesion_sa.gap.emulators import GPFeatureEmulator, ModelEmulator
from cohesion_sa.gap.features import FEATURES, SD_FLOOR
from cohesion_sa.gap.level import (
    LEVEL_PACKINGS,
    MIN_LEVEL_RUNS,
    level_design,
    level_of,
    refit_on_level,
)
from cohesion_sa.gap.pipeline import MODEL_PACKINGS, TRAINING_SEEDS
from cohesion_sa.space import Parameter, ParameterSpace
from cohesion_sa.surrogates import GPSurrogate

P = len(FEATURES)
SPACE = ParameterSpace((Parameter("YM", 20.0, 60.0), Parameter("NS", 1e8, 1e10, scale="log10")))
SLOPE = np.random.default_rng(3).normal(size=(2, P))
SCATTER = 0.05
"""Specimen scatter of every feature (above each SD_FLOOR but the drops' 0.25 and the fracture
offset's 1.0, which the standard error then uses)."""


def features_of(X_physical, packing_offset, rng):
    """A linear model in design coordinates plus each packing's offset and specimen scatter."""
    Xd = SPACE.to_design(X_physical)
    return (Xd @ (SLOPE / np.array([[40.0], [2.0]])) + packing_offset
            + SCATTER * rng.standard_normal((Xd.shape[0], P)))


def trained_on_few_packings(offset, n=48, seed=0):
    """An emulator whose training runs all carry one shared packing offset."""
    rng = np.random.default_rng(seed)
    X = designs.lhs(SPACE, n, seed=seed).X
    F = features_of(X, offset, rng)
    Xd = SPACE.to_design(X)
    gps = [GPSurrogate(bounds=SPACE.design_bounds, noise=True, n_restarts_optimizer=0,
                       random_state=0).fit(Xd, F[:, j]) for j in range(P)]
    return ModelEmulator(GPFeatureEmulator(SPACE, gps,
                                           np.array([np.sqrt(g.noise_variance_) for g in gps])))


def test_level_of_recovers_the_training_packings_offset():
    """Training runs shifted by +0.08 in every feature, population runs (mean offset 0, packing
    scatter 0.04) on 100 points: the correction is -0.08 within 4 standard errors (a 4-sigma
    band: the test fails by chance once in ~16,000 features), and the corrected emulator
    predicts the population's mean at held-out points within 0.03 (the GP's own fit error on
    48 runs of scatter 0.05, ~0.01, plus the correction's error)."""
    shared = 0.08
    em = trained_on_few_packings(shared)
    rng = np.random.default_rng(7)
    X = level_design(SPACE, 100, seed=1).X
    F = features_of(X, 0.04 * rng.standard_normal((100, 1)), rng)
    lv = level_of(em, X, F, "baseline", LEVEL_PACKINGS)
    assert np.all(np.abs(lv.bias + shared) < 4 * lv.bias_sd)
    # the standard error: the residuals' sd (0.05 scatter and 0.04 packings, ~0.065) over 10,
    # floored at SD_FLOOR / 10 (the drops' 0.025, the fracture offset's 0.1)
    want = np.maximum(np.hypot(SCATTER, 0.04), SD_FLOOR) / 10
    np.testing.assert_allclose(lv.bias_sd, want, rtol=0.25)
    leveled = em.with_level(lv.bias, lv.bias_sd)
    test = designs.lhs(SPACE, 20, seed=5).X
    truth = SPACE.to_design(test) @ (SLOPE / np.array([[40.0], [2.0]]))  # population mean
    raw_err = np.abs(em.predict_features(test)[0] - truth).mean(axis=0)
    err = np.abs(leveled.predict_features(test)[0] - truth).mean(axis=0)
    assert np.all(raw_err > 0.05) and np.all(err < 0.03)
    # its sd widened by the correction's error in quadrature
    sd0 = em.predict_features(test)[1]
    np.testing.assert_allclose(leveled.predict_features(test)[1] ** 2, sd0 ** 2 + lv.bias_sd ** 2)
    assert lv.to_dict()["packings"] == [200, 299]


def bumpy_features(X_physical, packing_offset, rng):
    """A smooth but curved model (a bump of amplitude 0.1 over the unit square, a different
    phase for each feature) plus each packing's offset and specimen scatter 0.05, each feature
    in units of :data:`UNIT` (so that every feature's noise floor stands as far below its
    scatter as the log features' does): 48 runs of it leave a GP a fit error a second design of
    100 runs reduces."""
    Xd = SPACE.to_design(X_physical)
    lo, hi = np.array(SPACE.design_bounds).T
    u = (Xd - lo) / (hi - lo)
    phase = np.linspace(0.0, np.pi, P)
    mean = 0.1 * np.sin(2 * np.pi * u[:, :1] + phase) * np.cos(np.pi * u[:, 1:2])
    noisy = mean + packing_offset + SCATTER * rng.standard_normal((Xd.shape[0], P))
    return mean * UNIT, noisy * UNIT


UNIT = SD_FLOOR / SD_FLOOR.min()
"""Each feature's unit in :func:`bumpy_features`: 1 for the log features and the nonlinearity,
25 for the drop count, 100 for the fracture offset (their floors' ratio)."""


def test_the_refit_stands_at_the_population_level_and_fits_closer_than_the_shift():
    """Training runs (48) all carry a shared packing offset of +0.08; 100 level runs on packings
    of their own (offset sd 0.04). The levelled emulator (the constant shift) and the refit
    (both designs, the training runs moved by the shift) are compared with the population mean
    at 200 held-out points: the refit's mean error is within 0.02 of zero (three standard errors
    of the shift, ~0.0064: the residuals' sd ~0.064 over 10), and its mean absolute error is
    below 0.8 of the shift's (the 100 further runs of scatter 0.05 resolve the bump the 48 leave
    rough; 0.72 with these seeds). A refit that ignored the level runs would stand at ~1.0; one
    that did not move the training runs would keep ~0.026 of their offset (0.08 x 48 / 148)."""
    rng = np.random.default_rng(11)
    Xt = designs.lhs(SPACE, 48, seed=3).X
    _, Ft = bumpy_features(Xt, 0.08, rng)
    gps = [GPSurrogate(bounds=SPACE.design_bounds, noise=True, n_restarts_optimizer=1,
                       random_state=0).fit(SPACE.to_design(Xt), Ft[:, j]) for j in range(P)]
    em = ModelEmulator(GPFeatureEmulator(SPACE, gps, np.array([np.sqrt(g.noise_variance_)
                                                                for g in gps])))
    Xl = level_design(SPACE, 100, seed=4).X
    _, Fl = bumpy_features(Xl, 0.04 * rng.standard_normal((100, 1)), rng)
    lv = level_of(em, Xl, Fl)
    shifted = em.with_level(lv.bias, lv.bias_sd)
    refit = refit_on_level(em, Xt, Ft, Xl, Fl, lv)
    test = designs.lhs(SPACE, 200, seed=9).X
    truth, _ = bumpy_features(test, 0.0, rng)
    err_shift = (shifted.predict_features(test)[0] - truth) / UNIT
    err_refit = (refit.predict_features(test)[0] - truth) / UNIT
    assert np.all(np.abs(err_refit.mean(axis=0)) < 0.02)
    assert np.abs(err_refit).mean() < 0.8 * np.abs(err_shift).mean()
    # no offset of its own; the shift's standard error kept in its sd
    np.testing.assert_array_equal(refit.level, np.zeros(P))
    np.testing.assert_array_equal(refit.level_sd, lv.bias_sd)


def test_a_refitted_library_is_not_levelled_again():
    from cohesion_sa.gap.level import level_library
    from cohesion_sa.gap.pipeline import EmulatorLibrary

    em = trained_on_few_packings(0.0)
    lib = EmulatorLibrary("quick", em, {}, {"level": {"runs": 100, "refit": True}})
    with pytest.raises(ValueError, match="refitted on their level runs"):
        level_library(lib, 100)
    with pytest.raises(ValueError, match="refit = 1; allowed: True or False"):
        level_library(EmulatorLibrary("quick", em, {}), 100, refit=1)


def test_level_of_leaves_out_what_too_few_runs_define():
    em = trained_on_few_packings(0.0)
    rng = np.random.default_rng(1)
    X = level_design(SPACE, 20, seed=2).X
    F = features_of(X, 0.0, rng)
    F[: 20 - MIN_LEVEL_RUNS + 1, 2] = np.nan  # the drops on 9 runs only
    lv = level_of(em, X, F)
    assert lv.bias[2] == 0.0 and lv.bias_sd[2] == 0.0 and lv.used[2] == 0
    assert np.all(lv.used[np.arange(P) != 2] == 20)
    with pytest.raises(ValueError, match="at least 10 runs, got 9"):
        level_of(em, X[:9], F[:9])
    with pytest.raises(ValueError, match=r"level runs n = 101: allowed 10 \.\. 100"):
        level_design(SPACE, 101, seed=0)


def test_a_levelled_emulator_conditions_on_runs_without_its_level():
    """DEM runs at a point (the refinement's with_runs) are the model's features: the level
    correction is taken off them before the GP is conditioned, and kept after, so the
    conditioned prediction there is the unlevelled emulator's conditioned on the runs minus the
    level, plus the level."""
    em = trained_on_few_packings(0.0)
    level = np.linspace(-0.1, 0.1, P)
    leveled = em.with_level(level, np.full(P, 0.01))
    x0 = np.array([[31.0, 3.0e9]])
    runs = leveled.predict_features(x0)[0] + 0.2
    up = leveled.with_runs(np.repeat(x0, 4, axis=0), np.repeat(runs, 4, axis=0))
    ref = em.with_runs(np.repeat(x0, 4, axis=0), np.repeat(runs - level, 4, axis=0))
    np.testing.assert_allclose(up.predict_features(x0)[0], ref.predict_features(x0)[0] + level)
    np.testing.assert_array_equal(up.level, level)


def test_with_level_refuses_bad_corrections():
    em = trained_on_few_packings(0.0)
    with pytest.raises(ValueError, match="level must be 7 finite values"):
        em.with_level(np.zeros(3), np.zeros(3))
    with pytest.raises(ValueError, match="level_sd must be >= 0"):
        em.with_level(np.zeros(P), -np.ones(P))
    bad = np.zeros(P)
    bad[0] = np.nan
    with pytest.raises(ValueError, match="level must be 7 finite values"):
        em.with_level(bad, np.zeros(P))


def test_level_packings_are_no_one_elses():
    """Not a training packing, not a diagnosis' model packing, not a synthetic case's first
    specimens (100-104) nor the blind check's (1000 on)."""
    assert min(LEVEL_PACKINGS) > max(TRAINING_SEEDS)
    assert min(LEVEL_PACKINGS) >= MODEL_PACKINGS[1] and min(LEVEL_PACKINGS) > 104
    assert max(LEVEL_PACKINGS) < 1000
