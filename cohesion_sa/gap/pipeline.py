"""The diagnosis with the DEM: an emulator library trained on DEM runs, and its confirmation.

:func:`build_library` runs, for the baseline and for each candidate effect, a Latin hypercube of
DEM tensile tests over the calibration space (extended by the effect's magnitude) into the run
store, point i on packing ``TRAINING_SEEDS[i % 8]``, and fits per model a feature emulator
(:class:`cohesion_sa.gap.emulators.GPFeatureEmulator`: what the diagnosis judges) and a curve
emulator (:class:`cohesion_sa.gap.emulators.SurrogateEmulator`: what the overlay draws when no
DEM confirmation is run). The library is saved once and reused for every lab file; its runs
stay in the store, so a rebuild recomputes nothing.

:func:`diagnose_lab` reads a lab file, calls :func:`cohesion_sa.gap.diagnose.diagnose` with the
library's emulators, then **confirms** the answer with full DEM runs: the baseline at its
calibrated parameters and the best candidate at its own, each on the packings of
:func:`confirm_seeds` (twice as many specimens as the lab has replicates, 6 to 24), from a base
drawn from the lab's own data (:func:`lab_packing_base`). The gap before and after that the report
gives are those of the DEM runs, not of the emulators. The DEM runs also hold a veto
(:func:`dem_veto`): a gap that rests on the baseline's emulated misfit stands only if the DEM runs
of the calibrated baseline miss the lab too (:data:`CONFIRM_LEVEL`), where that check had the power
to see it (:data:`VETO_POWER`); a refutation (:func:`dem_refute`): a named effect falls when its
own DEM runs miss the lab at the gap level and either are further from it than the baseline's or
its magnitude was calibrated against an end of its range (:func:`at_range_bound`); and an arbiter
(:func:`arbitrated_candidate`, :func:`dem_settles`): an "unexplained" whose best-ranked supported
candidate in the emulators' grey band (misfit p in [GAP_LEVEL, CLOSE_LEVEL)), or without one the
best-ranked supported candidate below it (with no candidate supported at all, the top-ranked one),
is decided by that candidate's DEM runs; and a **runoff** (:func:`dem_runoff`): an "explained"
whose named effect the emulators cannot tell from other closing candidates (likelihood ratios
within :data:`cohesion_sa.gap.diagnose.AMBIGUITY`) runs them too and refines each: the nearest
whose refined runs settle the gap closing half of it is named, else the one whose first runs come
nearest (a rival only where its runs also settle the gap, :func:`dem_settles`;
:func:`runoff_winner`). Then the DEM corrects the emulators (:func:`refine`,
:mod:`cohesion_sa.gap.refine`): an "explained" answer's two models are recalibrated with their
emulators corrected by the check's runs at their calibrated points (conditioned on them) and run
again on fresh packings, for the refined gap before and after; and an emulated "no gap" whose DEM
check misses the lab is a gap only if the refined baseline's fresh runs miss it too
(:func:`dem_detection`, :func:`dem_detected`). Last, a **shrink bar** (:func:`closes_enough`): an
"explained" whose named effect's DEM runs close less than :data:`SHRINK_BAR` of the gap, by the
check's runs and by the refined ones, is no explanation ("unexplained" where the gap stands).

Calibration space. A tensile curve says little about the tangential bond parameters (the paper's
ANOVA and our sensitivity study: TS and TSL barely move F_max, energy or stiffness in tension), so
the diagnosis calibrates YM, NS and NSL over Table 1's ranges and holds TS and TSL at Table 1's
middle levels (:data:`CALIBRATED`). ``particle_size`` is not a default candidate: every value of
its magnitude is a new packing to compact, too costly for an emulator's training design; name it
with ``effects=`` to include it. Nor is ``rolling``: in tension the bonds, not the contacts,
carry the load, and mu_r = 0.2 moved F_max, energy and stiffness of the quick bar by < 0.4 %
(Table 1's middle levels, seed 0) -- a tensile curve cannot tell it from the baseline.
"""

from __future__ import annotations

import dataclasses
import json
import zlib
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .. import designs
from ..execution import run_design
from ..space import PAPER_MIDDLE, ParameterSpace, paper_space
from ..store import open_store
from .diagnose import (
    AMBIGUITY,
    CLOSE_LEVEL,
    EXPLAIN_LEVEL,
    GAP_LEVEL,
    LEVELLED_GAP_LEVEL,
    CandidateResult,
    Diagnosis,
    decide,
    diagnose,
    gap_size,
)
from .emulators import GPFeatureEmulator, ModelEmulator, SurrogateEmulator
from .features import CURVE_FEATURES, FEATURES, FRACTURE, run_fracture_offset
from .refine import correction_of, refined_calibration

CALIBRATED = ("YM", "NS", "NSL")
"""Parameters the diagnosis calibrates; the others are held at Table 1's middle levels."""

DEFAULT_CANDIDATES = ("weibull", "weak_plane", "compliance", "viscosity", "residual")
"""Candidate effects tried when none are named (see the module docstring)."""

LIBRARY_VERSION = "6"


def calibration_space() -> ParameterSpace:
    """YM, NS, NSL over Table 1's ranges; TS, TSL fixed at the middle levels."""
    space = paper_space()
    fixed = {n: PAPER_MIDDLE[n] for n in space.names if n not in CALIBRATED}
    return ParameterSpace(tuple(space[n] for n in CALIBRATED), fixed=fixed)


def _model(config: str, effect: str | None):
    from reference_dem.effects.model import EffectTensileModel

    return EffectTensileModel(config, effects=(effect,) if effect else ())


def _space(effect: str | None) -> ParameterSpace:
    from reference_dem.effects.model import effect_space

    base = calibration_space()
    return effect_space(base, [effect]) if effect else base


@dataclass
class EmulatorLibrary:
    """Curve emulators of the baseline and of each candidate effect, trained on DEM runs."""

    config: str
    baseline: SurrogateEmulator
    candidates: dict = field(default_factory=dict)
    meta: dict = field(default_factory=dict)

    @property
    def level_runs(self) -> int:
        """Runs a model the emulators were level-corrected on (:mod:`cohesion_sa.gap.level`;
        0: not level-corrected)."""
        return int(self.meta.get("level", {}).get("runs", 0))

    @property
    def level_refit(self) -> bool:
        """Whether the level-corrected emulators were refitted on their training and level runs
        together (:func:`cohesion_sa.gap.level.refit_on_level`) rather than shifted."""
        return bool(self.meta.get("level", {}).get("refit", False))

    @property
    def gap_level(self) -> float:
        """The level the baseline's emulated misfit is a gap at: :data:`cohesion_sa.gap.
        diagnose.LEVELLED_GAP_LEVEL` for a level-corrected library (its emulators' test at
        its nominal size), :data:`cohesion_sa.gap.diagnose.GAP_LEVEL` otherwise."""
        return LEVELLED_GAP_LEVEL if self.level_runs else GAP_LEVEL

    def save(self, path) -> Path:
        import joblib

        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        joblib.dump({"version": LIBRARY_VERSION, "library": self}, path)
        return path

    @classmethod
    def load(cls, path) -> EmulatorLibrary:
        import joblib

        path = Path(path)
        if not path.is_file():
            raise FileNotFoundError(f"emulator library {path} does not exist; build it with "
                                    "`cohesion-sa diagnose --build-library` or build_library()")
        doc = joblib.load(path)
        if not isinstance(doc, dict) or doc.get("version") != LIBRARY_VERSION:
            raise ValueError(f"{path} is not an emulator library of version {LIBRARY_VERSION}")
        return doc["library"]


N_TRAINING = 128
"""DEM training runs per candidate effect. 64 left the emulators' bias the limit of the blind
check (session 3: with K = 10 replicates viscosity was named weak_plane 3 of 3 times)."""

N_BASELINE = 128
"""DEM training runs of the baseline. Its emulator is what a lab is calibrated and judged
against, so its error sets how small a gap the emulated check can see. 256 were tried (session
11, the K = 20 blind-check set, the 128 runs added as a second Latin hypercube,
:func:`training_design`): the emulated misfit of residual-cohesion labs fell (baseline p 0.16 /
0.30 / 0.08 -> 0.02 / 0.01 / 0.007) but none was named, one viscosity case was lost (p 0.001 ->
0.03: "no gap"), top-1 13/16 -> 12/16 -- not adopted; ``n_baseline=256`` builds it."""

TRAINING_BATCH = 128
"""A training design of n points is ceil(n / 128) Latin hypercubes of up to 128 points,
batch b drawn with its own seed: a larger library reuses every run of a smaller one (the run
store keys a run by its parameters and packing), and n <= 128 is one Latin hypercube."""

TRAINING_SEEDS = tuple(range(8))
"""Packing seeds of the emulators' training runs: point i of a design runs on packing
``TRAINING_SEEDS[i % 8]``, so the emulators see the model's own specimen-to-specimen scatter
(the feature emulators learn it as noise) instead of one packing's idiosyncrasies. The lab's
seeds (synthetic cases: 100..104, blind check: 1000 + 10 c ..) never coincide with these."""


def training_design(space: ParameterSpace, n: int, seed: int) -> designs.Design:
    """The ``n`` training points: Latin hypercubes of :data:`TRAINING_BATCH` points, batch b
    with seed ``seed + 7919 b``, the last one cut to the points left."""
    n = designs._check_positive_int("n", n)
    if n <= TRAINING_BATCH:
        return designs.lhs(space, n, seed=seed)
    sizes = [TRAINING_BATCH] * (n // TRAINING_BATCH) + [n % TRAINING_BATCH] * bool(
        n % TRAINING_BATCH)
    X = np.vstack([designs.lhs(space, m, seed=seed + 7919 * b).X for b, m in enumerate(sizes)])
    return designs.given(space, X, batches=len(sizes), seed=seed)


def design_runs(config, effect, design, seeds, store, run_opts):
    """The DEM runs of model ``effect`` at the points of ``design``, point i on packing
    ``seeds[i]``, into ``store`` (reusing stored runs). Returns (X, curves, fracture offsets) of
    the runs that finished (failed runs stay in the store as failed and are left out here;
    offsets by :func:`cohesion_sa.gap.features.run_fracture_offset`, NaN where a run recorded
    none)."""
    frame = run_design(_model(config, effect), design, store, point_seeds=list(seeds),
                       **run_opts)
    store = open_store(store)
    X, curves, fractures = [], [], []
    for _, row in frame[frame["status"] == "ok"].iterrows():
        rec = store.get(row["key"])
        c = None if rec is None else rec.curve
        if c is not None and len(c) >= 3:
            X.append(design.X[int(row["point"])])
            curves.append(c)
            fractures.append(run_fracture_offset(rec.meta))
    return np.array(X), curves, fractures


def model_seed_offset(effect: str | None) -> int:
    """A stable per-model offset of a design seed (str hash() is salted per process)."""
    return 0 if effect is None else zlib.crc32(effect.encode()) % 997 + 1


def run_training(config, effect, n, store, seed, run_opts):
    """The DEM training runs of one model: the ``n`` points of :func:`training_design`, point
    i on packing ``TRAINING_SEEDS[i % len(TRAINING_SEEDS)]`` (:func:`design_runs`). Returns
    (space, X, curves, fracture offsets) of the runs that finished."""
    space = _space(effect)
    design = training_design(space, n, seed + model_seed_offset(effect))
    seeds = [TRAINING_SEEDS[i % len(TRAINING_SEEDS)] for i in range(n)]
    return (space, *design_runs(config, effect, design, seeds, store, run_opts))


def _train(config, effect, n, store, seed, run_opts):
    space, X, curves, fractures = run_training(config, effect, n, store, seed, run_opts)
    features = GPFeatureEmulator.fit(space, X, curves, fractures, random_state=seed)
    plot_curves = SurrogateEmulator.fit(space, X, curves, n_grid=96, random_state=seed)
    return ModelEmulator(features, plot_curves), {
        "runs": n, "used": len(curves),
        "with_fracture_position": int(np.sum(np.isfinite(np.asarray(fractures, float))))}


def build_library(config: str = "quick", effects: Sequence[str] = DEFAULT_CANDIDATES, *,
                  n_baseline: int = N_BASELINE, n_effect: int = N_TRAINING,
                  store="runs/gap_library",
                  seed: int = 0, workers: int | None = None, backend: str = "local",
                  progress: bool = True, retry_failed: bool = False,
                  level_runs: int = 0, level_refit: bool = False) -> EmulatorLibrary:
    """Run the training designs (reusing stored runs; ``retry_failed`` recomputes the ones
    stored as failed) and fit the emulators; with ``level_runs`` > 0 each model's emulator is
    then moved to the level of that many runs on other packings
    (:func:`cohesion_sa.gap.level.level_library`; ``cohesion-sa diagnose`` asks for
    :data:`cohesion_sa.gap.level.LEVEL_RUNS` of a new library); ``level_refit`` refits each
    emulator on its training and level runs together instead of shifting it
    (:func:`cohesion_sa.gap.level.refit_on_level`)."""
    from .level import LEVEL_PACKINGS, MIN_LEVEL_RUNS

    if (isinstance(level_runs, bool) or not isinstance(level_runs, int | np.integer)
            or not (level_runs == 0 or MIN_LEVEL_RUNS <= level_runs <= len(LEVEL_PACKINGS))):
        raise ValueError(f"level_runs = {level_runs!r}; allowed: 0 (no level correction) or an "
                         f"integer from {MIN_LEVEL_RUNS} to {len(LEVEL_PACKINGS)}")
    if not isinstance(level_refit, bool) or (level_refit and not level_runs):
        raise ValueError(f"level_refit = {level_refit!r} with level_runs = {level_runs}; "
                         "allowed: True or False, and True only with level runs (> 0)")
    run_opts = {"backend": backend, "workers": workers, "progress": progress,
                "retry_failed": retry_failed}
    base, meta = _train(config, None, n_baseline, store, seed, run_opts)
    cands, runs = {}, {"baseline": meta}
    for name in effects:
        cands[name], runs[name] = _train(config, name, n_effect, store, seed, run_opts)
    library = EmulatorLibrary(config, base, cands, {"runs": runs, "seed": seed})
    if level_runs:
        from .level import level_library

        library = level_library(library, level_runs, store=store, seed=seed, workers=workers,
                                backend=backend, progress=progress, refit=level_refit)
    return library


CONFIRM_SPECIMENS = (6, 24)
"""Fewest and most specimens (packings) of the DEM check of one calibrated model
(:func:`confirm_seeds`)."""


CHECK_SEED_BASE = max(TRAINING_SEEDS) + 1
"""The first of the model's packings for a diagnosis' DEM runs (:data:`MODEL_PACKINGS`), past
the emulators' training packings :data:`TRAINING_SEEDS`; the default base of
:func:`check_seeds` (a diagnosis takes its lab's, :func:`lab_packing_base`)."""


def check_seeds(m: int, base: int = CHECK_SEED_BASE) -> tuple[int, ...]:
    """The ``m`` packings of a DEM check: seeds ``base`` .. + m - 1 (a lab's base:
    :func:`lab_packing_base`), none of them a training packing of the emulators."""
    return tuple(range(int(base), int(base) + int(m)))


MODEL_PACKINGS = (CHECK_SEED_BASE, 100)
"""The model's packings for the DEM runs of a diagnosis: seeds 8 .. 99 (the quick preset's all
in git, data/packings; the synthetic cases' specimens start at 100, the blind check's at 1000).
Each lab takes a window of them from a base drawn from its own data (:func:`lab_packing_base`).

Up to session 32 every lab's runs took the same packings, 8 .. 27 at K = 5, and the mean of
twenty packings is off the model's by a sampling error every lab then shared: on the blind
check's effect-free labs the directed test's z's lay -0.85 to -0.92 along Weibull's, the weak
plane's and compliance's directions (8 labs with specimens of their own, set 2085; the halves
8-17 and 18-27 of the block differing by up to 1.3, docs/STATUS.md #6 session 32). Its sd is
sqrt((1/m) / (1/k + 1/m)) in z, 0.45 at k = 5, m = 20 -- inside each lab's test, which
allows for it, but one and the same for every lab of every user, so a blind check's labs were
not independent and each direction's power or false-alarm rate rode on one draw. A window
drawn per lab from 92 packings spreads it: over labs the offset left is the whole pool's,
sd ~0.23 (sqrt((1/92) / (1/5 + 1/92)))."""

MAX_DEM_SPECIMENS = (MODEL_PACKINGS[1] - MODEL_PACKINGS[0]) // 3
"""Most packings of a DEM check (``dem_specimens``): its three blocks (:func:`packing_window`)
fill the model's 92 packings at 30."""


def packing_window(m: int) -> int:
    """Packings a lab's DEM runs take from its base, the DEM check having ``m``: the check's,
    the refined runs' (and the second look's) after them, a detection's third block after
    those (3m), and the directed test's :data:`cohesion_sa.gap.directed.DIRECTED_PACKINGS`
    from the check's first."""
    from .directed import DIRECTED_PACKINGS

    return max(3 * int(m), DIRECTED_PACKINGS)


def last_packing_base(m: int) -> int:
    """The last base whose :func:`packing_window` fits :data:`MODEL_PACKINGS` (below the first
    when none fits: m over :data:`MAX_DEM_SPECIMENS`)."""
    return MODEL_PACKINGS[1] - packing_window(m)


def lab_packing_base(curves, m: int) -> int:
    """The first of a lab's packings (:data:`MODEL_PACKINGS`): drawn uniformly over the bases
    whose :func:`packing_window` fits the pool, seeded by a digest of the lab's curves
    (``curves``: replicate -> (n, 2) displacement, force, as :func:`cohesion_sa.gap.synth.
    read_lab_curves` gives them) -- so the same lab always takes the same packings (its
    diagnoses with and without a candidate share their runs) and different labs take windows
    spread over the pool (windows overlap, and at K = 5 two labs of 24 take the same one
    about four times)."""
    import hashlib

    lo, hi = MODEL_PACKINGS
    n = last_packing_base(m) - lo + 1
    if n < 1:
        raise ValueError(f"m = {m!r}: a window of {packing_window(m)} packings is longer than "
                         f"the model's {hi - lo} ({lo}..{hi - 1}); allowed: m up to "
                         f"{MAX_DEM_SPECIMENS}")
    digest = hashlib.sha256()
    for rep, c in curves.items():
        digest.update(str(rep).encode())
        digest.update(np.ascontiguousarray(c, dtype=float).tobytes())
    return lo + int.from_bytes(digest.digest()[:8], "little") % n


def _not_training(seeds, where: str) -> None:
    """A DEM check or refinement on one of the emulators' training packings is refused
    (:func:`confirm_seeds` says why)."""
    shared = sorted(set(seeds) & set(TRAINING_SEEDS))
    if shared:
        raise ValueError(f"{where}: seeds {shared} are training packings of the emulators "
                         f"(seeds {TRAINING_SEEDS[0]}..{TRAINING_SEEDS[-1]}); a DEM check "
                         f"needs others, e.g. check_seeds(m) from {CHECK_SEED_BASE}")


def confirm_seeds(k: int, base: int = CHECK_SEED_BASE) -> tuple[int, ...]:
    """Packings of the DEM check for a lab of ``k`` replicates: m = 2k seeds, at least 6 and at
    most 24 (:data:`CONFIRM_SPECIMENS`), from ``base`` on (:func:`check_seeds`; a diagnosis
    gives its lab's, :func:`lab_packing_base`).

    Each calibrated model is run on m specimens and their features averaged, as the lab
    averages its replicates. The check compares two means, so its statistic is
    rᵀ Σ⁻¹ r / (1/k + 1/m) (:func:`cohesion_sa.gap.calibrate.two_sample_p_value`): its power
    is set by the lab's k and the DEM's m together. Six specimens whatever the lab (the rule of
    sessions 3-10) gave a K = 20 lab's check 23 % of the statistic its own replicates allow
    (0.05 against 0.05 + 0.17) and vetoed real gaps the emulators had seen (blind checks of
    session 10: 5 of 48 effect cases, emulated p ≤ 0.009, DEM p 0.12-0.71); m = 2k keeps two
    thirds of it at any k below the cap (55 % at K = 20). The cap bounds the cost: 2 x 24
    runs are ~1.5 min of the quick preset and ~15 min of the standard one, inside the issue's
    30 minutes a diagnosis.

    None of the packings is one of the emulators' training packings (:data:`TRAINING_SEEDS`).
    A packing's own arrangement moves every feature of a specimen (its part of the scatter
    the lab's replicates show), and the emulators' means carry the average of their eight
    training packings' offsets: a check run on those packings (the rule up to session 14,
    seeds 0 .. m - 1, so 8 of a five-replicate lab's 10 specimens) shares that average with the
    calibration it checks, and its runs agree with the emulated point more than independent
    specimens would, against the 1/k + 1/m scatter its statistic assumes. (Seen on the same
    eight effect-free labs of blind check 2046, K = 20: at the emulated calibration three had a
    check p below 0.05 on packings 0..23, five on 8..31; the refined runs of
    :func:`dem_detection` kept every one "no gap", docs/STATUS.md #6 session 15.)
    """
    if isinstance(k, bool) or not isinstance(k, int | np.integer) or k < 1:
        raise ValueError(f"k = {k!r}: the lab's replicate count, an integer >= 1")
    lo, hi = CONFIRM_SPECIMENS
    return check_seeds(min(max(2 * int(k), lo), hi), base)


CONFIRM_LEVEL = 0.1
"""The DEM check's veto level. A gap that rests on the baseline's emulated misfit stands only if
the DEM runs of the calibrated baseline miss the lab too, at p < CONFIRM_LEVEL
(:func:`cohesion_sa.gap.calibrate.two_sample_p_value`); otherwise the emulators' error, not the
model, made the gap, and the answer is "no gap" -- where the check could have seen the gap
(:data:`VETO_POWER`): with few replicates and specimens a real gap of the emulated size often
does not show in the DEM check either, and the veto then removed right answers only. Where the
emulators are biased it caps the false alarms they cause at the veto level, 10 %, the issue's
allowance. Seen before the veto (blind checks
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
    model = _model(config, effect)
    if store is None:
        runs = [model.evaluate(params, s) for s in seeds]
        return [r.curve for r in runs], [run_fracture_offset(r.meta) for r in runs]
    space = _space(effect)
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
    (None: :func:`confirm_seeds` of the lab's replicate count, from seed 8; :func:`diagnose_lab`
    gives its lab's window, :func:`lab_packing_base`). With ``store`` the runs go
    through that run store: a second diagnosis that lands on the same parameters reuses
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
:func:`dem_settles`). Why refined: each runner's first runs stand at the point its emulator
chose, and where that emulator is off there a right effect misses the lab by the emulator's
error while an imitator's runs may not; refined (its emulator conditioned on those runs,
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
    (``refined_gap_before``; :func:`dem_settles`) and close at least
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
    their DEM runs decide: each rival runs at its own calibrated point on the check's packings
    (the named one's and the baseline's runs are the check's). With the ``library`` given
    (the refined runoff, session 29) every runner is then refined as :func:`refine` refines a
    named effect -- its emulator corrected by its check runs, recalibrated, run on the refined
    packings beside the one refined baseline -- and a runner whose refined runs settle the gap
    and close at least :data:`RUNOFF_REFINED_SHRINK` of it takes the name, the nearest such
    one; without one (or without the library) the check's first runs decide: a rival takes the
    name only where its runs also settle the gap by the arbiter's rule (:func:`dem_settles`:
    they fit the lab at the closing level and are nearer to it than the baseline's) and come
    nearest; otherwise the named one stays, for the DEM rules that follow to judge
    (:func:`runoff_winner`). The likelihood ratios of near-tied candidates differ by what the
    emulators' error moves (an excess error of ~0.5 replicate sd per feature,
    ``studies/emulator_holdout.py``), the runs of the real model do not: on the six in-library
    labs of blind sets 2059 - 2063 with such a tie, the true effect's runs were the nearer
    every time, three of them behind a wrong name, two of those three fitting the lab (p 0.75,
    0.09); where the true effect was left out, once an imitator's runs were the nearer at p
    0.029, short of settling, and the lab stayed "unexplained" (docs/STATUS.md, #6 session
    26). The first runs alone lost right answers where the right effect's emulator was off at
    its point (three weak planes in fourteen runoffs, :data:`RUNOFF_REFINED_SHRINK`).

    Returns ``(diagnosis, confirmation, record)``: unchanged with ``record`` None where there
    is no rival, else with the winner named and the confirmation's "after" its runs; ``record``
    lists every runner's DEM gap after and p (``runs``, with the refined figures where
    refined), the ``emulated_best``, the ``winner``, ``decided_by`` ("refined" or "check") and
    the refined baseline's gap and p; the winner's :class:`Refinement` (not serialised) is
    ``record["refinements"][winner]`` for the later rules to reuse."""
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


def refine_seeds(seeds, n: int | None = None) -> tuple[int, ...]:
    """Packings of the refined runs (:func:`refine`): ``n`` of them (None: as many as
    ``seeds``, the DEM check's), numbered on from the highest of ``seeds``, so that none is one
    the bias was measured on."""
    seeds = tuple(int(s) for s in seeds)
    if not seeds:
        raise ValueError("refine_seeds: no packings given to number on from")
    top = max(seeds) + 1
    return tuple(range(top, top + (len(seeds) if n is None else int(n))))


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
    """The refined runs' packings: ``seeds``, or None for :func:`refine_seeds` of the check's;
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
    with its emulator corrected by its DEM check's runs at its calibrated point (conditioned
    on them, :func:`cohesion_sa.gap.refine.corrected_emulator`), then run on ``seeds`` (None:
    :func:`refine_seeds` of the check's packings); None for any other verdict or a check
    without the candidate's runs. Both models are refined alike, so the shrink compares each
    at the point its own DEM runs favour."""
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
    by those runs (:func:`refine`) and run on fresh packings, the effect's runs still miss the
    lab at :data:`SECOND_LOOK_LEVEL`. To overturn a refutation its refined runs must fit the
    lab as a closing candidate must: the arbiter's bar (:func:`dem_settles`) less its "nearer
    than the baseline's" (the emulators had named this effect), and a higher one than the first
    refutation's, which lets an interior candidate whose runs miss stand where it shrinks the
    gap. :func:`diagnose_lab` asks it, and :func:`dem_settles`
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
:data:`CONFIRM_LEVEL`: the DEM check that found it also confirms it."""


def dem_detection(diagnosis: Diagnosis, confirmation: Confirmation, library: EmulatorLibrary, *,
                  model_sd=None, seed: int = 0, store=None) -> dict | None:
    """For an emulated "no gap" whose DEM check misses the lab (p_before < DEM_GAP_LEVEL): the
    baseline recalibrated with its emulator corrected by those runs
    (:func:`cohesion_sa.gap.refine.refined_calibration`) and run on :func:`refine_seeds`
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


def _judged_lab(diagnosis: Diagnosis) -> np.ndarray:
    """The lab's features with those the diagnosis does not judge (left out by ``features=``,
    or not given by its emulators) set to NaN, so the directed test does not read them."""
    return np.where(diagnosis.baseline.calibration.mask, diagnosis.lab.values, np.nan)


def directed_seeds(check_seeds: Sequence[int], packings: int | None = None) -> tuple:
    """The packings of the directed test: the DEM check's (``check_seeds``) and, up to
    ``packings`` (default :data:`cohesion_sa.gap.directed.DIRECTED_PACKINGS`), the ones after
    its last; never fewer than the check's."""
    from .directed import DIRECTED_PACKINGS

    check = tuple(int(s) for s in check_seeds)
    want = DIRECTED_PACKINGS if packings is None else packings
    if not (isinstance(want, int | np.integer) and want >= 2):
        raise ValueError(f"packings = {want!r}; allowed: an integer >= 2")
    extra = max(want - len(check), 0)
    return check + tuple(range(max(check) + 1, max(check) + 1 + int(extra)))


def directed_check(diagnosis: Diagnosis, confirmation: Confirmation | None,
                   library: EmulatorLibrary, names: Sequence[str], store=None,
                   packings: int | None = None, limits: dict | None = None):
    """The DEM test aimed at each candidate (:mod:`cohesion_sa.gap.directed`) of a lab the
    diagnosis leaves at "no gap": the calibrated baseline's check runs (reused) and its runs on
    the packings after them (:func:`directed_seeds`, ``packings`` in all) against each
    candidate's on the same packings at its reference magnitude (run here, through ``store``),
    each candidate tested at the share of the level its range's part below its detection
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
    emulators' calibration of it to the lab) on the check's packings beside the baseline's
    runs (:func:`confirm`), and it explains the gap where its runs fit the lab
    (``p_after`` >= CLOSE_LEVEL) and leave it along its direction within the two-sided 5 %
    point (:func:`cohesion_sa.gap.directed.directed_after`): "explained" by it, else
    "unexplained" (a gap the DEM sees that the candidate it points to does not account for).
    The omnibus rules (:func:`dem_settles`, the shrink bar) cannot judge it: they read the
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


def dem_detected(diagnosis: Diagnosis) -> Diagnosis:
    """The diagnosis re-decided as where the baseline misses the lab (the DEM's finding,
    :func:`dem_detection`): the candidates counted as supported at the closed-testing level
    :data:`cohesion_sa.gap.diagnose.EXPLAIN_LEVEL`, as after an emulated gap (the global test
    came first, here the DEM's); "explained" by a supported candidate that closes the gap,
    else "unexplained". The emulators saw no gap, so their "closes" says little: the
    candidate's DEM runs then decide (:func:`dem_settles`, in :func:`diagnose_lab`)."""
    cands = [dataclasses.replace(c, level=EXPLAIN_LEVEL) for c in diagnosis.candidates]
    verdict, best = decide(False, [(c.name, c.supported, c.fit.p_value) for c in cands])
    return dataclasses.replace(diagnosis, verdict=verdict, best=best, candidates=cands)


VETO_POWER = 0.9
"""The veto needs a DEM check that could have seen the gap: its power to find the emulated gap
at :data:`CONFIRM_LEVEL` (:func:`dem_check_power`) must be at least this (the power the
detection limits use, :data:`cohesion_sa.gap.identifiability.POWER`). A check that would miss
a real gap of that size half the time says nothing when it misses this one. Seen on the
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
    (:data:`CONFIRM_LEVEL`) though they could have (:data:`VETO_POWER`; ``power`` the check's,
    :func:`veto_power` if None), unless the named effect's own runs overrule it
    (:func:`effect_runs_overrule`). A candidate supported while the baseline fits (strong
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

    ``saturated`` (:func:`at_range_bound`): the candidate was calibrated against an end of its
    magnitude's range. Then a DEM miss at the gap level refutes it even where its gap is smaller
    than the baseline's: the data ask for more of the effect than its range holds (or for none
    of it), so no recalibration within the range can be expected to close the gap; an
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
    cannot be recalibrated within its range to close the gap (:func:`dem_refutes`)."""
    return calibration_at_bound(candidate.calibration, space, baseline_names)


def calibration_at_bound(cal, space: ParameterSpace, baseline_names: Sequence[str]) -> bool:
    """:func:`at_range_bound` of a calibration ``cal`` (a
    :class:`cohesion_sa.gap.calibrate.Calibration` in ``space``)."""
    base = set(baseline_names)
    return any(magnitude_at_bound(space[n], float(cal.x[i]), cal.interval[i])
               for i, n in enumerate(space.names) if n not in base)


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
    candidate is :func:`at_range_bound`): a refuted "explained" becomes "unexplained" where a
    gap stands (the baseline misses the lab, emulated or by the DEM check), else "no_gap"."""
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
    DEM check's runs at the emulators' calibration (``shrink``, :attr:`Confirmation.shrink`) or
    by its DEM-refined runs (``refined_shrink``, :attr:`Refinement.shrink`), either one. A
    measure that is None or NaN (not run) is not counted; with neither, nothing is judged
    (True)."""
    shrinks = [float(s) for s in (shrink, refined_shrink) if s is not None and s == s]
    return not shrinks or max(shrinks) >= SHRINK_BAR


def _emulated_curve(emulator, params, grid):
    """The emulated curve at ``params`` on ``grid``, or None for an emulator without curves."""
    try:
        X = np.array([[params[n] for n in emulator.space.names]])
        return np.column_stack([grid, emulator.predict_curves(X, grid)[0][0]])
    except (AttributeError, ValueError):
        return None


def _finite_lines(ax):
    ys = (np.asarray(ln.get_ydata(), dtype=float) for ln in ax.get_lines())
    return [y for y in ys if np.isfinite(y).any()]


def _recoil_only_below(ax, frac: float) -> bool:
    """Whether the curves drawn on ``ax`` go below ``-frac`` times the highest peak, and only
    after their own peaks (a rupture's recoil, not a force offset or a failed run)."""
    lines = _finite_lines(ax)
    if not lines:
        return False
    top = max(float(np.max(y[np.isfinite(y)])) for y in lines)
    if not top > 0:
        return False
    deep = False
    for y in lines:
        y = np.where(np.isfinite(y), y, 0.0)
        k = int(np.argmax(y))
        if np.any(y[: k + 1] < -frac * top):
            return False  # below the axis before the peak: show everything
        deep |= bool(np.any(y[k:] < -frac * top))
    return deep


def baseline_label(confirmation: Confirmation, refined: Refinement | None = None,
                   detection: dict | None = None) -> str:
    """The legend of the check's baseline DEM runs: their gap, and the refined baseline's where
    one was run (``refined``, or a DEM detection's refined runs, which decide its answer)."""
    if refined is not None:
        return f"baseline DEM (gap {confirmation.gap_before:.2f}; refined {refined.gap_before:.2f})"
    if detection is not None:
        return (f"baseline DEM (gap {confirmation.gap_before:.2f}; refined "
                f"{detection['gap_refined']:.2f}, p {detection['p_refined']:.2f})")
    return f"baseline DEM (gap {confirmation.gap_before:.2f})"


def rupture_rows(diagnosis: Diagnosis, confirmation: Confirmation | None,
                 name: str | None = None, why: str | None = None) -> list[dict]:
    """What the overlay's rupture panel draws: one row per source of fracture offsets (mm from
    mid-length), each ``{"label", "color", "values", "mean", "sd"}``. The lab's replicates; with
    a DEM check, its baseline runs and (``name``, where its runs exist; ``why``: the reason the
    DEM set them aside, as the curve panel gives it) the candidate's; without one, the
    calibrated models' emulated means with the replicate sd the test judged by (``values``
    empty). A label counts the runs that recorded a rupture, "k of m" where some did not.
    Empty where the diagnosis did not judge where the specimens broke."""
    if diagnosis.lab is None or FRACTURE not in diagnosis.baseline.features:
        return []
    j = FEATURES.index(FRACTURE)

    def specimens(label, color, F, note=None):
        v = np.asarray(F, float)[:, j]
        m = v.size
        v = v[np.isfinite(v)]
        count = f"{v.size}" if v.size == m else f"{v.size} of {m}"
        label = f"{label} ({count}{', ' + note if note else ''})"
        return {"label": label, "color": color, "values": v,
                "mean": float(v.mean()) if v.size else float("nan"), "sd": float("nan")}

    rows = [specimens("lab", "0.35", diagnosis.lab.values)]
    if confirmation is not None:
        if confirmation.baseline_features is not None:
            rows.append(specimens("baseline DEM", "tab:red", confirmation.baseline_features))
        if name and confirmation.extended_features is not None:
            rows.append(specimens(f"+ {name} DEM", "tab:blue", confirmation.extended_features,
                                  why))
        return rows
    fits = [("baseline (emulated)", "tab:red", diagnosis.baseline)]
    best = diagnosis.best_candidate
    if best is not None:
        fits.append((f"+ {best.name} (emulated)", "tab:blue", best.fit))
    for label, color, fit in fits:
        cal = fit.calibration
        rows.append({"label": label, "color": color, "values": np.zeros(0),
                     "mean": float(cal.features[j]), "sd": float(np.sqrt(cal.covariance[j, j]))})
    return rows


def _rupture_panel(cx, rows) -> None:
    """The rows of :func:`rupture_rows` as a strip plot: each specimen a dot (spread over a
    fixed vertical jitter, no random draw), its row's mean a bar; an emulated row its mean with
    +-1 replicate sd."""
    for y, row in enumerate(rows):
        v = row["values"]
        if v.size:
            jitter = np.linspace(-0.18, 0.18, v.size) if v.size > 1 else np.zeros(1)
            cx.scatter(v, y + jitter, s=18, color=row["color"], alpha=0.8, zorder=3)
            cx.plot([row["mean"]] * 2, [y - 0.3, y + 0.3], color=row["color"], lw=2)
        else:
            cx.errorbar(row["mean"], y, xerr=row["sd"], fmt="o", color=row["color"],
                        capsize=3, ms=5)
    cx.set_yticks(range(len(rows)), [r["label"] for r in rows], fontsize=7)
    cx.set_ylim(len(rows) - 0.5, -0.5)
    ends = [float(v) for r in rows for v in (*r["values"], r["mean"] + np.nan_to_num(r["sd"]))
            if np.isfinite(v)]
    cx.set_xlim(0.0, 1.08 * max(ends) if ends and max(ends) > 0 else None)
    cx.set_xlabel("rupture: distance from mid-length (mm)")
    cx.set_title("where the specimens broke (bar: mean)", fontsize=9)


def overlay_plot(path, lab_curves, diagnosis: Diagnosis, confirmation: Confirmation | None,
                 library: EmulatorLibrary | None = None,
                 set_aside: tuple[str, str] | None = None,
                 refined: Refinement | None = None, detection: dict | None = None):
    """Lab replicates, baseline and extended model curves; the feature z-scores beside them
    (``set_aside``: (candidate, why) when the DEM check set the emulators' answer aside -- its
    DEM runs are drawn dashed and labelled so; ``refined``: the DEM-refined gaps, given in the
    legend beside the check's; ``detection``: a DEM detection's refined baseline, likewise,
    :func:`baseline_label`); and, where the diagnosis judged where the specimens broke, a third
    panel with the lab's fracture offsets beside the models' (:func:`rupture_rows`)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    name, why = ((diagnosis.best, None) if diagnosis.best or set_aside is None else set_aside)
    rows = rupture_rows(diagnosis, confirmation, name, why)
    if rows:
        fig, (ax, bx, cx) = plt.subplots(1, 3, figsize=(14.5, 4.2), width_ratios=(1.6, 1, 0.8))
        _rupture_panel(cx, rows)
    else:
        fig, (ax, bx) = plt.subplots(1, 2, figsize=(11, 4.2), width_ratios=(1.6, 1))
    for i, c in enumerate(lab_curves.values()):
        ax.plot(c[:, 0], c[:, 1], color="0.55", lw=0.9, label="lab replicates" if i == 0 else None)
    best = diagnosis.best_candidate
    if confirmation is not None:
        label = baseline_label(confirmation, refined, detection)
        for i, c in enumerate(confirmation.baseline_curves):
            ax.plot(*c.T, color="tab:red", lw=1.1, alpha=0.8, label=label if i == 0 else None)
        for i, c in enumerate(confirmation.extended_curves or ()):
            ax.plot(*c.T, color="tab:blue", lw=1.1, alpha=0.8, ls="--" if why else "-",
                    label=f"+ {name} DEM (gap {confirmation.gap_after:.2f}"
                    + (f", {why})" if why else f"; refined {refined.gap_after:.2f})" if refined
                       else ")") if i == 0 else None)
    elif library is not None:
        u_end = max(float(c[-1, 0]) for c in lab_curves.values())
        grid = np.linspace(0.0, 1.3 * u_end, 300)
        c = _emulated_curve(library.baseline, diagnosis.baseline.calibration.params, grid)
        if c is not None:
            ax.plot(*c.T, color="tab:red", lw=1.4, ls="--",
                    label=f"baseline (emulated, gap {diagnosis.gap_before:.2f})")
        if best is not None:
            c = _emulated_curve(library.candidates[best.name], best.calibration.params, grid)
            if c is not None:
                ax.plot(*c.T, color="tab:blue", lw=1.4, ls="--",
                        label=f"+ {best.name} (emulated, gap {diagnosis.gap_after:.2f})")
    ax.set_xlabel("grip displacement (mm)")
    ax.set_ylabel("force (N)")
    # a specimen's snap-back at rupture can drive the grip force negative for a sample or two,
    # to a few times the peak: below -10 % of the highest peak the axis cuts it off
    if _recoil_only_below(ax, 0.1):
        top = max(float(np.max(y[np.isfinite(y)])) for y in _finite_lines(ax))
        ax.set_ylim(-0.1 * top, 1.08 * top)
        ax.text(0.99, 0.02, "rupture recoil below the axis: cut off", transform=ax.transAxes,
                ha="right", va="bottom", fontsize=7, color="0.4")
    ax.set_title(f"diagnosis: {diagnosis.verdict}" + (f" — {diagnosis.best}"
                                                       if diagnosis.best else ""))
    ax.legend(fontsize=8)
    ax.set_xlim(left=0)

    names = [f for f in FEATURES if f in diagnosis.baseline.features]
    y = np.arange(len(names))
    zb = [diagnosis.baseline.features[f].z for f in names]
    bx.barh(y + 0.2, zb, height=0.4, color="tab:red", label="baseline")
    if best is not None:
        zc = [best.fit.features[f].z if f in best.fit.features else np.nan for f in names]
        bx.barh(y - 0.2, zc, height=0.4, color="tab:blue", label=f"+ {best.name}")
    thr = next(iter(diagnosis.baseline.features.values())).threshold
    for t in (-thr, thr):
        bx.axvline(t, color="k", ls=":", lw=1)
    bx.set_yticks(y, [f"{n}\n({diagnosis.baseline.features[n].region})" for n in names],
                  fontsize=7)
    bx.invert_yaxis()
    bx.set_xlabel("lab − model (standardised)")
    bx.set_title("features (dotted: family-wise 1 % threshold)", fontsize=9)
    bx.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return Path(path)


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


def clearance_line(clear: dict, p_check=None) -> str:
    """The summary's line for a refined clearance record (:func:`refined_clearance`);
    ``p_check``: the DEM check's p for the baseline (at or above :data:`CONFIRM_LEVEL` where the
    check's power was too low for the veto to act on it)."""
    check = ("confirmed" if p_check is None or p_check < CONFIRM_LEVEL else
             f"did not rule out (p = {p_check:.3g}, too weak a check to veto it)")
    return (f"the emulators named {clear['emulated_best']} for a gap the DEM check {check}, "
            "but the baseline recalibrated with its emulator corrected by those runs fits the "
            f"lab on fresh packings (p = {clear['p_before_refined']:.3g} >= {clear['level']:g}, "
            f"gap {clear['gap_before_refined']:.2f}): the emulators' calibration error, not a "
            "gap")


def runoff_line(runoff: dict) -> str:
    """The summary's line for a DEM runoff record (:func:`dem_runoff`)."""
    refined = "refined_gap_before" in runoff

    def figures(r):
        out = f"{r['candidate']} gap after {r['gap_after']:.2f} (p = {r['p_after']:.3g}"
        if refined:
            out += (f"; refined {r['refined_gap_after']:.2f}, p = {r['refined_p_after']:.3g}, "
                    f"closing {r['refined_shrink']:.0%}")
        return out + ")"

    head = (f"the emulators could not tell {runoff['emulated_best']} from "
            + ", ".join(r["candidate"] for r in runoff["runs"][1:])
            + f" (likelihood ratios within {runoff['margin']:g}), so their DEM runs decided"
            + (f" (refined baseline gap {runoff['refined_gap_before']:.2f})" if refined else "")
            + ": " + "; ".join(figures(r) for r in runoff["runs"]) + "; ")
    win = runoff["winner"]
    if runoff.get("decided_by") == "refined":
        return head + (f"{win}'s refined runs fit the lab closing at least "
                       f"{runoff['refined_bar']:.0%} of the gap, and its two blocks of runs come "
                       f"nearest of those that do: {win} named")
    lead = (f"no runner's refined runs fit the lab closing {runoff['refined_bar']:.0%} of the "
            "gap, so the first runs decide: " if refined else "")
    return head + lead + (
        f"nearest: {win}" if win == runoff["nearest"] else
        f"{win} kept ({runoff['nearest']}'s nearer runs do not settle the gap: p >= "
        f"{CLOSE_LEVEL:g} and nearer than the baseline's)")


def summary_text(result: dict) -> str:
    """A few lines: the verdict, where the baseline misses, the ranking, the DEM check."""
    base = result["baseline"]
    lines = [f"verdict: {result['verdict']}" + (f" ({result['best']})" if result["best"] else "")
             + (f"; cannot be told from: {', '.join(result['alternatives'])}"
                if result.get("alternatives") else "")]
    where = ", ".join(f"{r} ({', '.join(names)})" for r, names in base["regions"].items()
                      if names)
    lines.append(f"baseline misfit p = {base['p_value']:.3g} (a gap below "
                 f"{base.get('level', GAP_LEVEL):g}); gap "
                 f"{result['gap_before']:.2f} replicate sd; significant in: "
                 f"{where or 'no region'}")
    if "fractures_used" in result:
        lines.append("where the specimens broke: " + (
            "judged (fracture_offset, region rupture)" if result["fractures_used"] else
            "not judged (no fracture positions given, or the library does not emulate them)"))
    if result.get("library_level_runs"):
        how = ("refitted on their training runs and" if result.get("library_level_refit")
               else "level-corrected on")
        lines.append(f"emulators {how} {result['library_level_runs']} runs a model "
                     "on other packings (cohesion_sa.gap.level)")
    left_out = [f for f in CURVE_FEATURES if f not in result.get("features_used", CURVE_FEATURES)]
    if left_out:
        lines.append(f"left out of the judgement: {', '.join(left_out)}")
    refuted = result.get("dem_refuted")
    for c in result["candidates"]:
        lines.append(f"  {c['name']:<12} LR {c['likelihood_ratio']:7.1f}  p {c['evidence_p']:.2g}"
                     f"  supported: {c['supported']!s:<5}  closes gap: {c['closes_gap']}"
                     + ("  (refuted by its DEM runs)" if refuted
                        and c["name"] == refuted["emulated_best"] else "")
                     + ("  (its DEM runs close too little of the gap)"
                        if result.get("dem_shrink_bar")
                        and c["name"] == result["dem_shrink_bar"]["emulated_best"] else ""))
    limits = result.get("detection_limits")
    if limits:
        k = result.get("replicates")
        lines.append(f"no gap; with {k} replicates these would have been seen (90 %): " + "; ".join(
            f"{v['parameter']} >= {v['limit']:.3g}" if v["limit"] is not None
            else f"{v['parameter']}: at no magnitude in its range" for v in limits.values()))
    dc = result.get("dem_confirmation")
    if dc:
        after = dc["gap_after"]
        power = result.get("dem_check_power")
        seeds = dc["seeds"]
        where = (f"packings {min(seeds)}-{max(seeds)}, " if seeds == list(
            range(min(seeds), max(seeds) + 1)) else "")
        lines.append(f"DEM check ({where}{len(seeds)} specimens): gap before "
                     f"{dc['gap_before']:.2f} (p = {dc['p_before']:.3g}"
                     + (f"; power {power:.2f} to see the emulated gap" if power is not None
                        else "") + ")"
                     + (f", after {after:.2f} (p = {dc.get('p_after', float('nan')):.3g}, "
                        f"shrink {dc['shrink']:.0%})" if after is not None else ""))
    ref = result.get("dem_refined")
    if ref:
        lines.append(f"DEM-refined calibrations ({len(ref['seeds'])} fresh specimens each, the "
                     f"emulators corrected by the check's runs): gap before "
                     f"{ref['gap_before']:.2f} (p = {ref['p_before']:.3g}), after "
                     f"{ref['gap_after']:.2f} (p = {ref['p_after']:.3g}, shrink "
                     f"{ref['shrink']:.0%})")
    if refuted:  # right under the verdict, as the veto
        gaps = f"gap {refuted['gap_before']:.2f} -> {refuted['gap_after']:.2f}"
        if refuted.get("at_range_bound") and refuted["gap_after"] <= refuted["gap_before"]:
            why = (f"miss the lab (p = {refuted['p_after']:.3g}, {gaps}) with its magnitude "
                   "calibrated against an end of its range")
        else:
            why = f"miss the lab by more than the baseline's ({gaps})"
        lines.insert(1, f"the emulators named {refuted['emulated_best']}, but its DEM runs "
                     f"{why}: refuted, not an explanation")
    arb = result.get("dem_arbiter")
    if arb:  # right under the verdict: the emulated lines show the candidate short of closing
        runs = (f"(p = {arb['p_after']:.3g}, gap {arb['gap_before']:.2f} -> "
                f"{arb['gap_after']:.2f})")
        why = (f"no candidate has the evidence to be named (the top-ranked, "
               f"{arb['candidate']}, at likelihood-ratio p = {arb['evidence_p']:.3g})"
               if arb.get("unsupported") else
               f"the emulators left {arb['candidate']} short of closing the gap (misfit "
               f"p = {arb['emulated_p']:.3g}, closing at {arb['level']:g})")
        lines.insert(1, why + ", so its DEM runs decide: they "
                     + (f"fit the lab {runs}, nearer than the baseline's"
                        if arb["explains"] else f"do not {runs}"))
    det = result.get("dem_detection")
    if det:  # right under the verdict: the emulated lines below show no gap
        runs = (f"the DEM runs of the calibrated baseline miss the lab (p = {det['p_before']:.3g}"
                f" < {det['level']:g})")
        refined = (f"its DEM-refined calibration on {len(det['seeds'])} fresh packings "
                   f"(p = {det['p_refined']:.3g})")
        tried = (f"; {det['candidate']}'s DEM runs "
                 + ("(the top-ranked candidate, none supported by the emulators) "
                    if det.get("unsupported") else "")
                 + ("fit it" if det["explains"] else "do not fit it")
                 if det.get("candidate") else "")
        lines.insert(1, f"the emulators saw no gap, but {runs} and so do those of {refined}: "
                     f"a gap the emulators missed{tried}" if det["detects"] else
                     f"{runs}, but not those of {refined}: the emulators' calibration error, "
                     "not a gap")
    look = result.get("dem_second_look")
    if look:  # after the line of the rule it reconsidered (refutation, arbiter, detection)
        runs = (f"p = {look['p_after']:.3g}, gap {look['gap_before']:.2f} -> "
                f"{look['gap_after']:.2f}")
        at = 2 if lines[1].startswith(("the emulators", "no candidate has")) else 1
        lines.insert(at, f"second look at {look['candidate']}: its first DEM runs (at the "
                     "emulators' calibration) turned it down; with it and the baseline "
                     "recalibrated, their emulators corrected by those runs, its runs on "
                     f"{len(look['seeds'])} fresh packings "
                     + (f"fit it ({runs}): the first miss was the emulator's error, and "
                        f"{look['candidate']} stands" if look["overturns"] else
                        f"do not fit it either ({runs})"))
    clear = result.get("dem_refined_clearance")
    if clear:  # right under the verdict: the lines below still show the gap and the effect
        lines.insert(1, clearance_line(clear, (result.get("dem_confirmation") or {}).get(
            "p_before")))
    over = result.get("dem_overrule")
    if over:  # right under the verdict: the named effect stands against those rules
        said = []
        if "veto" in over["rules"]:
            said.append(f"the DEM runs of the calibrated baseline do not miss the lab (p = "
                        f"{over['p_before']:.3g} >= {over['level']:g})")
        if "refined clearance" in over["rules"]:
            said.append("the baseline recalibrated with its emulator corrected by the check's "
                        f"runs fits the lab on fresh packings (p = "
                        f"{over['p_before_refined']:.3g} >= {over['level_refined']:g})")
        base = " and ".join(said)
        lines.insert(1, f"{base}, but {over['candidate']}'s DEM runs fit it (p = "
                     f"{over['p_after']:.3g}) closing {over['shrink']:.0%} of the DEM gap "
                     f"({over['gap_before']:.2f} -> {over['gap_after']:.2f}; at least "
                     f"{over['bar']:.0%} asked): they overrule the {over['rule']}")
    short = result.get("dem_shrink_bar")
    if short:  # right under the verdict: the lines below show the effect and its shrinks
        refined = ("" if short["shrink_refined"] is None else
                   f", its DEM-refined runs {short['shrink_refined']:.0%}")
        lines.insert(1, f"{short['emulated_best']} was named, but its DEM runs close "
                     f"{short['shrink']:.0%} of the gap{refined}: less than {short['bar']:.0%}"
                     " by either, no explanation of the gap")
    veto = result.get("dem_veto")
    if veto:  # right under the verdict: the emulated lines below still show that gap
        lines.insert(1, f"the emulators saw a gap ({veto['emulated_verdict']}"
                     + (f": {veto['emulated_best']}" if veto["emulated_best"] else "")
                     + f") that the DEM runs of the calibrated baseline do not show (p = "
                     f"{veto['p_before']:.3g} >= {veto['level']:g}"
                     + (f", with power {veto['power']:.2f} to see it" if "power" in veto else "")
                     + "): an emulator error, not a gap")
    runoff = result.get("dem_runoff")
    if runoff:  # first under the verdict: it came before every other DEM rule
        lines.insert(1, runoff_line(runoff))
    aimed = result.get("dem_directed")
    if aimed:  # last: a report beside the verdict, not a part of it
        lines.append(directed_line(aimed))
    return "\n".join(lines)


def directed_line(aimed: dict) -> str:
    """The summary's line of the DEM test aimed at each candidate (:func:`directed_check`) and,
    where it decided, of its decision (:func:`directed_decision`)."""
    thr = aimed.get("thresholds") or dict.fromkeys(aimed["z"], aimed.get("threshold"))
    zs = ", ".join(f"{c} {z:.1f} ({thr[c]:.2f})" for c, z in aimed["z"].items()
                   if np.isfinite(z))
    dec = aimed.get("decision")
    said = (f"it sees a gap pointing to {aimed['pointed']}" if aimed["seen"] else
            "it sees no gap either")
    if dec is not None:
        said += (f"; {dec['candidate']}'s runs at its calibrated point fit the lab (p = "
                 f"{dec['p_after']:.3g}) and leave it {dec['z_after']:.1f} along its direction"
                 f" (within +-{dec['bound']:.2f}): it explains the gap" if dec["explains"] else
                 f"; {dec['candidate']}'s runs at its calibrated point (p = "
                 f"{dec['p_after']:.3g}, {dec['z_after']:.1f} along its direction, +-"
                 f"{dec['bound']:.2f} asked) do not account for it: unexplained")
        how = "the verdict follows it"
    else:
        how = "reported, the verdict stands"
    return (f"DEM test aimed at each candidate ({len(aimed['seeds'])} packings, each candidate "
            f"at its reference magnitude; {how}): z (and the point it must pass, at its share "
            f"of {aimed['level']:.0%} over the candidates) {zs or 'none'}: {said}")


def report_markdown(result: dict, diagnosis: Diagnosis) -> str:
    """The report: verdict, the feature table (lab, baseline, best candidate), the ranking."""
    best = diagnosis.best_candidate
    rows = ["| feature | region | lab mean | baseline | z | " +
            (f"+ {best.name} | z |" if best else ""),
            "|---|---|---|---|---|" + ("---|---|" if best else "")]
    for f in FEATURES:
        g = diagnosis.baseline.features.get(f)
        if g is None:
            continue
        mark = " **gap**" if g.significant else ""
        row = f"| {f} | {g.region} | {g.lab:.3f} | {g.model:.3f} | {g.z:+.2f}{mark} |"
        if best is not None and f in best.fit.features:
            h = best.fit.features[f]
            row += f" {h.model:.3f} | {h.z:+.2f}{' **gap**' if h.significant else ''} |"
        rows.append(row)
    refuted = (result.get("dem_refuted") or {}).get("emulated_best")
    short = (result.get("dem_shrink_bar") or {}).get("emulated_best")
    cands = ["| candidate | LR | p | supported | closes gap (emulated) | magnitude (95 % interval) "
             "|", "|---|---|---|---|---|---|"]
    for c in diagnosis.candidates:
        extra = [n for n in c.calibration.params if n not in diagnosis.baseline.calibration.params]
        ci = c.fit.to_dict()["params_interval"]
        mag = ", ".join(f"{n} = {c.calibration.params[n]:.3g} ({ci[n][0]:.3g}–"
                        f"{ci[n][1]:.3g})" for n in extra)
        cands.append(f"| {c.name} | {c.likelihood_ratio:.1f} | {c.evidence_p:.2g} | "
                     f"{c.supported} | {c.closes_gap}"
                     f"{' (refuted by its DEM runs)' if c.name == refuted else ''}"
                     f"{' (its DEM runs close too little of the gap)' if c.name == short else ''}"
                     f" | {mag} |")
    params = ", ".join(f"{k} = {v:.4g}" for k, v in diagnosis.baseline.calibration.params.items())
    return "\n".join([
        f"# Gap diagnosis of {result['lab']}", "", "```", result["summary"], "```", "",
        f"Baseline calibrated to: {params}", "",
        "Features (lab mean of the replicates; models: emulated means at their calibrated "
        "parameters; z: standardised residual, a gap beyond the family-wise 1 % threshold "
        f"{next(iter(diagnosis.baseline.features.values())).threshold:.2f})", "",
        *rows, "", "Candidates (each adds one parameter; LR = J_baseline - J_candidate, p its "
        "null p-value; the interval is the Laplace approximation at the best point, nan where "
        "the misfit is flat there)", "", *cands,
        "", "![overlay](overlay.png)", ""])


def refined_clearance(diagnosis: Diagnosis, refinement: Refinement | None,
                      detection: dict | None = None,
                      confirmation: Confirmation | None = None) -> dict | None:
    """An "explained" answer to a gap the emulators saw falls to "no gap" when the refined
    baseline -- recalibrated with its emulator conditioned on the DEM check's runs and run on
    fresh packings (:func:`refine`) -- fits the lab at :data:`CONFIRM_LEVEL`: corrected for the
    emulators' calibration error, the baseline leaves no gap for an effect to explain (as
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


def _veto_and_refute(settled: Diagnosis, conf: Confirmation | None, library: EmulatorLibrary):
    """(the check's power, the diagnosis after :func:`dem_veto`, whether its best candidate is
    :func:`at_range_bound`, the diagnosis after :func:`dem_refute` as well)."""
    power = veto_power(settled, conf) if conf is not None else None
    vetoed = dem_veto(settled, conf, power)
    best = vetoed.best_candidate
    saturated = (conf is not None and best is not None and at_range_bound(
        best, library.candidates[best.name].space, library.baseline.space.names))
    return power, vetoed, saturated, dem_refute(vetoed, conf, saturated)


def set_aside_answer(result: dict, emulated, *, cleared=None, short=None, arbiter=None,
                     detection=None) -> tuple[str, str] | None:
    """(candidate, why) when the DEM runs set an emulated answer aside, for the overlay to
    draw as such; None when they did not (or a decision of the directed test stands). The
    first that applies: the refined DEM found no gap (``cleared``), the candidate's runs closed
    too little of it (``short``), its runs refuted it, the DEM veto took the gap away, the
    arbiter's or the detection's candidate missed the lab."""
    if (result.get("dem_directed") or {}).get("decision"):
        return None
    if cleared is not None:
        return cleared["emulated_best"], "no gap by the refined DEM"
    if short is not None:
        return short["emulated_best"], "closes too little of the gap"
    if "dem_refuted" in result:
        return result["dem_refuted"]["emulated_best"], "refuted"
    if "dem_veto" in result and emulated.best:
        return emulated.best, "no gap by the DEM"
    if arbiter is not None and not arbiter["explains"]:
        return arbiter["candidate"], "misses the lab"
    if detection is not None and detection.get("candidate") and not detection.get("explains"):
        return detection["candidate"], "misses the lab"
    return None


def diagnose_lab(lab_path, library: EmulatorLibrary, *, effects: Sequence[str] | None = None,
                 confirm_runs: bool = True, seed: int = 0, out_dir=None,
                 store=None, fractures=None, use_fractures: bool = True,
                 dem_specimens: int | None = None,
                 features: Sequence[str] | None = None, refine_runs: bool = True,
                 directed: str = "off", packing_base: int | None = None) -> dict:
    """Diagnose one lab file with the library; optionally confirm by DEM (through the run
    ``store`` if given) on ``dem_specimens`` packings per model (None: :func:`confirm_seeds`,
    twice the lab's replicates, 6 to 24); write the report. The DEM runs take their packings
    from ``packing_base`` on (None: the lab's own, :func:`lab_packing_base`; the result's
    ``packing_base``).

    Where each specimen broke comes from ``fractures`` (a ``replicate,fracture_offset_mm``
    file, :func:`cohesion_sa.gap.synth.read_fractures`) or, when that is None, from
    ``NAME.fractures.csv`` beside the lab file if there is one; ``use_fractures=False`` leaves
    them out (the curves alone). ``features``: judge only these
    (:func:`cohesion_sa.gap.diagnose.diagnose`; default all the lab has). ``refine_runs``
    (with ``confirm_runs``): an "explained" answer's two models are also recalibrated with
    their emulators corrected by the DEM check's runs and run again on fresh packings
    (:func:`refine`): the refined gap before and after (``dem_refined``); and an emulated "no
    gap" whose DEM check misses the lab is checked so (:func:`dem_detection`), which can turn
    it into a gap. Before the check's first runs turn a named effect down (the refutation,
    the arbiter's or the detection's "no"), the same refinement of both models decides
    (:func:`second_look_refutes`, :func:`dem_settles` on its runs): ``dem_second_look`` in the
    result, ``first_check`` what the first runs alone decided. False skips all three.
    ``directed`` (with ``confirm_runs``): "report" -- a lab left at "no gap" also gets the DEM
    test aimed at each candidate (:func:`directed_check`: the baseline on the packings after
    the check's up to :data:`cohesion_sa.gap.directed.DIRECTED_PACKINGS`, each candidate on all),
    reported as ``dem_directed``, the verdict unchanged; "decide" -- as "report", and where the
    test sees a gap the candidate it points to is run at its calibrated point and decides
    (:func:`directed_decision`: "explained" where its runs account for the gap, else
    "unexplained"); "off" (the default) -- neither.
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
