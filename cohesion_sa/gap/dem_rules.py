"""The rules by which the DEM runs judge the emulators' answer (:mod:`cohesion_sa.gap.pipeline`
applies them in order): the veto (:func:`dem_veto`), the refutation (:func:`dem_refute`) and its
second look (:func:`second_look_refutes`), the arbiter (:func:`arbitrated_candidate`,
:func:`dem_settles`), the detection of a gap the emulators missed (:func:`dem_detection`), the
refined clearance (:func:`refined_clearance`), the named effect's runs overruling those
(:func:`effect_runs_overrule`) and the shrink bar (:func:`closes_enough`).
"""

from __future__ import annotations

import dataclasses

import numpy as np

from .dem_check import CONFIRM_LEVEL, Confirmation, Refinement, _refined_runs, shrink_of
from .diagnose import CLOSE_LEVEL, EXPLAIN_LEVEL, GAP_LEVEL, CandidateResult, Diagnosis, decide
from .library import EmulatorLibrary
from .packings import refine_seeds
from .refine import correction_of

SECOND_LOOK_LEVEL = CLOSE_LEVEL
"""The refined runs of a refuted effect overturn the refutation when they fit the lab at this
level (:func:`second_look_refutes`). It was the gap level, 0.01, to session 25: a lower bar than
the arbiter's because the emulators had named the effect. On the blind sets since the second
look (sessions 17 - 26; each library's diagnosis of a lab counted once) nine refutations were
overturned at refined p in [0.01, 0.05): one a right answer (a Weibull, p 0.034), eight a wrong
name -- two weak planes named viscosity (p 0.015, 0.021) and six imitators of an effect left
out (a residual cohesion for a viscosity three times, a viscosity for a weak plane twice, a
Weibull for a weak plane once; p 0.015 - 0.048); the five other right answers overturned at
p 0.32 - 0.94 (docs/STATUS.md, #6 session 26). So the closing level, as for a candidate's own
emulated fit."""


def second_look_refutes(refinement: Refinement) -> bool:
    """Whether a refutation by the check's first runs (:func:`dem_refutes`) stands after the
    second look: the named effect and the baseline recalibrated with their emulators corrected
    by those runs (:func:`cohesion_sa.gap.dem_check.refine`) and run on fresh packings, the effect's
    runs still miss the lab at :data:`SECOND_LOOK_LEVEL`. To overturn a refutation its refined runs
    must fit the lab as a closing candidate must: the arbiter's bar (:func:`dem_settles`) less its
    "nearer than the baseline's" (the emulators had named this effect), and a higher one than the
    first refutation's, which lets an interior candidate whose runs miss stand where it shrinks the
    gap. :func:`cohesion_sa.gap.pipeline.diagnose_lab` asks it, and :func:`dem_settles`
    on the refined runs for the arbiter's and the detection's "no" (the second look): the first
    runs judge each model at the point its emulator chose, and where that emulator is off there
    a right effect misses the lab by the emulator's error (seen in session 15's four blind
    sets: six right answers lost so, Weibull, compliance and viscosity, each at an
    emulator-sized miss). ``extended_at_bound`` is reported, not read: a refined magnitude
    still at its range's end whose runs fit is an answer, not a saturated miss."""
    return not bool(refinement.p_after >= SECOND_LOOK_LEVEL)


DEM_GAP_LEVEL = 0.05
"""A gap the emulators did not see stands when the DEM runs of the calibrated baseline miss the
lab at this level and so do those of its DEM-refined calibration on fresh packings
(:func:`dem_detection`). The refined runs guard against the emulators' calibration error, which
alone makes the first runs miss (seen: effect-free labs at DEM p 0.0003 - 0.005). Seen on the
blind checks 2036 - 2044 (nine sets, 144 in-library and 72 effect-free cases) before the rule:
of the emulated "no gap" answers, 8 of 39 in-library cases had DEM p < 0.05 at the emulated
calibration, 1 of 69 effect-free ones. A detected answer whose candidate is later refuted stays
a gap ("unexplained", :func:`refuted_verdict`) because this level lies below the veto's
:data:`cohesion_sa.gap.dem_check.CONFIRM_LEVEL`: the DEM check that found it also confirms it."""


def dem_detection(diagnosis: Diagnosis, confirmation: Confirmation, library: EmulatorLibrary, *,
                  model_sd=None, seed: int = 0, store=None) -> dict | None:
    """For an emulated "no gap" whose DEM check misses the lab (p_before < DEM_GAP_LEVEL): the
    baseline recalibrated with its emulator corrected by those runs
    (:func:`cohesion_sa.gap.refine.refined_calibration`) and run on
    :func:`cohesion_sa.gap.packings.refine_seeds`
    packings; ``detects`` when these miss the lab too. None where the rule does not apply."""
    if (diagnosis.verdict != "no_gap" or confirmation.baseline_features is None
            or not bool(confirmation.p_before < DEM_GAP_LEVEL)):
        return None
    seeds = refine_seeds(confirmation.seeds)
    base = diagnosis.baseline.calibration
    cal, _, gap, p = _refined_runs(library, None, base, confirmation.baseline_features,
                                   seeds, diagnosis.lab, base, model_sd, seed, store)
    return {"p_before": confirmation.p_before, "seeds": list(seeds),
            "refined_params": cal.params, "correction": correction_of(library.baseline),
            "gap_refined": gap, "p_refined": p, "level": DEM_GAP_LEVEL,
            "detects": bool(p < DEM_GAP_LEVEL)}


def detection_candidate(detected: Diagnosis) -> CandidateResult | None:
    """The candidate whose DEM runs are tried for a gap only the DEM saw (:func:`dem_detected`)
    where no candidate is supported there: the top-ranked one (by likelihood ratio); None
    without candidates, where ``detected`` names one already, or where a candidate is supported
    that does not close (the rule was measured on labs with none supported). The emulators
    fitted the lab with the baseline, so no candidate's likelihood ratio can rise far above its
    null's:
    their support, asked at :data:`cohesion_sa.gap.diagnose.EXPLAIN_LEVEL`, is what these gaps
    rarely have (the right weak planes of blind set 2068 case017 and case020: evidence p 0.21
    and 0.018), and the DEM runs decide as for a supported one (:func:`dem_settles`, with the
    second look). Seen on the fresh sets 2068 - 2070 before the rule, every DEM-detected gap
    left "unexplained" without a supported candidate, its top-ranked candidate run so
    (docs/results/blind_check_s29/detection_top_probe.py, .jsonl): both right weak planes
    settle (DEM p 0.14 and 0.076, refined 0.69 and 0.83), both imitators of their removed twins
    miss (a residual cohesion and a viscosity: p 0.0002 and 0.010, refined 0.0045 and 0.011);
    an effect-free lab whose baseline the detection had kept missing (2069 case021, a false
    alarm "unexplained" either way) gets viscosity named (p 0.15). Fresh set 2071 replayed
    with the rule: its one such lab, a removed twin, had the Weibull tried, whose runs missed
    (refined p 0.00075): "unexplained" kept. Few labs."""
    if (detected.best is not None or not detected.candidates
            or any(c.supported for c in detected.candidates)):
        return None
    return detected.candidates[0]


def dem_detected(diagnosis: Diagnosis) -> Diagnosis:
    """The diagnosis re-decided as where the baseline misses the lab (the DEM's finding,
    :func:`dem_detection`): the candidates counted as supported at the closed-testing level
    :data:`cohesion_sa.gap.diagnose.EXPLAIN_LEVEL`, as after an emulated gap (the global test
    came first, here the DEM's); "explained" by a supported candidate that closes the gap,
    else "unexplained". The emulators saw no gap, so their "closes" says little: the
    candidate's DEM runs then decide (:func:`dem_settles`, in
    :func:`cohesion_sa.gap.pipeline.diagnose_lab`)."""
    cands = [dataclasses.replace(c, level=EXPLAIN_LEVEL) for c in diagnosis.candidates]
    verdict, best = decide(False, [(c.name, c.supported, c.fit.p_value) for c in cands])
    return dataclasses.replace(diagnosis, verdict=verdict, best=best, candidates=cands)


VETO_POWER = 0.9
"""The veto needs a DEM check that could have seen the gap: its power to find the emulated gap
at :data:`cohesion_sa.gap.dem_check.CONFIRM_LEVEL` (:func:`dem_check_power`) must be at least this
(the power the detection limits use, :data:`cohesion_sa.gap.identifiability.POWER`). A check that
would miss a real gap of that size half the time says nothing when it misses this one. Seen on the
session-12 blind checks (five sets, K = 20, 10, 5, 10, 5; 160 diagnoses): the veto fired 8
times, all at K = 5 (m = 10), all on cases with a true effect (emulated gaps 0.51 - 0.68,
DEM check power 0.51 - 0.76), none on the 40 effect-free cases."""


def dem_check_power(gap: float, k: int, m: int, p: int, level: float = CONFIRM_LEVEL) -> float:
    """Power of the DEM check (:func:`cohesion_sa.gap.calibrate.two_sample_p_value`) to find,
    at ``level``, a gap of ``gap`` replicate sd per feature (:func:`cohesion_sa.gap.diagnose.
    gap_size`) on ``p`` features between ``k`` lab replicates and ``m`` DEM specimens: its T²
    taken as noncentral chi² with p degrees of freedom and noncentrality p gap² / (1/k + 1/m).
    The real test re-estimates the covariance from the few replicates, so its own power is
    lower: the approximation errs towards letting the veto act."""
    from scipy.stats import chi2, ncx2

    if not (k >= 1 and m >= 1 and p >= 1) or not np.isfinite(gap) or gap < 0:
        raise ValueError(f"dem_check_power: gap = {gap!r}, k = {k!r}, m = {m!r}, p = {p!r}; "
                         "need gap >= 0 and k, m, p >= 1")
    lam = p * float(gap) ** 2 / (1.0 / k + 1.0 / m)
    return float(ncx2.sf(chi2.ppf(1.0 - level, p), p, lam)) if lam > 0 else float(level)


def vetoes(verdict: str, baseline_fits: bool, p_before, level: float = CONFIRM_LEVEL, *,
           power: float) -> bool:
    """The veto rule: a gap verdict that rests on the baseline's emulated misfit (the baseline
    does not fit) falls when the DEM check's p-value is at least ``level`` and the check had
    the ``power`` (:func:`dem_check_power`) to see that gap (:data:`VETO_POWER`)."""
    return (verdict != "no_gap" and not baseline_fits and p_before is not None
            and p_before >= level and power >= VETO_POWER)


def veto_power(diagnosis: Diagnosis, confirmation: Confirmation,
               level: float = CONFIRM_LEVEL) -> float:
    """:func:`dem_check_power` of this DEM check for the diagnosis' emulated gap."""
    return dem_check_power(diagnosis.gap_before, diagnosis.lab.k, len(confirmation.seeds),
                           int(diagnosis.baseline.calibration.mask.sum()), level)


OVERRULE_SHRINK = 0.5
"""The named effect's DEM runs overrule the veto and the refined clearance
(:func:`effect_runs_overrule`) where they fit the lab and close at least this share of the
DEM baseline's gap."""


def effect_runs_overrule(diagnosis: Diagnosis, confirmation: Confirmation | None) -> bool:
    """Whether an "explained" answer's own DEM runs stand against the rules that take its gap
    away because the baseline's DEM runs fit the lab (:func:`dem_veto`, and
    :func:`refined_clearance` for the refined baseline): the named effect's check runs fit the
    lab at the closing level, nearer than the baseline's (:func:`dem_settles`), and close at
    least :data:`OVERRULE_SHRINK` of the DEM baseline's gap. Those rules read "the baseline's
    runs do not miss the lab" as "no gap"; with K = 5 replicates a real gap of half a
    replicate sd often does not reach p < 0.1, while the effect that makes it, run, removes it.
    Seen on the stored blind sets 2049 - 2071 (sessions 16 - 29; each lab once, its newest
    diagnosis): seven in-library labs whose right effect was named and then taken away, its
    runs closing the DEM gap (2050 case022 viscosity 0.48 -> 0.10, p 0.41; 2062 case018 weak
    plane 1.24 -> 0.16, p 0.51, cleared; 2068 case002 viscosity 0.48 -> 0.00, p 0.58; 2069
    case023 0.45 -> 0.18, p 0.50; 2070 case015 0.23 -> 0.00, p 0.67, cleared; 2071 case010
    0.30 -> 0.00, p 0.72, cleared; 2071 case018 0.61 -> 0.00, p 0.93), and no effect-free lab
    named and then taken away at all; an imitator of a removed effect would be named in two
    removed twins (2049 case005, 2071 case010: weak planes for a viscosity), whose "no gap"
    was no right answer either. The risk is where the rules were built: in the early sets
    (2028 - 2034, other libraries) two of the four effect-free labs named and then vetoed had
    the named effect's runs closing a DEM gap of ~0.4 (2029 case010, 2032 case010). Replayed
    on the fresh sets 2068 - 2072 (docs/results/blind_check_s29/overrule_replay_*.jsonl): five
    viscosity labs named right that were "no gap" (2068 case002, 2069 case023, 2070 case015,
    2071 case010 and case018), one removed twin named residual instead of "no gap" (2071
    case010), nothing else moved; fresh set 2073 run with it: one more (case014, a viscosity
    whose refined baseline fitted at p >= 0.1), no effect-free lab named (docs/STATUS.md, #6
    session 29)."""
    if (confirmation is None or diagnosis.verdict != "explained"
            or confirmation.gap_after is None):
        return False
    return overrules(confirmation.gap_before, confirmation.gap_after, confirmation.p_after)


def overrules(gap_before, gap_after, p_after) -> bool:
    """:func:`effect_runs_overrule`'s test on the DEM check's figures: the named effect's runs
    settle the gap (:func:`dem_settles`) and close at least :data:`OVERRULE_SHRINK` of it."""
    return (gap_before is not None and dem_settles(gap_before, gap_after, p_after)
            and bool(shrink_of(gap_before, gap_after) >= OVERRULE_SHRINK))


def dem_veto(diagnosis: Diagnosis, confirmation: Confirmation | None,
             power: float | None = None) -> Diagnosis:
    """The diagnosis after the DEM check: a gap that rests on the baseline's emulated misfit
    becomes "no_gap" when the DEM runs of the calibrated baseline do not confirm it
    (:data:`cohesion_sa.gap.dem_check.CONFIRM_LEVEL`) though they could have (:data:`VETO_POWER`;
    ``power`` the check's, :func:`veto_power` if None), unless the named effect's own runs overrule
    it (:func:`effect_runs_overrule`). A candidate supported while the baseline fits (strong
    evidence, :data:`cohesion_sa.gap.diagnose.EVIDENCE_LEVEL`) is not judged by this check."""
    if confirmation is None:
        return diagnosis
    if power is None:
        power = veto_power(diagnosis, confirmation)
    if (not vetoes(diagnosis.verdict, diagnosis.baseline.fits, confirmation.p_before,
                   power=power) or effect_runs_overrule(diagnosis, confirmation)):
        return diagnosis
    return dataclasses.replace(diagnosis, verdict="no_gap", best=None)


def veto_overruled(diagnosis: Diagnosis, confirmation: Confirmation | None,
                   power: float) -> bool:
    """Whether the veto would have taken this answer's gap away but its named effect's DEM
    runs overruled it (:func:`dem_veto`, :func:`effect_runs_overrule`)."""
    return (confirmation is not None
            and vetoes(diagnosis.verdict, diagnosis.baseline.fits, confirmation.p_before,
                       power=power)
            and effect_runs_overrule(diagnosis, confirmation))


def dem_refutes(verdict: str, gap_before, gap_after, p_after, saturated: bool = False) -> bool:
    """The refutation rule: an "explained" verdict falls when the full DEM runs of the
    recalibrated best candidate miss the lab (``p_after`` below
    :data:`cohesion_sa.gap.diagnose.GAP_LEVEL`, the level a gap is declared at) and are
    further from it than those of the calibrated baseline (``gap_after > gap_before``): the
    named effect does not shrink the gap it is named for. Both, because a few DEM specimens
    estimate a gap with scatter: a right effect calibrated a little off can come out with a
    slightly larger gap than the baseline's (seen in an early blind check: weak plane, gap 0.83
    -> 1.37) while its runs still fit the lab.

    Scored on every stored blind check (five quick sets, the standard one; 96 in-library
    cases): it changed three answers, each one where the emulators named a wrong effect whose
    DEM gap grew 2.2-2.3x at p_after <= 0.0007, and no right one (docs/STATUS.md, #6
    session 7).

    ``saturated`` (:func:`cohesion_sa.gap.dem_check.at_range_bound`): the candidate was calibrated
    against an end of its magnitude's range. Then a DEM miss at the gap level refutes it even where
    its gap is smaller than the baseline's: the data ask for more of the effect than its range holds
    (or for none of it), so no recalibration within the range can be expected to close the gap; an
    interior candidate whose DEM runs miss may be calibrated a little off, and stands unless
    it makes the gap worse. Seen on the session-12 blind checks (four sets, K = 20, 10, 5, 10;
    160 diagnoses): the four such verdicts were residual cohesion named at 0.46 - 0.5 of its
    0.5 for a bond viscosity left out of the library (DEM shrink 0.09 - 0.29, p_after 0.0003 -
    0.008), each refuted rightly; the right answers whose DEM runs missed at p < 0.01 (a weak
    plane, a Weibull population) were interior (docs/STATUS.md, #6 session 12)."""
    if not (verdict == "explained" and gap_before is not None and gap_after is not None
            and p_after is not None and bool(p_after < GAP_LEVEL)):
        return False
    return bool(gap_after > gap_before) or bool(saturated)


def arbitrated_candidate(diagnosis: Diagnosis) -> CandidateResult | None:
    """The candidate whose DEM runs decide an "unexplained" verdict, or None: the best-ranked
    supported candidate whose recalibrated emulated misfit has a p-value in [GAP_LEVEL,
    CLOSE_LEVEL) -- no gap at the raw library's level (1 %, kept for a level-corrected library
    too: a candidate's misfit is the best of fits with a free extra parameter, and at its 5 %
    the band would be empty), yet short of the closing level, the
    band where a wrong effect bent far enough imitates the lab and where a right one calibrated
    through an emulator-sized error also lands (:data:`cohesion_sa.gap.diagnose.CLOSE_LEVEL`).
    The emulators cannot tell the two apart there; the candidate's full DEM runs can
    (:func:`dem_settles`). Where no supported candidate is in that band, the best-ranked
    supported one below it (misfit p < GAP_LEVEL): an emulator's error can be larger than the
    band (the Weibull emulator at weibull_cov ~0.7, its error ~0.6 specimen sd in log F_max and
    energy at random points there; a compliance lab whose five specimens broke off-centre, a
    reading the emulator averages away), and an imitator's DEM runs miss the lab as its emulator
    says. Seen on fresh blind sets 2068 and 2069 (K5) before the rule, the diagnoses' best-ranked
    supported candidate of every "unexplained" without an arbiter run as the arbiter runs one,
    with its second look (docs/results/blind_check_s28/top_candidate_probe.py, its .jsonl): one
    of two in-library labs settled, a compliance lab (2068 case019: DEM p 0.097, gap 1.44 ->
    0.67; refined p 0.14) -- the Weibull one at cov 0.70 came nearer but missed (p 0.002,
    refined 0.022) -- and none of the eleven imitators of a removed effect (DEM p <= 0.013,
    refined <= 0.041: one of them near the closing level, 2069 case014, residual for a
    Weibull). Few labs; a fresh-set question what it costs where an imitator's refined runs
    come nearer.

    Where no candidate is supported at all, the top-ranked one (by likelihood ratio), as for a
    gap only the DEM saw (:func:`detection_candidate`): a gap the emulated test declares near
    its level leaves every candidate's ratio near its null's, so none has the support
    (:data:`cohesion_sa.gap.diagnose.EXPLAIN_LEVEL`) even where the right one ranks first. Seen
    on fresh set 2092 (K5) with the level-corrected library at its 5 % gap level: three such
    labs, each with the true effect ranked first (two weak planes at evidence p 0.013 and
    0.048, a viscosity at 0.021; docs/STATUS.md, #6 session 36)."""
    if diagnosis.verdict != "unexplained":
        return None
    top = detection_candidate(diagnosis)  # the top-ranked where none is supported
    if top is not None:
        return top
    supported = [c for c in diagnosis.candidates if c.supported and c.fit.p_value < CLOSE_LEVEL]
    return next((c for c in supported if c.fit.p_value >= GAP_LEVEL),
                supported[0] if supported else None)


def dem_settles(gap_before, gap_after, p_after) -> bool:
    """The arbiter's rule: the candidate of :func:`arbitrated_candidate` explains the gap when
    its DEM runs fit the lab at the closing level (``p_after`` >= CLOSE_LEVEL) and are nearer
    to it than the calibrated baseline's (``gap_after < gap_before``); otherwise the verdict
    stays "unexplained". Seen on the session-12 blind checks (four sets, 160 diagnoses): six
    verdicts in the band, decided five times right -- two right effects made "explained"
    (compliance, Weibull: DEM p_after 0.080 and 0.21, shrink 0.48 and 0.68), three wrong ones
    where the true effect was left out kept "unexplained" (p_after 0.0002 - 0.001) -- and once
    wrong: a bond viscosity imitating a weak plane left out at K = 10
    (p_after 0.17, shrink 0.52) (docs/STATUS.md, #6 session 12)."""
    return (gap_after is not None and p_after is not None and bool(p_after >= CLOSE_LEVEL)
            and bool(gap_after < gap_before))


def dem_refute(diagnosis: Diagnosis, confirmation: Confirmation | None,
               saturated: bool = False) -> Diagnosis:
    """The diagnosis after the refutation rule (:func:`dem_refutes`; ``saturated``: the best
    candidate is :func:`cohesion_sa.gap.dem_check.at_range_bound`): a refuted "explained" becomes
    "unexplained" where a gap stands (the baseline misses the lab, emulated or by the DEM check),
    else "no_gap"."""
    if confirmation is None or not dem_refutes(diagnosis.verdict, confirmation.gap_before,
                                               confirmation.gap_after, confirmation.p_after,
                                               saturated):
        return diagnosis
    return dataclasses.replace(diagnosis, best=None, verdict=refuted_verdict(
        diagnosis.baseline.fits, confirmation.p_before))


def refuted_verdict(baseline_fits: bool, p_before, level: float = CONFIRM_LEVEL) -> str:
    """What a refuted "explained" becomes: "unexplained" where a gap stands (the baseline's
    emulated misfit, or its DEM runs missing the lab at p < ``level``), else "no_gap"."""
    dem_gap = p_before is not None and bool(p_before < level)
    return "unexplained" if (not baseline_fits or dem_gap) else "no_gap"


SHRINK_BAR = 0.2
"""An "explained" answer stands only where the named effect's DEM runs close at least this share
of the gap (:func:`closes_enough`), by the check's runs or by the refined ones. The other DEM
rules ask whether the effect's runs fit the lab or are further from it than the baseline's; an
effect whose runs come out a little nearer than the baseline's, still missing the lab, passed
them all with a shrink of a few per cent -- an answer that explains nothing of the gap it is
named for. Seen on the stored blind sets that keep both shrinks (25 sets, 2043 - 2067, sessions
14 - 27, the default library; each lab counted once; docs/results/blind_check_s28/
shrink_bar_scan.py): of 39 imitators (an effect named where the true one was left out of the
library) 10 closed less than 20 % by both measures in every stored version of their diagnosis
(12 in some), of 258 right answers one (2054 case014, a viscosity: 0.00 and 0.06; two in some);
at 25 % two right answers and 11 imitators, at 15 % one and 8. On the newest version of each
set, "unexplained when removed" 262 -> 273 of 400, top-1 257 -> 256 of 400. A right effect's
runs carry the DEM scatter of a few specimens (a gap of ~0.4 replicate sd at no true gap), so
each shrink alone is noisy; both of two runs below a fifth is what an effect that does not act
on the gap gives about half the time, and a right one rarely."""


def closes_enough(shrink, refined_shrink=None) -> bool:
    """Whether the named effect's DEM runs close at least :data:`SHRINK_BAR` of the gap: by its
    DEM check's runs at the emulators' calibration (``shrink``,
    :attr:`cohesion_sa.gap.dem_check.Confirmation.shrink`) or by its DEM-refined runs
    (``refined_shrink``, :attr:`cohesion_sa.gap.dem_check.Refinement.shrink`), either one. A measure
    that is None or NaN (not run) is not counted; with neither, nothing is judged
    (True)."""
    shrinks = [float(s) for s in (shrink, refined_shrink) if s is not None and s == s]
    return not shrinks or max(shrinks) >= SHRINK_BAR


def refined_clearance(diagnosis: Diagnosis, refinement: Refinement | None,
                      detection: dict | None = None,
                      confirmation: Confirmation | None = None) -> dict | None:
    """An "explained" answer to a gap the emulators saw falls to "no gap" when the refined
    baseline -- recalibrated with its emulator conditioned on the DEM check's runs and run on
    fresh packings (:func:`cohesion_sa.gap.dem_check.refine`) -- fits the lab at
    :data:`cohesion_sa.gap.dem_check.CONFIRM_LEVEL`: corrected for the emulators' calibration error,
    the baseline leaves no gap for an effect to explain (as
    :func:`dem_detection` rules for a gap only the DEM saw; its own refined runs decided that
    gap, so it is left alone here). Returns what the report shows (None where the rule does
    not apply).

    Seen on the blind checks that keep the refined baseline's p (sets 2055 - 2057, 24
    effect-free and 48 in-library labs, and their removed twins, before the rule; docs/STATUS.md
    #6 session 20): it would have cleared the three false alarms of those sets -- viscosity
    named for an effect-free lab whose DEM check missed it at p 0.048, 0.00025 and 0.00025 and
    whose refined baseline then fitted at p 0.22, 0.89 and 0.88, while the named effect's DEM
    runs shrank the gap by 0.01 - 0.08 -- and no right answer. Fresh set 2058 (session 21) gave
    it nothing to clear: no false alarm, and its right answers' refined baselines missed the lab
    at p <= 0.01 (2057's at <= 0.004), two orders below the level the false alarms passed by
    (0.88 - 0.89). Adopted in session 21. Where the named effect's DEM check runs (the
    ``confirmation``) fit the lab closing half of the DEM gap, they overrule it
    (:func:`effect_runs_overrule`, session 29; those false alarms' runs closed 1 - 8 %): the
    record then carries ``overruled`` True and the answer stands."""
    if (diagnosis.verdict != "explained" or refinement is None
            or (detection is not None and detection.get("detects"))
            or not bool(refinement.p_before >= CONFIRM_LEVEL)):
        return None
    return {"emulated_best": diagnosis.best, "gap_before_refined": float(refinement.gap_before),
            "p_before_refined": float(refinement.p_before), "level": CONFIRM_LEVEL,
            "overruled": effect_runs_overrule(diagnosis, confirmation)}


def _settles(refinement: Refinement | None) -> bool:
    """:func:`dem_settles` on a refinement's runs (False without one)."""
    return refinement is not None and dem_settles(refinement.gap_before, refinement.gap_after,
                                                  refinement.p_after)
