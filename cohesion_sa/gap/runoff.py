"""The DEM runoff: where the emulators cannot tell the named effect from other closing
candidates, their DEM runs (first and refined) decide which is named (:func:`dem_runoff`).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence

from .dem_check import (
    Confirmation,
    _dem_check,
    _refine_packings,
    _refined_runs,
    _refinement_of,
    shrink_of,
)
from .dem_rules import dem_settles
from .diagnose import AMBIGUITY, CLOSE_LEVEL, CandidateResult, Diagnosis
from .library import EmulatorLibrary


def runoff_rivals(diagnosis: Diagnosis) -> list[CandidateResult]:
    """The candidates an emulated "explained" answer cannot be told from, whose DEM runs go with
    the named one's (:func:`dem_runoff`): every other candidate that, recalibrated, closes the
    gap too (misfit p >= CLOSE_LEVEL) with a likelihood ratio within :data:`AMBIGUITY` of the
    named one's, in the emulators' order. Support is not asked of them: each adds one
    parameter, so a ratio within e^2 of a supported one's is about as much evidence, and the
    evidence p-values just above :data:`EXPLAIN_LEVEL` that leave one unsupported rest on a few
    null draws (blind set 2063, case020: a weak plane at LR 8.5, p 0.012, behind a viscosity
    at LR 9.2, p 0.0095)."""
    best = diagnosis.best_candidate
    if diagnosis.verdict != "explained" or best is None:
        return []
    return [c for c in diagnosis.candidates if c is not best
            and c.fit.p_value >= CLOSE_LEVEL
            and c.likelihood_ratio >= best.likelihood_ratio - AMBIGUITY]


RUNOFF_REFINED_SHRINK = 0.5
"""In the refined runoff (:func:`runoff_winner`) a runner's DEM-refined runs name it only where
they close at least this share of the refined baseline's gap (and settle it,
:func:`cohesion_sa.gap.dem_rules.dem_settles`). Why refined: each runner's first runs stand at the
point its emulator chose, and where that emulator is off there a right effect misses the lab by the
emulator's error while an imitator's runs may not; refined (its emulator conditioned on those runs,
recalibrated, run on fresh packings) each is judged at the point its own DEM runs favour. Why a
half: an imitator's refined runs can settle a gap they close only partly. Seen on the fourteen
runoffs of the stored blind sets 2063 (replayed) - 2067 and 2070 (docs/results/blind_check_s27/
refined_runoff_probe.jsonl, docs/results/blind_check_s28/refined_runoff_probe_2070.jsonl; the
refined shrink of each runner against the one refined baseline): the right effects that the
first runs had named wrong closed 100 %, 53 % and 100 % of the refined gap (three weak planes,
2065 case022, 2067 case007, 2070 case009), the right ones kept 66 - 100 %; the one imitator
whose refined runs settled (2066 case011 removed: viscosity for a weak plane, p 0.10) closed
28 %, and the wrong rivals next to a right answer 12 - 40 %. On these fourteen: top-1 +3, no
"unexplained when removed" lost; without the bar the imitator takes the name (-1). The margin
is thin at the bar (2067 case007: the weak plane 53 % against viscosity's 49.5 %). On the fresh
sets after the rule (session 29): 2070 case009's weak plane named (its refined runs 100 %, p
0.83, against viscosity's 40 %), 2072 case019's residual (100 %, p 0.77, against the Weibull's
41 %), and one right answer lost: 2072 case023, a viscosity whose refined runs moved away
(-35 %, p 0.0015) while the weak plane's closed 69 % (p 0.26) -- the first runs had named
viscosity (p 0.056 against 0.013). +2 / -1 there; a higher bar (0.75) would have kept that
one and lost 2067 case007: not chosen on the set it would be tuned to. 2074 case009 then
showed the refined runs alone ranking two eligible runners by a hair (a viscosity lost to the
weak plane, 0.46 against 0.47): the ranking among the eligible takes both blocks of runs since
(:func:`runoff_winner`), which names it and changes no other of the seventeen runoffs."""


def _nearness(r: dict, block: str = "") -> tuple[float, float]:
    """A runoff runner's sort key on one block of its runs (``block`` "" for the check's,
    "refined_" for the refined ones): its gap after, then the larger p first."""
    return r[f"{block}gap_after"], -r[f"{block}p_after"]


def runoff_winner(runs: Sequence[dict], gap_before: float,
                  refined_gap_before: float | None = None) -> tuple[str, str]:
    """The runoff's answer from its runners' DEM figures, ``runs`` in the emulators' order with
    the named one first (each a dict of ``candidate``, ``gap_after``, ``p_after`` and, where
    refined, ``refined_gap_after`` and ``refined_p_after``): ``(winner, decided_by)``.

    Refined first: among the runners whose refined runs settle the refined baseline's gap
    (``refined_gap_before``; :func:`cohesion_sa.gap.dem_rules.dem_settles`) and close at least
    :data:`RUNOFF_REFINED_SHRINK` of it, the nearest by both blocks of its runs (the smallest
    sum of its first and refined gaps after, the larger sum of their p on a tie) takes the
    name, ``decided_by`` "refined": the refined runs say who may take it, and two independent
    blocks of DEM runs say more than the second alone where refined runs come out alike (blind
    set 2074 case009, a viscosity: refined 0.47 against the weak plane's 0.46, first runs 0.35
    against 0.74). Without such a runner the
    check's first runs decide (``decided_by`` "check"): the nearest of the named one and the
    rivals whose runs settle the check's gap (``gap_before``), so the named one stays unless a
    rival's runs fit the lab and come nearer. ``min`` keeps the first of equals: the emulators'
    order breaks an exact tie."""
    def shrinks_enough(r):
        return (r.get("refined_gap_after") is not None and refined_gap_before is not None
                and dem_settles(refined_gap_before, r["refined_gap_after"],
                                r["refined_p_after"])
                and shrink_of(refined_gap_before, r["refined_gap_after"])
                >= RUNOFF_REFINED_SHRINK)

    refined = [r for r in runs if shrinks_enough(r)]
    if refined:
        win = min(refined, key=lambda r: (r["gap_after"] + r["refined_gap_after"],
                                          -(r["p_after"] + r["refined_p_after"])))
        return win["candidate"], "refined"
    eligible = [runs[0], *(r for r in runs[1:]
                           if dem_settles(gap_before, r["gap_after"], r["p_after"]))]
    win = min(eligible, key=_nearness)
    return win["candidate"], "check"


def dem_runoff(diagnosis: Diagnosis, confirmation: Confirmation, config: str, *,
               model_sd=None, seed: int = 0, store=None,
               library: EmulatorLibrary | None = None):
    """Where the emulators cannot tell the named effect from others (:func:`runoff_rivals`),
    their DEM runs decide: each rival runs at its own calibrated point on the check's packings (the
    named one's and the baseline's runs are the check's). With the ``library`` given (the refined
    runoff, session 29) every runner is then refined as :func:`cohesion_sa.gap.dem_check.refine`
    refines a named effect -- its emulator corrected by its check runs, recalibrated, run on the
    refined packings beside the one refined baseline -- and a runner whose refined runs settle the
    gap and close at least :data:`RUNOFF_REFINED_SHRINK` of it takes the name, the nearest such one;
    without one (or without the library) the check's first runs decide: a rival takes the name only
    where its runs also settle the gap by the arbiter's rule
    (:func:`cohesion_sa.gap.dem_rules.dem_settles`: they fit the lab at the closing level and are
    nearer to it than the baseline's) and come nearest; otherwise the named one stays, for the DEM
    rules that follow to judge (:func:`runoff_winner`). The likelihood ratios of near-tied
    candidates differ by what the emulators' error moves (an excess error of ~0.5 replicate sd per
    feature, ``studies/emulator_holdout.py``), the runs of the real model do not: on the six
    in-library labs of blind sets 2059 - 2063 with such a tie, the true effect's runs were the
    nearer every time, three of them behind a wrong name, two of those three fitting the lab (p
    0.75, 0.09); where the true effect was left out, once an imitator's runs were the nearer at p
    0.029, short of settling, and the lab stayed "unexplained" (docs/STATUS.md, #6 session 26). The
    first runs alone lost right answers where the right effect's emulator was off at its point
    (three weak planes in fourteen runoffs, :data:`RUNOFF_REFINED_SHRINK`).

    Returns ``(diagnosis, confirmation, record)``: unchanged with ``record`` None where there is no
    rival, else with the winner named and the confirmation's "after" its runs; ``record`` lists
    every runner's DEM gap after and p (``runs``, with the refined figures where refined), the
    ``emulated_best``, the ``winner``, ``decided_by`` ("refined" or "check") and the refined
    baseline's gap and p; the winner's :class:`cohesion_sa.gap.dem_check.Refinement` (not
    serialised) is ``record["refinements"][winner]`` for the later rules to reuse."""
    rivals = runoff_rivals(diagnosis)
    if confirmation is None or not rivals or confirmation.gap_after is None:
        return diagnosis, confirmation, None
    best = diagnosis.best_candidate
    lab, base = diagnosis.lab, diagnosis.baseline.calibration
    runs = [{"candidate": best.name, "likelihood_ratio": best.likelihood_ratio,
             "gap_after": confirmation.gap_after, "p_after": confirmation.p_after}]
    checked = {best.name: (confirmation.extended_curves, confirmation.extended_features)}
    for c in rivals:
        curves, after, F, p = _dem_check(config, c.name, c.calibration.params,
                                         confirmation.seeds, lab, base, model_sd, seed, store)
        runs.append({"candidate": c.name, "likelihood_ratio": c.likelihood_ratio,
                     "gap_after": after, "p_after": p})
        checked[c.name] = (curves, F)
    record = {"emulated_best": best.name, "runs": runs, "margin": AMBIGUITY}
    refinements = {}
    if library is not None and confirmation.baseline_features is not None:
        seeds = _refine_packings(confirmation, None)
        refined_baseline = _refined_runs(library, None, base, confirmation.baseline_features,
                                         seeds, lab, base, model_sd, seed, store)
        for c, r in zip([best, *rivals], runs, strict=True):
            ref = _refinement_of(library, c, checked[c.name][1], seeds, lab, base,
                                 refined_baseline, model_sd, seed, store)
            refinements[c.name] = ref
            r.update(refined_gap_after=ref.gap_after, refined_p_after=ref.p_after,
                     refined_shrink=ref.shrink)
        record.update(refined_gap_before=refined_baseline[2],
                      refined_p_before=refined_baseline[3],
                      refined_seeds=list(seeds), refined_bar=RUNOFF_REFINED_SHRINK)
    winner, decided_by = runoff_winner(runs, confirmation.gap_before,
                                       record.get("refined_gap_before"))
    record.update(winner=winner, decided_by=decided_by,
                  nearest=min(runs, key=_nearness)["candidate"])
    if refinements:
        record["refined_nearest"] = min(
            runs, key=lambda r: _nearness(r, "refined_"))["candidate"]
        record["refinements"] = {winner: refinements[winner]}
    if winner == best.name:
        return diagnosis, confirmation, record
    win = next(r for r in runs if r["candidate"] == winner)
    curves, F = checked[winner]
    return (dataclasses.replace(diagnosis, best=winner),
            dataclasses.replace(confirmation, extended_curves=curves,
                                gap_after=win["gap_after"], p_after=win["p_after"],
                                extended_features=F),
            record)
