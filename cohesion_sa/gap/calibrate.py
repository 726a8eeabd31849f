"""Calibrate a model to lab replicates through their curve features, and the null distributions.

The data are the K replicate feature vectors of the lab (:mod:`cohesion_sa.gap.features`); the
model is a *feature emulator* over a parameter space:

    emulator.space                      -> ParameterSpace
    emulator.predict_features(X)        -> (mean (n, p), sd (n, p)); X physical (n, d)
    emulator.replicate_sd               -> (p,) the model's own specimen-to-specimen scatter
                                           of each feature, or None when it has none

The emulator's mean is the model's mean over specimens (the DEM emulators are trained on runs
over several packings, so one packing's idiosyncrasies are noise to them, not signal), and its
sd is its own uncertainty about that mean. The lab mean of K replicates is compared with it:

    r(θ) = x̄_lab − μ(θ),   V(θ) = Σ / K + diag(σ_em(θ)²),
    J(θ) = rᵀ V⁻¹ r + ln det V(θ) − ln det(Σ / K)        (−2 log-likelihood + const)

with Σ the replicate covariance of the features: per feature, the lab's replicate variance
(K − 1 degrees of freedom) pooled with the model's own (:data:`PRIOR_DOF` degrees of freedom;
a lab of five specimens estimates a scatter poorly on its own), and the correlations of the
lab's standardised features, shrunk towards none by the Ledoit–Wolf rule (K < p). The
log-determinant keeps the calibration from preferring parameter regions only because the
emulator is unsure there.

Minimisation: J on a scrambled Sobol' set in the unit cube, then L-BFGS-B from the best few.
The parameters' uncertainty is the Laplace approximation at the best point: J is −2 log L, so
their covariance is 2 H⁻¹ with H the Hessian of J (central differences in the unit cube); the
95 % interval θ̂ ± 1.96 sd is clipped to the parameter range.

Null distributions (:func:`null_draws`). Five replicates estimate their own scatter poorly, so
neither χ² nor Hotelling quantiles hold for the minimised misfit. Its distribution under "the
model is right" is drawn by Monte Carlo instead, on the model linearised at the calibrated
point: K replicate vectors from N(0, Σ), an emulator error from N(0, diag σ_em²), the covariance
re-estimated from the draw exactly as from the lab, and the misfit minimised over the d
parameter directions (weighted least squares on the Jacobian). The same draws give the null of
each feature's standardised residual and of the likelihood-ratio of a nested candidate.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Protocol

import numpy as np
from scipy.optimize import minimize
from scipy.stats import qmc

from ..space import ParameterSpace
from .features import SD_FLOOR, feature_matrix

PRIOR_DOF = 4.0
"""Degrees of freedom given to the model's own replicate scatter when it is pooled with the
lab's (the lab's K − 1). Four: as much weight as a second lab of five specimens — the model
knows its specimen scatter from dozens of packings, but the lab's rig adds its own."""

HESSIAN_STEP = 1e-3
"""Central-difference step in the unit cube for the misfit's Hessian at the best point."""

FD_STEP = 1e-4
"""Finite-difference step in the unit cube for gradients and Jacobians."""

N_NULL = 4000
"""Monte Carlo draws of each null distribution (a p-value of 0.001 rests on ~4 draws beyond;
quantiles at 0.99 on ~40)."""


class FeatureEmulator(Protocol):
    space: ParameterSpace
    replicate_sd: np.ndarray | None

    def predict_features(self, X) -> tuple[np.ndarray, np.ndarray]: ...


@dataclass(frozen=True)
class LabFeatures:
    """The features of K replicate lab curves.

    Attributes
    ----------
    values : ndarray (K, p)
    names : tuple of str
        Replicate ids in row order.
    """

    values: np.ndarray
    names: tuple[str, ...]

    @classmethod
    def from_curves(cls, curves: Mapping[str, np.ndarray],
                    fractures: Mapping[str, float] | None = None) -> LabFeatures:
        """``fractures``: each replicate's fracture offset (mm; NaN: not recorded), None: not
        recorded at all (the feature is then left out)."""
        if len(curves) < 3:
            raise ValueError(f"the diagnosis needs at least 3 replicate curves (to estimate "
                             f"their scatter), got {len(curves)}")
        names = tuple(str(k) for k in curves)
        if fractures is not None:
            missing = [n for n in curves if n not in fractures]
            if missing:
                raise ValueError("fractures: no value for replicate(s) "
                                 f"{', '.join(map(str, missing))}")
        values = feature_matrix(list(curves.values()), None if fractures is None
                                else [fractures[n] for n in curves])
        if not np.all(np.isfinite(values), axis=0).any():
            raise ValueError("no curve feature is defined on every replicate")
        return cls(values, names)

    @property
    def k(self) -> int:
        return self.values.shape[0]

    @property
    def observed(self) -> np.ndarray:
        """Features defined on every replicate (the others are left out of the diagnosis)."""
        return np.all(np.isfinite(self.values), axis=0)

    @property
    def mean(self) -> np.ndarray:
        """Replicate mean of each feature (0 where unobserved: never used)."""
        return np.where(self.observed, self.values, 0.0).mean(axis=0)

    @property
    def sd(self) -> np.ndarray:
        return np.where(self.observed, self.values, 0.0).std(axis=0, ddof=1)


def _ledoit_wolf_correlation(z: np.ndarray) -> np.ndarray:
    from sklearn.covariance import ledoit_wolf

    if z.shape[0] < 3 or z.shape[1] < 2:
        return np.eye(z.shape[1])
    cov, _ = ledoit_wolf(z, assume_centered=False)
    d = np.sqrt(np.diag(cov))
    if not np.all(d > 0):  # every replicate identical: nothing to correlate
        return np.eye(z.shape[1])
    return cov / np.outer(d, d)


def _ledoit_wolf_correlation_batch(z: np.ndarray) -> np.ndarray:
    """:func:`_ledoit_wolf_correlation` of each of ``z``'s (n, K, p) samples at once (the same
    Ledoit–Wolf shrinkage as scikit-learn's ``ledoit_wolf``, written for a batch)."""
    n_b, k, p = z.shape
    if k < 3 or p < 2:
        return np.broadcast_to(np.eye(p), (n_b, p, p)).copy()
    x = z - z.mean(axis=1, keepdims=True)
    emp = np.einsum("bki,bkj->bij", x, x) / k                       # (n, p, p)
    x2 = x**2
    trace = x2.sum(axis=1) / k                                      # (n, p) diagonal of emp
    mu = trace.sum(axis=1) / p
    beta_ = np.einsum("bki,bkj->b", x2, x2)                         # sum of (X²)ᵀ X²
    delta_ = np.einsum("bij,bij->b", emp, emp)                      # sum of (XᵀX/k)²
    beta = (beta_ / k - delta_) / (p * k)
    delta = (delta_ - 2.0 * mu * trace.sum(axis=1) + p * mu**2) / p
    beta = np.minimum(beta, delta)
    shrink = np.where(beta > 0, beta / np.where(delta > 0, delta, 1.0), 0.0)
    cov = (1.0 - shrink)[:, None, None] * emp
    cov = cov + (shrink * mu)[:, None, None] * np.eye(p)[None]
    d = np.sqrt(np.einsum("bii->bi", cov))
    ok = np.all(d > 0, axis=1)
    d = np.where(d > 0, d, 1.0)
    corr = cov / (d[:, :, None] * d[:, None, :])
    corr[~ok] = np.eye(p)
    return corr


def _pooled_sd(s2, model_sd, k: int, floor, prior_dof: float = PRIOR_DOF):
    """Replicate sd: the lab's variances ``s2`` (K − 1 dof; any leading batch axes) pooled with
    ``model_sd``² at ``prior_dof`` (None: the lab's alone), floored at ``floor``."""
    var = s2
    if model_sd is not None:
        var = ((k - 1) * s2 + prior_dof * np.asarray(model_sd, dtype=float) ** 2) / (
            k - 1 + prior_dof)
    return np.sqrt(np.maximum(var, np.asarray(floor) ** 2))


def replicate_covariance(values: np.ndarray, model_sd: np.ndarray | None,
                         prior_dof: float = PRIOR_DOF, floor=None) -> tuple[np.ndarray, float]:
    """Pooled replicate covariance (p, p) of ``values`` (K, p) and its degrees of freedom.

    Variances: the lab's (K − 1 dof) pooled with ``model_sd``² (``prior_dof``), floored at
    ``floor``² (default :data:`cohesion_sa.gap.features.SD_FLOOR`, p features in its order);
    correlations: Ledoit–Wolf on the standardised lab values.
    """
    k = values.shape[0]
    s2 = np.var(values, axis=0, ddof=1)
    dof = float(k - 1) if model_sd is None else float(k - 1 + prior_dof)
    sd = _pooled_sd(s2, model_sd, k, SD_FLOOR[: s2.size] if floor is None else floor,
                    prior_dof)
    raw_sd = np.sqrt(np.maximum(s2, 1e-300))
    z = (values - values.mean(axis=0)) / raw_sd
    corr = _ledoit_wolf_correlation(np.where(s2 > 0, z, 0.0))
    corr = np.where(np.outer(s2 > 0, s2 > 0), corr, np.eye(len(sd)))
    return corr * np.outer(sd, sd), dof


@dataclass(frozen=True)
class Calibration:
    """The result of calibrating a feature emulator to lab features.

    Attributes
    ----------
    params : dict
        Best physical parameter point (with the space's fixed inputs).
    misfit : float
        J at the best point (see module docstring).
    mahalanobis : float
        rᵀ V⁻¹ r at the best point (the part of J that the null distribution judges).
    n_params : int
    interval : ndarray (d, 2)
        Approximate 95 % interval of each parameter (physical; Laplace approximation, clipped
        to the range; NaN where the misfit is flat or the Hessian not positive there).
    x : ndarray (d,)
        Best point, physical.
    unit : ndarray (d,)
        Best point in the unit cube.
    features : ndarray (p,)
        Emulated feature means at the best point.
    features_sd : ndarray (p,)
        Emulator sd there.
    covariance : ndarray (p, p)
        The pooled replicate covariance Σ used (NaN in the rows and columns of the features
        left out).
    dof : float
        Its degrees of freedom.
    mask : ndarray (p,) of bool
        Features used (observed on every lab replicate and emulated by the model).
    """

    params: dict
    misfit: float
    mahalanobis: float
    n_params: int
    interval: np.ndarray
    x: np.ndarray
    unit: np.ndarray
    features: np.ndarray
    features_sd: np.ndarray
    covariance: np.ndarray
    dof: float
    mask: np.ndarray

    def residual(self, lab: LabFeatures) -> np.ndarray:
        """Lab mean minus model, per feature (NaN where unused)."""
        return np.where(self.mask, lab.mean - self.features, np.nan)

    def z_scores(self, lab: LabFeatures) -> np.ndarray:
        """Each feature's residual over its sd (sqrt of V's diagonal)."""
        v = np.diag(self.covariance) / lab.k + self.features_sd**2
        return self.residual(lab) / np.sqrt(v)


def emulated_features(emulator: FeatureEmulator) -> np.ndarray:
    """(p,) bool: the features ``emulator`` predicts (finite at the centre of its space); an
    emulator trained without fracture positions predicts NaN for that feature."""
    space = emulator.space
    x = space.to_physical(space.from_unit(np.full((1, space.dim), 0.5)))
    mu, sd = emulator.predict_features(x)
    return np.isfinite(np.asarray(mu, float)[0]) & np.isfinite(np.asarray(sd, float)[0])


def _misfit(mu, sd_em, mean, cov_k, mask):
    """J and the Mahalanobis part for each row of mu (n, p), on the masked features."""
    r = (mean - mu)[:, mask]
    base = cov_k[np.ix_(mask, mask)]
    V = base[None] + np.einsum("ni,ij->nij", sd_em[:, mask] ** 2, np.eye(int(mask.sum())))
    sol = np.linalg.solve(V, r[..., None])[..., 0]
    maha = np.einsum("ni,ni->n", r, sol)
    logdet = np.linalg.slogdet(V)[1] - np.linalg.slogdet(base)[1]
    return maha + logdet, maha


def calibrate(emulator: FeatureEmulator, lab: LabFeatures, *, n_scan: int = 512,
              n_starts: int = 6, seed: int = 0, mask=None) -> Calibration:
    """Calibrate ``emulator`` to the lab features (module docstring); deterministic for a seed.

    ``mask``: the features to judge (default: those observed on the lab and emulated); a
    diagnosis passes one mask to every model it compares, so that their misfits are sums over
    the same features.
    """
    space = emulator.space
    usable = lab.observed & emulated_features(emulator)
    if mask is None:
        mask = usable
    else:
        mask = np.asarray(mask, bool)
        if mask.shape != usable.shape or np.any(mask & ~usable):
            raise ValueError(f"mask {mask.astype(int).tolist()} asks for features the lab or "
                             f"the emulator lacks (usable: {usable.astype(int).tolist()})")
    # estimated on the features used alone (Ledoit-Wolf's shrinkage depends on how many there
    # are); the rows and columns of the others are NaN, never read
    model_sd = emulator.replicate_sd
    used, dof = replicate_covariance(lab.values[:, mask], None if model_sd is None else
                                     np.asarray(model_sd, float)[mask], floor=SD_FLOOR[mask])
    cov = np.full((mask.size, mask.size), np.nan)
    cov[np.ix_(mask, mask)] = used
    cov_k = cov / lab.k
    mean = lab.mean

    def evaluate(U):
        X = space.to_physical(space.from_unit(np.clip(np.atleast_2d(U), 0.0, 1.0)))
        mu, sd = emulator.predict_features(X)
        return _misfit(np.asarray(mu, float), np.asarray(sd, float), mean, cov_k, mask)

    U0 = qmc.Sobol(d=space.dim, scramble=True, seed=seed).random(n_scan)
    J0 = evaluate(U0)[0]
    found_U, found_J = [U0], [J0]
    eye = np.eye(space.dim) * FD_STEP

    def value_and_gradient(u):
        # one batched emulator call for the point and its d forward (at the upper bound,
        # backward) neighbours
        step = np.where(u + FD_STEP <= 1.0, 1.0, -1.0)[:, None] * eye
        J = evaluate(np.vstack([u, u + step]))[0]
        return float(J[0]), (J[1:] - J[0]) / np.diag(step)

    for i in np.argsort(J0)[:n_starts]:
        res = minimize(value_and_gradient, U0[i], method="L-BFGS-B", jac=True,
                       bounds=[(0.0, 1.0)] * space.dim, options={"maxiter": 200})
        found_U.append(np.atleast_2d(np.clip(res.x, 0.0, 1.0)))
        found_J.append(np.atleast_1d(res.fun))
    U = np.vstack(found_U)
    J = np.concatenate(found_J)
    best = int(np.argmin(J))
    X = space.to_physical(space.from_unit(U))
    mu, sd = emulator.predict_features(X[best : best + 1])
    _, maha = _misfit(mu, sd, mean, cov_k, mask)
    params = dict(zip(space.names, (float(v) for v in X[best]), strict=True))
    params.update(space.fixed)
    interval = _laplace_interval(space, lambda V: evaluate(V)[0], U[best])
    return Calibration(params, float(J[best]), float(maha[0]), space.dim, interval, X[best],
                       U[best], mu[0], sd[0], cov, dof, mask)


def _laplace_interval(space: ParameterSpace, j_unit, u) -> np.ndarray:
    """(d, 2) physical 95 % intervals from the Hessian of J at ``u`` (module docstring)."""
    d = space.dim
    h = HESSIAN_STEP
    u = np.clip(u, h, 1.0 - h)  # central differences stay inside the cube
    E = np.eye(d) * h
    pts = [u]
    for i in range(d):
        for j in range(i, d):
            pts += [u + E[i] + E[j], u + E[i] - E[j], u - E[i] + E[j], u - E[i] - E[j]]
    Jv = j_unit(np.vstack(pts))
    H = np.empty((d, d))
    k = 1
    for i in range(d):
        for j in range(i, d):
            H[i, j] = H[j, i] = (Jv[k] - Jv[k + 1] - Jv[k + 2] + Jv[k + 3]) / (4 * h * h)
            k += 4
    out = np.full((d, 2), np.nan)
    try:
        w = np.linalg.eigvalsh(H)
        if np.all(w > 0):
            sd = np.sqrt(np.diag(2.0 * np.linalg.inv(H)))
            lo = np.clip(u - 1.96 * sd, 0.0, 1.0)
            hi = np.clip(u + 1.96 * sd, 0.0, 1.0)
            out = np.column_stack([space.to_physical(space.from_unit(lo[None]))[0],
                                   space.to_physical(space.from_unit(hi[None]))[0]])
    except np.linalg.LinAlgError:
        pass
    return out


def jacobian(emulator: FeatureEmulator, cal: Calibration) -> np.ndarray:
    """(p, d) derivative of the emulated feature means in unit-cube coordinates at the best
    point (one-sided differences, inward at a bound)."""
    space = emulator.space
    u = cal.unit
    step = np.where(u + 1e-3 <= 1.0, 1e-3, -1e-3)
    U = np.vstack([u, u + np.diag(step)])
    mu, _ = emulator.predict_features(space.to_physical(space.from_unit(U)))
    return ((mu[1:] - mu[0]) / step[:, None]).T


@dataclass(frozen=True)
class NullDraws:
    """Monte Carlo draws of the minimised Mahalanobis misfit and the features' standardised
    residuals when the model is right (module docstring)."""

    misfit: np.ndarray   # (B,)
    z: np.ndarray        # (B, p_used)

    def p_value(self, observed: float) -> float:
        return float((1 + np.sum(self.misfit >= observed)) / (1 + self.misfit.size))

    def z_threshold(self, level: float) -> float:
        """The (1 − level) quantile of the largest |z| over the features (a family-wise test)."""
        return float(np.quantile(np.max(np.abs(self.z), axis=1), 1.0 - level))


def _draw_lab(cal: Calibration, model_sd, k: int, n: int, rng):
    """Draws of the lab mean's error and of the re-estimated V (n, p, p), masked features."""
    mask = cal.mask
    cov = cal.covariance[np.ix_(mask, mask)]
    p = int(mask.sum())
    L = np.linalg.cholesky(cov + 1e-12 * np.eye(p))
    x = rng.standard_normal((n, k, p)) @ L.T                      # replicates
    s2 = np.var(x, axis=1, ddof=1)                                  # (n, p)
    sd = _pooled_sd(s2, None if model_sd is None else np.asarray(model_sd)[mask], k,
                    SD_FLOOR[mask])
    # correlation as estimated from the draw would need a Ledoit-Wolf fit per draw; the
    # correlation of the fit is used instead (its estimation error is second order next to
    # the variances')
    corr = cov / np.outer(np.sqrt(np.diag(cov)), np.sqrt(np.diag(cov)))
    V = corr[None] * (sd[:, :, None] * sd[:, None, :]) / k
    em_sd = cal.features_sd[mask]
    V = V + np.einsum("i,ij->ij", em_sd**2, np.eye(p))[None]
    err = x.mean(axis=1) + rng.standard_normal((n, p)) * em_sd
    return err, V


def _wls_min(err, V, G):
    """min over δ of (err − Gδ)ᵀ V⁻¹ (err − Gδ) for each draw; returns (misfit, residual)."""
    Vi = np.linalg.inv(V)
    A = np.einsum("ji,njk,kl->nil", G, Vi, G)                      # (n, d, d)
    b = np.einsum("ji,njk,nk->ni", G, Vi, err)                     # (n, d)
    # pseudo-inverse: a parameter that does not move the features locally (a flat direction,
    # e.g. an effect below the level at which it shows) fits nothing
    delta = np.einsum("nij,nj->ni", np.linalg.pinv(A, hermitian=True), b)
    res = err - delta @ G.T
    return np.einsum("ni,nij,nj->n", res, Vi, res), res


def null_draws(emulator: FeatureEmulator, cal: Calibration, k: int, *, n: int = N_NULL,
               seed: int = 0) -> NullDraws:
    """The null distribution of ``cal``'s minimised misfit for a lab of ``k`` replicates."""
    rng = np.random.default_rng([0x6A9, int(seed)])
    err, V = _draw_lab(cal, emulator.replicate_sd, k, n, rng)
    G = jacobian(emulator, cal)[cal.mask]
    misfit_b, res = _wls_min(err, V, G)
    z = res / np.sqrt(np.diagonal(V, axis1=1, axis2=2))
    return NullDraws(misfit_b, z)


def null_likelihood_ratio(base: FeatureEmulator, base_cal: Calibration,
                          cand: FeatureEmulator, cand_cal: Calibration, k: int, *,
                          n: int = N_NULL, seed: int = 0) -> np.ndarray:
    """Draws of J_baseline − J_candidate when the baseline is right (the candidate's extra
    directions fit noise only): both minimised on the same draws, each on its own Jacobian."""
    rng = np.random.default_rng([0x1A7, int(seed)])
    err, V = _draw_lab(base_cal, base.replicate_sd, k, n, rng)
    mask = base_cal.mask & cand_cal.mask
    keep = mask[base_cal.mask]
    err, V = err[:, keep], V[:, keep][:, :, keep]
    G_base = jacobian(base, base_cal)[mask]
    G_cand = jacobian(cand, cand_cal)[mask]
    return _wls_min(err, V, G_base)[0] - _wls_min(err, V, G_cand)[0]


def two_sample_p_value(lab: LabFeatures, model_features: np.ndarray, cal: Calibration,
                       model_sd, *, n: int = N_NULL, seed: int = 0) -> float:
    """p-value of the gap between the lab's K replicates and m full model runs (``(m, p)``
    features, e.g. DEM specimens at the calibrated point), judged on the features of
    ``cal.mask`` that every run has.

    Statistic: T² = rᵀ Σ⁻¹ r / (1/K + 1/m), r the difference of the two means and Σ =
    ``cal.covariance`` (the per-specimen covariance estimated from the lab pooled with the
    model's ``model_sd``). Null: both samples drawn from one normal population with that
    covariance, Σ re-estimated on every draw exactly as it was on the lab (the lab's variances
    with K − 1 degrees of freedom pooled with ``model_sd``² at :data:`PRIOR_DOF`, floored;
    Ledoit–Wolf correlations of the draw), so the p-value carries the poor estimate of a
    covariance from a few replicates. (Holding the correlations, as the calibration's nulls do,
    rejected 49 of 300 true nulls at the 10 % level in the test; re-estimating them: within
    binomial scatter.) No emulator enters: both sides are model runs or lab records.
    """
    F = np.atleast_2d(np.asarray(model_features, dtype=float))
    mask = cal.mask & np.all(np.isfinite(F), axis=0)
    p = int(mask.sum())
    k, m = lab.k, F.shape[0]
    if p == 0 or m < 1:
        raise ValueError(f"two_sample_p_value: {p} usable features, {m} model runs; need both "
                         "at least 1")
    cov = cal.covariance[np.ix_(mask, mask)]
    scale = 1.0 / k + 1.0 / m
    r = lab.mean[mask] - F[:, mask].mean(axis=0)
    t2_obs = float(r @ np.linalg.solve(cov, r)) / scale
    rng = np.random.default_rng([0x2C5, int(seed)])
    L = np.linalg.cholesky(cov + 1e-12 * np.eye(p))
    x = rng.standard_normal((n, k, p)) @ L.T
    y = rng.standard_normal((n, m, p)) @ L.T
    s2 = np.var(x, axis=1, ddof=1)                                  # (n, p)
    sd = _pooled_sd(s2, None if model_sd is None else np.asarray(model_sd)[mask], k,
                    SD_FLOOR[mask])
    z = (x - x.mean(axis=1, keepdims=True)) / np.sqrt(s2)[:, None, :]
    V = _ledoit_wolf_correlation_batch(z) * (sd[:, :, None] * sd[:, None, :])
    rb = x.mean(axis=1) - y.mean(axis=1)
    t2 = np.einsum("ni,ni->n", rb, np.linalg.solve(V, rb[:, :, None])[:, :, 0]) / scale
    return float((1 + np.sum(t2 >= t2_obs)) / (1 + n))
