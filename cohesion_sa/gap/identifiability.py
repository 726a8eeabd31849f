"""Which effects a tensile curve can identify, and with how many replicates.

An effect is identifiable from force–displacement records only as far as its curves cannot be
imitated by the baseline at other parameters: machine compliance lowers the slope as a softer
bond does, a weak plane lowers the peak as a weaker bond does. The measure is the *separation*
of a candidate model at a point x = (θ, magnitude) from the whole baseline,

    d²(x) = min over θ' of  (μ_c(x) − μ_b(θ'))ᵀ S⁻¹ (μ_c(x) − μ_b(θ')),

S = diag(s²) the candidate's own specimen-to-specimen scatter of the features (its emulator's
noise, floored as in the diagnosis): the squared distance, in replicate standard deviations,
between the effect and the nearest baseline imitation. With K replicates the misfit test of
the diagnosis sees a noncentrality of about λ = K d²; its power at level α on the p − d degrees
of freedom left after calibrating the d baseline parameters is the noncentral χ² tail. This is
the known-scatter, linearised limit of the diagnosis's test; with five replicates, which estimate
their scatter poorly, the real test needs somewhat more (its Monte Carlo null is wider), so the
numbers are a lower bound on the replicates a lab needs.
:func:`detection_limit` (what a "no gap" answer rules out) measures d² in the lab's pooled
scatter and counts the baseline emulator's own uncertainty as the test does (``separation``'s
``scatter`` and ``k``), which brings it closer to the real test.
"""

from __future__ import annotations

import numpy as np
from scipy import stats
from scipy.optimize import minimize
from scipy.stats import qmc

from .calibrate import FD_STEP, FeatureEmulator, emulated_features
from .features import FEATURES, SD_FLOOR

POWER = 0.9
"""Detection probability asked of "identifiable with K replicates"."""


def _scatter(candidate: FeatureEmulator) -> np.ndarray:
    sd = candidate.replicate_sd
    if sd is None:
        raise ValueError("the candidate emulator has no replicate scatter of its own "
                         "(replicate_sd is None); separation needs one")
    sd = np.maximum(np.asarray(sd, float), SD_FLOOR)
    return np.where(np.isfinite(sd), sd, np.inf)  # a feature it does not emulate: left out


def separation(baseline: FeatureEmulator, candidate: FeatureEmulator, X_candidate, *,
               n_scan: int = 256, n_starts: int = 3, seed: int = 0,
               scatter=None, k: int | None = None) -> np.ndarray:
    """d² (module docstring) for each row of ``X_candidate`` (physical, candidate space).

    ``scatter``: the per-feature specimen sd (p,) the distance is measured in; None: the
    candidate's own (its emulator's noise, floored). A lab's diagnosis passes the scatter its
    test judges by — the lab's replicates pooled with the model's — and ``inf`` for a feature the
    lab does not have. ``k``: the replicates of the lab the distance is for; the baseline
    emulator's own sd then counts as the diagnosis's test counts it (its misfit's variance is
    s²/K + sd_em²), so feature j weighs 1 / (s_j² + K sd_em,j²) and K d² is still the test's
    noncentrality; None: the emulators taken as exact (the known-scatter limit, larger).
    """
    X = np.atleast_2d(np.asarray(X_candidate, dtype=float))
    target, _ = candidate.predict_features(X)
    if scatter is None:
        scatter = _scatter(candidate)
    scatter = np.asarray(scatter, dtype=float)
    if scatter.shape != (target.shape[1],) or not np.all(scatter > 0):
        raise ValueError(f"scatter has shape {scatter.shape} and min {scatter.min():g}; need "
                         f"({target.shape[1]},) positive values (inf: a feature left out)")
    # features left out (infinite scatter) or not emulated by either model weigh nothing
    used = np.isfinite(scatter) & compared_features(baseline, target)
    target = target[:, used]
    scatter = scatter[used]
    w = 1.0 / scatter**2
    space = baseline.space
    U0 = qmc.Sobol(space.dim, scramble=True, seed=seed).random(n_scan)

    def d2(U, t):
        mu, sd = baseline.predict_features(space.to_physical(space.from_unit(
            np.clip(np.atleast_2d(U), 0.0, 1.0))))
        mu, sd = np.asarray(mu)[:, used], np.asarray(sd)[:, used]
        wk = w if k is None else 1.0 / (scatter**2 + int(k) * sd**2)
        return np.sum((mu - t) ** 2 * wk, axis=1)

    out = np.empty(X.shape[0])
    eye = np.eye(space.dim) * FD_STEP
    for i, t in enumerate(target):
        J0 = d2(U0, t)
        best = float(J0.min())
        for j in np.argsort(J0)[:n_starts]:
            def fg(u, t=t):
                step = np.where(u + FD_STEP <= 1.0, 1.0, -1.0)[:, None] * eye
                J = d2(np.vstack([u, u + step]), t)
                return float(J[0]), (J[1:] - J[0]) / np.diag(step)

            res = minimize(fg, U0[j], jac=True, method="L-BFGS-B",
                           bounds=[(0.0, 1.0)] * space.dim, options={"maxiter": 100})
            best = min(best, float(res.fun))
        out[i] = best
    return out


def compared_features(baseline: FeatureEmulator, target) -> np.ndarray:
    """(p,) bool: features both the candidate (its predictions ``target``, (n, p)) and the
    baseline (:func:`cohesion_sa.gap.calibrate.emulated_features`) emulate."""
    return np.all(np.isfinite(target), axis=0) & emulated_features(baseline)


def degrees_of_freedom(baseline: FeatureEmulator, n_features: int | None = None) -> int:
    """Features left free after calibrating the baseline's parameters (at least 1), of
    ``n_features`` compared (None: every feature of :data:`FEATURES`)."""
    return max(1, (len(FEATURES) if n_features is None else int(n_features))
               - baseline.space.dim)


def detection_power(d2, k: int, dof: int, level: float) -> np.ndarray:
    """Power of a level-``level`` χ² test on ``dof`` degrees of freedom at noncentrality k d²."""
    crit = stats.chi2.ppf(1.0 - level, dof)
    return stats.ncx2.sf(crit, dof, k * np.maximum(np.asarray(d2, float), 1e-12))


def replicates_needed(d2, dof: int, level: float, power: float = POWER,
                      k_max: int = 200) -> np.ndarray:
    """Smallest K (>= 3) with :func:`detection_power` >= ``power``; NaN beyond ``k_max``."""
    d2 = np.atleast_1d(np.asarray(d2, float))
    ks = np.arange(3, k_max + 1)
    pw = detection_power(d2[:, None], ks[None, :], dof, level)
    ok = pw >= power
    return np.where(ok.any(axis=1), ks[np.argmax(ok, axis=1)], np.nan)


def detection_limit(baseline: FeatureEmulator, candidate: FeatureEmulator, params: dict,
                    k: int, *, level: float, n_magnitudes: int = 9, seed: int = 0,
                    scatter=None) -> dict:
    """The smallest magnitude of the candidate's effect that ``k`` replicates would detect
    (power :data:`POWER`) at the baseline point ``params``; ``None`` if none in its range.
    ``scatter`` as in :func:`separation`, which counts the baseline emulator's own uncertainty
    for these ``k`` replicates as the diagnosis's test does.

    Returns ``{"parameter", "limit", "magnitudes", "separation", "power"}``.
    """
    extra = [n for n in candidate.space.names if n not in baseline.space.names]
    if len(extra) != 1:
        raise ValueError(f"detection_limit needs a candidate with one extra parameter; "
                         f"got {extra}")
    par = candidate.space[extra[0]]
    mags = np.linspace(par.low, par.high, n_magnitudes + 1)[1:]
    X = np.array([[params[n] if n != par.name else m for n in candidate.space.names]
                  for m in mags])
    d2 = separation(baseline, candidate, X, seed=seed, scatter=scatter, k=k)
    sc = _scatter(candidate) if scatter is None else np.asarray(scatter, float)
    target, _ = candidate.predict_features(X)
    dof = degrees_of_freedom(baseline, int(np.sum(np.isfinite(sc)
                                                  & compared_features(baseline, target))))
    pw = detection_power(d2, k, dof, level)
    hit = np.flatnonzero(pw >= POWER)
    return {"parameter": par.name, "limit": float(mags[hit[0]]) if hit.size else None,
            "magnitudes": mags.tolist(), "separation": d2.tolist(), "power": pw.tolist()}
