"""The diagnosis with the DEM: an emulator library trained on DEM runs, and its confirmation.

The library (:func:`cohesion_sa.gap.library.build_library`, its module says how it is trained)
is built once and reused for every lab file.

:func:`diagnose_lab` reads a lab file, calls :func:`cohesion_sa.gap.diagnose.diagnose` with the
library's emulators, then **confirms** the answer with full DEM runs: the baseline at its
calibrated parameters and the best candidate at its own, each on the packings of
:func:`cohesion_sa.gap.packings.confirm_seeds` (twice as many specimens as the lab has replicates, 6
to 24), from a base drawn from the lab's own data
(:func:`cohesion_sa.gap.packings.lab_packing_base`). The gap before and after that the report gives
are those of the DEM runs, not of the emulators. The DEM runs also hold a veto
(:func:`cohesion_sa.gap.dem_rules.dem_veto`): a gap that rests on the baseline's emulated misfit
stands only if the DEM runs of the calibrated baseline miss the lab too
(:data:`cohesion_sa.gap.dem_check.CONFIRM_LEVEL`), where that check had the power to see it
(:data:`cohesion_sa.gap.dem_rules.VETO_POWER`); a refutation
(:func:`cohesion_sa.gap.dem_rules.dem_refute`): a named effect falls when its own DEM runs miss the
lab at the gap level and either are further from it than the baseline's or its magnitude was
calibrated against an end of its range (:func:`cohesion_sa.gap.dem_check.at_range_bound`); and an
arbiter (:func:`cohesion_sa.gap.dem_rules.arbitrated_candidate`,
:func:`cohesion_sa.gap.dem_rules.dem_settles`): an "unexplained" whose best-ranked supported
candidate in the emulators' grey band (misfit p in [GAP_LEVEL, CLOSE_LEVEL)), or without one the
best-ranked supported candidate below it (with no candidate supported at all, the top-ranked one),
is decided by that candidate's DEM runs; and a **runoff**
(:func:`cohesion_sa.gap.runoff.dem_runoff`): an "explained" whose named effect the emulators cannot
tell from other closing candidates (likelihood ratios within
:data:`cohesion_sa.gap.diagnose.AMBIGUITY`) runs them too and refines each: the nearest whose
refined runs settle the gap closing half of it is named, else the one whose first runs come nearest
(a rival only where its runs also settle the gap, :func:`cohesion_sa.gap.dem_rules.dem_settles`;
:func:`cohesion_sa.gap.runoff.runoff_winner`). Then the DEM corrects the emulators
(:func:`cohesion_sa.gap.dem_check.refine`,
:mod:`cohesion_sa.gap.refine`): an "explained" answer's two models are recalibrated with their
emulators corrected by the check's runs at their calibrated points (conditioned on them) and run
again on fresh packings, for the refined gap before and after; and an emulated "no gap" whose DEM
check misses the lab is a gap only if the refined baseline's fresh runs miss it too
(:func:`cohesion_sa.gap.dem_rules.dem_detection`, :func:`cohesion_sa.gap.dem_rules.dem_detected`).
Last, a **shrink bar** (:func:`cohesion_sa.gap.dem_rules.closes_enough`): an "explained" whose named
effect's DEM runs close less than :data:`cohesion_sa.gap.dem_rules.SHRINK_BAR` of the gap, by the
check's runs and by the refined ones, is no explanation ("unexplained" where the gap stands).

The parts: :mod:`cohesion_sa.gap.library` (the emulator library), :mod:`cohesion_sa.gap.
packings` (which packings the DEM runs take), :mod:`cohesion_sa.gap.dem_check` (the check and
its refinement), :mod:`cohesion_sa.gap.dem_rules` (what the DEM runs rule), :mod:`cohesion_sa.
gap.runoff`, :mod:`cohesion_sa.gap.directed_dem` (the directed test's runs) and :mod:`cohesion_sa.
gap.report`; their names are importable from here too.
"""

from __future__ import annotations

import dataclasses
import json
from collections.abc import Sequence
from pathlib import Path

import numpy as np

# the parts' names, importable from here as before the split (session 39)
from .dem_check import (
    BOUND_POINT,
    CONFIRM_LEVEL,
    Confirmation,
    Refinement,
    _dem_runs,
    at_range_bound,
    calibration_at_bound,
    confirm,
    magnitude_at_bound,
    refine,
    shrink_of,
)
from .dem_rules import (
    DEM_GAP_LEVEL,
    OVERRULE_SHRINK,
    SECOND_LOOK_LEVEL,
    SHRINK_BAR,
    VETO_POWER,
    _settles,
    arbitrated_candidate,
    closes_enough,
    dem_check_power,
    dem_detected,
    dem_detection,
    dem_refute,
    dem_refutes,
    dem_settles,
    dem_veto,
    detection_candidate,
    effect_runs_overrule,
    overrules,
    refined_clearance,
    refuted_verdict,
    second_look_refutes,
    veto_overruled,
    veto_power,
    vetoes,
)
from .diagnose import CLOSE_LEVEL, Diagnosis, diagnose
from .directed_dem import (
    DIRECTED_MODES,
    _judged_lab,
    detection_limits,
    directed_check,
    directed_decision,
    directed_shares,
)
from .features import FEATURES, FRACTURE
from .library import (
    CALIBRATED,
    DEFAULT_CANDIDATES,
    LIBRARY_VERSION,
    N_BASELINE,
    N_TRAINING,
    TRAINING_BATCH,
    TRAINING_SEEDS,
    EmulatorLibrary,
    _model,
    _space,
    build_library,
    calibration_space,
    design_runs,
    effect_model,
    model_seed_offset,
    model_space,
    run_training,
    training_design,
)
from .packings import (
    CHECK_SEED_BASE,
    CONFIRM_SPECIMENS,
    MAX_DEM_SPECIMENS,
    MODEL_PACKINGS,
    check_seeds,
    confirm_seeds,
    directed_seeds,
    lab_packing_base,
    last_packing_base,
    packing_window,
    refine_seeds,
)
from .report import (
    baseline_label,
    clearance_line,
    directed_line,
    overlay_plot,
    report_markdown,
    runoff_line,
    rupture_rows,
    set_aside_answer,
    summary_text,
)
from .runoff import (
    RUNOFF_REFINED_SHRINK,
    dem_runoff,
    runoff_rivals,
    runoff_winner,
)

__all__ = [
    "BOUND_POINT",
    "CALIBRATED",
    "CHECK_SEED_BASE",
    "CONFIRM_LEVEL",
    "CONFIRM_SPECIMENS",
    "Confirmation",
    "DEFAULT_CANDIDATES",
    "DEM_GAP_LEVEL",
    "DIRECTED_MODES",
    "EmulatorLibrary",
    "LIBRARY_VERSION",
    "MAX_DEM_SPECIMENS",
    "MODEL_PACKINGS",
    "N_BASELINE",
    "N_TRAINING",
    "OVERRULE_SHRINK",
    "RUNOFF_REFINED_SHRINK",
    "Refinement",
    "SECOND_LOOK_LEVEL",
    "SHRINK_BAR",
    "TRAINING_BATCH",
    "TRAINING_SEEDS",
    "VETO_POWER",
    "_dem_runs",
    "_model",
    "_space",
    "arbitrated_candidate",
    "at_range_bound",
    "baseline_label",
    "build_library",
    "calibration_at_bound",
    "calibration_space",
    "check_seeds",
    "clearance_line",
    "closes_enough",
    "confirm",
    "confirm_seeds",
    "dem_check_power",
    "dem_detected",
    "dem_detection",
    "dem_refute",
    "dem_refutes",
    "dem_runoff",
    "dem_settles",
    "dem_veto",
    "design_runs",
    "detection_candidate",
    "detection_limits",
    "diagnose_lab",
    "directed_check",
    "directed_decision",
    "directed_line",
    "directed_seeds",
    "directed_shares",
    "effect_model",
    "effect_runs_overrule",
    "lab_packing_base",
    "last_packing_base",
    "magnitude_at_bound",
    "model_seed_offset",
    "model_space",
    "overlay_plot",
    "overrules",
    "packing_window",
    "refine",
    "refine_seeds",
    "refined_clearance",
    "refuted_verdict",
    "report_markdown",
    "run_training",
    "runoff_line",
    "runoff_rivals",
    "runoff_winner",
    "rupture_rows",
    "second_look_refutes",
    "set_aside_answer",
    "shrink_of",
    "summary_text",
    "training_design",
    "veto_overruled",
    "veto_power",
    "vetoes",
]


def _veto_and_refute(settled: Diagnosis, conf: Confirmation | None, library: EmulatorLibrary):
    """(the check's power, the diagnosis after :func:`cohesion_sa.gap.dem_rules.dem_veto`, whether
    its best candidate is :func:`cohesion_sa.gap.dem_check.at_range_bound`, the diagnosis after
    :func:`cohesion_sa.gap.dem_rules.dem_refute` as well)."""
    power = veto_power(settled, conf) if conf is not None else None
    vetoed = dem_veto(settled, conf, power)
    best = vetoed.best_candidate
    saturated = (conf is not None and best is not None and at_range_bound(
        best, library.candidates[best.name].space, library.baseline.space.names))
    return power, vetoed, saturated, dem_refute(vetoed, conf, saturated)


@dataclasses.dataclass(frozen=True)
class _LabCheck:
    """What every stage of :func:`diagnose_lab` reads and none changes: the lab, the library,
    the candidates tried and where and how the DEM runs go."""

    lab_path: object
    curves: list
    library: EmulatorLibrary
    names: list
    packing_base: int
    seeds: tuple
    seed: int
    store: object
    refine_runs: bool
    directed: str

    @property
    def model_sd(self):
        return self.library.baseline.replicate_sd

    @property
    def refine_kw(self) -> dict:
        return {"model_sd": self.model_sd, "seed": self.seed, "store": self.store}

    def dem_check(self, dx: Diagnosis) -> Confirmation:
        """The DEM check of ``dx`` (:func:`cohesion_sa.gap.dem_check.confirm`: the baseline's and
        its best candidate's runs) on the lab's check packings."""
        return confirm(dx, self.library.config, seeds=self.seeds, model_sd=self.model_sd,
                       seed=self.seed, store=self.store)


@dataclasses.dataclass
class _Rulings:
    """The answer as the DEM rules of :func:`diagnose_lab` hand it on, stage to stage, with each
    rule's record.

    ``emulated`` is the emulators' diagnosis (after a runoff, its winner named); ``settled`` the
    answer the rules so far give; ``first`` what the check's first runs alone decide; ``second``
    the refinement whose fresh runs overturned a "no" of theirs (the second look,
    :func:`cohesion_sa.gap.dem_rules.second_look_refutes`) and ``look`` the last second look
    taken (rule, candidate, refinement); ``conf`` the check the record gives and ``drawn`` the
    one the overlay draws; ``final`` the answer after every rule."""

    emulated: Diagnosis
    grey: object = None  # the arbiter's candidate (arbitrated_candidate)
    trial: Diagnosis | None = None  # the emulated answer with the arbiter's candidate named
    conf: Confirmation | None = None
    drawn: Confirmation | None = None
    runoff: dict | None = None  # the runoff's record (dem_runoff)
    runoff_refined: Refinement | None = None  # its winner's refinement
    detection: dict | None = None  # the detection's record (dem_detection)
    refined_seeds: tuple | None = None  # after a detection: the third block of packings
    arbiter: dict | None = None  # the arbiter's record
    settled: Diagnosis | None = None
    first: Diagnosis | None = None
    second: Refinement | None = None
    look: tuple | None = None
    power: float | None = None  # the check's power to see the emulated gap (veto_power)
    vetoed: Diagnosis | None = None  # the answer after the veto
    saturated: bool = False  # its candidate calibrated at an end of its range
    final: Diagnosis | None = None
    first_check: Diagnosis | None = None  # ``first`` after the veto and the refutation
    refined: Refinement | None = None  # the refinement of the answer after the veto, the
    # refutation and the second looks (the clearance and the shrink bar read it)
    refuted: bool = False
    cleared: dict | None = None  # the refined clearance's record
    overrule: dict | None = None  # the rules the named effect's runs overruled
    short: dict | None = None  # the shrink bar's record
    limits: dict | None = None  # a "no gap"'s detection limits
    aimed_record: dict | None = None  # the directed test's record


def _first_runs(lab: _LabCheck, r: _Rulings) -> None:
    """The DEM check's first runs. An "unexplained" with a supported candidate: the best-ranked
    such candidate in the emulators' grey band (or, without one there, below it; with none
    supported at all, the top-ranked candidate) has its DEM runs go with the baseline's, and
    they decide (:func:`cohesion_sa.gap.dem_rules.arbitrated_candidate`, :func:`_arbiter`)."""
    r.grey = arbitrated_candidate(r.emulated)
    if r.grey is not None:
        r.trial = dataclasses.replace(r.emulated, verdict="explained", best=r.grey.name)
    r.conf = lab.dem_check(r.trial if r.trial is not None else r.emulated)


def _runoff(lab: _LabCheck, r: _Rulings) -> None:
    """An "explained" the emulators cannot tell from other closing candidates: their DEM runs
    decide which is named (:func:`cohesion_sa.gap.runoff.dem_runoff`); every rule after judges
    the winner, whose refinement, run in the runoff, is the one the later rules read."""
    if r.conf is not None and r.trial is None:
        r.emulated, r.conf, r.runoff = dem_runoff(
            r.emulated, r.conf, lab.library.config, seed=lab.seed, store=lab.store,
            model_sd=lab.model_sd, library=lab.library if lab.refine_runs else None)
        if r.runoff is not None:
            r.runoff_refined = r.runoff.pop("refinements", {}).get(r.runoff["winner"])


def _detection(lab: _LabCheck, r: _Rulings) -> None:
    """An emulated "no gap" whose DEM check misses the lab is a gap only if the refined
    baseline's fresh runs miss it too (:func:`cohesion_sa.gap.dem_rules.dem_detection`); the
    gap's candidate (with none supported, the top-ranked one) then has its DEM runs join the
    check and decide, as the arbiter's do, with a second look where they say no."""
    if r.conf is None or not lab.refine_runs or r.trial is not None:
        return
    det = r.detection = dem_detection(r.emulated, r.conf, lab.library, **lab.refine_kw)
    if det is None or not det["detects"]:
        return
    r.settled = r.first = dem_detected(r.emulated)
    # the refined baseline's runs decided that the gap stands: a shrink measured on them
    # would start from runs kept because they missed, so refine() takes a third block
    r.refined_seeds = refine_seeds(tuple(r.conf.seeds) + tuple(det["seeds"]), len(r.conf.seeds))
    top = detection_candidate(r.settled)
    if top is not None:
        # no candidate supported: the top-ranked one's DEM runs are tried all the same
        r.settled = r.first = dataclasses.replace(r.settled, verdict="explained", best=top.name)
        det["unsupported"] = True
    if r.settled.best is None:
        return
    # the baseline's runs come from the store, or are run again without one
    r.conf = lab.dem_check(r.settled)
    det.update(candidate=r.settled.best,
               explains=dem_settles(r.conf.gap_before, r.conf.gap_after, r.conf.p_after))
    if det["explains"]:
        return
    r.first = dataclasses.replace(r.settled, verdict="unexplained", best=None)
    r.look = ("detection", r.settled.best, refine(r.settled, r.conf, lab.library,
                                                  seeds=r.refined_seeds, **lab.refine_kw))
    if _settles(r.look[2]):
        r.second = r.look[2]
    else:
        r.settled = r.first


def _arbiter(lab: _LabCheck, r: _Rulings) -> None:
    """The arbiter's candidate's DEM runs decide its "unexplained"
    (:func:`cohesion_sa.gap.dem_rules.dem_settles`), with a second look where they say no and
    the veto would not take the gap away whatever they showed; where the answer stays
    "unexplained" the record has no gap after (the overlay draws the runs dashed)."""
    if r.trial is None:
        return
    conf, grey = r.conf, r.grey
    r.arbiter = {"candidate": grey.name, "emulated_p": grey.fit.p_value,
                 "unsupported": not grey.supported, "evidence_p": grey.evidence_p,
                 "gap_before": conf.gap_before, "gap_after": conf.gap_after,
                 "p_after": conf.p_after, "level": CLOSE_LEVEL,
                 "explains": dem_settles(conf.gap_before, conf.gap_after, conf.p_after)}
    if r.arbiter["explains"]:
        r.settled = r.first = r.trial
        return
    if lab.refine_runs and dem_veto(r.trial, conf) is r.trial:
        r.look = ("arbiter", grey.name, refine(r.trial, conf, lab.library, **lab.refine_kw))
        if _settles(r.look[2]):
            r.settled, r.second = r.trial, r.look[2]
    if r.second is None:
        r.conf = dataclasses.replace(conf, extended_curves=None, gap_after=None,
                                     p_after=float("nan"), extended_features=None)


def _refinement_of(lab: _LabCheck, r: _Rulings, dx: Diagnosis,
                   seeds=None) -> Refinement | None:
    """``dx``'s refinement (:func:`cohesion_sa.gap.dem_check.refine`): the runoff's, where it
    ran one for the same winner on the default packings."""
    if (r.runoff_refined is not None and seeds is None and dx.verdict == "explained"
            and dx.best == r.runoff["winner"]):
        return r.runoff_refined
    return refine(dx, r.conf, lab.library, seeds=seeds, **lab.refine_kw)


def _veto_refutation_second_look(lab: _LabCheck, r: _Rulings) -> None:
    """The veto and the refutation on the check's runs
    (:func:`cohesion_sa.gap.dem_rules.dem_veto`, :func:`cohesion_sa.gap.dem_rules.dem_refute`);
    a refutation by the first runs is decided by the refined runs (the second look,
    :func:`cohesion_sa.gap.dem_rules.second_look_refutes`), and refined runs that settled the
    arbiter's or the detection's "no" stand against it. Then the answer's refinement."""
    r.power, r.vetoed, r.saturated, d = _veto_and_refute(r.settled, r.conf, lab.library)
    r.first_check = (d if r.first is r.settled
                     else _veto_and_refute(r.first, r.conf, lab.library)[3])
    if d is not r.vetoed and r.second is not None:
        d = r.vetoed
    elif d is not r.vetoed and lab.refine_runs:
        r.look = ("refutation", r.vetoed.best, _refinement_of(lab, r, r.vetoed, r.refined_seeds))
        if r.look[2] is not None and not second_look_refutes(r.look[2]):
            d, r.second = r.vetoed, r.look[2]
    if r.second is not None and d.verdict != "explained":
        r.second = None  # vetoed after the arbiter's or the detection's second look
    r.refined = (r.second if r.second is not None else
                 _refinement_of(lab, r, d, r.refined_seeds)
                 if r.conf is not None and lab.refine_runs else None)
    r.refuted = d is not r.vetoed
    r.final = d


def _clearance_and_overrule(lab: _LabCheck, r: _Rulings) -> None:
    """The refined clearance (:func:`cohesion_sa.gap.dem_rules.refined_clearance`: the refined
    baseline fits, so no gap) and the rules the named effect's own DEM runs overrule
    (:func:`cohesion_sa.gap.dem_rules.effect_runs_overrule`: the veto, the clearance, or both)."""
    conf, cleared = r.conf, refined_clearance(r.final, r.refined, r.detection, r.conf)
    overrule = {"rules": [], "candidate": r.final.best}
    if conf is not None and veto_overruled(r.settled, conf, r.power):
        overrule.update(p_before=conf.p_before, level=CONFIRM_LEVEL, power=r.power)
        overrule["rules"].append("veto")
    if cleared is not None and cleared["overruled"]:
        overrule.update(p_before_refined=cleared["p_before_refined"],
                        gap_before_refined=cleared["gap_before_refined"],
                        level_refined=cleared["level"])
        overrule["rules"].append("refined clearance")
        cleared = None
    if overrule["rules"]:
        overrule.update(rule=" and ".join(overrule["rules"]), gap_before=conf.gap_before,
                        gap_after=conf.gap_after, p_after=conf.p_after, shrink=conf.shrink,
                        bar=OVERRULE_SHRINK)
        r.overrule = overrule
    r.cleared = cleared
    if cleared is not None:
        r.final = dataclasses.replace(r.final, verdict="no_gap", best=None)


def _shrink_bar(lab: _LabCheck, r: _Rulings) -> None:
    """An effect whose DEM runs close less than :data:`cohesion_sa.gap.dem_rules.SHRINK_BAR` of
    the gap, first or refined, is no explanation of it
    (:func:`cohesion_sa.gap.dem_rules.closes_enough`)."""
    d, conf = r.final, r.conf
    refined_shrink = None if r.refined is None else r.refined.shrink
    if (d.verdict == "explained" and conf is not None and conf.gap_after is not None
            and not closes_enough(conf.shrink, refined_shrink)):
        r.short = {"emulated_best": d.best, "shrink": conf.shrink,
                   "shrink_refined": refined_shrink, "bar": SHRINK_BAR}
        r.final = dataclasses.replace(d, best=None, verdict=refuted_verdict(d.baseline.fits,
                                                                             conf.p_before))


def _directed(lab: _LabCheck, r: _Rulings) -> None:
    """What a "no gap" rules out, measured once
    (:func:`cohesion_sa.gap.directed_dem.detection_limits`): the directed test's shares and the
    record's; with ``directed`` "report" or "decide" the DEM test aimed at each candidate
    (:func:`cohesion_sa.gap.directed_dem.directed_check`), and with "decide" the candidate it
    points to decides (:func:`cohesion_sa.gap.directed_dem.directed_decision`; the record's
    confirmation becomes the decision's runs, the one the verdict's rules read kept with the
    decision, which a rescoring re-reads the rules on)."""
    d = r.final
    r.limits = detection_limits(d, lab.library, lab.names) if d.verdict == "no_gap" else None
    if lab.directed == "off" or r.limits is None:
        return
    aimed = directed_check(d, r.conf, lab.library, lab.names, lab.store, limits=r.limits)
    if aimed is None:
        return
    r.aimed_record = aimed.to_dict()
    if len(aimed.seeds) > len(r.conf.seeds):
        # what the check's packings alone would have said (session 30's test), for the record
        from .directed import first_block

        r.aimed_record["check_block"] = first_block(aimed, _judged_lab(d), len(r.conf.seeds))
    if aimed.seen and lab.directed == "decide":
        before = r.conf.to_dict()
        r.final, r.conf, r.aimed_record["decision"] = directed_decision(
            d, r.conf, aimed, lab.library, seed=lab.seed, store=lab.store)
        r.aimed_record["decision"]["confirmation_before"] = before
        r.drawn = r.conf


def _put_records(result: dict, **records) -> None:
    """Each rule's record into ``result`` under its key, in the order given, where the rule
    made one (not None)."""
    result.update({k: v for k, v in records.items() if v is not None})


def _record(lab: _LabCheck, r: _Rulings) -> dict:
    """The diagnosis' JSON record: the final answer and every rule's own entry."""
    d, conf = r.final, r.conf
    used = d.baseline.calibration.mask
    result = {"lab": str(lab.lab_path), "effects_tried": lab.names, **d.to_dict(),
              "packing_base": int(lab.packing_base),
              "features_used": [f for f, m in zip(FEATURES, used, strict=True) if m],
              "fractures_used": bool(used[FEATURES.index(FRACTURE)]),
              "library_level_runs": lab.library.level_runs,
              "library_level_refit": lab.library.level_refit, "directed": lab.directed}
    if r.runoff is not None:
        result["dem_runoff"] = r.runoff
        # the runoff's DEM runs told its runners apart: none is an alternative any more
        ran = {run["candidate"] for run in r.runoff["runs"]}
        result["alternatives"] = [a for a in result["alternatives"] if a not in ran]
    _put_records(result, dem_arbiter=r.arbiter, dem_detection=r.detection,
                 dem_check_power=r.power)
    if r.vetoed is not r.settled:  # what the emulators said (the arbiter's is its own entry)
        result["dem_veto"] = {"emulated_verdict": r.emulated.verdict,
                              "emulated_best": r.emulated.best, "p_before": conf.p_before,
                              "level": CONFIRM_LEVEL, "power": r.power}
    _put_records(result, dem_refined_clearance=r.cleared, dem_overrule=r.overrule,
                 dem_shrink_bar=r.short)
    if r.refuted:
        result["dem_refuted"] = {"emulated_best": r.vetoed.best, "gap_before": conf.gap_before,
                                 "gap_after": conf.gap_after, "p_after": conf.p_after,
                                 "at_range_bound": bool(r.saturated)}
    if r.look is not None and r.look[2] is not None:
        rule, name, ref = r.look
        result["dem_second_look"] = {"rule": rule, "candidate": name,
                                     "overturns": r.second is ref, **ref.to_dict()}
    if conf is not None:
        result["first_check"] = {"verdict": r.first_check.verdict, "best": r.first_check.best}
    if d.verdict == "no_gap":  # the diagnosis the limits were measured on (only a decision
        result["detection_limits"] = r.limits  # of the directed test replaces it, and not so)
    if r.aimed_record is not None:
        result["dem_directed"] = r.aimed_record
    if conf is not None:
        result["dem_confirmation"] = conf.to_dict()
    if r.refined is not None:
        result["dem_refined"] = r.refined.to_dict()
    result["summary"] = summary_text(result)
    return result


def _write_report(out_dir, lab: _LabCheck, r: _Rulings, result: dict) -> None:
    """The overlay, the report and the JSON record in ``out_dir`` (their paths in ``result``)."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    set_aside = set_aside_answer(result, r.emulated, cleared=r.cleared, short=r.short,
                                 arbiter=r.arbiter, detection=r.detection)
    result["overlay_png"] = str(overlay_plot(out / "overlay.png", lab.curves, r.final, r.drawn,
                                             lab.library, set_aside=set_aside,
                                             refined=r.refined, detection=r.detection))
    result["report_md"] = str(out / "report.md")
    (out / "report.md").write_text(report_markdown(result, r.final))
    (out / "diagnosis.json").write_text(json.dumps(result, indent=2, default=float))


def diagnose_lab(lab_path, library: EmulatorLibrary, *, effects: Sequence[str] | None = None,
                 confirm_runs: bool = True, seed: int = 0, out_dir=None,
                 store=None, fractures=None, use_fractures: bool = True,
                 dem_specimens: int | None = None,
                 features: Sequence[str] | None = None, refine_runs: bool = True,
                 directed: str = "decide", packing_base: int | None = None) -> dict:
    """Diagnose one lab file with the library; optionally confirm by DEM (through the run
    ``store`` if given) on ``dem_specimens`` packings per model (None:
    :func:`cohesion_sa.gap.packings.confirm_seeds`, twice the lab's replicates, 6 to 24); write the
    report. The DEM runs take their packings from ``packing_base`` on (None: the lab's own,
    :func:`cohesion_sa.gap.packings.lab_packing_base`; the result's ``packing_base``).

    Where each specimen broke comes from ``fractures`` (a ``replicate,fracture_offset_mm``
    file, :func:`cohesion_sa.gap.synth.read_fractures`) or, when that is None, from
    ``NAME.fractures.csv`` beside the lab file if there is one; ``use_fractures=False`` leaves
    them out (the curves alone). ``features``: judge only these
    (:func:`cohesion_sa.gap.diagnose.diagnose`; default all the lab has). ``refine_runs``
    (with ``confirm_runs``): an "explained" answer's two models are also recalibrated with
    their emulators corrected by the DEM check's runs and run again on fresh packings
    (:func:`cohesion_sa.gap.dem_check.refine`): the refined gap before and after (``dem_refined``);
    and an emulated "no gap" whose DEM check misses the lab is checked so
    (:func:`cohesion_sa.gap.dem_rules.dem_detection`), which can turn it into a gap. Before the
    check's first runs turn a named effect down (the refutation, the arbiter's or the detection's
    "no"), the same refinement of both models decides
    (:func:`cohesion_sa.gap.dem_rules.second_look_refutes`,
    :func:`cohesion_sa.gap.dem_rules.dem_settles` on its runs): ``dem_second_look`` in the result,
    ``first_check`` what the first runs alone decided. False skips all three. ``directed`` (with
    ``confirm_runs``): "report" -- a lab left at "no gap" also gets the DEM test aimed at each
    candidate (:func:`cohesion_sa.gap.directed_dem.directed_check`: the baseline on the packings
    after the check's up to :data:`cohesion_sa.gap.directed.DIRECTED_PACKINGS`, each candidate on
    all), reported as ``dem_directed``, the verdict unchanged; "decide" -- as "report", and where
    the test sees a gap the candidate it points to is run at its calibrated point and decides
    (:func:`cohesion_sa.gap.directed_dem.directed_decision`: "explained" where its runs account for
    the gap, else "unexplained"; the default, as ``cohesion-sa diagnose`` and the blind checks
    run it); "off" -- neither.
    """
    from .synth import read_lab, read_lab_curves

    if directed not in DIRECTED_MODES:
        raise ValueError(f"directed = {directed!r}; allowed: {', '.join(DIRECTED_MODES)}")
    if dem_specimens is not None and (isinstance(dem_specimens, bool) or not isinstance(
            dem_specimens, int | np.integer) or not 2 <= dem_specimens <= MAX_DEM_SPECIMENS):
        raise ValueError(f"dem_specimens = {dem_specimens!r}; allowed: an integer from 2 to "
                         f"{MAX_DEM_SPECIMENS} (packings of the DEM check per model; three "
                         "blocks of them fill the model's packings), or None for twice the "
                         "lab's replicates")
    if fractures is not None and not use_fractures:
        raise ValueError(f"fractures = {str(fractures)!r} with use_fractures=False: give "
                         "the fracture file or leave the positions out, not both")
    if use_fractures:
        curves, offsets = read_lab(lab_path, fractures)
    else:
        curves, offsets = read_lab_curves(lab_path), None
    names = list(library.candidates) if effects is None else list(effects)
    unknown = [n for n in names if n not in library.candidates]
    if unknown:
        raise ValueError(f"effects {', '.join(unknown)} are not in the emulator library; "
                         f"available: {', '.join(library.candidates)}")
    emulated = diagnose(curves, library.baseline, {n: library.candidates[n] for n in names},
                        seed=seed, fractures=offsets, features=features,
                        gap_level=library.gap_level)
    m = len(confirm_seeds(len(curves))) if dem_specimens is None else int(dem_specimens)
    top = last_packing_base(m)
    if packing_base is None:
        packing_base = lab_packing_base(curves, m)
    elif (isinstance(packing_base, bool) or not isinstance(packing_base, int | np.integer)
          or not CHECK_SEED_BASE <= packing_base <= top):
        raise ValueError(f"packing_base = {packing_base!r}; allowed: an integer from "
                         f"{CHECK_SEED_BASE} to {top} (the {packing_window(m)} packings a "
                         f"check of {m} can take, inside the model's {MODEL_PACKINGS[0]}.."
                         f"{MODEL_PACKINGS[1] - 1}: below are the emulators' training "
                         "packings, above the synthetic cases' specimens), or None for the "
                         "lab's own")
    lab = _LabCheck(lab_path=lab_path, curves=curves, library=library,
                    names=names, packing_base=int(packing_base),
                    seeds=check_seeds(m, packing_base), seed=seed, store=store,
                    refine_runs=refine_runs, directed=directed)
    # the DEM rules in the order they act, each reading what the ones before it decided
    # (without the DEM check's runs only the emulated answer's records are made)
    r = _Rulings(emulated=emulated)
    if confirm_runs:
        _first_runs(lab, r)
    _runoff(lab, r)
    r.settled = r.first = r.emulated  # the emulators' answer (a runoff's winner named)
    _detection(lab, r)
    r.drawn = r.conf  # the overlay draws the check's runs as they ran
    for stage in (_arbiter, _veto_refutation_second_look, _clearance_and_overrule,
                  _shrink_bar, _directed):
        stage(lab, r)
    result = _record(lab, r)
    if out_dir is not None:
        _write_report(out_dir, lab, r, result)
    return result
