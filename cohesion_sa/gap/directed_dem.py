"""The DEM test aimed at each candidate, run for a diagnosis that leaves a lab at "no gap"
(:func:`directed_check`; the test itself: :mod:`cohesion_sa.gap.directed`), the decision it
makes where it sees a gap (:func:`directed_decision`), and what a "no gap" rules out
(:func:`detection_limits`).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence

import numpy as np

from .dem_check import Confirmation, confirm
from .diagnose import CLOSE_LEVEL, Diagnosis
from .library import EmulatorLibrary
from .packings import directed_seeds


def _judged_lab(diagnosis: Diagnosis) -> np.ndarray:
    """The lab's features with those the diagnosis does not judge (left out by ``features=``,
    or not given by its emulators) set to NaN, so the directed test does not read them."""
    return np.where(diagnosis.baseline.calibration.mask, diagnosis.lab.values, np.nan)


def directed_check(diagnosis: Diagnosis, confirmation: Confirmation | None,
                   library: EmulatorLibrary, names: Sequence[str], store=None,
                   packings: int | None = None, limits: dict | None = None):
    """The DEM test aimed at each candidate (:mod:`cohesion_sa.gap.directed`) of a lab the
    diagnosis leaves at "no gap": the calibrated baseline's check runs (reused) and its runs on
    the packings after them (:func:`cohesion_sa.gap.packings.directed_seeds`, ``packings`` in all)
    against each candidate's on the same packings at its reference magnitude (run here, through
    ``store``), each candidate tested at the share of the level its range's part below its detection
    limit gives it (:func:`cohesion_sa.gap.directed.miss_shares` of :func:`detection_limits`:
    the verdict's tests missed the gap, so an effect they cannot see is the likelier cause;
    ``limits``: those limits where already measured for this diagnosis).
    Reported beside the verdict (``diagnose_lab(..., directed="report")``; "decide" lets it
    decide, :func:`directed_decision`;
    on the stored blind sets' "no gap" labs it sees gaps that the verdict's tests do not:
    docs/STATUS.md #6 session 30). None where the diagnosis has a gap, no check ran, or no
    candidate is asked."""
    from .directed import dem_features, run_directed

    if (diagnosis.verdict != "no_gap" or confirmation is None
            or confirmation.baseline_features is None or not names):
        return None
    shares = directed_shares(diagnosis, library, names, limits)
    dem = dem_features(library.config, store)
    check = tuple(int(s) for s in confirmation.seeds)
    seeds = directed_seeds(check, packings)

    def features_of(effect, params, run_seeds):
        if effect is not None:
            return dem(effect, params, run_seeds)
        # the baseline's check runs are reused; it runs on the packings after them only
        extra = tuple(run_seeds)[len(check):]
        B = np.asarray(confirmation.baseline_features, dtype=float)
        return np.vstack([B, dem(None, params, extra)]) if extra else B

    return run_directed(_judged_lab(diagnosis), diagnosis.baseline.calibration.params,
                        seeds, {n: library.candidates[n].space for n in names},
                        library.baseline, features_of, shares=shares)


def directed_shares(diagnosis: Diagnosis, library: EmulatorLibrary, names,
                    limits: dict | None = None) -> dict:
    """The directed test's shares of its level (:func:`cohesion_sa.gap.directed.miss_shares`):
    per candidate, the part of its effect parameter's range below the detection limit at the
    calibrated point (:func:`detection_limits`); a candidate whose emulator gives no limit
    (no specimen scatter of its own) counts its whole range. ``limits``: the diagnosis'
    :func:`detection_limits` where already measured."""
    from .directed import miss_shares

    if limits is None:
        limits = detection_limits(diagnosis, library, names)
    bounds = {}
    for n in names:
        par = library.candidates[n].space.parameters[-1]
        given = (limits.get(n) or {}).get("parameter", par.name)
        if given != par.name:
            raise ValueError(f"candidate {n!r}: its detection limit is of {given!r}, its "
                             f"effect parameter {par.name!r}")
        bounds[n] = (par.low, par.high)
    return miss_shares({n: (limits.get(n) or {}).get("limit") for n in names}, bounds)


DIRECTED_MODES = ("off", "report", "decide")
"""What ``diagnose_lab(..., directed=...)`` does with the DEM test aimed at each candidate."""


def directed_decision(diagnosis: Diagnosis, confirmation: Confirmation, aimed,
                      library: EmulatorLibrary, *, seed: int = 0, store=None):
    """(diagnosis, confirmation, record) once the directed test (:func:`directed_check`) saw a
    gap the verdict had not: the candidate it points to is run at its calibrated point (the
    emulators' calibration of it to the lab) on the check's packings beside the baseline's runs
    (:func:`cohesion_sa.gap.dem_check.confirm`), and it explains the gap where its runs fit the lab
    (``p_after`` >= CLOSE_LEVEL) and leave it along its direction within the two-sided 5 % point
    (:func:`cohesion_sa.gap.directed.directed_after`): "explained" by it, else "unexplained" (a gap
    the DEM sees that the candidate it points to does not account for). The omnibus rules
    (:func:`cohesion_sa.gap.dem_rules.dem_settles`, the shrink bar) cannot judge it: they read the
    all-features DEM gap, which is ~0 on the labs this test is for."""
    from .directed import directed_after

    name = aimed.pointed
    trial = dataclasses.replace(diagnosis, verdict="explained", best=name)
    conf = confirm(trial, library.config, seeds=confirmation.seeds,
                   model_sd=library.baseline.replicate_sd, seed=seed, store=store)
    after = directed_after(aimed, _judged_lab(diagnosis), name, conf.extended_features)
    explains = bool(after["accounts"] and conf.p_after >= CLOSE_LEVEL)
    record = {**after, "p_after": conf.p_after, "close_level": CLOSE_LEVEL,
              "explains": explains}
    if explains:
        return trial, conf, record
    conf = dataclasses.replace(conf, extended_curves=None, gap_after=None,
                               p_after=float("nan"), extended_features=None)
    return dataclasses.replace(diagnosis, verdict="unexplained", best=None), conf, record


def detection_limits(diagnosis: Diagnosis, library: EmulatorLibrary, names) -> dict:
    """What a "no gap" answer rules out: per candidate, the smallest magnitude that a lab of
    this many replicates would have detected (90 % power) at the calibrated baseline point
    (:func:`cohesion_sa.gap.identifiability.detection_limit`), measured in the scatter the
    diagnosis's test judges by — this lab's replicates pooled with the model's (the diagonal
    of the calibration's covariance; features the lab lacks left out) — not the candidate
    model's own, which a noisier lab would make an overclaim; ``limit`` None where no
    magnitude in the candidate's range would have been."""
    from .identifiability import detection_limit

    out = {}
    cal = diagnosis.baseline.calibration
    scatter = np.where(cal.mask, np.sqrt(np.diag(cal.covariance)), np.inf)
    for name in names:
        cand = library.candidates[name]
        if getattr(cand, "replicate_sd", None) is None:
            continue  # an emulator without a specimen scatter of its own (analytic test doubles)
        lim = detection_limit(library.baseline, cand, cal.params, diagnosis.lab.k,
                              level=diagnosis.baseline.level, scatter=scatter)
        out[name] = {"parameter": lim["parameter"], "limit": lim["limit"]}
    return out
