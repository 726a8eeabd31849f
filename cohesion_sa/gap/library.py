"""The emulator library: DEM training runs of the baseline and of each candidate effect, and
the emulators fitted on them (:func:`build_library`, :class:`EmulatorLibrary`).

:func:`build_library` runs, for the baseline and for each candidate effect, a Latin hypercube of
DEM tensile tests over the calibration space (extended by the effect's magnitude) into the run
store, point i on packing ``TRAINING_SEEDS[i % 8]``, and fits per model a feature emulator
(:class:`cohesion_sa.gap.emulators.GPFeatureEmulator`: what the diagnosis judges) and a curve
emulator (:class:`cohesion_sa.gap.emulators.SurrogateEmulator`: what the overlay draws when no
DEM confirmation is run). The library is saved once and reused for every lab file; its runs
stay in the store, so a rebuild recomputes nothing.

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

import zlib
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .. import designs
from ..execution import run_design
from ..space import PAPER_MIDDLE, ParameterSpace, paper_space
from ..store import open_store
from .diagnose import GAP_LEVEL, LEVELLED_GAP_LEVEL
from .emulators import GPFeatureEmulator, ModelEmulator, SurrogateEmulator
from .features import run_fracture_offset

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


def effect_model(config: str, effect: str | None):
    """The DEM tensile model of ``config`` with ``effect`` switched on (None: the baseline)."""
    from reference_dem.effects.model import EffectTensileModel

    return EffectTensileModel(config, effects=(effect,) if effect else ())


def model_space(effect: str | None) -> ParameterSpace:
    """The parameters a model is calibrated in: :func:`calibration_space`, with ``effect``'s own
    parameter after them (None: the baseline's)."""
    from reference_dem.effects.model import effect_space

    base = calibration_space()
    return effect_space(base, [effect]) if effect else base


_model, _space = effect_model, model_space  # the names studies and older scripts import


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
    frame = run_design(effect_model(config, effect), design, store, point_seeds=list(seeds),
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
    space = model_space(effect)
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
                  level_runs: int | None = None,
                  level_refit: bool = False) -> EmulatorLibrary:
    """Run the training designs (reusing stored runs; ``retry_failed`` recomputes the ones
    stored as failed) and fit the emulators; then each model's emulator is moved to the level
    of ``level_runs`` runs on other packings (:func:`cohesion_sa.gap.level.level_library`;
    None: :data:`cohesion_sa.gap.level.LEVEL_RUNS`, the library ``cohesion-sa diagnose`` builds
    and the blind checks score; 0: no level correction, the raw library); ``level_refit``
    refits each emulator on its training and level runs together instead of shifting it
    (:func:`cohesion_sa.gap.level.refit_on_level`)."""
    from .level import LEVEL_PACKINGS, LEVEL_RUNS, MIN_LEVEL_RUNS

    if level_runs is None:
        level_runs = LEVEL_RUNS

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
