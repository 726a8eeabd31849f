"""A DEM test aimed at each candidate effect: the gap an omnibus misfit is too blunt to see.

The diagnosis detects a gap by the baseline's misfit over all its features at once (a test
with as many degrees of freedom as features) and by each candidate's likelihood ratio on the
emulators. An effect that moves the features along one direction of its own is seen far more
often by a test aimed at that direction: on the blind sets 2068-2076 (K = 5) the best such test,
the effect and the baseline known, sees 128 of 144 in-library labs at 1 %, an omnibus test
at the true parameters 104 (studies/detectability_oracle.py, docs/STATUS.md #6 session 30);
bond viscosity and residual cohesion are where the two part.

Here the directions come from the DEM itself, at the point the diagnosis calibrated the
baseline to: the baseline and each candidate (at a reference magnitude,
:func:`reference_magnitude`) run on the same packings, so delta_c = mean(candidate - baseline)
over the packings is the candidate's direction with the packings' scatter paired away. The lab's
residual r = lab mean - baseline runs' mean is then read along each direction, after taking out
what a recalibration of the baseline moves (the baseline emulator's derivatives J by its
parameters at the calibrated point):

    z_c = r' w_c / sqrt(w_c' Sigma_B w_c (1/k + 1/m)),   w_c = A delta_c,
    A = Sigma_w^-1 - Sigma_w^-1 J (J' Sigma_w^-1 J)^-1 J' Sigma_w^-1,

Sigma_B the baseline runs' specimen covariance (plus :data:`cohesion_sa.gap.features.SD_FLOOR`
squared on its diagonal): the scatter of a lab under "no gap"; Sigma_w, for the weights only,
the diagonal of the covariance pooled over all the runs (each model about its own mean;
:data:`SHRINK`). Under "no gap" each z_c is ~t with m - 1 degrees of freedom (A J = 0: a small
recalibration error does not move it; on the 54 effect-free labs of the blind sets' replay its
sd was ~1, against ~0.8 with the variance pooled over the candidates' runs, Weibull's at cov
0.4 the widest). One-sided: an effect is a direction, not its reverse.

The family-wise ``level`` is shared out over the candidates (a weighted Bonferroni: candidate c
is tested at ``level * share_c``, the shares summing to 1, so the level holds dependent or not).
Equal shares by default; the diagnosis gives each candidate the share of its range the
verdict's own tests would miss (:func:`miss_shares`): the test runs only on a lab they left at
"no gap", and there an effect they see at most magnitudes (Weibull scatter, compliance) is
rarely the cause, one they see at none (residual cohesion, bond viscosity: no detection limit
in their range) most often. The test points to the candidate that passes its own point by the
most, the smallest ``p_c / share_c``.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np
from scipy.stats import norm
from scipy.stats import t as student_t

from .features import SD_FLOOR

DIRECTED_LEVEL = 0.01
"""Family-wise level of the directed test over the candidates (Bonferroni): the diagnosis' gap
level."""

SHRINK = 1.0
"""Weight of its diagonal in the covariance the directed test's weights are built from: 1, the
diagonal alone. An inverse of a covariance estimated from a few runs overweights its smallest
directions, and the weighted sum's variance, estimated from the same runs, then falls short:
on unit Gaussian features (5 features, 20 runs) z's sd was 1.16 with weights from a covariance
shrunk halfway, 1.07 from the diagonal -- the t distribution's 1.06 with 19 degrees of freedom
(the variance then from the same runs' full covariance)."""

DIRECTED_PACKINGS = 20
"""Packings the directed test runs the baseline and each candidate on: the DEM check's block
and the next ones. Its Bonferroni point over five candidates at 1 % is that of t(m - 1):
3.83 for the check's ten packings alone, 3.27 for twenty (and the variance of the baseline's
mean halved), so a lab lying 3.3-3.8 sd along a candidate's direction is seen; each extra
packing costs one run of the baseline and one of each candidate."""

REFERENCE_FRACTION = 0.5
"""A candidate's direction is measured at this fraction of its effect parameter's range."""


def reference_magnitude(space) -> float:
    """The effect parameter's value (the last of the candidate's space) at which its direction
    is measured: :data:`REFERENCE_FRACTION` of the way from its low to its high bound."""
    p = space.parameters[-1]
    return float(p.low + REFERENCE_FRACTION * (p.high - p.low))


def recalibration_metric(S: np.ndarray, J: np.ndarray) -> np.ndarray:
    """A = S^-1 - S^-1 J (J' S^-1 J)^-1 J' S^-1: the S^-1 metric blind to the span of J's
    columns. A column that moves nothing (its S^-1 length below 1e-3 of the longest) spans
    nothing and is dropped, so the solve stays regular."""
    S = np.asarray(S, dtype=float)
    J = np.asarray(J, dtype=float)
    Si = np.linalg.inv(S)
    if J.size == 0:
        return Si
    if not np.all(np.isfinite(J)):
        raise ValueError("jacobian: not finite; leave out the features it has no value for")
    lengths = np.sqrt(np.einsum("pc,pq,qc->c", J, Si, J))
    keep = lengths > 1e-3 * max(float(lengths.max()), 1e-300)
    if not keep.any():
        return Si
    J = J[:, keep] / lengths[keep]
    G = Si @ J
    # least squares: two parameters that move the features alike leave J' S^-1 J singular
    return Si - G @ np.linalg.lstsq(J.T @ G, G.T, rcond=None)[0]


def _columns(lab, baseline, candidates: Mapping, jacobian) -> np.ndarray:
    """The features the test reads: finite in the lab, in every run and in the jacobian."""
    cols = (np.all(np.isfinite(np.asarray(lab, dtype=float)), axis=0)
            & np.all(np.isfinite(baseline), axis=0) & np.all(np.isfinite(jacobian), axis=1))
    for E in candidates.values():
        cols &= np.all(np.isfinite(E), axis=0)
    return cols


def directed_z(lab: np.ndarray, baseline: np.ndarray, effects: Mapping[str, np.ndarray],
               jacobian: np.ndarray, floor: np.ndarray | None = None,
               reference: np.ndarray | None = None) -> dict[str, float]:
    """z_c of the module text for each candidate of ``effects`` ((m, p) features of the
    candidate on the same m packings as ``baseline``, row for row); ``lab`` (k, p);
    ``jacobian`` (p, n); ``floor`` the features' smallest standard deviations (default
    :data:`SD_FLOOR`). Judged on the features finite in every row of every array and in the
    jacobian; NaN for a candidate that moves none of them, or only what a recalibration
    moves. ``reference`` ((m_r, p) runs, default the baseline's):
    the runs the lab is read against, their mean and scatter in the baseline's place, the
    directions kept -- how far the lab still lies along each direction from, say, a
    candidate's own runs at its calibrated point."""
    lab = np.asarray(lab, dtype=float)
    B = np.asarray(baseline, dtype=float)
    R = B if reference is None else np.asarray(reference, dtype=float)
    if R.ndim != 2 or R.shape[1] != B.shape[1] or len(R) < 2:
        raise ValueError(f"reference {R.shape}: need (m_r >= 2, {B.shape[1]})")
    Es = {c: np.asarray(E, dtype=float) for c, E in effects.items()}
    if lab.ndim != 2 or B.ndim != 2 or lab.shape[1] != B.shape[1]:
        raise ValueError(f"lab {lab.shape} and baseline {B.shape}: need (k, p) and (m, p)")
    for c, E in Es.items():
        if E.shape != B.shape:
            raise ValueError(f"{c}: features {E.shape}, baseline {B.shape}; the candidate's "
                             "runs must be on the baseline's packings, row for row")
    k, m = len(lab), len(B)
    if k < 2 or m < 2:
        raise ValueError(f"lab has {k} rows and baseline {m}; need at least 2 each")
    fl = SD_FLOOR[: B.shape[1]] if floor is None else np.asarray(floor, dtype=float)
    J = np.asarray(jacobian, dtype=float)
    cols = _columns(lab, B, Es, J) & np.all(np.isfinite(R), axis=0)
    if not cols.any():
        raise ValueError("no feature is finite in every run and replicate")
    groups = [B[:, cols]] + [E[:, cols] for E in Es.values()]
    centred = np.vstack([g - g.mean(axis=0) for g in groups])
    floor = np.diag(fl[cols] ** 2)
    pooled = centred.T @ centred / sum(len(g) - 1 for g in groups) + floor
    S_B = np.cov(R[:, cols], rowvar=False) + floor
    # the weights from the pooled covariance shrunk to its diagonal (SHRINK: the most runs, and
    # no inverse of a few runs' covariance); the variance of the weighted sum from the
    # baseline's runs alone (the model a lab is under "no gap"; w' S_B w is an unbiased
    # variance of a sum for fixed weights, with m - 1 degrees of freedom)
    S_w = SHRINK * np.diag(np.diag(pooled)) + (1.0 - SHRINK) * pooled
    A = recalibration_metric(S_w, J[cols])
    r = lab[:, cols].mean(axis=0) - R[:, cols].mean(axis=0)
    m = len(R)
    out = {}
    inv_w = np.linalg.inv(S_w)
    for c, E in Es.items():
        delta = (E[:, cols] - B[:, cols]).mean(axis=0)
        w = A @ delta
        # the share of the direction's length a recalibration leaves (delta' A delta over
        # delta' S_w^-1 delta): below 1e-9 the direction lies in the recalibration's span and
        # what is left of it is rounding, not a test
        length = float(delta @ inv_w @ delta)
        if length <= 0.0 or float(delta @ A @ delta) <= 1e-9 * length:
            out[c] = float("nan")
            continue
        out[c] = float(r @ w / np.sqrt(float(w @ S_B @ w) * (1.0 / k + 1.0 / m)))
    return out


def miss_shares(limits: Mapping[str, float | None],
                bounds: Mapping[str, tuple[float, float]]) -> dict[str, float]:
    """Each candidate's share of the directed test's level: the fraction of its effect
    parameter's range (``bounds[c]``, (low, high)) below its detection limit ``limits[c]`` (the
    smallest magnitude the verdict's tests see at 90 % power,
    :func:`cohesion_sa.gap.identifiability.detection_limit`; None: none in the range, the
    whole range missed), normalised to sum 1. A magnitude uniform over the range would be
    missed by those tests with about that probability, so a "no gap" lab is read with most
    weight where an effect is most likely to hide."""
    if not limits:
        raise ValueError("limits: none given; need one per candidate")
    raw = {}
    for c, lim in limits.items():
        if c not in bounds:
            raise ValueError(f"candidate {c!r}: no bounds given; bounds has {sorted(bounds)}")
        lo, hi = (float(b) for b in bounds[c])
        if not (np.isfinite(lo) and np.isfinite(hi) and hi > lo):
            raise ValueError(f"bounds[{c!r}] = {bounds[c]!r}; allowed: (low, high), finite, "
                             "high > low")
        if lim is None:  # no magnitude in the range is seen: all of it is missed
            raw[c] = 1.0
            continue
        lim = float(lim)
        if not lo < lim <= hi:
            raise ValueError(f"limits[{c!r}] = {lim!r}; allowed: None or a magnitude in "
                             f"({lo:g}, {hi:g}]")
        raw[c] = (lim - lo) / (hi - lo)
    total = sum(raw.values())
    return {c: v / total for c, v in raw.items()}


def _checked_shares(shares: Mapping[str, float] | None, names) -> dict[str, float]:
    names = list(names)
    if shares is None:
        return {c: 1.0 / len(names) for c in names}
    if set(shares) != set(names):
        raise ValueError(f"shares for {sorted(shares)}; need one for each of {sorted(names)}")
    vals = np.array([float(shares[c]) for c in names])
    if not (np.all(np.isfinite(vals)) and np.all(vals > 0.0) and abs(vals.sum() - 1.0) < 1e-9):
        raise ValueError(f"shares = {dict(shares)!r}; allowed: positive numbers summing to 1")
    return {c: float(shares[c]) for c in names}


def z_thresholds(shares: Mapping[str, float], level: float = DIRECTED_LEVEL,
                 dof: int | None = None) -> dict[str, float]:
    """Each candidate's one-sided point at ``level * share_c`` (N(0, 1) for ``dof`` None, else
    t with ``dof`` degrees of freedom): under "no gap" any of them is passed with probability
    at most ``level``, the z's dependent or not (a weighted Bonferroni)."""
    if not 0.0 < level < 1.0:
        raise ValueError(f"level = {level!r}; allowed: a number in (0, 1)")
    shares = _checked_shares(shares, list(shares))
    if dof is not None and (isinstance(dof, bool) or not (isinstance(dof, int | np.integer)
                                                          and dof >= 1)):
        raise ValueError(f"dof = {dof!r}; allowed: an integer >= 1")
    dist = norm if dof is None else student_t(int(dof))
    return {c: float(dist.isf(level * a)) for c, a in shares.items()}


def z_threshold(n_candidates: int, level: float = DIRECTED_LEVEL,
                dof: int | None = None) -> float:
    """The one-sided Bonferroni point: the largest of n z's, each N(0, 1) (``dof`` None) or t
    with ``dof`` degrees of freedom, passes it with probability at most ``level`` under "no
    gap", dependent or not."""
    if not (isinstance(n_candidates, int) and n_candidates >= 1):
        raise ValueError(f"n_candidates = {n_candidates!r}; allowed: an integer >= 1")
    return z_thresholds({c: 1.0 / n_candidates for c in range(n_candidates)}, level, dof)[0]


@dataclass(frozen=True)
class DirectedDetection:
    """The directed test of one lab: each candidate's z, its share of the level and its
    threshold, whether a gap is seen and the candidate the test points to (None: none
    passes)."""

    z: dict
    thresholds: dict
    magnitudes: dict
    seeds: tuple
    level: float = DIRECTED_LEVEL
    shares: dict | None = None
    dof: int | None = None  # the z's t degrees of freedom (None: N(0, 1))
    # what the test was computed from (not in to_dict): the baseline's and the candidates'
    # features and the recalibration's derivatives, for a reading against other runs
    runs: dict | None = field(default=None, repr=False, compare=False)

    def __post_init__(self):
        # the thresholds must be the shares' points, or "passes" and "pointed" could disagree
        shares = _checked_shares(self.shares, list(self.z))
        want = z_thresholds(shares, self.level, self.dof)
        if set(self.thresholds) != set(want) or not all(
                np.isclose(self.thresholds[c], want[c], rtol=1e-9) for c in want):
            raise ValueError(f"thresholds = {dict(self.thresholds)!r} are not the points of "
                             f"shares {shares!r} at level {self.level!r} (dof {self.dof!r}): "
                             f"{want!r}")

    def _log_ratios(self) -> dict:
        """log(p_c / share_c) of the candidates past their thresholds (the smallest is
        pointed; logs, so that far tails do not underflow to ties)."""
        shares = _checked_shares(self.shares, list(self.z))
        dist = norm if self.dof is None else student_t(self.dof)
        return {c: float(dist.logsf(v)) - float(np.log(shares[c])) for c, v in self.z.items()
                if np.isfinite(v) and v > self.thresholds[c]}

    @property
    def pointed(self) -> str | None:
        ratios = self._log_ratios()
        return min(ratios, key=ratios.get) if ratios else None

    @property
    def seen(self) -> bool:
        return self.pointed is not None

    def to_dict(self) -> dict:
        return {"z": dict(self.z), "thresholds": dict(self.thresholds),
                "shares": None if self.shares is None else dict(self.shares),
                "level": self.level, "dof": self.dof, "seen": self.seen,
                "pointed": self.pointed,
                "magnitudes": dict(self.magnitudes), "seeds": list(self.seeds)}


def directed_detection(lab_features: np.ndarray, baseline_features: np.ndarray,
                       candidate_features: Mapping[str, np.ndarray], jacobian: np.ndarray,
                       magnitudes: Mapping[str, float], seeds: Sequence[int],
                       level: float = DIRECTED_LEVEL,
                       shares: Mapping[str, float] | None = None) -> DirectedDetection:
    """:func:`directed_z` and its (weighted) Bonferroni decision over the candidates given;
    ``shares`` of the level per candidate (None: equal)."""
    shares = _checked_shares(shares, list(candidate_features))
    z = directed_z(lab_features, baseline_features, candidate_features, jacobian)
    dof = len(np.asarray(baseline_features)) - 1
    runs = {"baseline": np.asarray(baseline_features, dtype=float),
            "candidates": {c: np.asarray(E, dtype=float) for c, E in candidate_features.items()},
            "jacobian": np.asarray(jacobian, dtype=float)}
    return DirectedDetection(z, z_thresholds(shares, level, dof), dict(magnitudes),
                             tuple(seeds), level, shares, dof, runs)


def first_block(detection: DirectedDetection, lab_features: np.ndarray, m: int) -> dict:
    """The same test on the first ``m`` of its packings alone (the DEM check's block): each
    candidate's z, the Bonferroni point of t(m - 1) at the detection's level, the candidate
    it would point to -- what a test of ``m`` packings would have said of the same lab (the
    detection's shares of the level)."""
    runs = detection.runs
    if runs is None:
        raise ValueError("the detection holds no runs to read a block of")
    n = len(runs["baseline"])
    if not (isinstance(m, int | np.integer) and 2 <= m <= n):
        raise ValueError(f"m = {m!r}; allowed: an integer from 2 to the test's {n} packings")
    block = directed_detection(lab_features, runs["baseline"][:m],
                               {c: E[:m] for c, E in runs["candidates"].items()},
                               runs["jacobian"], detection.magnitudes, detection.seeds[:m],
                               detection.level, detection.shares)
    return {"packings": int(m), "z": block.z, "thresholds": block.thresholds,
            "pointed": block.pointed}


AFTER_LEVEL = 0.05
"""Two-sided level at which a candidate's own runs at its calibrated point still leave the lab
along its direction (:func:`directed_after`): within it, the candidate accounts for the gap the
directed test saw."""


def directed_after(detection: DirectedDetection, lab_features: np.ndarray,
                   candidate: str, candidate_runs: np.ndarray) -> dict:
    """How far the lab still lies along ``candidate``'s direction from that candidate's own
    runs (``candidate_runs``, (m, p) features at its calibrated point; None: no runs, which
    account for nothing): z_after
    (:func:`directed_z` with those runs as the reference) and whether it is within the
    two-sided :data:`AFTER_LEVEL` point of t(m - 1) -- the candidate's runs account for the
    gap the test saw along its direction."""
    runs = detection.runs
    if runs is None or candidate not in runs["candidates"]:
        raise ValueError(f"candidate {candidate!r}: the detection holds no runs of it")
    R = None if candidate_runs is None else np.asarray(candidate_runs, dtype=float)
    used = _columns(lab_features, runs["baseline"], runs["candidates"], runs["jacobian"])
    bound = (float("nan") if R is None or len(R) < 2 else
             float(student_t.isf(AFTER_LEVEL / 2.0, len(R) - 1)))
    if (R is None or R.ndim != 2 or R.shape[1] != used.size
            or not np.all(np.isfinite(R[:, used]))):
        # runs that lack a feature the detection read cannot be read on its columns
        return {"candidate": candidate, "z_before": float(detection.z[candidate]),
                "z_after": float("nan"), "bound": bound, "level": AFTER_LEVEL,
                "accounts": False}
    # every candidate's runs given, so the weights are the detection's (pooled alike)
    z = directed_z(lab_features, runs["baseline"], runs["candidates"], runs["jacobian"],
                   reference=R)[candidate]
    return {"candidate": candidate, "z_before": float(detection.z[candidate]),
            "z_after": z, "bound": bound, "level": AFTER_LEVEL,
            "accounts": bool(np.isfinite(z) and abs(z) < bound)}


def baseline_jacobian(emulator, params: Mapping[str, float], rel_step: float = 0.02) -> np.ndarray:
    """(p, n) derivatives of a feature emulator's mean features by its n parameters at
    ``params`` (central differences, steps of ``rel_step`` of each parameter's range in design
    coordinates -- NS's log scale included): the directions in which a recalibration of the
    baseline moves a lab's features."""
    space = emulator.space
    u0 = space.to_design(np.array([[float(params[q.name]) for q in space.parameters]]))
    lo, hi = space.design_bounds.T
    cols = []
    for c in range(len(space.parameters)):
        h = rel_step * (hi[c] - lo[c])
        up, dn = u0.copy(), u0.copy()
        up[0, c] += h
        dn[0, c] -= h
        fu = emulator.predict_features(space.to_physical(up))[0][0]
        fd = emulator.predict_features(space.to_physical(dn))[0][0]
        cols.append((fu - fd) / (2.0 * h))
    return np.column_stack(cols)


def dem_features(config: str, store=None):
    """``features_of(effect, params, seeds) -> (m, p)``: the features of DEM runs (through
    ``store`` when given: runs already there are reused)."""
    def features_of(effect, params, seeds):
        from .dem_check import _dem_runs
        from .features import feature_matrix

        curves, fractures = _dem_runs(config, effect, params, seeds, store)
        return feature_matrix(curves, fractures)
    return features_of


def run_directed(lab_features: np.ndarray, baseline_params: Mapping[str, float],
                 seeds: Sequence[int], candidate_spaces: Mapping, baseline_emulator,
                 features_of, level: float = DIRECTED_LEVEL,
                 shares: Mapping[str, float] | None = None) -> DirectedDetection:
    """The directed test of a lab at the baseline's calibrated point ``baseline_params``: the
    baseline and each candidate of ``candidate_spaces`` (name -> its parameter space, the
    effect parameter last; run at :func:`reference_magnitude`, the baseline's parameters
    otherwise) evaluated by ``features_of(effect, params, seeds)`` (None: the baseline) on the
    packings ``seeds``, the recalibration's directions from ``baseline_emulator``; ``shares``
    of the level per candidate (None: equal; the diagnosis': :func:`miss_shares`)."""
    if not candidate_spaces:
        raise ValueError("candidates: none given; the directed test aims at at least one")
    seeds = tuple(int(s) for s in seeds)
    base_params = {k: float(v) for k, v in baseline_params.items()}
    B = features_of(None, base_params, seeds)
    feats, mags = {}, {}
    for c, space in candidate_spaces.items():
        mags[c] = reference_magnitude(space)
        feats[c] = features_of(c, {**base_params, space.parameters[-1].name: mags[c]}, seeds)
    J = baseline_jacobian(baseline_emulator, base_params)
    return directed_detection(lab_features, B, feats, J, mags, seeds, level, shares)
