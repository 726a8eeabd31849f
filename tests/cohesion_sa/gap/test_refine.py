"""The DEM-corrected recalibration (cohesion_sa/gap/refine.py) on the linear-Gaussian feature
model of test_calibrate, where the "DEM" is the emulator plus a known error."""

import numpy as np
import pytest

from cohesion_sa.gap.calibrate import LabFeatures, calibrate
from cohesion_sa.gap.features import SD_FLOOR
from cohesion_sa.gap.refine import BiasCorrected, measured_bias, refined_calibration

from .test_calibrate import SD, A, B, LinearEmulator

P = B.size
THETA = np.array([0.4, 0.55])
# what the emulator gets wrong: an offset the parameters can imitate (in A's span), so that
# calibrating the emulator lands off the truth by about (0.2, -0.15)
ERROR = A @ np.array([0.2, -0.15])


def dem_runs(rng, theta, m):
    """m specimens of the "DEM" at theta: the emulator's mean plus ERROR, with scatter SD."""
    mu = B + A @ np.asarray(theta) + ERROR
    return mu + SD * rng.standard_normal((m, P))


def test_bias_is_the_runs_mean_minus_the_emulated_mean_on_the_judged_features():
    rng = np.random.default_rng(0)
    em = LinearEmulator()
    lab = LabFeatures(dem_runs(rng, THETA, 10), tuple(f"r{i}" for i in range(10)))
    cal = calibrate(em, lab, seed=0)
    runs = dem_runs(rng, cal.x, 24)
    bias, sd = measured_bias(cal, runs)
    use = cal.mask
    np.testing.assert_allclose(bias[use], runs[:, use].mean(axis=0) - cal.features[use])
    np.testing.assert_allclose(
        sd[use], np.maximum(runs[:, use].std(axis=0, ddof=1), SD_FLOOR[use]) / np.sqrt(24))
    # the measured error is the true one within 4 standard errors in every feature
    assert np.all(np.abs(bias[use] - ERROR[use]) < 4 * sd[use])
    runs[3, 0] = np.nan  # a feature some run lacks is not corrected
    assert measured_bias(cal, runs)[0][0] == 0.0
    with pytest.raises(ValueError, match="at least 2 runs"):
        measured_bias(cal, runs[:1])


def test_the_corrected_emulator_adds_the_bias_and_its_uncertainty():
    em = LinearEmulator()
    bias, sd = np.full(P, 0.1), np.full(P, 0.2)
    x = np.array([[0.3, 0.6]])
    mu, s = BiasCorrected(em, bias, sd).predict_features(x)
    np.testing.assert_allclose(mu, em.mean(x) + 0.1)
    np.testing.assert_allclose(s, 0.2)  # the linear emulator's own sd is 0
    assert BiasCorrected(em, bias, sd).space is em.space


def test_one_corrected_step_lands_nearer_the_dem_best_point():
    """The emulator-calibrated point is off by the emulator's error; the DEM runs there give
    that error, and the corrected calibration lands near the truth, where fresh DEM runs fit
    the lab better (mean over 20 labs; tolerance: each lab's own scatter)."""
    em = LinearEmulator()
    far0, far1, gap0, gap1 = [], [], [], []
    for s in range(20):
        rng = np.random.default_rng(100 + s)
        lab = LabFeatures(dem_runs(rng, THETA, 10), tuple(f"r{i}" for i in range(10)))
        cal0 = calibrate(em, lab, seed=0)
        cal1 = refined_calibration(em, cal0, dem_runs(rng, cal0.x, 20), lab)
        far0.append(np.linalg.norm(cal0.x - THETA))
        far1.append(np.linalg.norm(cal1.x - THETA))
        for cal, out in ((cal0, gap0), (cal1, gap1)):
            fresh = dem_runs(rng, cal.x, 20).mean(axis=0)
            r = (lab.mean - fresh)[cal0.mask] / SD[cal0.mask]
            out.append(float(r @ r))
    # measured: 0.033 against 0.26 (the lab's own scatter moves a calibration by ~0.03)
    assert np.mean(far1) < 0.3 * np.mean(far0)
    # the refined runs miss the lab by its and their own scatter alone: E[d²] = p (1/K + 1/m)
    # (measured 0.99 against 1.05; before the step 20.8)
    noise = int(cal0.mask.sum()) * (1 / 10 + 1 / 20)
    assert np.mean(gap1) < 1.5 * noise < np.mean(gap0)


def _gp_emulator(n=30, seed=1):
    """A Gaussian-process feature emulator of the linear model, one GP per feature fitted on
    n runs of it (scatter SD), as the DEM library's emulators are fitted on DEM runs."""
    from cohesion_sa.gap.emulators import GPFeatureEmulator
    from cohesion_sa.surrogates import GPSurrogate

    rng = np.random.default_rng(seed)
    space = LinearEmulator().space
    X = rng.random((n, 2))
    F = B + X @ A.T + SD * rng.standard_normal((n, P))
    gps = [GPSurrogate(bounds=space.design_bounds, noise=True, length_scale_bounds=(0.2, 100.0),
                       n_restarts_optimizer=0, random_state=0).fit(X, F[:, j])
           for j in range(P)]
    return GPFeatureEmulator(space, gps, np.array([np.sqrt(g.noise_variance_) for g in gps]))


def test_a_gp_emulator_is_corrected_by_its_own_weight_of_the_runs():
    """The runs' bias b moves a GP emulator at the calibrated point by k0/(k0 + s²/m) of b per
    judged feature (Bayes' rule; k0 its latent variance there, s² its fitted noise): less than
    the whole of b where it is sure of itself, which is what keeps the refined calibration from
    following the runs' scatter along a ridge; a feature not judged is not conditioned; the
    specimen scatter is kept. An emulator with no posterior is shifted by the whole of b.
    Tolerance 1e-6 relative: the GP's jitter and round-off."""
    from cohesion_sa.gap.refine import corrected_emulator, correction_of

    rng = np.random.default_rng(5)
    em = _gp_emulator()
    lab = LabFeatures(dem_runs(rng, THETA, 10), tuple(f"r{i}" for i in range(10)))
    cal = calibrate(em, lab, seed=0)
    m = 20
    runs = dem_runs(rng, cal.x, m)
    skip = int(np.flatnonzero(cal.mask)[0])
    mask = cal.mask.copy()
    mask[skip] = False
    import dataclasses
    cal_masked = dataclasses.replace(cal, mask=mask)
    up = corrected_emulator(em, cal_masked, runs)
    x0 = cal.x[None]
    mu0, sd0 = em.predict_features(x0)
    mu1, _ = up.predict_features(x0)
    s2 = em.replicate_sd ** 2
    weight = sd0[0] ** 2 / (sd0[0] ** 2 + s2 / m)
    b = runs.mean(axis=0) - mu0[0]
    np.testing.assert_allclose(mu1[0, mask], mu0[0, mask] + weight[mask] * b[mask], rtol=1e-6)
    assert mu1[0, skip] == mu0[0, skip]  # not judged: not conditioned
    np.testing.assert_array_equal(up.replicate_sd, em.replicate_sd)
    lin = corrected_emulator(LinearEmulator(), cal, runs)
    assert isinstance(lin, BiasCorrected)
    assert correction_of(em) == "conditioned" and correction_of(LinearEmulator()) == "shifted"
    np.testing.assert_allclose(lin.bias[cal.mask], b[cal.mask])
    with pytest.raises(ValueError, match="at least 2 runs"):
        corrected_emulator(em, cal, runs[:1])
    with pytest.raises(ValueError, match="one row of features per run"):
        em.with_runs(np.repeat(x0, 3, axis=0), runs[:2])
