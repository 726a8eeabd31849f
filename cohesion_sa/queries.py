"""Forward and inverse queries of a :class:`~cohesion_sa.surrogates.SurrogateSet`.

* :func:`forward` — physical parameters → every response with its standard deviation and 95 %
  interval.
* :func:`inverse` — target responses (with their uncertainty) → the parameter sets that reach
  them: a weighted sample of the posterior under a uniform prior on the design box, its spread,
  and the best-fitting point refined by bounded optimisation from the best samples.
* :func:`inverse_curve` — the same for a whole measured curve (one or several replicates),
  through the curve surrogate.
* :func:`check_point` — run the real model at a point and report the surrogate's error there.

The posterior is sampled by two-stage importance sampling (population Monte Carlo, Cappé et al.
2004, "Population Monte Carlo", J. Comput. Graph. Stat. 13, 907–929): uniform Sobol' points,
then a defensive mixture of Gaussians centred on points resampled by weight. All in the unit
cube of design coordinates, vectorised, so a query takes well under a second.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass, field

import numpy as np
import pandas as pd
from scipy.optimize import minimize
from scipy.special import logsumexp
from scipy.stats import qmc

from .curve_surrogate import resample_curve
from .surrogates import SurrogateSet


def forward(surrogates: SurrogateSet, params, *, level=0.95) -> dict:
    """Each response's mean, std and interval at one point (dict) or many (n, d) physical rows.

    For a single point (a dict) the values are floats.
    """
    single = isinstance(params, Mapping)
    out = surrogates.predict(params, level=level)
    if single:
        out = {r: {k: float(v[0]) for k, v in d.items()} for r, d in out.items()}
    return out


@dataclass(frozen=True, eq=False)
class InverseResult:
    """Parameter sets consistent with a target, and the best one.

    Attributes
    ----------
    names : tuple of str
    samples : ndarray (m, d)
        Physical parameter sets (posterior sample, with ``weights``).
    weights : ndarray (m,)
        Normalised importance weights.
    best : dict
        Best-fitting physical parameter set.
    best_misfit : float
        χ² of the best point (sum over targets / curve points of squared standardised misfit).
    predicted : dict
        Surrogate prediction at ``best``.
    ess : float
        Effective sample size of the weighted sample.
    summary : DataFrame
        Per parameter: weighted mean, std, 5 %, 50 %, 95 % quantiles (physical units; quantiles
        of log parameters taken in log space).
    targets : dict
    """

    names: tuple[str, ...]
    samples: np.ndarray
    weights: np.ndarray
    best: dict
    best_misfit: float
    predicted: dict
    ess: float
    summary: pd.DataFrame
    targets: dict = field(default_factory=dict)

    def to_dict(self) -> dict:
        return {"best": self.best, "best_misfit": self.best_misfit, "ess": self.ess,
                "predicted": self.predicted, "targets": self.targets,
                "spread": self.summary.reset_index().to_dict(orient="records")}


def _weighted_quantile(x, w, q):
    order = np.argsort(x)
    cw = np.cumsum(w[order])
    return np.interp(np.asarray(q) * cw[-1], cw, x[order])


def _population_search(loglik: Callable[[np.ndarray], np.ndarray], d: int, *, n: int,
                       seed: int, n_components: int = 256, defensive: float = 0.2):
    """Two-stage importance sample of ``exp(loglik)`` on the unit cube (uniform prior)."""
    rng = np.random.default_rng(seed)
    U0 = qmc.Sobol(d, scramble=True, seed=rng).random(n)
    ll0 = loglik(U0)
    w0 = np.exp(ll0 - ll0.max())
    w0 /= w0.sum()
    centres = U0[rng.choice(n, size=n_components, p=w0)]
    cov = np.cov(U0.T, aweights=w0 + 1e-300) if d > 1 else np.atleast_2d(np.var(U0))
    cov = np.atleast_2d(cov) * (2.38**2 / d) * 0.5 + 1e-6 * np.eye(d)
    chol = np.linalg.cholesky(cov)
    n_mix = rng.binomial(n, 1 - defensive)
    U1 = np.vstack([centres[rng.integers(0, n_components, n_mix)]
                    + rng.standard_normal((n_mix, d)) @ chol.T,
                    rng.random((n - n_mix, d))])
    inside = np.all((U1 >= 0) & (U1 <= 1), axis=1)
    # mixture density q(u) = defensive · 1 + (1 − defensive) · mean_c N(u; c, cov)
    inv = np.linalg.inv(cov)
    logdet = 2 * np.sum(np.log(np.diag(chol)))
    diff = U1[:, None, :] - centres[None, :, :]
    maha = np.einsum("ncj,jk,nck->nc", diff, inv, diff)
    log_gauss = logsumexp(-0.5 * maha, axis=1) - np.log(n_components) \
        - 0.5 * (d * np.log(2 * np.pi) + logdet)
    log_q = np.logaddexp(np.log(defensive), np.log1p(-defensive) + log_gauss)
    ll1 = np.full(n, -np.inf)
    ll1[inside] = loglik(U1[inside])
    logw = ll1 - log_q
    w1 = np.exp(logw - logw[inside].max())
    w1[~inside] = 0.0
    w1 /= w1.sum()
    U = np.vstack([U0, U1])
    ll = np.concatenate([ll0, ll1])
    return U1, w1, U, ll


def _summary(space, X_design, w) -> pd.DataFrame:
    rows = []
    for j, p in enumerate(space.parameters):
        x = X_design[:, j]
        m = float(np.sum(w * x))
        sd = float(np.sqrt(np.sum(w * (x - m) ** 2)))
        q05, q50, q95 = _weighted_quantile(x, w, [0.05, 0.5, 0.95])
        phys = p.to_physical(np.array([m, q05, q50, q95]))
        row = {"parameter": p.name, "mean": float(phys[0]), "q05": float(phys[1]),
               "median": float(phys[2]), "q95": float(phys[3]), "unit": p.unit}
        if p.scale == "log10":
            row["std_log10"] = sd
            row["std"] = float(np.sqrt(np.sum(w * (p.to_physical(x) - phys[0]) ** 2)))
        else:
            row["std"] = sd
        rows.append(row)
    return pd.DataFrame(rows).set_index("parameter")


def _solve(space, loglik, misfit, predict, *, n, seed, n_starts, targets) -> InverseResult:
    d = space.dim
    U1, w1, U_all, ll_all = _population_search(loglik, d, n=n, seed=seed)
    starts = U_all[np.argsort(ll_all)[::-1][:n_starts]]
    best_u, best_val = starts[0], float(misfit(starts[:1])[0])
    for u0 in starts:
        res = minimize(lambda u: float(misfit(u[None, :])[0]), u0, method="L-BFGS-B",
                       bounds=[(0.0, 1.0)] * d, options={"maxiter": 60})
        if res.fun < best_val:
            best_u, best_val = res.x, float(res.fun)
    Xd = space.from_unit(U1)
    best_phys = space.to_physical(space.from_unit(best_u[None, :]))[0]
    best = dict(zip(space.names, map(float, best_phys), strict=True))
    ess = float(1.0 / np.sum(w1**2))
    keep = w1 > 0
    return InverseResult(space.names, space.to_physical(Xd[keep]), w1[keep], best, best_val,
                         predict(best_phys[None, :]), ess, _summary(space, Xd[keep], w1[keep]),
                         targets)


def inverse(surrogates: SurrogateSet, targets: Mapping[str, float],
            sigma: Mapping[str, float] | None = None, *, rel_sigma: float = 0.05,
            n: int = 4096, n_starts: int = 4, seed: int = 0) -> InverseResult:
    """Parameter sets whose predicted responses reach ``targets``.

    The misfit of a point is χ² = Σ_r (μ_r − t_r)² / (σ_r² + s_r²), with μ_r, s_r the surrogate's
    predictive mean and standard deviation and σ_r the target's uncertainty: ``sigma[r]`` if
    given, else ``rel_sigma · |t_r|`` (e.g. replicate scatter of lab tests). The posterior under
    a uniform prior on the design box is ∝ exp(−χ²/2) / Π sqrt(σ_r² + s_r²).
    """
    unknown = sorted(set(targets) - set(surrogates.models))
    if unknown or not targets:
        raise ValueError(f"target response(s) {', '.join(unknown) or '(none)'} not in the "
                         f"surrogate set; known: {', '.join(surrogates.models)}")
    sigma = dict(sigma or {})
    t = {r: float(v) for r, v in targets.items()}
    sig = {r: float(sigma.get(r, rel_sigma * abs(v))) for r, v in t.items()}
    for r, s in sig.items():
        if not s > 0:
            raise ValueError(f"uncertainty of target {r!r} is {s!r}; need > 0 "
                             "(pass sigma or rel_sigma)")
    space = surrogates.space
    models = {r: surrogates.models[r] for r in t}

    def terms(U):
        Xd = space.from_unit(U)
        chi2, logn = np.zeros(len(U)), np.zeros(len(U))
        for r, m in models.items():
            mu, sd, _, _ = m.moments(Xd, _checked=True, _bounds=False)
            v = sig[r] ** 2 + sd**2
            chi2 += (mu - t[r]) ** 2 / v
            logn += 0.5 * np.log(v)
        return chi2, logn

    def loglik(U):
        chi2, logn = terms(U)
        return -0.5 * chi2 - logn

    def misfit(U):
        return terms(U)[0]

    def predict(Xp):
        return {r: {k: float(v[0]) for k, v in d.items()}
                for r, d in surrogates.predict(Xp).items()}

    return _solve(space, loglik, misfit, predict, n=n, seed=seed, n_starts=n_starts,
                  targets={r: {"value": t[r], "sigma": sig[r]} for r in t})


def inverse_curve(surrogates: SurrogateSet, curves, *, rel_sigma: float = 0.05, n: int = 2048,
                  n_starts: int = 3, seed: int = 0) -> InverseResult:
    """Parameter sets whose predicted curve matches a measured one (or replicates of it).

    ``curves``: one (m, 2) curve or a list of replicate curves. Each is resampled on the curve
    surrogate's normalised grid; the measurement uncertainty per grid point is the replicates'
    standard deviation (two or more replicates) or ``rel_sigma`` times the peak force, and for
    the end displacement likewise. Grid misfits are correlated, so the curve χ² is tempered by
    (k + 1)/m, k the number of principal components and m the grid size — the curve carries
    about k + 1 independent numbers, not m.
    """
    cs = surrogates.curve
    if cs is None:
        raise ValueError("this surrogate set has no curve surrogate; fit one with "
                         "SurrogateSet.fit_curves(...)")
    reps = [curves] if isinstance(curves, np.ndarray) and curves.ndim == 2 else list(curves)
    pairs = [resample_curve(c, len(cs.s_)) for c in reps]
    u_m = np.array([p[0] for p in pairs])
    F_m = np.vstack([p[1] for p in pairs])
    peak = float(np.max(np.abs(F_m.mean(axis=0))))
    if len(reps) >= 2:
        f_sig = np.maximum(F_m.std(axis=0, ddof=1), 0.01 * peak)
        u_sig = max(float(u_m.std(ddof=1)), 0.01 * u_m.mean())
    else:
        f_sig = np.full(F_m.shape[1], rel_sigma * peak)
        u_sig = rel_sigma * float(u_m[0])
    f_t, u_t = F_m.mean(axis=0), float(u_m.mean())
    temper = (len(cs.components_) + 1) / len(cs.s_)
    space = surrogates.space

    def terms(U):
        pred = cs.predict(space.from_unit(U))
        v = f_sig**2 + pred.force_std**2
        chi2 = temper * np.sum((pred.force - f_t) ** 2 / v, axis=1)
        vu = u_sig**2 + pred.u_end_std**2
        chi2 += (pred.u_end - u_t) ** 2 / vu
        logn = temper * 0.5 * np.sum(np.log(v), axis=1) + 0.5 * np.log(vu)
        return chi2, logn

    def loglik(U):
        chi2, logn = terms(U)
        return -0.5 * chi2 - logn

    def predict(Xp):
        pred = cs.predict(space.to_design(Xp))
        return {"u_end": float(pred.u_end[0]), "F_peak": float(pred.force[0].max()),
                "rms_misfit_N": float(np.sqrt(np.mean((pred.force[0] - f_t) ** 2)))}

    return _solve(space, loglik, lambda U: terms(U)[0], predict, n=n, seed=seed,
                  n_starts=n_starts, targets={"curve_replicates": len(reps), "u_end": u_t,
                                              "F_peak": float(f_t.max())})


def check_point(model, surrogates: SurrogateSet, params: Mapping[str, float], *, seed: int = 0
                ) -> pd.DataFrame:
    """Run the full ``model`` at ``params`` and compare with the surrogate's prediction.

    Returns per response: model value, predicted mean, std, error, error in standard deviations
    and whether the model value lies in the 95 % interval.
    """
    point = surrogates.space.point(params)
    result = model.evaluate(point, seed)
    pred = forward(surrogates, {n: point[n] for n in surrogates.space.names})
    rows = []
    for r, p in pred.items():
        y = float(result.responses[r])
        rows.append({"response": r, "model": y, "predicted": p["mean"], "std": p["std"],
                     "error": p["mean"] - y, "z": (p["mean"] - y) / p["std"] if p["std"] > 0
                     else float("inf"), "inside_95": bool(p["low"] <= y <= p["high"])})
    return pd.DataFrame(rows).set_index("response")
