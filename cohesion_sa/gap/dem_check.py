"""The DEM check of a diagnosis and its refinement: full DEM runs of the calibrated baseline and
of the named candidate (:func:`confirm`, :class:`Confirmation`), and the two recalibrated with
their emulators corrected by those runs and run again on fresh packings (:func:`refine`,
:class:`Refinement`); whether a candidate's magnitude was calibrated against an end of its
range (:func:`at_range_bound`).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from .. import designs
from ..execution import run_design
from ..space import ParameterSpace
from ..store import open_store
from .diagnose import CandidateResult, Diagnosis, gap_size
from .features import run_fracture_offset
from .library import EmulatorLibrary, effect_model, model_space
from .packings import _not_training, confirm_seeds, refine_seeds
from .refine import correction_of, refined_calibration

CONFIRM_LEVEL = 0.1
"""The DEM check's veto level. A gap that rests on the baseline's emulated misfit stands only if
the DEM runs of the calibrated baseline miss the lab too, at p < CONFIRM_LEVEL
(:func:`cohesion_sa.gap.calibrate.two_sample_p_value`); otherwise the emulators' error, not the
model, made the gap, and the answer is "no gap" -- where the check could have seen the gap
(:data:`cohesion_sa.gap.dem_rules.VETO_POWER`): with few replicates and specimens a real gap of the
emulated size often does not show in the DEM check either, and the veto then removed right answers
only. Where the emulators are biased it caps the false alarms they cause at the veto level, 10 %,
the issue's allowance. Seen before the veto (blind checks
2028 and 2029, quick, 128-run library): every false alarm had a DEM gap of 0 - 0.5 replicate sd
at its calibrated point, the emulated gap 0.56 - 0.81."""


def shrink_of(gap_before: float, gap_after: float | None) -> float:
    """1 - gap_after / gap_before: the share of the gap the named effect closes (0 without a
    gap after, or without a gap before)."""
    if gap_after is None or gap_before <= 0:
        return 0.0
    return 1.0 - gap_after / gap_before


@dataclass(frozen=True)
class Confirmation:
    """DEM runs of the calibrated baseline and of the recalibrated best candidate.

    ``gap_before`` / ``gap_after``: :func:`cohesion_sa.gap.diagnose.gap_size` of the mean
    features of the runs (m = len(seeds) specimens) against the lab; ``p_before`` /
    ``p_after``: the p-values of those two gaps
    (:func:`cohesion_sa.gap.calibrate.two_sample_p_value`, one yardstick: the baseline's
    calibration covariance).
    """

    seeds: tuple
    baseline_curves: list
    gap_before: float
    extended_curves: list | None
    gap_after: float | None
    p_before: float = float("nan")
    p_after: float = float("nan")
    # the runs' features (m, p), what :func:`refine` corrects the calibrations by
    baseline_features: np.ndarray | None = field(default=None, repr=False, compare=False)
    extended_features: np.ndarray | None = field(default=None, repr=False, compare=False)

    @property
    def confirms_gap(self) -> bool:
        """Whether the DEM runs of the calibrated baseline miss the lab (p < CONFIRM_LEVEL)."""
        return bool(self.p_before < CONFIRM_LEVEL)

    @property
    def shrink(self) -> float:
        return shrink_of(self.gap_before, self.gap_after)

    def to_dict(self) -> dict:
        return {"seeds": list(self.seeds), "gap_before": self.gap_before,
                "gap_after": self.gap_after, "shrink": self.shrink,
                "p_before": self.p_before, "p_after": self.p_after,
                "confirms_gap": self.confirms_gap}


def _dem_runs(config, effect, params, seeds, store=None):
    """(curves, fracture offsets) of the model at ``params`` on each packing of ``seeds``:
    evaluated here, or with ``store`` through it (runs already there are reused, new ones
    kept), in this process."""
    model = effect_model(config, effect)
    if store is None:
        runs = [model.evaluate(params, s) for s in seeds]
        return [r.curve for r in runs], [run_fracture_offset(r.meta) for r in runs]
    space = model_space(effect)
    point = [float(params[n]) for n in space.names]
    design = designs.given(space, [point] * len(seeds))
    frame = run_design(model, design, store, point_seeds=list(seeds), backend="serial",
                       progress=False).sort_values("point")
    bad = frame[frame["status"] != "ok"]
    if len(bad):
        raise RuntimeError(f"DEM confirmation run(s) failed at {params} on packing(s) "
                           f"{bad['seed'].tolist()}: {bad['reason'].iloc[0]}")
    opened = open_store(store)
    recs = []
    for k in frame["key"]:
        rec = opened.get(k)
        if rec is None or rec.curve is None:
            raise KeyError(f"DEM confirmation run {k} is missing from the store {store} "
                           "(or has no curve)")
        recs.append(rec)
    return [r.curve for r in recs], [run_fracture_offset(r.meta) for r in recs]


def _dem_check(config, effect, params, seeds, lab, cal, model_sd, seed, store=None):
    """(curves, gap, features, p) of the DEM runs of model ``effect`` at ``params`` on ``seeds``
    against the lab, on the yardstick of calibration ``cal`` (its covariance and mask; p by
    :func:`cohesion_sa.gap.calibrate.two_sample_p_value` with ``model_sd`` pooled in)."""
    from .calibrate import two_sample_p_value
    from .features import feature_matrix

    curves, fractures = _dem_runs(config, effect, params, seeds, store)
    F = feature_matrix(curves, fractures)
    mask = cal.mask & np.all(np.isfinite(F), axis=0)
    mean = np.full(F.shape[1], np.nan)  # judged on the mask only: no mean of a NaN column
    mean[mask] = F[:, mask].mean(axis=0)
    gap = gap_size(lab, mean, cal.covariance, mask, m_model=len(seeds))
    return curves, gap, F, two_sample_p_value(lab, F, cal, model_sd, seed=seed)


def confirm(diagnosis: Diagnosis, config: str, *, seeds=None,
            model_sd=None, seed: int = 0, store=None) -> Confirmation:
    """Full DEM runs at the calibrated parameters: the gap before and after, by the DEM, and
    the p-value of the baseline's DEM gap (``model_sd``: the baseline's own specimen scatter,
    pooled into the null as in the calibration). ``seeds``: the packings, one specimen each
    (None: :func:`cohesion_sa.gap.packings.confirm_seeds` of the lab's replicate count, from seed 8;
    :func:`cohesion_sa.gap.pipeline.diagnose_lab` gives its lab's window,
    :func:`cohesion_sa.gap.packings.lab_packing_base`). With ``store`` the runs go through that run
    store: a second diagnosis that lands on the same parameters reuses
    them."""
    lab = diagnosis.lab
    seeds = confirm_seeds(lab.k) if seeds is None else tuple(int(s) for s in seeds)
    if len(seeds) < 2 or len(set(seeds)) != len(seeds):
        raise ValueError(f"seeds = {list(seeds)}: the DEM check needs at least 2 distinct "
                         "packings")
    _not_training(seeds, "confirm")
    base = diagnosis.baseline.calibration
    b_curves, before, F, p_before = _dem_check(config, None, base.params, seeds, lab, base,
                                               model_sd, seed, store)
    e_curves = after = F_ext = None
    p_after = float("nan")
    best = diagnosis.best_candidate
    if best is not None:
        # judged on the baseline's covariance, so that before and after share one yardstick
        e_curves, after, F_ext, p_after = _dem_check(config, best.name, best.calibration.params,
                                                     seeds, lab, base, model_sd, seed, store)
    return Confirmation(tuple(seeds), b_curves, before, e_curves, after, p_before, p_after,
                        F, F_ext)


@dataclass(frozen=True)
class Refinement:
    """The baseline and the named candidate calibrated again with the emulators corrected by
    their DEM check's runs (:func:`cohesion_sa.gap.refine.refined_calibration`), and run again
    on fresh packings (``seeds``): the gap before and after of the refined calibrations, on the
    baseline's yardstick as in :class:`Confirmation`."""

    seeds: tuple
    baseline_params: dict
    extended_params: dict
    baseline_curves: list
    extended_curves: list
    gap_before: float
    gap_after: float
    p_before: float
    p_after: float
    # the refined candidate's magnitude against an end of its range (at_range_bound), what the
    # refutation rule reads when these runs decide (second_look_refutes)
    extended_at_bound: bool = False
    # how the emulators were corrected by the check's runs (refine.correction_of): "conditioned"
    # since session 17, "shifted" (the whole bias) before and for emulators without a posterior
    correction: str = "conditioned"

    @property
    def shrink(self) -> float:
        return shrink_of(self.gap_before, self.gap_after)

    def to_dict(self) -> dict:
        return {"seeds": list(self.seeds), "baseline_params": self.baseline_params,
                "extended_params": self.extended_params, "gap_before": self.gap_before,
                "gap_after": self.gap_after, "shrink": self.shrink,
                "p_before": self.p_before, "p_after": self.p_after,
                "extended_at_bound": self.extended_at_bound, "correction": self.correction}


def _refined_runs(library: EmulatorLibrary, effect, cal, runs, seeds, lab, base, model_sd,
                  seed, store):
    """(calibration, curves, gap, p) of model ``effect`` (None: the baseline) recalibrated
    from ``cal`` with its emulator corrected by ``runs`` (its DEM check's features there), run
    on ``seeds``; gap and p on the baseline calibration ``base``'s yardstick."""
    emulator = library.baseline if effect is None else library.candidates[effect]
    new = refined_calibration(emulator, cal, runs, lab, seed=seed)
    curves, gap, _, p = _dem_check(library.config, effect, new.params, seeds, lab, base,
                                   model_sd, seed, store)
    return new, curves, gap, p


def _refinement_of(library: EmulatorLibrary, candidate: CandidateResult, features, seeds, lab,
                   base, refined_baseline, model_sd, seed, store) -> Refinement:
    """The :class:`Refinement` of ``candidate`` (its check's runs' ``features`` correcting its
    emulator) beside ``refined_baseline``, the baseline's :func:`_refined_runs` on ``seeds``."""
    cal_b, b_curves, before, p_b = refined_baseline
    cal_e, e_curves, after, p_e = _refined_runs(library, candidate.name, candidate.calibration,
                                                features, seeds, lab, base, model_sd, seed,
                                                store)
    bound = calibration_at_bound(cal_e, library.candidates[candidate.name].space,
                                 library.baseline.space.names)
    return Refinement(seeds, cal_b.params, cal_e.params, b_curves, e_curves, before, after,
                      p_b, p_e, bool(bound), correction_of(library.baseline))


def _refine_packings(confirmation: Confirmation, seeds) -> tuple[int, ...]:
    """The refined runs' packings: ``seeds``, or None for
    :func:`cohesion_sa.gap.packings.refine_seeds` of the check's;
    refused where they are training packings or the check's own."""
    seeds = refine_seeds(confirmation.seeds) if seeds is None else tuple(int(s) for s in seeds)
    _not_training(seeds, "refine")
    if set(seeds) & set(confirmation.seeds):
        raise ValueError(f"refine: seeds {list(seeds)} overlap the check's packings "
                         f"{list(confirmation.seeds)}; the refined runs need fresh ones")
    return seeds


def refine(diagnosis: Diagnosis, confirmation: Confirmation, library: EmulatorLibrary, *,
           model_sd=None, seed: int = 0, store=None, seeds=None) -> Refinement | None:
    """For an "explained" diagnosis: the baseline and the best candidate each recalibrated
    with its emulator corrected by its DEM check's runs at its calibrated point (conditioned on
    them, :func:`cohesion_sa.gap.refine.corrected_emulator`), then run on ``seeds`` (None:
    :func:`cohesion_sa.gap.packings.refine_seeds` of the check's packings); None for any other
    verdict or a check without the candidate's runs. Both models are refined alike, so the shrink
    compares each at the point its own DEM runs favour."""
    best = diagnosis.best_candidate
    if (diagnosis.verdict != "explained" or best is None
            or confirmation.baseline_features is None
            or confirmation.extended_features is None):
        return None
    lab = diagnosis.lab
    base = diagnosis.baseline.calibration
    seeds = _refine_packings(confirmation, seeds)
    refined_baseline = _refined_runs(library, None, base, confirmation.baseline_features,
                                     seeds, lab, base, model_sd, seed, store)
    return _refinement_of(library, best, confirmation.extended_features, seeds, lab, base,
                          refined_baseline, model_sd, seed, store)


BOUND_POINT = 1e-3
"""A calibrated magnitude within this of an end of its unit range is at that end (the misfit's
Hessian is taken this far inside, :data:`cohesion_sa.gap.calibrate.HESSIAN_STEP`)."""


def magnitude_at_bound(par, value: float, interval) -> bool:
    """Whether a calibrated magnitude ``value`` of parameter ``par`` (a
    :class:`cohesion_sa.space.Parameter`) with 95 % ``interval`` (physical, clipped to the range;
    NaN or None where undefined) was calibrated against an end of its range: the point lies
    within :data:`BOUND_POINT` of an end of the unit range (in the parameter's design scale), or
    the interval reaches a bound."""
    lo_d, hi_d = par.design_bounds
    u = (float(par.to_design(value)) - lo_d) / (hi_d - lo_d)
    if u <= BOUND_POINT or u >= 1.0 - BOUND_POINT:
        return True
    lo, hi = (float("nan") if v is None else float(v) for v in interval)
    tol = 1e-9 * (par.high - par.low)
    return bool(np.isfinite(lo) and np.isfinite(hi)
                and (lo <= par.low + tol or hi >= par.high - tol))


def at_range_bound(candidate: CandidateResult, space: ParameterSpace,
                   baseline_names: Sequence[str]) -> bool:
    """Whether ``candidate``'s effect magnitude was calibrated against an end of its range in
    ``space`` (the candidate emulator's): :func:`magnitude_at_bound` of each parameter the
    effect adds to ``baseline_names``. The lower end is no effect at all, the upper one as much
    as the library holds; either way, a candidate pinned there whose DEM runs miss the lab
    cannot be recalibrated within its range to close the gap
    (:func:`cohesion_sa.gap.dem_rules.dem_refutes`)."""
    return calibration_at_bound(candidate.calibration, space, baseline_names)


def calibration_at_bound(cal, space: ParameterSpace, baseline_names: Sequence[str]) -> bool:
    """:func:`at_range_bound` of a calibration ``cal`` (a
    :class:`cohesion_sa.gap.calibrate.Calibration` in ``space``)."""
    base = set(baseline_names)
    return any(magnitude_at_bound(space[n], float(cal.x[i]), cal.interval[i])
               for i, n in enumerate(space.names) if n not in base)
