"""The level correction: each emulator moved to the mean of a population of packings.

An emulator of the library learns its model's mean over the packings its training runs were
made on, :data:`cohesion_sa.gap.pipeline.TRAINING_SEEDS` (eight). Their mean is one draw of the
packing population's: at Table 1's middle point the baseline emulator of the quick library
stands off 492 runs on other packings by 0.35 - 0.8 sd in the pre-peak drops, the fracture
offset, the energy, F_max and the nonlinearity (docs/STATUS.md, #6 session 34), the size of
the sampling error of an eight-packing mean (1/sqrt(8) = 0.35 sd) and more. A lab's specimens
are other packings, so the emulated test judges every lab against that offset as well as
against the model: on the effect-free labs of the blind sets 2077-2089 it ran at 7.7 % against
its nominal 1 %, and the offset lies along some effects' directions (viscosity's).

The correction: ``n`` further runs of the model (:data:`LEVEL_RUNS`), point i of a Latin
hypercube over the emulator's space on packing :data:`LEVEL_PACKINGS` [i] (each run a packing
of its own, none a training packing nor one the diagnosis' DEM checks or the labs take), give
per feature the mean residual b = mean_i (F_i - mu(x_i)) and its standard error (the
residuals' sd, floored at :data:`cohesion_sa.gap.features.SD_FLOOR`, over sqrt(n)). The
emulator predicts mu + b thereafter, its sd widened by that error in quadrature
(:meth:`cohesion_sa.gap.emulators.ModelEmulator.with_level`). b is taken as constant over the
space: a packing's idiosyncrasy moves a model's features alike at every parameter point to
first order; the residuals spread over the space also average the emulator's own fit error,
which a single point would carry whole. The mean, not a robust location: Huber's estimate
(tried, session 35) is pulled to the mode of the drop count's residuals, mostly one value (no
drop where the emulator predicts a fraction of one), by up to 0.1 (-0.19 against the mean's
-0.10 for the compliance model); and where a feature saturates (the compliance model's
ductility at its floor on nine tenths of the level runs), whose transition's residuals move its
mean (+0.07), the emulator's own sd there (0.15 - 0.34) is what the calibration weighs it by,
three times that shift and more. ``cohesion-sa diagnose`` builds a new library with it
(:data:`LEVEL_RUNS` runs a model; session 37, after the blind sets 2091-2094 run both ways);
``build_library()`` too since session 40 (``level_runs=0`` builds the bare library), and
:func:`level_library` levels an existing one. A levelled
library declares the baseline's emulated gap at :data:`cohesion_sa.gap.diagnose.
LEVELLED_GAP_LEVEL` (5 %) rather than 1 %: at its nominal size the test flags at 5 % about as
many effect-free labs as the raw one did at 1 % (:attr:`cohesion_sa.gap.pipeline.
EmulatorLibrary.gap_level`).

The **refit** (:func:`refit_on_level`, ``level_library(refit=True)``): the level runs are a
second Latin hypercube over the same space and hold as much about the shape of each feature
as the training runs do; the shift uses them only for one number a feature. Refitted, each
feature GP learns from both designs (the training runs moved by the shift first), kernel and
noise fitted again. Held out at the blind check's points it cut the candidates' emulator error
from 0.60 to 0.44 replicate sd (session 38, docs/results/blind_check_s38). It is opt-in
(``cohesion-sa diagnose --level-refit``): the five blind sets 2091-2095 replayed with it scored
top-1 58/80, no false alarm 38/40, "unexplained when removed" 47/80 against the shifted
library's 60/80, 39/40, 50/80 on the same labs -- closer emulators, no better answers (the
check is bounded by what the labs show, session 30; the DEM rules were set against the
shifted library's test).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .. import designs
from .emulators import _from_zero
from .features import FEATURES, SD_FLOOR, feature_matrix
from .library import EmulatorLibrary, design_runs, model_seed_offset, run_training

LEVEL_PACKINGS = tuple(range(200, 300))
"""Packing seeds of the level runs (compacted into data/packings): past the emulators' training
packings (0-7), the diagnosis' model packings (:data:`cohesion_sa.gap.pipeline.MODEL_PACKINGS`,
8-99) and the synthetic cases' first specimens (100-104), below the blind check's (1000 on)."""

LEVEL_RUNS = 100
"""Level runs per model by default: the correction's standard error is then a tenth of the
specimen scatter (0.1 sd), below the eight training packings' sampling error (0.35 sd) by
3.5x; ~1 s a run at quick, so a library of six models levels in ~5 min on two workers."""

MIN_LEVEL_RUNS = 10
"""Fewest level runs accepted: below it the correction's own error (>= 0.32 sd) is as large as
the offset it corrects."""

LEVEL_DESIGN_SEED = 104729
"""Added to the library's seed for the level runs' Latin hypercubes (other points than the
training designs')."""

@dataclass(frozen=True)
class Level:
    """One model's level correction: ``bias`` and ``bias_sd`` (p,) in FEATURES order (0 for a
    feature the emulator does not predict or too few runs define), from ``used`` (p,) of
    ``runs`` runs on packings ``seeds``."""

    model: str
    bias: np.ndarray
    bias_sd: np.ndarray
    runs: int
    used: np.ndarray
    seeds: tuple

    def in_sd(self, replicate_sd) -> np.ndarray:
        """The correction in units of the model's specimen scatter ``replicate_sd`` (p,)."""
        sd = np.maximum(np.nan_to_num(np.asarray(replicate_sd, float), nan=1.0), SD_FLOOR)
        return self.bias / sd

    def to_dict(self) -> dict:
        return {"model": self.model, "runs": self.runs, "used": self.used.tolist(),
                "packings": [min(self.seeds), max(self.seeds)], "features": list(FEATURES),
                "bias": [round(float(b), 5) for b in self.bias],
                "bias_sd": [round(float(s), 5) for s in self.bias_sd]}


def level_of(emulator, X_physical, F, model: str = "model", seeds=()) -> Level:
    """The level correction of ``emulator`` from runs at ``X`` (n, d) physical with features
    ``F`` (n, p): per feature the mean of F - mu(X) over the runs where both are finite and its
    standard error (module docstring). A feature finite on fewer than :data:`MIN_LEVEL_RUNS`
    runs (or not predicted) is not moved (0 +- 0)."""
    F = np.atleast_2d(np.asarray(F, dtype=float))
    X = np.atleast_2d(np.asarray(X_physical, dtype=float))
    if F.shape != (X.shape[0], len(FEATURES)):
        raise ValueError(f"F has shape {F.shape}; need ({X.shape[0]}, {len(FEATURES)}): one "
                         "row of features per run")
    if X.shape[0] < MIN_LEVEL_RUNS:
        raise ValueError(f"a level correction needs at least {MIN_LEVEL_RUNS} runs, got "
                         f"{X.shape[0]}")
    mu, _ = emulator.predict_features(X)
    R = F - mu
    ok = np.isfinite(R)
    used = ok.sum(axis=0)
    bias, sd = np.zeros(R.shape[1]), np.zeros(R.shape[1])
    for j in np.flatnonzero(used >= MIN_LEVEL_RUNS):
        r = R[ok[:, j], j]
        bias[j] = r.mean()
        sd[j] = max(r.std(ddof=1), SD_FLOOR[j]) / np.sqrt(r.size)
    used[used < MIN_LEVEL_RUNS] = 0
    return Level(model, bias, sd, X.shape[0], used, tuple(int(s) for s in seeds))


def level_design(space, n: int, seed: int) -> designs.Design:
    """The ``n`` points of the level runs: a Latin hypercube over ``space``."""
    n = designs._check_positive_int("n", n)
    if not MIN_LEVEL_RUNS <= n <= len(LEVEL_PACKINGS):
        raise ValueError(f"level runs n = {n}: allowed {MIN_LEVEL_RUNS} .. "
                         f"{len(LEVEL_PACKINGS)} (one packing of LEVEL_PACKINGS a run)")
    return designs.lhs(space, n, seed=seed)


def level_runs(config: str, effect: str | None, space, n: int = LEVEL_RUNS, *,
               store="runs/gap_library", seed: int = 0, run_opts=None):
    """Run model ``effect`` (None: the baseline) at the ``n`` points of :func:`level_design`
    over ``space``, point i on packing ``LEVEL_PACKINGS[i]``, into ``store`` (reusing stored
    runs). Returns (X, F, seeds) of the runs that finished: physical points (m, d), features
    (m, p) and the packings the level runs were given."""
    design = level_design(space, n, seed + LEVEL_DESIGN_SEED + model_seed_offset(effect))
    seeds = LEVEL_PACKINGS[:n]
    X, curves, fractures = design_runs(config, effect, design, seeds, store,
                                       run_opts or {"backend": "serial", "progress": False})
    if len(curves) < MIN_LEVEL_RUNS:
        raise RuntimeError(f"only {len(curves)} of {n} level runs of "
                           f"{effect or 'the baseline'} finished (need {MIN_LEVEL_RUNS})")
    return X, feature_matrix([_from_zero(c) for c in curves], fractures), seeds


def measure_level(config: str, effect: str | None, emulator, n: int = LEVEL_RUNS, *,
                  store="runs/gap_library", seed: int = 0, run_opts=None) -> Level:
    """``emulator``'s level correction (:func:`level_of`) from the ``n`` level runs of model
    ``effect`` over its space (:func:`level_runs`)."""
    X, F, seeds = level_runs(config, effect, emulator.space, n, store=store, seed=seed,
                             run_opts=run_opts)
    return level_of(emulator, X, F, effect or "baseline", seeds)


def refit_on_level(emulator, X_training, F_training, X_level, F_level, level: Level, *,
                   random_state: int = 0):
    """``emulator`` refitted on its training runs moved to the level of the level runs and on
    the level runs themselves (the *refit*, :func:`level_library` ``refit=True``).

    The constant correction of :func:`level_of` moves an emulator's mean and leaves its shape
    as 128 runs on eight packings drew it; the level runs are a second design over the same
    space, each on a packing of its own, and hold as much information about that shape. Here
    the training features are moved by the correction (``level.bias``: the eight packings'
    offset from the population, so both designs stand at one level) and every feature GP is
    fitted again, kernel and noise included, on both designs together. The result predicts at
    the population's level with no offset of its own; its sd keeps the correction's standard
    error in quadrature (``level_sd``), as a levelled emulator's does: the training runs' move
    is known to that error. Held out at the blind check's points (studies/emulator_holdout.py,
    twenty points a candidate on four packings each), the emulators' excess error fell from
    0.60 to 0.44 replicate sd (rms over five candidates and seven features; session 38)."""
    from .emulators import GPFeatureEmulator, ModelEmulator

    X = np.vstack([np.atleast_2d(X_training), np.atleast_2d(X_level)])
    F = np.vstack([np.atleast_2d(F_training) + level.bias, np.atleast_2d(F_level)])
    features = GPFeatureEmulator.fit_features(emulator.space, X, F, random_state=random_state)
    return ModelEmulator(features, emulator.curves, np.zeros(len(FEATURES)), level.bias_sd)


def level_library(library: EmulatorLibrary, n: int = LEVEL_RUNS, *,
                  store="runs/gap_library", seed: int | None = None,
                  workers: int | None = None, backend: str = "local",
                  progress: bool = True, refit: bool = False) -> EmulatorLibrary:
    """A copy of ``library`` with every model's emulator level-corrected (:func:`measure_level`,
    ``n`` runs a model; a correction it had is replaced, measured against the uncorrected
    emulator) and the corrections in ``meta["level"]``; ``seed`` defaults to the library's.
    ``refit``: each emulator is then fitted again on its training runs (from ``store``) moved by
    its correction together with its level runs (:func:`refit_on_level`), and
    ``meta["level"]["refit"]`` says so."""
    if not isinstance(refit, bool):
        raise ValueError(f"refit = {refit!r}; allowed: True or False")
    if library.level_refit:
        raise ValueError("the library's emulators were refitted on their level runs, so no "
                         "uncorrected emulator is left to measure against: level the library "
                         "it was built from")
    seed = library.meta.get("seed", 0) if seed is None else seed
    run_opts = {"backend": backend, "workers": workers, "progress": progress}
    models = {None: library.baseline, **library.candidates}
    training = library.meta.get("runs", {})
    levelled, meta = {}, {}
    for effect, em in models.items():
        bare = em.with_level(np.zeros(len(FEATURES)), np.zeros(len(FEATURES)))
        X, F, seeds = level_runs(library.config, effect, bare.space, n, store=store, seed=seed,
                                 run_opts=run_opts)
        lv = level_of(bare, X, F, effect or "baseline", seeds)
        if refit:
            n_training = training.get(lv.model, {}).get("runs")
            if not n_training:
                raise ValueError(f"refit: the library's meta does not say how many training "
                                 f"runs {lv.model} had; rebuild it with build_library")
            _, Xt, curves, fractures = run_training(library.config, effect, int(n_training),
                                                    store, seed, run_opts)
            Ft = feature_matrix([_from_zero(c) for c in curves], fractures)
            levelled[effect] = refit_on_level(bare, Xt, Ft, X, F, lv, random_state=seed)
        else:
            levelled[effect] = bare.with_level(lv.bias, lv.bias_sd)
        meta[lv.model] = {**lv.to_dict(),
                          "bias_in_sd": [round(float(z), 3) for z in lv.in_sd(em.replicate_sd)]}
    base = levelled.pop(None)
    return EmulatorLibrary(library.config, base, levelled,
                           {**library.meta, "level": {"runs": n, "seed": seed, "refit": refit,
                                                      **meta}})
