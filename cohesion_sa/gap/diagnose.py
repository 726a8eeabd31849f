"""Diagnose the sim-to-real gap: calibrate, locate, rank candidate effects, decide.

Steps (DESIGN.md §4), all on the features of :mod:`cohesion_sa.gap.features` (the curve's, and
where the specimens broke when the lab gives it and the emulators emulate it):

1. Calibrate the baseline's feature emulator to the lab replicates
   (:func:`cohesion_sa.gap.calibrate.calibrate`) and judge the remaining misfit against its
   null distribution (:func:`cohesion_sa.gap.calibrate.null_draws`): the p-value of the
   minimised misfit says whether there is a gap; each feature's standardised residual, against
   the family-wise null threshold, says where it lies — by curve region (pre-peak, peak,
   softening), at the rupture (where the specimens broke) and by response (F_max, energy,
   stiffness).
2. Calibrate each candidate (the baseline extended by one unmodelled effect) and rank them by
   the likelihood ratio LR = J_baseline − J_candidate, judged by its own null distribution
   (:func:`cohesion_sa.gap.calibrate.null_likelihood_ratio`: the drop an extra parameter buys by
   fitting noise — the penalty for the extra parameter). A candidate is *supported* when its
   LR's p-value is below :data:`EXPLAIN_LEVEL` where the baseline already shows a gap (the
   candidate then only has to be a real improvement that closes it), and below the stricter
   :data:`EVIDENCE_LEVEL` where it does not (the candidate alone then claims that there is a
   gap, so it must be strong evidence). Candidates whose LR comes within
   :data:`AMBIGUITY` of the best one's, and which also close the gap, are reported as
   alternatives the data cannot rule out.
3. Decide:

   ``no_gap``       the baseline's misfit is within its null (p ≥ :data:`GAP_LEVEL`) and no
                    candidate is supported;
   ``explained``    a candidate is supported and, recalibrated, leaves no gap (its own misfit's
                    p ≥ :data:`CLOSE_LEVEL`); the best such candidate is the answer;
   ``unexplained``  otherwise: there is a gap and no candidate in the library closes it.

Gap size. ``gap`` is the Mahalanobis distance between the lab's mean features and the model's,
in units of the replicate scatter, less what K replicates and the model's own sampling explain:
gap² = max(0, rᵀ Σ⁻¹ r − p (1/K + 1/m)) / p, m the number of model specimens averaged
(∞ for an emulator's mean). 0 is "as close as the replicates allow"; 1 is one replicate
standard deviation per feature. shrink = 1 − gap_after / gap_before. Confirmation of the gap
before and after by full DEM runs is the caller's (:mod:`cohesion_sa.gap.pipeline`).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np

from .calibrate import (
    Calibration,
    FeatureEmulator,
    LabFeatures,
    calibrate,
    emulated_features,
    null_draws,
    null_likelihood_ratio,
)
from .features import FEATURES, REGION_OF, REGIONS

GAP_LEVEL = 0.01
"""A misfit whose null p-value is below this is a gap (a 1 % false-alarm rate per lab file)."""

LEVELLED_GAP_LEVEL = 0.05
"""The gap level of the baseline's emulated test where its emulator was moved to the level of a
packing population (:mod:`cohesion_sa.gap.level`; :attr:`cohesion_sa.gap.pipeline.
EmulatorLibrary.gap_level`). The raw emulators carry their eight training packings' offset, so
their test at the nominal 1 % flagged 8 of the 104 effect-free labs of the blind sets 2077-2089
(7.7 %) -- the rate the DEM rules after it were tuned against; moved to the level of 492 runs on
other packings the same test flagged 2 of 104 at 1 %, 4 at 2 % and 8 at 5 %, and saw 143 of the
208 in-library labs at 5 % against the raw test's 134 at 1 % (docs/results/blind_check_s34/
level_summary.json). At 5 % the levelled test keeps the raw one's burden on the DEM rules and
sees more of the gaps that are there."""

EVIDENCE_LEVEL = 0.001
"""A candidate's likelihood ratio must have a null p-value below this to count as evidence: an
effect is named only on strong evidence (with five candidates, a 0.5 % chance that noise alone
supports one)."""

AMBIGUITY = 2.0
"""A closing candidate whose LR is within this of the best one's is an alternative the data
cannot tell apart (a likelihood ratio below e ≈ 2.7, "not worth more than a bare mention" on
Jeffreys' scale)."""

EXPLAIN_LEVEL = 0.01
"""Where the baseline's misfit is a gap already, a candidate's likelihood ratio counts as an
explanation at this null p-value (a closed-testing step: the global test came first)."""

CLOSE_LEVEL = 0.05
"""A supported candidate closes the gap when its own recalibrated misfit has a null p-value of at
least this. Stricter than :data:`GAP_LEVEL`: the candidate is the best of several fits, each with
a free extra parameter, so a wrong effect that bends its parameters far enough imitates the lab
at a misfit p just above 1 % (seen: the imitations, when the true effect was left out of the
library, had p 0.03 - 0.8; the true effects 0.06 - 0.85). Set on the blind checks 2028, 2029
(K = 10) and 2030 against 0.01: "unexplained" when the true effect was removed 18/48 against
15/48, top-1 26/48 both, no false alarm 23/24 both; checked on fresh cases in docs/STATUS.md."""

FEATURE_LEVEL = 0.01
"""Family-wise level of the per-feature test that locates a gap."""

VERDICTS = ("no_gap", "explained", "unexplained")
RESPONSE_FEATURES = {"F_max": "log_F_max", "energy": "log_energy", "stiffness": "log_stiffness"}


def gap_size(lab: LabFeatures, features: np.ndarray, covariance: np.ndarray, mask,
             m_model: float = np.inf) -> float:
    """The gap of a model's mean ``features`` (p,) from the lab (module docstring)."""
    mask = np.asarray(mask, bool)
    r = (lab.mean - np.asarray(features, float))[mask]
    cov = covariance[np.ix_(mask, mask)]
    d2 = float(r @ np.linalg.solve(cov, r))
    p = int(mask.sum())
    expected = p * (1.0 / lab.k + (0.0 if np.isinf(m_model) else 1.0 / m_model))
    return float(np.sqrt(max(0.0, d2 - expected) / p))


@dataclass(frozen=True)
class FeatureGap:
    """One feature of the calibrated model against the lab."""

    name: str
    region: str
    lab: float
    model: float
    z: float
    threshold: float

    @property
    def significant(self) -> bool:
        return bool(np.isfinite(self.z) and abs(self.z) > self.threshold)

    def to_dict(self) -> dict:
        return {"region": self.region, "lab": self.lab, "model": self.model, "z": self.z,
                "threshold": self.threshold, "significant": self.significant}


@dataclass(frozen=True)
class ModelFit:
    """A calibrated model judged against the lab: misfit p-value, feature gaps, gap size."""

    name: str
    calibration: Calibration
    p_value: float
    features: dict
    gap: float
    _space_names: tuple = ()
    level: float = GAP_LEVEL
    """The gap level of :attr:`fits`: the diagnosis' own for the baseline (:func:`diagnose`'s
    ``gap_level``); a candidate's is the default and not read (a candidate closes the gap at
    :data:`CLOSE_LEVEL`, :attr:`CandidateResult.closes_gap`)."""

    @property
    def fits(self) -> bool:
        """No gap: the misfit's null p-value is at least the gap level."""
        return self.p_value >= self.level

    @property
    def regions(self) -> dict:
        """Per region: the significant features there (empty: no gap in that region)."""
        return {r: [f.name for f in self.features.values() if f.region == r and f.significant]
                for r in REGIONS}

    @property
    def significant_regions(self) -> tuple[str, ...]:
        return tuple(r for r, names in self.regions.items() if names)

    @property
    def responses(self) -> dict:
        """F_max, energy, stiffness (N, J, N/mm) of the lab mean and the model, and their test."""
        out = {}
        for resp, feat in RESPONSE_FEATURES.items():
            g = self.features.get(feat)
            if g is not None:
                out[resp] = {"lab": float(np.exp(g.lab)), "model": float(np.exp(g.model)),
                             "z": g.z, "significant": g.significant}
        return out

    def to_dict(self) -> dict:
        interval = {n: [float(v) for v in self.calibration.interval[j]]
                    for j, n in enumerate(self._space_names)}
        return {"params": self.calibration.params, "params_interval": interval,
                "misfit": self.calibration.mahalanobis,
                "p_value": self.p_value, "level": self.level, "fits": self.fits,
                "gap": self.gap,
                "significant_regions": list(self.significant_regions),
                "regions": self.regions,
                "features": {k: v.to_dict() for k, v in self.features.items()},
                "responses": self.responses}


def judge(name: str, emulator: FeatureEmulator, cal: Calibration, lab: LabFeatures, *,
          seed: int = 0, level: float = GAP_LEVEL) -> ModelFit:
    """Null p-value of the calibrated misfit and the per-feature gaps of one model; ``level``:
    the p-value below which its misfit is a gap."""
    null = null_draws(emulator, cal, lab.k, seed=seed)
    threshold = null.z_threshold(FEATURE_LEVEL)
    z = cal.z_scores(lab)
    feats = {f: FeatureGap(f, REGION_OF[f], float(lab.mean[j]), float(cal.features[j]),
                           float(z[j]), threshold)
             for j, f in enumerate(FEATURES) if cal.mask[j]}
    return ModelFit(name, cal, null.p_value(cal.mahalanobis), feats,
                    gap_size(lab, cal.features, cal.covariance, cal.mask),
                    tuple(emulator.space.names), float(level))


@dataclass(frozen=True)
class CandidateResult:
    """One candidate effect, recalibrated and compared with the baseline."""

    fit: ModelFit
    likelihood_ratio: float
    evidence_p: float
    level: float = EVIDENCE_LEVEL

    @property
    def name(self) -> str:
        return self.fit.name

    @property
    def calibration(self) -> Calibration:
        return self.fit.calibration

    @property
    def supported(self) -> bool:
        return self.evidence_p < self.level

    @property
    def closes_gap(self) -> bool:
        return self.fit.p_value >= CLOSE_LEVEL

    def to_dict(self) -> dict:
        return {"name": self.name, "likelihood_ratio": self.likelihood_ratio,
                "evidence_p": self.evidence_p, "evidence_level": self.level,
                "supported": self.supported,
                "closes_gap": self.closes_gap, **self.fit.to_dict()}


@dataclass(frozen=True)
class Diagnosis:
    """The answer of :func:`diagnose`."""

    verdict: str
    best: str | None
    baseline: ModelFit
    candidates: list = field(default_factory=list)
    lab: LabFeatures | None = None

    @property
    def gap_before(self) -> float:
        return self.baseline.gap

    @property
    def best_candidate(self) -> CandidateResult | None:
        return next((c for c in self.candidates if c.name == self.best), None)

    @property
    def alternatives(self) -> list[str]:
        """Other candidates that close the gap about as well as the best (:data:`AMBIGUITY`)."""
        best = self.best_candidate
        if best is None:
            return []
        return [c.name for c in self.candidates if c is not best and c.supported
                and c.closes_gap and c.likelihood_ratio >= best.likelihood_ratio - AMBIGUITY]

    @property
    def gap_after(self) -> float:
        best = self.best_candidate
        return self.gap_before if best is None else best.fit.gap

    @property
    def shrink(self) -> float:
        return 1.0 - self.gap_after / self.gap_before if self.gap_before > 0 else 0.0

    def to_dict(self) -> dict:
        return {
            "verdict": self.verdict,
            "best": self.best,
            "alternatives": self.alternatives,
            "gap_before": self.gap_before,
            "gap_after": self.gap_after,
            "shrink": self.shrink,
            "replicates": None if self.lab is None else self.lab.k,
            "baseline": self.baseline.to_dict(),
            "candidates": [c.to_dict() for c in self.candidates],
        }


def diagnose(lab_curves: Mapping[str, np.ndarray], baseline: FeatureEmulator,
             candidates: Mapping[str, FeatureEmulator], *, seed: int = 0,
             fractures: Mapping[str, float] | None = None,
             features: Sequence[str] | None = None,
             gap_level: float = GAP_LEVEL) -> Diagnosis:
    """Diagnose the gap between replicate lab curves and a model (see module docstring).

    Parameters
    ----------
    lab_curves : mapping of replicate id to (n, 2) curve (mm, N); at least 3 replicates
    baseline : FeatureEmulator
        Emulator of the baseline model over its calibration space.
    candidates : mapping of effect name to FeatureEmulator
        Each over the baseline space extended by the effect's parameters.
    seed : int
        Seed of the calibration scans and the null draws.
    fractures : mapping of replicate id to fracture offset (mm), optional
        Where each specimen broke (:func:`cohesion_sa.gap.features.fracture_offset`); used
        where the emulators emulate it.
    features : sequence of feature names, optional
        Judge only these (:data:`cohesion_sa.gap.features.FEATURES`; default all that the lab
        has and the emulators emulate): a feature the lab's test does not share with the DEM's
        is left out rather than read as a gap -- e.g. ``log_ductility`` for a lab pulled far
        slower than the DEM test (the quick test's post-peak travel is not converged in the
        pull speed).
    gap_level : float
        The baseline's misfit is a gap below this null p-value (:data:`GAP_LEVEL`;
        :data:`LEVELLED_GAP_LEVEL` for level-corrected emulators); in (0, 0.2].
    """
    if (isinstance(gap_level, bool) or not isinstance(gap_level, float | int | np.floating)
            or not 0.0 < float(gap_level) <= 0.2):
        raise ValueError(f"gap_level = {gap_level!r}; allowed: a p-value in (0, 0.2] (the "
                         f"default {GAP_LEVEL:g}; {LEVELLED_GAP_LEVEL:g} for level-corrected "
                         "emulators)")
    lab = LabFeatures.from_curves(lab_curves, fractures)
    # one set of features for every model, so that likelihood ratios compare like with like
    mask = lab.observed & emulated_features(baseline) & feature_selection(features)
    for emulator in candidates.values():
        mask &= emulated_features(emulator)
    n_par = max([baseline.space.dim, *(e.space.dim for e in candidates.values())])
    if mask.sum() <= n_par:  # a model with as many parameters as features fits any lab
        raise ValueError(f"{int(mask.sum())} feature(s) left to judge "
                         f"({', '.join(f for f, m in zip(FEATURES, mask, strict=True) if m)}) "
                         f"for models of up to {n_par} calibrated parameters; the diagnosis "
                         "needs more features than parameters (name more in features, or give "
                         "the fracture positions)")
    base_cal = calibrate(baseline, lab, seed=seed, mask=mask)
    base = judge("baseline", baseline, base_cal, lab, seed=seed, level=float(gap_level))

    results = []
    for name, emulator in candidates.items():
        extra = set(emulator.space.names) - set(baseline.space.names)
        if not extra:
            raise ValueError(f"candidate {name!r} adds no parameter to the baseline space")
        cal = calibrate(emulator, lab, seed=seed, mask=mask)
        lr = base_cal.misfit - cal.misfit
        null_lr = null_likelihood_ratio(baseline, base_cal, emulator, cal, lab.k, seed=seed)
        p = float((1 + np.sum(null_lr >= lr)) / (1 + null_lr.size))
        level = EVIDENCE_LEVEL if base.fits else EXPLAIN_LEVEL
        results.append(CandidateResult(judge(name, emulator, cal, lab, seed=seed), float(lr), p,
                                       level))
    # every candidate adds one parameter, so the ratio itself ranks them (the p-values only
    # say whether a ratio is evidence: beyond ~1e-3 they rest on a few null draws and tie)
    results.sort(key=lambda c: -c.likelihood_ratio)

    verdict, best = decide(base.fits, [(c.name, c.supported, c.fit.p_value) for c in results])
    return Diagnosis(verdict, best, base, results, lab)


def feature_selection(features: Sequence[str] | None) -> np.ndarray:
    """(p,) bool over :data:`FEATURES`: the named ones (all for None); an unknown or repeated
    name, or an empty selection, is an error that names it and the allowed names."""
    if features is None:
        return np.ones(len(FEATURES), dtype=bool)
    if isinstance(features, str):
        features = [features]
    names = [str(f) for f in features]
    unknown = [f for f in names if f not in FEATURES]
    if unknown or not names or len(set(names)) != len(names):
        what = (f"unknown {', '.join(map(repr, unknown))}" if unknown else
                "none given" if not names else "a name repeated")
        raise ValueError(f"features = {names!r}: {what}; allowed: any of "
                         f"{', '.join(FEATURES)}")
    return np.isin(np.array(FEATURES), names)


def decide(baseline_fits: bool, ranked, close_level: float = CLOSE_LEVEL):
    """The verdict (module docstring, step 3) and the best candidate's name (or None) from the
    baseline's fit and the candidates ranked by likelihood ratio, as ``(name, supported,
    misfit p-value)``; a supported candidate closes the gap at p ≥ ``close_level``."""
    supported = [(name, p) for name, ok, p in ranked if ok]
    closing = [name for name, p in supported if p >= close_level]
    if not baseline_fits or supported:
        return ("explained", closing[0]) if closing else ("unexplained", None)
    return "no_gap", None
