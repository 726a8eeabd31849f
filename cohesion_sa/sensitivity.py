"""Variance-based (Sobol') sensitivity indices: direct from a Saltelli design, or via a surrogate.

Two routes, one result type (:class:`SobolResult`):

* :func:`sobol_direct` — SALib ``analyze.sobol`` on the runs of a ``'saltelli'``
  :class:`~cohesion_sa.designs.Design` (any other scheme is refused), with bootstrap intervals;
* :func:`sobol_gp` — Marrel et al. (2009): sample the GP surrogate's posterior jointly on a large
  Saltelli point set, compute the indices per posterior draw, and bootstrap the Monte-Carlo
  sample within each draw, so the interval carries both the surrogate's and the sampling
  uncertainty.

:func:`compare_indices` puts two results side by side. The estimators are the short functions
:func:`saltelli_2010_first_order` and :func:`jansen_1999_total` (the ones SALib uses).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import pandas as pd

from .designs import Design, saltelli
from .space import ParameterSpace


@dataclass(frozen=True)
class SobolResult:
    """First- and total-order Sobol' indices of one response, with confidence intervals.

    Attributes
    ----------
    names : tuple of str
        Parameter names, the order of every array.
    response : str
    S1, ST : ndarray (d,)
        Point estimates.
    S1_low, S1_high, ST_low, ST_high : ndarray (d,)
        Bounds of the ``conf_level`` interval.
    method : str
        ``"direct"`` or ``"gp"``.
    n_evals : int
        Model runs used (for the GP route: training runs, not surrogate evaluations).
    conf_level : float
    extra : dict
        Route-specific diagnostics (e.g. the share of the interval width due to the surrogate).
    """

    names: tuple[str, ...]
    response: str
    S1: np.ndarray
    S1_low: np.ndarray
    S1_high: np.ndarray
    ST: np.ndarray
    ST_low: np.ndarray
    ST_high: np.ndarray
    method: str
    n_evals: int
    conf_level: float = 0.95
    extra: dict = field(default_factory=dict)

    def to_frame(self) -> pd.DataFrame:
        """One row per parameter: S1, its interval, ST, its interval."""
        return pd.DataFrame({"S1": self.S1, "S1_low": self.S1_low, "S1_high": self.S1_high,
                             "ST": self.ST, "ST_low": self.ST_low, "ST_high": self.ST_high},
                            index=pd.Index(self.names, name="parameter"))


def saltelli_2010_first_order(f_a, f_b, f_ab):
    """First-order index S_i = E[f_B (f_ABi − f_A)] / V (Saltelli et al. 2010, Table 2 (b)).

    Saltelli, A., Annoni, P., Azzini, I., Campolongo, F., Ratto, M., Tarantola, S. (2010).
    Variance based sensitivity analysis of model output. Comput. Phys. Commun. 181, 259–270.

    Parameters
    ----------
    f_a, f_b : ndarray (..., N)
        Model values on the base matrices A and B (leading axes broadcast, e.g. GP draws).
    f_ab : ndarray (..., d, N)
        Values on A with column i taken from B.

    Returns
    -------
    ndarray (..., d)
    """
    var = np.var(np.concatenate([f_a, f_b], axis=-1), axis=-1)
    return np.mean(f_b[..., None, :] * (f_ab - f_a[..., None, :]), axis=-1) / var[..., None]


def jansen_1999_total(f_a, f_b, f_ab):
    """Total-order index S_Ti = E[(f_A − f_ABi)²] / (2V) (Jansen 1999; Saltelli et al. 2010 (f)).

    Jansen, M. J. W. (1999). Analysis of variance designs for model output. Comput. Phys. Commun.
    117, 35–43. Arrays as in :func:`saltelli_2010_first_order`.
    """
    var = np.var(np.concatenate([f_a, f_b], axis=-1), axis=-1)
    return 0.5 * np.mean((f_a[..., None, :] - f_ab) ** 2, axis=-1) / var[..., None]


def split_saltelli(y, d: int):
    """Split outputs of a SALib Saltelli sample (no second order) into f_A, f_B, f_AB.

    SALib orders each base sample's block as ``A, AB_1 … AB_d, B``. ``y`` may carry leading axes
    (posterior draws); the last axis is the design row.
    """
    y = np.asarray(y, dtype=float)
    step = d + 2
    if y.shape[-1] % step:
        raise ValueError(f"{y.shape[-1]} outputs is not a multiple of d + 2 = {step}")
    blocks = y.reshape(*y.shape[:-1], -1, step)  # (..., N, d + 2)
    f_a, f_b = blocks[..., 0], blocks[..., -1]
    f_ab = np.moveaxis(blocks[..., 1:-1], -1, -2)  # (..., d, N)
    return f_a, f_b, f_ab


def _response_vector(design: Design, y, response: str) -> np.ndarray:
    y = np.asarray(y, dtype=float).ravel()
    if y.shape != (len(design),):
        raise ValueError(f"response {response!r} has {y.size} values for a design of "
                         f"{len(design)} points")
    bad = ~np.isfinite(y)
    if bad.any():
        raise ValueError(f"response {response!r} has {int(bad.sum())} non-finite values (first "
                         f"at row {int(np.flatnonzero(bad)[0])}); a Saltelli estimate needs every "
                         "run — rerun the failed points")
    return y


def sobol_direct(design: Design, y, *, response: str = "y", num_resamples: int = 1000,
                 conf_level: float = 0.95, seed: int = 0) -> SobolResult:
    """Sobol' indices straight from the runs of a ``'saltelli'`` design (SALib ``analyze.sobol``).

    First order by Saltelli et al. (2010), total order by Jansen (1999); intervals are bootstrap
    percentile-normal intervals over the ``N`` base samples (SALib's ``*_conf`` half-widths).
    Refuses any design that is not ``saltelli`` without second order.
    """
    from SALib.analyze import sobol as salib_sobol

    design.require("saltelli", calc_second_order=False)
    if not 0 < conf_level < 1:
        raise ValueError(f"conf_level={conf_level!r}; need 0 < conf_level < 1")
    y = _response_vector(design, y, response)
    space = design.space
    res = salib_sobol.analyze(space.to_salib(), y, calc_second_order=False,
                              num_resamples=int(num_resamples), conf_level=conf_level, seed=seed)
    s1, st = np.asarray(res["S1"]), np.asarray(res["ST"])
    c1, ct = np.asarray(res["S1_conf"]), np.asarray(res["ST_conf"])
    return SobolResult(space.names, response, s1, s1 - c1, s1 + c1, st, st - ct, st + ct,
                       "direct", len(design), conf_level,
                       {"N": design.options["N"], "num_resamples": int(num_resamples)})


def sobol_gp(surrogate, space: ParameterSpace, *, response: str = "y", N: int = 2048,
             n_draws: int = 100, num_resamples: int = 100, conf_level: float = 0.95,
             n_train: int | None = None, seed: int = 0,
             design: Design | None = None) -> SobolResult:
    """Sobol' indices of a GP surrogate with its own uncertainty (Marrel et al. 2009).

    Marrel, A., Iooss, B., Laurent, B., Roustant, O. (2009). Calculations of Sobol indices for
    the Gaussian process metamodel. Reliab. Eng. Syst. Saf. 94, 742–751 (as in R's
    ``sensitivity::sobolGP``).

    ``n_draws`` joint posterior draws of the latent (noise-free) GP on a Saltelli sample of
    ``N (d + 2)`` points; per draw the estimators of :func:`saltelli_2010_first_order` and
    :func:`jansen_1999_total`, and ``num_resamples`` bootstrap resamples of the ``N`` base rows.
    The point estimate is the mean over draws; the interval the percentiles over all
    (draw, resample) pairs. ``extra`` reports the standard deviation over draws alone (the
    surrogate's share) and over resamples alone (the Monte-Carlo share).

    Parameters
    ----------
    surrogate : GPSurrogate
        Fitted on design coordinates of ``space``; needs ``sample_posterior``.
    space : ParameterSpace
    n_train : int, optional
        Runs the surrogate was trained on (reported as ``n_evals``).
    design : Design, optional
        A ``'saltelli'`` design (no second order) of ``space`` to draw the surrogate on instead of
        a fresh one of ``N`` base rows — e.g. the direct DEM design's own points. Sharing the
        Monte-Carlo sample with :func:`sobol_direct` ("common random numbers") makes the
        difference of the two estimates the surrogate's error alone: with a heavy-tailed
        response two independent samples can differ by more than the surrogate does.
    """
    if not 0 < conf_level < 1:
        raise ValueError(f"conf_level={conf_level!r}; need 0 < conf_level < 1")
    d = space.dim
    if design is None:
        design = saltelli(space, N, calc_second_order=False, seed=seed)
    else:
        design.require("saltelli", calc_second_order=False)
        if design.space.names != space.names:
            raise ValueError(f"design is over {design.space.names}, the surrogate's space over "
                             f"{space.names}")
        N = int(design.options["N"])
    draws = surrogate.sample_posterior(design.X_design, n_draws, random_state=seed)
    draws = draws - draws.mean(axis=1, keepdims=True)  # centred per draw, as SALib centres Y
    f_a, f_b, f_ab = split_saltelli(draws, d)  # (D, N), (D, N), (D, d, N)
    s1_draw = saltelli_2010_first_order(f_a, f_b, f_ab)  # (D, d)
    st_draw = jansen_1999_total(f_a, f_b, f_ab)
    rng = np.random.default_rng(seed + 1)
    idx = rng.integers(0, N, size=(int(num_resamples), N))
    s1_all = np.empty((len(draws), len(idx), d))
    st_all = np.empty_like(s1_all)
    for k in range(len(draws)):  # one draw at a time keeps memory at B·d·N
        fa_r, fb_r, fab_r = f_a[k, idx], f_b[k, idx], np.moveaxis(f_ab[k][:, idx], 0, 1)
        s1_all[k] = saltelli_2010_first_order(fa_r, fb_r, fab_r)
        st_all[k] = jansen_1999_total(fa_r, fb_r, fab_r)
    q = [50 * (1 - conf_level), 50 * (1 + conf_level)]
    s1_lo, s1_hi = np.percentile(s1_all.reshape(-1, d), q, axis=0)
    st_lo, st_hi = np.percentile(st_all.reshape(-1, d), q, axis=0)
    extra = {"N": N, "n_draws": int(n_draws), "num_resamples": int(num_resamples),
             "S1_sd_gp": s1_draw.std(axis=0), "ST_sd_gp": st_draw.std(axis=0),
             "S1_sd_mc": s1_all.std(axis=1).mean(axis=0),
             "ST_sd_mc": st_all.std(axis=1).mean(axis=0)}
    return SobolResult(space.names, response, s1_draw.mean(axis=0), s1_lo, s1_hi,
                       st_draw.mean(axis=0), st_lo, st_hi, "gp",
                       int(n_train) if n_train is not None else -1, conf_level, extra)


def compare_indices(a: SobolResult, b: SobolResult, exact: dict | None = None,
                    labels: tuple[str, str] | None = None) -> pd.DataFrame:
    """Side-by-side table of two results (e.g. direct vs GP), with differences ``b − a``.

    ``exact`` optionally adds exact values (``{"S1": ..., "ST": ...}``) for analytic models;
    ``labels`` name the two columns groups (default: the results' methods).
    """
    labels = labels or (a.method, b.method)
    if labels[0] == labels[1]:
        raise ValueError(f"labels={labels!r}; the two results need different labels")
    if a.names != b.names:
        raise ValueError(f"results over different parameters: {a.names} vs {b.names}")
    rows = {}
    for idx in ("S1", "ST"):
        for res, label in zip((a, b), labels, strict=True):
            tag = f"{idx}_{label}"
            rows[tag] = getattr(res, idx)
            rows[f"{tag}_low"] = getattr(res, f"{idx}_low")
            rows[f"{tag}_high"] = getattr(res, f"{idx}_high")
        rows[f"{idx}_diff"] = getattr(b, idx) - getattr(a, idx)
        if exact is not None:
            rows[f"{idx}_exact"] = np.asarray(exact[idx], dtype=float)
    frame = pd.DataFrame(rows, index=pd.Index(a.names, name="parameter"))
    frame.attrs.update(response=a.response, runs={labels[0]: a.n_evals, labels[1]: b.n_evals})
    return frame
