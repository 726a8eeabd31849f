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
