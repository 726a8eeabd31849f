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
