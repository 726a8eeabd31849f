"""Gaussian-process surrogates of scalar responses.

:class:`GPSurrogate` follows the scikit-learn estimator contract: ``__init__`` stores settings,
:meth:`GPSurrogate.fit` validates and returns ``self``, learned attributes end in ``_``,
``predict(X, return_std=True)`` gives the uncertainty and ``random_state`` seeds the optimiser
restarts. Inputs are **design coordinates** (log10 for log-scale parameters, see
:mod:`cohesion_sa.space`), scaled to the unit cube by ``bounds`` (the space's design bounds) so
that the anisotropic length scales are comparable between parameters.

Responses that span decades are fitted on a transformed scale: ``log_y`` fits ``log y``, or with
``boxcox_lambda`` = λ ≠ 0 the Box–Cox transform ``(y^λ − 1)/λ`` (λ → 0 is the log). The sensitivity
indices and held-out errors are judged on the response's own scale, where a log fit can weigh the
many small values over the few large ones; :func:`select_boxcox_lambda` picks λ from a grid by
repeated K-fold cross-validation of response-scale predictions on the training runs alone.

The kernel is ``C · k(r) + W``: an anisotropic Matérn (ν = 3/2, 5/2) or RBF signal ``k`` times an
amplitude ``C``, plus a white-noise term ``W`` that absorbs run-to-run scatter of the simulator.
The *latent* (noise-free) posterior is what sensitivity indices need; the *predictive* one, which
adds the noise variance, is what held-out runs are compared with.

Predictive intervals are Gaussian on the fitted scale unless ``intervals="cv"``: DEM responses
have heavier tails than a Gaussian (on the 352-run quick training set the cross-validated
standardised residuals have their median and 68 % quantile where a Gaussian has them, but their
95 % quantile at 2.4 instead of 1.96), so the interval half-width is then the conformal quantile
of those residuals (:class:`IntervalCalibration`: cross-validated residuals normalised by the GP's
own standard deviation), which covers held-out runs at about the stated level whatever the
shape of the tails (approximately: no finite-sample guarantee, see the class). Means, standard
deviations and posterior draws are unchanged.

:class:`SurrogateSet` bundles one surrogate per response (and optionally a curve surrogate) with
the parameter space, so a saved file answers physical queries on its own.
"""

from __future__ import annotations

import copy
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path

import numpy as np
from scipy.linalg import cho_solve, solve_triangular
from scipy.stats import norm
from sklearn.base import BaseEstimator, RegressorMixin
from sklearn.gaussian_process import GaussianProcessRegressor
from sklearn.gaussian_process.kernels import RBF, ConstantKernel, Matern, WhiteKernel
from sklearn.utils.validation import check_is_fitted, validate_data

from .space import ParameterSpace

KERNELS = ("matern52", "matern32", "rbf")
FILE_FORMAT = "cohesion-sa-surrogates/3"  # /2: GPs may have a Box–Cox scale; /3: CV intervals
READABLE_FORMATS = ("cohesion-sa-surrogates/1", "cohesion-sa-surrogates/2", FILE_FORMAT)
INTERVALS = ("gaussian", "cv")
CV_FOLDS, CV_REPEATS = 5, 3  # the cross-validation behind intervals="cv"
MIN_CV_RUNS = 20  # runs intervals="cv" needs: 5 folds of >= 4, and 19 for a 95 % interval
BOXCOX_GRID = (0.0, 0.1, 0.2, 0.3, 0.5)  # exponents tried by select_boxcox_lambda
# Gauss–Hermite rule for response-scale moments of a Box–Cox latent (exact for polynomials of
# degree < 2·40; the inverse transform is smooth over the few latent sd that matter)
_GH_X, _GH_W = np.polynomial.hermite_e.hermegauss(40)
_GH_W = _GH_W / _GH_W.sum()


class GPSurrogate(RegressorMixin, BaseEstimator):
    """Anisotropic GP regression on unit-scaled design coordinates.

    Parameters
    ----------
    kernel : {"matern52", "matern32", "rbf"}
        Signal kernel (anisotropic: one length scale per input).
    bounds : array-like of shape (d, 2) or None
        Design-coordinate box mapped onto the unit cube. ``None``: the training data's range.
    log_y : bool
        Fit ``log(y)`` (positive responses spanning decades); predictions are returned on the
        response scale (log-normal mean and standard deviation; quantiles by
        :meth:`predict_interval`).
    boxcox_lambda : float or None
        With ``log_y``, fit the Box–Cox transform ``(y^λ − 1)/λ`` instead of the log (``None``
        or 0: the log), 0 ≤ λ ≤ 1 (a negative λ bounds the fitted scale from above, so a
        Gaussian latent has an infinite response-scale mean: refused). Response-scale moments
        then come from a Gauss–Hermite rule, quantiles and posterior draws from the exact
        inverse; a latent value below −1/λ, outside the transform's range, maps to y = 0, the
        end of that range.
    intervals : {"gaussian", "cv"}
        How predictive intervals are drawn (:meth:`predict_interval`, :meth:`moments` with
        ``include_noise``): Gaussian on the fitted scale, or ``"cv"``: the fit also runs
        5-fold cross-validation three times (shuffles seeded by ``random_state``, an integer
        or None for 0) and keeps each run's standardised residual (:class:`IntervalCalibration`,
        attribute ``interval_calibration_``; needs at least 20 runs); an interval's half-width
        is then their conformal quantile times the predictive standard deviation. Latent
        intervals, means, standard deviations and draws are Gaussian either way. Without
        ``noise`` the residuals are scaled by the latent standard deviation of an
        interpolating GP, so the multiplier can be large.
    noise : bool
        Add a fitted white-noise term (recommended for DEM responses).
    noise_bounds : tuple of float
        Bounds of the white-noise variance on the standardised response.
    length_scale_bounds : tuple of float
        Bounds of every length scale, in unit-cube units.
    n_restarts_optimizer : int
        Extra restarts of the marginal-likelihood optimiser from random hyperparameters.
    random_state : int or None
        Seed of those restarts.
    """

    # class defaults: surrogates saved before these existed
    boxcox_lambda = None
    intervals = "gaussian"
    interval_calibration_ = None

    def __init__(self, kernel="matern52", bounds=None, log_y=False, noise=True,
                 noise_bounds=(1e-10, 1.0), length_scale_bounds=(5e-2, 1e2),
                 n_restarts_optimizer=2, random_state=None, boxcox_lambda=None,
                 intervals="gaussian"):
        self.kernel = kernel
        self.intervals = intervals
        self.bounds = bounds
        self.log_y = log_y
        self.boxcox_lambda = boxcox_lambda
        self.noise = noise
        self.noise_bounds = noise_bounds
        self.length_scale_bounds = length_scale_bounds
        self.n_restarts_optimizer = n_restarts_optimizer
        self.random_state = random_state

    # -- fitting ------------------------------------------------------------------------------
    def _signal_kernel(self, d: int):
        ls = np.full(d, 0.5)
        if self.kernel == "rbf":
            k = RBF(ls, length_scale_bounds=self.length_scale_bounds)
        else:
            nu = 2.5 if self.kernel == "matern52" else 1.5
            k = Matern(ls, length_scale_bounds=self.length_scale_bounds, nu=nu)
        return ConstantKernel(1.0, (1e-3, 1e3)) * k

    def fit(self, X, y):
        """Fit to ``X`` (n, d) in design coordinates and responses ``y`` (n,). Returns self."""
        if self.kernel not in KERNELS:
            raise ValueError(f"kernel={self.kernel!r}; allowed: {', '.join(KERNELS)}")
        if (isinstance(self.n_restarts_optimizer, bool)
                or not isinstance(self.n_restarts_optimizer, (int, np.integer))
                or self.n_restarts_optimizer < 0):
            raise ValueError(f"n_restarts_optimizer={self.n_restarts_optimizer!r}; "
                             "need an integer >= 0")
        if self.intervals not in INTERVALS:
            raise ValueError(f"intervals={self.intervals!r}; allowed: {', '.join(INTERVALS)}")
        lam = self.boxcox_lambda
        if lam is not None:
            if not self.log_y:
                raise ValueError(f"boxcox_lambda={lam!r} needs log_y=True (the transform "
                                 "generalises the log)")
            if not _is_real(lam) or not 0.0 <= float(lam) <= 1.0:
                raise ValueError(f"boxcox_lambda={lam!r}; need a number in [0, 1] or None")
        if self.intervals == "cv" and self.random_state is not None:
            _check_cv_seed(self.random_state, CV_REPEATS,
                           "intervals='cv' needs an integer seed or None")
        X, y = validate_data(self, X, y, y_numeric=True, dtype=np.float64)
        if self.intervals == "cv" and len(y) < MIN_CV_RUNS:
            raise ValueError(f"intervals='cv' with {len(y)} runs; need at least {MIN_CV_RUNS} "
                             "(a 95 % conformal interval needs 19 cross-validated runs)")
        if self.log_y:
            if np.any(y <= 0):
                raise ValueError(f"log_y=True needs positive responses; min(y) = {y.min():g}")
        y_response = y
        y = self.transform_y(y)
        d = X.shape[1]
        if self.bounds is None:
            lo, hi = X.min(axis=0), X.max(axis=0)
        else:
            b = np.asarray(self.bounds, dtype=float)
            if b.shape != (d, 2) or not np.all(b[:, 1] > b[:, 0]):
                raise ValueError(f"bounds has shape {b.shape}; need ({d}, 2) with low < high")
            lo, hi = b[:, 0], b[:, 1]
        span = np.where(hi > lo, hi - lo, 1.0)
        self.x_low_, self.x_span_ = lo, span
        self.y_mean_ = float(y.mean())
        self.y_scale_ = float(y.std()) if y.std() > 0 else 1.0
        kernel = self._signal_kernel(d)
        if self.noise:
            lo, hi = self.noise_bounds
            # the optimiser starts inside the bounds (a floor above 1e-4: a feature emulator's)
            kernel = kernel + WhiteKernel(min(max(1e-4, lo), hi),
                                          noise_level_bounds=self.noise_bounds)
        gp = GaussianProcessRegressor(kernel, alpha=1e-10, normalize_y=False,
                                      n_restarts_optimizer=int(self.n_restarts_optimizer),
                                      random_state=self.random_state)
        gp.fit(self._unit(X), (y - self.y_mean_) / self.y_scale_)
        self.gp_ = gp
        self.kernel_ = gp.kernel_
        self.signal_kernel_ = gp.kernel_.k1 if self.noise else gp.kernel_
        self.noise_variance_ = (float(gp.kernel_.k2.noise_level) * self.y_scale_**2
                                if self.noise else 0.0)
        self.X_train_unit_ = gp.X_train_
        self.interval_calibration_ = None
        if self.intervals == "cv":
            self.interval_calibration_ = cross_validate(
                self, X, y_response, folds=CV_FOLDS, repeats=CV_REPEATS,
                random_state=self._cv_seed()).calibration
        return self

    def with_runs(self, X, y) -> GPSurrogate:
        """A copy conditioned on further runs ``X`` (n, d; design coordinates), ``y`` (n,): the
        same fitted kernel, noise and scale (no hyperparameter is fitted again), its training
        set the old one plus these. So the latent posterior is this one's updated by Bayes'
        rule: near the new runs it moves towards them by its own uncertainty against their
        noise, and where it is unaffected by them (beyond its length scales) it is unchanged.
        Refused for ``intervals="cv"``: its conformal calibration was measured on the old
        training set and would not hold for the new one."""
        check_is_fitted(self, "gp_")
        if self.intervals == "cv":
            raise ValueError("with_runs: intervals='cv' was calibrated by cross-validation on "
                             "the old training set; fit a new surrogate on all the runs")
        X, y = validate_data(self, X, y, reset=False, y_numeric=True, dtype=np.float64)
        if self.log_y and np.any(y <= 0):
            raise ValueError(f"log_y=True needs positive responses; min(y) = {y.min():g}")
        z = (self.transform_y(y) - self.y_mean_) / self.y_scale_
        gp = GaussianProcessRegressor(self.kernel_, alpha=1e-10, optimizer=None,
                                      normalize_y=False)
        gp.fit(np.vstack([self.X_train_unit_, self._unit(X)]),
               np.concatenate([self.gp_.y_train_, z]))
        new = copy.copy(self)
        new.gp_ = gp
        new.X_train_unit_ = gp.X_train_
        return new

    def _cv_seed(self) -> int:
        return 0 if self.random_state is None else int(self.random_state)

    def _unit(self, X) -> np.ndarray:
        return (X - self.x_low_) / self.x_span_

    # -- the fitted scale ---------------------------------------------------------------------
    @property
    def _lambda(self) -> float | None:
        """The Box–Cox exponent in use: None (identity), 0.0 (log) or λ."""
        if not self.log_y:
            return None
        lam = self.boxcox_lambda
        return 0.0 if lam is None else float(lam)

    def transform_y(self, y) -> np.ndarray:
        """Responses onto the fitted scale (identity, log, or Box–Cox)."""
        y = np.asarray(y, dtype=float)
        lam = self._lambda
        if lam is None:
            return y
        if lam == 0.0:
            return np.log(y)
        return np.expm1(lam * np.log(y)) / lam

    def inverse_y(self, z) -> np.ndarray:
        """Fitted-scale values back onto the response scale (see ``boxcox_lambda``)."""
        z = np.asarray(z, dtype=float)
        lam = self._lambda
        if lam is None:
            return z
        if lam == 0.0:
            return np.exp(z)
        base = 1.0 + lam * z
        y = np.exp(np.log(np.where(base > 0.0, base, 1.0)) / lam)
        return np.where(base > 0.0, y, np.where(np.isnan(z), np.nan, 0.0))

    def response_moments(self, mu, sd):
        """Mean and standard deviation on the response scale of a latent N(mu, sd²) on the
        fitted scale: itself (identity), log-normal (log), a 40-node Gauss–Hermite rule
        (Box–Cox)."""
        mu = np.asarray(mu, dtype=float)
        sd = np.asarray(sd, dtype=float)
        lam = self._lambda
        if lam is None:
            return mu, sd
        if lam == 0.0:
            mean = np.exp(mu + 0.5 * sd**2)
            return mean, mean * np.sqrt(np.expm1(sd**2))
        vals = self.inverse_y(mu[..., None] + sd[..., None] * _GH_X)
        mean = vals @ _GH_W
        var = np.maximum((vals - mean[..., None]) ** 2 @ _GH_W, 0.0)
        return mean, np.sqrt(var)

    def _check_X(self, X) -> np.ndarray:
        check_is_fitted(self, "gp_")
        return validate_data(self, X, reset=False, dtype=np.float64)

    # -- latent posterior (transformed scale) -------------------------------------------------
    def latent(self, X, return_cov=False):
        """Mean and std (or covariance) of the noise-free latent function on the fitted scale.

        The fitted scale is ``log(y)`` with ``log_y=True`` (the Box–Cox transform with
        ``boxcox_lambda``), else ``y``.
        """
        return self._latent_unit(self._unit(self._check_X(X)), return_cov)

    def _latent_unit(self, Xu, return_cov=False):
        k_star = self.signal_kernel_(Xu, self.X_train_unit_)
        mean = k_star @ self.gp_.alpha_
        v = solve_triangular(self.gp_.L_, k_star.T, lower=True, check_finite=False)
        if return_cov:
            cov = self.signal_kernel_(Xu) - v.T @ v
            return (self.y_mean_ + self.y_scale_ * mean, cov * self.y_scale_**2)
        var = np.maximum(self.signal_kernel_.diag(Xu) - np.einsum("ij,ij->j", v, v), 0.0)
        return self.y_mean_ + self.y_scale_ * mean, np.sqrt(var) * self.y_scale_

    def moments(self, X, level=0.95, include_noise=True, _checked=False, _bounds=True):
        """Mean, std, and the central ``level`` interval at ``X`` from one posterior evaluation.

        Returns ``(mean, std, low, high)`` on the response scale: log-normal moments and exact
        quantiles with ``log_y`` (Gauss–Hermite moments and exact quantiles with
        ``boxcox_lambda``), Gaussian ones otherwise. ``include_noise`` adds the fitted
        run-to-run noise (compare with held-out runs) or leaves it out (the latent function);
        with noise and ``intervals="cv"`` the interval's half-width on the fitted scale is the
        cross-validated conformal quantile (:meth:`IntervalCalibration.multiplier`) times the
        predictive standard deviation. (``_bounds=False``: low and high are None, for callers
        that use the moments only.)
        """
        if not 0 < level < 1:
            raise ValueError(f"level={level!r}; need 0 < level < 1")
        if _checked:  # internal fast path: X already float (n, d) design coordinates
            check_is_fitted(self, "gp_")
            X = np.asarray(X, dtype=float)
        else:
            X = self._check_X(X)
        mu, sd = self._latent_unit(self._unit(X))
        if include_noise:
            sd = np.sqrt(sd**2 + self.noise_variance_)
        mean, std = self.response_moments(mu, sd)
        if not _bounds:
            return mean, std, None, None
        z = norm.ppf(0.5 + level / 2)
        if include_noise and self.intervals == "cv":
            if self.interval_calibration_ is None:
                raise ValueError("intervals='cv' but this model has no calibration: fit it "
                                 "again (intervals was set after the fit)")
            z = self.interval_calibration_.multiplier(level)
        lo, hi = mu - z * sd, mu + z * sd
        return mean, std, self.inverse_y(lo), self.inverse_y(hi)

    def predict(self, X, return_std=False, include_noise=True):
        """Predict responses at ``X`` (design coordinates).

        Returns the mean, and with ``return_std`` the standard deviation, on the response scale;
        ``include_noise`` adds the fitted run-to-run noise (compare with held-out runs) or leaves
        it out (the latent function).
        """
        mean, std, _, _ = self.moments(X, include_noise=include_noise, _bounds=False)
        return (mean, std) if return_std else mean

    def predict_interval(self, X, level=0.95, include_noise=True):
        """Central ``level`` predictive interval (exact quantiles, also on a transformed
        scale)."""
        return self.moments(X, level, include_noise)[2:]

    def sample_posterior(self, X, n_draws, random_state=None, method="auto", n_features=2000):
        """Joint draws of the latent function at ``X``: array (n_draws, n), response scale.

        Used by the surrogate route to Sobol indices (Marrel et al. 2009), where each draw is one
        plausible model given the training runs.

        Parameters
        ----------
        method : {"auto", "exact", "pathwise"}
            ``exact``: Cholesky factor of the joint posterior covariance (O(n³); ``auto`` uses
            it up to 1,500 points). ``pathwise``: Matheron's rule with a random-Fourier-feature
            prior draw (Wilson et al. 2020, "Efficiently sampling functions from Gaussian
            process posteriors", ICML), linear in n, so Saltelli samples of many thousand
            points are affordable.
        n_features : int
            Random Fourier features of the pathwise prior draw.
        """
        n_draws = int(n_draws)
        if n_draws < 1:
            raise ValueError(f"n_draws={n_draws}; need >= 1")
        if method not in ("auto", "exact", "pathwise"):
            raise ValueError(f"method={method!r}; allowed: auto, exact, pathwise")
        X = self._check_X(X)
        rng = np.random.default_rng(random_state)
        if method == "exact" or (method == "auto" and len(X) <= 1500):
            draws = self._sample_exact(X, n_draws, rng)
        else:
            draws = self._sample_pathwise(X, n_draws, rng, int(n_features))
        return self.inverse_y(draws)

    def _sample_exact(self, X, n_draws, rng):
        mu, cov = self.latent(X, return_cov=True)
        cov = 0.5 * (cov + cov.T)
        jitter = 1e-10 * max(float(np.mean(np.diag(cov))), 1e-300)
        for _ in range(8):
            try:
                chol = np.linalg.cholesky(cov + jitter * np.eye(len(mu)))
                break
            except np.linalg.LinAlgError:
                jitter *= 100.0
        else:  # pragma: no cover - a PSD covariance factors once the jitter is large enough
            raise np.linalg.LinAlgError("posterior covariance could not be factorised")
        return mu + rng.standard_normal((n_draws, len(mu))) @ chol.T

    def _sample_pathwise(self, X, n_draws, rng, n_features):
        amp = float(self.signal_kernel_.k1.constant_value)
        base = self.signal_kernel_.k2
        ls = np.broadcast_to(np.asarray(base.length_scale, dtype=float), (X.shape[1],))
        # Spectral density: Gaussian for RBF, Student-t with 2ν dof for Matérn ν.
        omega = rng.standard_normal((n_features, X.shape[1])) / ls
        if isinstance(base, Matern):
            omega *= np.sqrt(2 * base.nu / rng.chisquare(2 * base.nu, size=(n_features, 1)))
        phase = rng.uniform(0, 2 * np.pi, n_features)
        weights = rng.standard_normal((n_features, n_draws))
        scale = np.sqrt(2 * amp / n_features)

        def prior(Xu):
            return scale * np.cos(Xu @ omega.T + phase) @ weights  # (n, n_draws)

        Xt = self.X_train_unit_
        y_t = self.gp_.y_train_  # standardised training responses
        eps = rng.standard_normal((len(Xt), n_draws)) * np.sqrt(
            float(self.kernel_.k2.noise_level) if self.noise else 0.0)
        resid = y_t[:, None] - prior(Xt) - eps
        coef = cho_solve((self.gp_.L_, True), resid, check_finite=False)  # (n_train, n_draws)
        Xu = self._unit(X)
        out = np.empty((n_draws, len(X)))
        for start in range(0, len(X), 2048):
            chunk = Xu[start:start + 2048]
            f = prior(chunk) + self.signal_kernel_(chunk, Xt) @ coef
            out[:, start:start + 2048] = f.T
        return self.y_mean_ + self.y_scale_ * out

    def log_marginal_likelihood(self) -> float:
        check_is_fitted(self, "gp_")
        return float(self.gp_.log_marginal_likelihood_value_)

    @property
    def length_scales_(self) -> np.ndarray:
        """Fitted length scales in unit-cube units (small = the response varies fast)."""
        check_is_fitted(self, "gp_")
        return np.atleast_1d(self.signal_kernel_.k2.length_scale)

    def __sklearn_tags__(self):
        tags = super().__sklearn_tags__()
        tags.target_tags.single_output = True
        return tags


@dataclass(frozen=True, eq=False)
class IntervalCalibration:
    """Cross-validated standardised residuals of a GP, the basis of its ``intervals="cv"``.

    ``scores[r, i]`` is run i's residual on the fitted scale, in the predictive standard
    deviations of the fold model that did not see it, in repeat r (normalised-residual
    conformal prediction, e.g. Papadopoulos et al. 2011, "Reliable prediction intervals with
    regression neural networks"). The interval of a new run is the *full* model's ``mean ± q sd``
    with q the ⌈level (n + 1)⌉-th smallest of the n |scores| (the rank split conformal
    prediction uses; the repeats pool at the same rank, averaging the fold split out). This is
    the plain K-fold scheme, not CV+ (Barber et al. 2021, which combines the fold models'
    predictions and guarantees 1 − 2 (1 − level)): its coverage is approximate, with no
    finite-sample guarantee, and slightly conservative where the fold models, fitted on
    (1 − 1/folds) of the runs, predict worse than the full one. Checked on analytic responses
    (tests/cohesion_sa/test_intervals.py) and on 3,584 held-out DEM runs.
    """

    scores: np.ndarray
    folds: int

    @property
    def n_runs(self) -> int:
        return int(self.scores.shape[1])

    @cached_property
    def _sorted(self) -> np.ndarray:
        return np.sort(np.abs(self.scores).ravel())

    @property
    def repeats(self) -> int:
        return int(self.scores.shape[0])

    def multiplier(self, level: float = 0.95) -> float:
        """Half-width of the central ``level`` interval in predictive standard deviations."""
        if not (_is_real(level) and 0 < level < 1):
            raise ValueError(f"level={level!r}; need 0 < level < 1")
        n = self.n_runs
        rank = int(np.ceil(level * (n + 1) - 1e-9))
        if rank > n:
            need = int(np.ceil(level / (1 - level) - 1e-9))
            raise ValueError(f"level={level!r} needs a calibration on at least {need} runs; "
                             f"this one has {n}")
        # the (repeats · rank)-th smallest pooled |score| (by index: a quantile at rank / n
        # can round up to the next order statistic)
        return float(self._sorted[self.repeats * rank - 1])

    def coverage(self, multiplier: float) -> float:
        """Fraction of the cross-validated runs within ``multiplier`` standard deviations."""
        return float(np.mean(np.abs(self.scores) <= multiplier))

    def to_dict(self) -> dict:
        q95 = self.multiplier(0.95) if self.n_runs >= 19 else None
        return {"folds": self.folds, "repeats": self.repeats, "runs": self.n_runs,
                "multiplier_95": q95, "gaussian_95": float(norm.ppf(0.975)),
                "cv_coverage_gaussian_95": self.coverage(float(norm.ppf(0.975)))}


@dataclass(frozen=True, eq=False)
class CrossValidation:
    """What :func:`cross_validate` found: response-scale predictive means (repeats, n) of each
    run by the fold model that did not see it, their RMSE, and the standardised residuals."""

    predictions: np.ndarray
    rmse: float
    calibration: IntervalCalibration


def _check_cv_seed(seed, repeats: int, need: str = "need an integer seed") -> None:
    """The CV's shuffles are seeded ``seed + 1000 r`` (r < repeats), each in [0, 2³² − 1]."""
    top = 2**32 - 1 - 1000 * (int(repeats) - 1)
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)):
        raise ValueError(f"random_state={seed!r}; {need} (its cross-validation shuffles)")
    if not 0 <= int(seed) <= top:
        raise ValueError(f"random_state={seed!r}; the cross-validation needs 0 <= seed <= {top}")


def _cv_inputs(X, y, folds, repeats, random_state) -> tuple[np.ndarray, np.ndarray]:
    """Validate a cross-validation's options against its runs; the runs as float arrays."""
    for name, v, lo in (("folds", folds, 2), ("repeats", repeats, 1)):
        if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < lo:
            raise ValueError(f"{name}={v!r}; need an integer >= {lo}")
    _check_cv_seed(random_state, repeats)
    X = np.asarray(X, dtype=float)
    y = np.asarray(y, dtype=float)
    if len(y) < 2 * folds:
        raise ValueError(f"{len(y)} runs for folds={folds}; need at least {2 * folds}")
    return X, y


def cross_validate(model: GPSurrogate, X, y, *, folds=CV_FOLDS, repeats=CV_REPEATS,
                   random_state=0) -> CrossValidation:
    """Repeated K-fold cross-validation of a fitted :class:`GPSurrogate` on its own runs.

    ``X`` (design coordinates) and ``y`` (response scale) are the runs ``model`` was fitted to.
    Each of ``repeats`` shuffles (seeded ``random_state + 1000 r``) splits them into ``folds``;
    each fold standardises its own training runs and refits the hyperparameters by marginal
    likelihood, with one optimiser start at the full fit's optimum (a cheap good start; the
    optimum found is the fold's own — hyperparameters held at the full fit's, which saw the
    held-out runs, would flatter it), and predicts its held-out runs with noise.
    """
    from sklearn.model_selection import KFold

    check_is_fitted(model, "gp_")
    X, y = _cv_inputs(X, y, folds, repeats, random_state)
    Xu = model._unit(X)
    t = model.transform_y(y)
    pred = np.empty((int(repeats), len(y)))
    scores = np.empty_like(pred)
    for r in range(int(repeats)):
        split = KFold(int(folds), shuffle=True, random_state=int(random_state) + 1000 * r)
        for train, test in split.split(Xu):
            mean, scale = float(t[train].mean()), float(t[train].std()) or 1.0
            gp = GaussianProcessRegressor(model.kernel_, alpha=1e-10, normalize_y=False,
                                          n_restarts_optimizer=0)
            gp.fit(Xu[train], (t[train] - mean) / scale)
            m, sd = gp.predict(Xu[test], return_std=True)
            mu, sd = mean + scale * m, scale * sd
            pred[r, test] = model.response_moments(mu, sd)[0]
            scores[r, test] = (t[test] - mu) / sd
    rmse = float(np.sqrt(np.mean((pred - y) ** 2)))
    return CrossValidation(pred, rmse, IntervalCalibration(scores, int(folds)))


@dataclass(frozen=True)
class BoxCoxSelection:
    """What :func:`select_boxcox_lambda` chose and why: the exponent with the smallest
    response-scale cross-validated RMSE (``rmse`` per exponent of the grid), and ``model``,
    the surrogate fitted at that exponent to all runs."""

    lam: float
    rmse: dict[float, float]
    folds: int
    repeats: int
    model: GPSurrogate | None = field(default=None, compare=False, repr=False)

    def to_dict(self) -> dict:
        return {"lambda": self.lam, "cv_rmse": {str(k): v for k, v in self.rmse.items()},
                "folds": self.folds, "repeats": self.repeats}


def select_boxcox_lambda(X, y, *, grid=BOXCOX_GRID, folds=CV_FOLDS, repeats=CV_REPEATS,
                         random_state=0, **gp_options) -> BoxCoxSelection:
    """Pick the Box–Cox exponent of a ``log_y`` surrogate by cross-validation on its training
    runs, on the response's own scale (where held-out errors and variance-based indices are
    judged).

    For each λ of ``grid`` a :class:`GPSurrogate` (``gp_options``) is fitted to all runs and
    cross-validated by :func:`cross_validate` (``folds``, ``repeats``, ``random_state``:
    predictive response-scale means of every run from the others). The λ with the smallest RMSE
    wins (ties: the smaller λ); λ = 0 is the log. With ``intervals="cv"`` among ``gp_options``
    the chosen model gets the calibration its own fit would compute: the selection's
    cross-validation at that λ when folds and repeats are the fit's (5, 3; the seed is
    ``random_state`` for both), else a second one. The same ``random_state`` gives the same table.
    """
    given = grid
    if (isinstance(grid, (str, bytes)) or not isinstance(grid, Sequence) or not grid
            or not all(_is_real(v) and 0.0 <= float(v) <= 1.0 for v in grid)):
        raise ValueError(f"grid={given!r}; need a sequence of one or more exponents in [0, 1]")
    grid = tuple(float(v) for v in grid)
    intervals = gp_options.pop("intervals", "gaussian")
    if intervals not in INTERVALS:
        raise ValueError(f"intervals={intervals!r}; allowed: {', '.join(INTERVALS)}")
    if intervals == "cv" and len(y) < MIN_CV_RUNS:
        raise ValueError(f"intervals='cv' with {len(y)} runs; need at least {MIN_CV_RUNS} "
                         "(a 95 % conformal interval needs 19 cross-validated runs)")
    X, y = _cv_inputs(X, y, folds, repeats, random_state)
    gp_options = dict(gp_options, log_y=True, random_state=random_state)
    rmse, fits, cvs = {}, {}, {}
    for lam in grid:
        fits[lam] = GPSurrogate(boxcox_lambda=lam, **gp_options).fit(X, y)
        cvs[lam] = cross_validate(fits[lam], X, y, folds=folds, repeats=repeats,
                                  random_state=random_state)
        rmse[lam] = cvs[lam].rmse
    best = min(grid, key=lambda v: (rmse[v], abs(v)))
    model = fits[best]
    if intervals == "cv":
        model.set_params(intervals="cv")
        if (folds, repeats) == (CV_FOLDS, CV_REPEATS):
            model.interval_calibration_ = cvs[best].calibration  # what its own fit would do
        else:
            model.interval_calibration_ = cross_validate(
                model, X, y, random_state=model._cv_seed()).calibration
    return BoxCoxSelection(best, rmse, int(folds), int(repeats), model)


def _is_real(v) -> bool:
    return not isinstance(v, bool) and isinstance(v, (int, float, np.integer, np.floating))


def _validate_responses(frame, names: Sequence[str]) -> dict[str, np.ndarray]:
    out = {}
    for name in names:
        try:
            y = np.asarray(frame[name], dtype=float)
        except KeyError:
            raise KeyError(f"no response column {name!r}") from None
        out[name] = y
    return out


@dataclass(eq=False)
class SurrogateSet:
    """One :class:`GPSurrogate` per response over a :class:`ParameterSpace`, plus metadata.

    Queries take **physical** parameter values (the units users type); conversion to design
    coordinates happens here. ``curve`` optionally holds a
    :class:`cohesion_sa.curve_surrogate.CurveSurrogate` fitted on the same space.
    """

    space: ParameterSpace
    models: dict[str, GPSurrogate]
    curve: object | None = None
    meta: dict = field(default_factory=dict)

    @property
    def response_names(self) -> tuple[str, ...]:
        return tuple(self.models)

    @classmethod
    def fit(cls, space: ParameterSpace, X_physical, responses: Mapping[str, Sequence[float]], *,
            log_y: Mapping[str, bool] | bool = False, kernel="matern52", noise=True,
            n_restarts_optimizer=2, random_state=0, meta=None,
            boxcox: Mapping[str, float | None] | str | None = None,
            intervals: str = "gaussian") -> SurrogateSet:
        """Fit one surrogate per entry of ``responses`` (a dict or a DataFrame of columns).

        Rows with a non-finite response are refused (drop failed runs first, explicitly).
        ``boxcox``: ``None`` fits the ``log_y`` responses on the log; ``"select"`` picks each
        one's Box–Cox exponent by :func:`select_boxcox_lambda` (the choice and its CV errors go
        into ``meta["boxcox"]``); a mapping gives the exponents by response. ``intervals``:
        ``"gaussian"`` or ``"cv"`` (cross-validated conformal intervals, see
        :class:`GPSurrogate`; each model's calibration summary goes into ``meta["intervals"]``).
        """
        if intervals not in INTERVALS:
            raise ValueError(f"intervals={intervals!r}; allowed: {', '.join(INTERVALS)}")
        if not (boxcox is None or boxcox == "select" or isinstance(boxcox, Mapping)):
            raise ValueError(f"boxcox={boxcox!r}; allowed: None, 'select', or a mapping "
                             "response -> exponent")
        X = space.to_design(space.check_matrix(X_physical))
        names = list(responses.keys()) if isinstance(responses, Mapping) else list(responses)
        ys = _validate_responses(responses, names)
        if isinstance(boxcox, Mapping):
            unknown = sorted(set(boxcox) - set(names))
            if unknown:
                raise ValueError(f"boxcox names {', '.join(map(repr, unknown))}, not responses "
                                 f"of this set ({', '.join(names)})")
        models, selections = {}, {}
        for name, y in ys.items():
            if y.shape != (len(X),):
                raise ValueError(f"response {name!r} has {y.size} values for {len(X)} points")
            bad = ~np.isfinite(y)
            if bad.any():
                raise ValueError(f"response {name!r} has {int(bad.sum())} non-finite values "
                                 f"(first at row {int(np.flatnonzero(bad)[0])}); drop failed runs")
            lg = log_y.get(name, False) if isinstance(log_y, Mapping) else bool(log_y)
            options = dict(kernel=kernel, bounds=space.design_bounds, log_y=lg, noise=noise,
                           n_restarts_optimizer=n_restarts_optimizer, random_state=random_state,
                           intervals=intervals)
            if lg and boxcox == "select":
                chosen = select_boxcox_lambda(X, y, random_state=random_state, **{
                    k: v for k, v in options.items() if k not in ("log_y", "random_state")})
                selections[name] = chosen.to_dict()
                models[name] = chosen.model  # the same options and seed: no second fit
                continue
            lam = None
            if isinstance(boxcox, Mapping) and boxcox.get(name) is not None:
                lam = boxcox[name]  # validated by GPSurrogate.fit, which names it
            models[name] = GPSurrogate(boxcox_lambda=lam, **options).fit(X, y)
        extra = {"boxcox": selections} if selections else {}
        if intervals == "cv":
            extra["intervals"] = {name: m.interval_calibration_.to_dict()
                                  for name, m in models.items()}
        return cls(space, models, None, dict(meta or {}, n_train=len(X), **extra))

    def fit_curves(self, X_physical, curves, **options) -> SurrogateSet:
        """Fit and attach a :class:`~cohesion_sa.curve_surrogate.CurveSurrogate`; returns self.

        ``options`` go to the curve surrogate (``n_grid``, ``n_components``, ...).
        """
        from .curve_surrogate import CurveSurrogate

        X = self.space.to_design(self.space.check_matrix(X_physical))
        options.setdefault("random_state", 0)
        self.curve = CurveSurrogate(bounds=self.space.design_bounds, **options).fit(X, curves)
        return self

    def _design(self, X_physical) -> np.ndarray:
        if isinstance(X_physical, Mapping):
            X_physical = [[X_physical[n] for n in self.space.names]] if all(
                n in X_physical for n in self.space.names) else self.space.point(X_physical)
        return self.space.to_design(self.space.check_matrix(X_physical))

    def predict(self, X_physical, *, level=0.95) -> dict[str, dict[str, np.ndarray]]:
        """``{response: {"mean", "std", "low", "high"}}`` at physical points (n, d) or a dict."""
        Xd = self._design(X_physical)
        out = {}
        for name, m in self.models.items():
            mean, std, lo, hi = m.moments(Xd, level, _checked=True)
            out[name] = {"mean": mean, "std": std, "low": lo, "high": hi}
        return out

    def save(self, path) -> Path:
        """Write the set (space, models, curve surrogate, metadata) to one file (joblib)."""
        import joblib

        path = Path(path)
        payload = {"format": FILE_FORMAT, "space": self.space.to_dict(), "models": self.models,
                   "curve": self.curve, "meta": self.meta}
        joblib.dump(payload, path, compress=3)
        return path

    @classmethod
    def load(cls, path) -> SurrogateSet:
        """Read a file written by :meth:`save`; refuses other files with a clear error.

        The file is a pickle: load only surrogate files you or your colleagues wrote.
        """
        import joblib

        path = Path(path)
        if not path.is_file():
            raise FileNotFoundError(f"surrogate file {str(path)!r} not found")
        try:
            payload = joblib.load(path)
        except Exception as err:
            raise ValueError(f"{path} is not a cohesion-sa surrogate file ({err})") from None
        if not isinstance(payload, dict) or payload.get("format") not in READABLE_FORMATS:
            raise ValueError(f"{path} is not a cohesion-sa surrogate file "
                             f"(expected format {FILE_FORMAT!r})")
        return cls(ParameterSpace.from_dict(payload["space"]), payload["models"],
                   payload.get("curve"), payload.get("meta", {}))

