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
    model_seed_offset,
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
    "effect_runs_overrule",
    "lab_packing_base",
    "last_packing_base",
    "magnitude_at_bound",
    "model_seed_offset",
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


def diagnose_lab(lab_path, library: EmulatorLibrary, *, effects: Sequence[str] | None = None,
                 confirm_runs: bool = True, seed: int = 0, out_dir=None,
                 store=None, fractures=None, use_fractures: bool = True,
                 dem_specimens: int | None = None,
                 features: Sequence[str] | None = None, refine_runs: bool = True,
                 directed: str = "off", packing_base: int | None = None) -> dict:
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
    the gap, else "unexplained"); "off" (the default) -- neither.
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
    seeds = check_seeds(m, packing_base)
    # an "unexplained" with a supported candidate: the best-ranked such candidate in the
    # emulators' grey band (or, without one there, below it; with none supported at all, the
    # top-ranked candidate) has its DEM runs go with the baseline's, and they decide
    # (arbitrated_candidate, dem_settles)
    grey = arbitrated_candidate(emulated) if confirm_runs else None
    trial = (None if grey is None else
             dataclasses.replace(emulated, verdict="explained", best=grey.name))
    conf = (confirm(trial if trial is not None else emulated, library.config, seeds=seeds,
                    model_sd=library.baseline.replicate_sd, seed=seed, store=store)
            if confirm_runs else None)
    refine_kw = {"model_sd": library.baseline.replicate_sd, "seed": seed, "store": store}
    # an "explained" the emulators cannot tell from other closing candidates: their DEM runs
    # decide which is named (dem_runoff); everything after judges the winner
    runoff, runoff_refined = None, None
    if conf is not None and trial is None:
        emulated, conf, runoff = dem_runoff(emulated, conf, library.config, seed=seed,
                                            store=store,
                                            model_sd=library.baseline.replicate_sd,
                                            library=library if refine_runs else None)
        if runoff is not None:
            # the winner's refinement, run in the runoff, is the one the later rules read
            runoff_refined = runoff.pop("refinements", {}).get(runoff["winner"])
    # ``first``: what the check's first runs alone decide; ``second``: the refinement whose
    # fresh runs overturned a "no" of theirs (the second look, second_look_refutes)
    arbiter, settled, first, second, look = None, emulated, emulated, None, None
    detection = (dem_detection(emulated, conf, library, **refine_kw)
                 if conf is not None and refine_runs and trial is None else None)
    refined_seeds = None
    if detection is not None and detection["detects"]:
        settled = first = dem_detected(emulated)
        # the refined baseline's runs decided that the gap stands: a shrink measured on them
        # would start from runs kept because they missed, so refine() takes a third block
        refined_seeds = refine_seeds(tuple(conf.seeds) + tuple(detection["seeds"]),
                                     len(conf.seeds))
        top = detection_candidate(settled)
        if top is not None:
            # no candidate supported: the top-ranked one's DEM runs are tried all the same
            settled = first = dataclasses.replace(settled, verdict="explained", best=top.name)
            detection["unsupported"] = True
        if settled.best is not None:
            # the candidate's DEM runs join the check (the baseline's come from the store, or
            # are run again without one) and decide, as the arbiter's do (dem_settles)
            conf = confirm(settled, library.config, seeds=seeds,
                           model_sd=library.baseline.replicate_sd, seed=seed, store=store)
            detection.update(candidate=settled.best, explains=dem_settles(
                conf.gap_before, conf.gap_after, conf.p_after))
            if not detection["explains"]:
                first = dataclasses.replace(settled, verdict="unexplained", best=None)
                look = ("detection", settled.best, refine(settled, conf, library,
                                                          seeds=refined_seeds, **refine_kw))
                if _settles(look[2]):
                    second = look[2]
                else:
                    settled = first
    drawn = conf
    if trial is not None:
        arbiter = {"candidate": grey.name, "emulated_p": grey.fit.p_value,
                   "unsupported": not grey.supported, "evidence_p": grey.evidence_p,
                   "gap_before": conf.gap_before, "gap_after": conf.gap_after,
                   "p_after": conf.p_after, "level": CLOSE_LEVEL,
                   "explains": dem_settles(conf.gap_before, conf.gap_after, conf.p_after)}
        if arbiter["explains"]:
            settled = first = trial
        else:
            # no second look where the veto takes the gap away whatever the candidate's runs
            if refine_runs and dem_veto(trial, conf) is trial:
                look = ("arbiter", grey.name, refine(trial, conf, library, **refine_kw))
                if _settles(look[2]):
                    settled, second = trial, look[2]
            if second is None:
                # the verdict stays "unexplained": no gap after to report, the runs drawn dashed
                conf = dataclasses.replace(conf, extended_curves=None, gap_after=None,
                                           p_after=float("nan"), extended_features=None)
    def refined_of(dx: Diagnosis, seeds=None) -> Refinement | None:
        if (runoff_refined is not None and seeds is None and dx.verdict == "explained"
                and dx.best == runoff["winner"]):
            return runoff_refined
        return refine(dx, conf, library, seeds=seeds, **refine_kw)

    power, vetoed, saturated, d = _veto_and_refute(settled, conf, library)
    first_d = d if first is settled else _veto_and_refute(first, conf, library)[3]
    if d is not vetoed and second is not None:
        d = vetoed  # refined runs that settled the arbiter's or the detection's "no" fit the lab
    elif d is not vetoed and refine_runs:
        # refuted by the check's first runs: the refined runs decide (second_look_refutes)
        look = ("refutation", vetoed.best, refined_of(vetoed, refined_seeds))
        if look[2] is not None and not second_look_refutes(look[2]):
            d, second = vetoed, look[2]
    if second is not None and d.verdict != "explained":
        second = None  # vetoed after the arbiter's or the detection's second look
    refined = (second if second is not None else
               refined_of(d, refined_seeds) if conf is not None and refine_runs else None)
    refuted = d is not vetoed
    cleared = refined_clearance(d, refined, detection, conf)
    # the rules the named effect's DEM runs overruled (effect_runs_overrule): the veto, the
    # refined clearance, or both
    overrule = {"rules": [], "candidate": d.best}
    if conf is not None and veto_overruled(settled, conf, power):
        overrule.update(p_before=conf.p_before, level=CONFIRM_LEVEL, power=power)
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
    else:
        overrule = None
    if cleared is not None:
        d = dataclasses.replace(d, verdict="no_gap", best=None)
    # an effect whose DEM runs close less than SHRINK_BAR of the gap, first or refined, is no
    # explanation of it (closes_enough)
    short = None
    refined_shrink = None if refined is None else refined.shrink
    if (d.verdict == "explained" and conf is not None and conf.gap_after is not None
            and not closes_enough(conf.shrink, refined_shrink)):
        short = {"emulated_best": d.best, "shrink": conf.shrink,
                 "shrink_refined": refined_shrink, "bar": SHRINK_BAR}
        d = dataclasses.replace(d, best=None, verdict=refuted_verdict(d.baseline.fits,
                                                                       conf.p_before))
    # what a "no gap" rules out, measured once: the directed test's shares and the record's
    limits = detection_limits(d, library, names) if d.verdict == "no_gap" else None
    aimed = (directed_check(d, conf, library, names, store, limits=limits)
             if directed != "off" and limits is not None else None)
    aimed_record = None if aimed is None else aimed.to_dict()
    if aimed is not None and len(aimed.seeds) > len(conf.seeds):
        # what the check's packings alone would have said (session 30's test), for the record
        from .directed import first_block

        aimed_record["check_block"] = first_block(aimed, _judged_lab(d), len(conf.seeds))
    if aimed is not None and aimed.seen and directed == "decide":
        # the record's confirmation becomes the decision's runs; the one the verdict's rules
        # read is kept with the decision (a rescoring re-reads the rules on it)
        before = conf.to_dict()
        d, conf, aimed_record["decision"] = directed_decision(d, conf, aimed, library,
                                                              seed=seed, store=store)
        aimed_record["decision"]["confirmation_before"] = before
        drawn = conf
    used = d.baseline.calibration.mask
    result = {"lab": str(lab_path), "effects_tried": names, **d.to_dict(),
              "packing_base": int(packing_base),
              "features_used": [f for f, m in zip(FEATURES, used, strict=True) if m],
              "fractures_used": bool(used[FEATURES.index(FRACTURE)]),
              "library_level_runs": library.level_runs,
              "library_level_refit": library.level_refit}
    if runoff is not None:
        result["dem_runoff"] = runoff
        # the runoff's DEM runs told its runners apart: none is an alternative any more
        ran = {r["candidate"] for r in runoff["runs"]}
        result["alternatives"] = [a for a in result["alternatives"] if a not in ran]
    if arbiter is not None:
        result["dem_arbiter"] = arbiter
    if detection is not None:
        result["dem_detection"] = detection
    if power is not None:
        result["dem_check_power"] = power
    if vetoed is not settled:  # what the emulators said (the arbiter's answer is its own entry)
        result["dem_veto"] = {"emulated_verdict": emulated.verdict, "emulated_best": emulated.best,
                              "p_before": conf.p_before, "level": CONFIRM_LEVEL,
                              "power": power}
    if cleared is not None:
        result["dem_refined_clearance"] = cleared
    if overrule is not None:
        result["dem_overrule"] = overrule
    if short is not None:
        result["dem_shrink_bar"] = short
    if refuted:
        result["dem_refuted"] = {"emulated_best": vetoed.best, "gap_before": conf.gap_before,
                                 "gap_after": conf.gap_after, "p_after": conf.p_after,
                                 "at_range_bound": bool(saturated)}
    if look is not None and look[2] is not None:
        rule, name, ref = look
        result["dem_second_look"] = {"rule": rule, "candidate": name,
                                     "overturns": second is ref, **ref.to_dict()}
    if conf is not None:
        result["first_check"] = {"verdict": first_d.verdict, "best": first_d.best}
    if d.verdict == "no_gap":  # the diagnosis the limits were measured on (only a decision
        result["detection_limits"] = limits  # of the directed test replaces it, and not so)
    if aimed_record is not None:
        result["dem_directed"] = aimed_record

    if conf is not None:
        result["dem_confirmation"] = conf.to_dict()
    if refined is not None:
        result["dem_refined"] = refined.to_dict()
    result["summary"] = summary_text(result)
    if out_dir is not None:
        out = Path(out_dir)
        out.mkdir(parents=True, exist_ok=True)
        set_aside = set_aside_answer(result, emulated, cleared=cleared, short=short,
                                     arbiter=arbiter, detection=detection)
        result["overlay_png"] = str(overlay_plot(out / "overlay.png", curves, d, drawn, library,
                                                 set_aside=set_aside, refined=refined,
                                                 detection=detection))
        result["report_md"] = str(out / "report.md")
        (out / "report.md").write_text(report_markdown(result, d))
        (out / "diagnosis.json").write_text(json.dumps(result, indent=2, default=float))
    return result
