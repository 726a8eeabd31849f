"""Diagnose the sim-to-real gap: calibrate, locate, rank candidate effects, decide.

Steps (DESIGN.md §4):

1. Calibrate the baseline emulator to the lab band (:func:`cohesion_sa.gap.calibrate.calibrate`)
   and locate the remaining gap by curve region (:func:`cohesion_sa.gap.locate.locate_gap`) and
   by response (F_max, energy, stiffness against the replicates' prediction interval).
2. Calibrate each candidate — the baseline extended by one unmodelled effect, i.e. one or more
   extra parameters — and rank them by the drop of the Bayesian information criterion,
   ΔBIC = BIC_baseline − BIC_candidate, which penalises each extra parameter by log n_eff.
3. Decide:

   ``no_gap``       the calibrated baseline is within the replicate scatter in every region and
                    every response, and no candidate has ΔBIC ≥ :data:`EVIDENCE_MIN` (the
                    likelihood pools the whole curve: small misfits everywhere are a gap too);
   ``explained``    the best candidate has ΔBIC ≥ :data:`EVIDENCE_MIN` and, recalibrated, leaves
                    no significant gap;
   ``unexplained``  otherwise: there is a gap and no candidate in the library closes it.

The gap before/after is the relative RMS of the curve residual (:class:`CurveGap.relative_rms`);
``shrink = 1 − after / before``. Confirmation by full DEM runs of the recalibrated models is the
caller's (:mod:`cohesion_sa.gap.pipeline`) job: this module only needs emulators.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np
from scipy import stats

from reference_dem.tensile.responses import curve_responses

from .band import Band
from .calibrate import Calibration, CurveEmulator, calibrate, effective_sample_size
from .locate import CurveGap, leave_one_out_thresholds, locate_gap

EVIDENCE_MIN = 10.0
"""ΔBIC above which a candidate counts as explaining the data ("very strong" evidence on the
Kass & Raftery 1995 scale)."""

VERDICTS = ("no_gap", "explained", "unexplained")
RESPONSES = ("F_max", "energy", "stiffness")


@dataclass(frozen=True)
class ResponseGap:
    """A model response against the replicates' 95 % prediction interval for one more test."""

    name: str
    model: float
    lab_mean: float
    lab_sd: float
    low: float
    high: float

    @property
    def significant(self) -> bool:
        return bool(np.isfinite(self.model) and not (self.low <= self.model <= self.high))

    def to_dict(self) -> dict:
        return {"model": self.model, "lab_mean": self.lab_mean, "lab_sd": self.lab_sd,
                "interval": [self.low, self.high], "significant": self.significant}


def response_gaps(model_curve, lab_curves: Mapping[str, np.ndarray]) -> dict[str, ResponseGap]:
    """F_max, energy, stiffness of a model curve against the replicates' prediction interval.

    The interval for one more replicate is mean ± t_{0.975, K−1} · sd · sqrt(1 + 1/K).
    """
    lab = [curve_responses(c).as_dict() for c in lab_curves.values()]
    model = curve_responses(model_curve).as_dict()
    k = len(lab)
    t = stats.t.ppf(0.975, k - 1)
    out = {}
    for name in RESPONSES:
        vals = np.array([r[name] for r in lab], dtype=float)
        vals = vals[np.isfinite(vals)]
        if vals.size < 2:
            out[name] = ResponseGap(name, model[name], float("nan"), float("nan"),
                                    -np.inf, np.inf)
            continue
        mean, sd = float(vals.mean()), float(vals.std(ddof=1))
        half = t * sd * np.sqrt(1 + 1 / vals.size)
        out[name] = ResponseGap(name, float(model[name]), mean, sd, mean - half, mean + half)
    return out


@dataclass(frozen=True)
class CandidateResult:
    """One candidate effect, recalibrated."""

    name: str
    calibration: Calibration
    delta_bic: float
    gap: CurveGap
    responses: dict

    @property
    def closes_gap(self) -> bool:
        return not self.gap.significant and not any(g.significant for g in self.responses.values())

    def to_dict(self) -> dict:
        return {"name": self.name, "delta_bic": self.delta_bic, "closes_gap": self.closes_gap,
                "params": self.calibration.params, "gap": self.gap.to_dict(),
                "responses": {k: v.to_dict() for k, v in self.responses.items()}}


@dataclass(frozen=True)
class Diagnosis:
    """The answer of :func:`diagnose`."""

    verdict: str
    best: str | None
    baseline: Calibration
    baseline_gap: CurveGap
    baseline_responses: dict
    candidates: list = field(default_factory=list)
    n_eff: float = float("nan")

    @property
    def gap_before(self) -> float:
        return self.baseline_gap.relative_rms

    @property
    def gap_after(self) -> float:
        if self.best is None:
            return self.gap_before
        return next(c for c in self.candidates if c.name == self.best).gap.relative_rms

    @property
    def shrink(self) -> float:
        return 1.0 - self.gap_after / self.gap_before if self.gap_before > 0 else 0.0

    def to_dict(self) -> dict:
        return {
            "verdict": self.verdict,
            "best": self.best,
            "gap_before": self.gap_before,
            "gap_after": self.gap_after,
            "shrink": self.shrink,
            "n_eff": self.n_eff,
            "baseline": {"params": self.baseline.params, "gap": self.baseline_gap.to_dict(),
                         "responses": {k: v.to_dict() for k, v in self.baseline_responses.items()}},
            "candidates": [c.to_dict() for c in self.candidates],
        }


def diagnose(lab_curves: Mapping[str, np.ndarray], baseline: CurveEmulator,
             candidates: Mapping[str, CurveEmulator], *, seed: int = 0,
             evidence_min: float = EVIDENCE_MIN, n_grid: int = 200) -> Diagnosis:
    """Diagnose the gap between replicate lab curves and a model (see module docstring).

    Parameters
    ----------
    lab_curves : mapping of replicate id to (n, 2) curve (mm, N)
    baseline : CurveEmulator
        Emulator of the baseline model over its calibration space.
    candidates : mapping of effect name to CurveEmulator
        Each over the baseline space extended by the effect's parameters.
    seed : int
        Seed of the calibration's space-filling scan.
    """
    band = Band.from_curves(lab_curves, n_grid=n_grid)
    n_eff = effective_sample_size(band)
    thresholds = leave_one_out_thresholds(band)

    base = calibrate(baseline, band, seed=seed)
    base_gap = locate_gap(base.curve, band, thresholds, model_std=base.curve_std)
    base_resp = response_gaps(base.curve, lab_curves)
    base_bic = base.bic(n_eff)

    results = []
    for name, emulator in candidates.items():
        extra = set(emulator.space.names) - set(baseline.space.names)
        if not extra:
            raise ValueError(f"candidate {name!r} adds no parameter to the baseline space")
        cal = calibrate(emulator, band, seed=seed)
        results.append(CandidateResult(name, cal, base_bic - cal.bic(n_eff),
                                       locate_gap(cal.curve, band, thresholds,
                                                  model_std=cal.curve_std),
                                       response_gaps(cal.curve, lab_curves)))
    results.sort(key=lambda c: c.delta_bic, reverse=True)

    # a gap is there when the calibrated baseline leaves a region or a response outside the
    # replicate scatter, or when a candidate's evidence says the baseline is inadequate: the
    # likelihood pools the whole curve, so many small misfits that no region shows on its own
    # still add up to a significant one (a nested-model test, penalised for the extra parameter)
    strong = bool(results) and results[0].delta_bic >= evidence_min
    has_gap = base_gap.significant or any(g.significant for g in base_resp.values()) or strong
    if not has_gap:
        verdict, best = "no_gap", None
    elif results and results[0].delta_bic >= evidence_min and results[0].closes_gap:
        verdict, best = "explained", results[0].name
    else:
        verdict, best = "unexplained", None
    return Diagnosis(verdict, best, base, base_gap, base_resp, results, n_eff)
