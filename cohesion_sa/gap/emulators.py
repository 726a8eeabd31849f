"""Emulators for the diagnosis: feature emulators (what it judges) and curve emulators (what
its pictures show), both trained on DEM runs.

:class:`GPFeatureEmulator` fits one Gaussian process per feature
(:mod:`cohesion_sa.gap.features`: the curve features, and where the specimen broke when the
runs recorded it) with a white-noise term: trained on runs over several packings, its latent
mean is the model's mean over specimens and its noise is the model's own specimen-to-specimen
scatter (:attr:`GPFeatureEmulator.replicate_sd`), the two things the
diagnosis compares with a lab's replicates (:mod:`cohesion_sa.gap.calibrate`).

:class:`SurrogateEmulator` adapts a fitted :class:`cohesion_sa.curve_surrogate.CurveSurrogate`
(which predicts curves on a grid normalised by each curve's end displacement) to curves on an
absolute grid in mm, for the overlay when no DEM confirmation is run. Beyond a predicted curve's
end the force is zero when the curve ended broken (below :data:`BROKEN_FRACTION` of its peak)
and its last value otherwise.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..curve_surrogate import CurveSurrogate
from ..space import ParameterSpace
from ..surrogates import GPSurrogate
from .features import FEATURES, FRACTURE, SD_FLOOR, feature_matrix

BROKEN_FRACTION = 0.1
"""A predicted curve whose last force is below this fraction of its peak ended broken: beyond
its end the force is zero (otherwise its last value)."""


def _from_zero(curve) -> np.ndarray:
    """The curve with displacements below zero set to zero.

    A released sample can start under a small residual compression, which a compliant rig (the
    compliance effect) records as a slightly negative displacement (-0.03 mm seen); the curve
    surrogate's normalised grid starts at zero displacement.
    """
    c = np.array(curve, dtype=float)
    c[:, 0] = np.maximum(c[:, 0], 0.0)
    return c


@dataclass
class SurrogateEmulator:
    """A curve surrogate over ``space`` (fitted on design coordinates) as a curve emulator."""

    space: ParameterSpace
    surrogate: CurveSurrogate

    @classmethod
    def fit(cls, space: ParameterSpace, X_physical, curves, *, n_grid: int = 64,
            random_state: int = 0, **options) -> SurrogateEmulator:
        """Fit a curve surrogate on physical points ``X`` and their (n_i, 2) curves (mm, N)."""
        X = space.to_design(space.check_matrix(X_physical))
        sur = CurveSurrogate(n_grid=n_grid, bounds=space.design_bounds,
                             random_state=random_state, **options)
        sur.fit(X, [_from_zero(c) for c in curves])
        return cls(space, sur)

    def predict_curves(self, X_physical, grid) -> tuple[np.ndarray, np.ndarray]:
        """Mean force and its standard deviation on ``grid`` (mm) for each row of X (physical)."""
        X = np.atleast_2d(np.asarray(X_physical, dtype=float))
        pred = self.surrogate.predict(self.space.to_design(X))
        grid = np.asarray(grid, dtype=float)
        n = X.shape[0]
        mean = np.empty((n, grid.size))
        std = np.empty((n, grid.size))
        for i in range(n):
            u = pred.s * max(float(pred.u_end[i]), 1e-12)
            f, sd = pred.force[i], pred.force_std[i]
            broken = f[-1] < BROKEN_FRACTION * max(float(np.max(f)), 1e-300)
            mean[i] = np.interp(grid, u, f, right=0.0 if broken else f[-1])
            std[i] = np.interp(grid, u, sd, right=sd[-1])
        return mean, std


FEATURE_LENGTH_SCALES = (0.2, 100.0)
"""Length-scale bounds of the feature GPs, in unit-cube units. The features vary smoothly over
the calibration space; a length scale below a fifth of a range would let a GP trained on 64
single-specimen runs fit specimen scatter as signal (seen on the drop count: zero noise, a
wiggly mean) and so lose the model's own scatter, which the diagnosis needs."""


NOISE_FLOOR = 0.5 * SD_FLOOR
"""Smallest specimen scatter a feature GP may fit (FEATURES order): half the smallest replicate
scatter a diagnosis admits (:data:`cohesion_sa.gap.features.SD_FLOOR`), which it pools the
model's with. Enough to keep a fit from collapsing to zero (:func:`noise_bounds`), low enough
not to smooth a feature the model holds tighter than a lab can read it (the weak plane's crack
position, 0.7 mm against the 1 mm floor, session 24)."""

NOISE_UPPER = 1.0
"""Upper bound of a feature GP's noise variance, in units of the training values' variance."""


def noise_bounds(values, floor: float) -> tuple[float, float]:
    """Bounds of a feature GP's white-noise variance (the GP works on values scaled to unit
    variance): from ``floor``² (the feature's :data:`NOISE_FLOOR`) to :data:`NOISE_UPPER`.

    Without the floor a GP can fit the model's specimen scatter as signal and its noise
    collapse to zero (session 24: the compliance emulator's nonlinearity, sd 0 from 128 runs
    where 256 runs give 0.013), and a diagnosis would then pool a zero model scatter with the
    lab's. Training values that vary less than the floor (all runs alike) get the floor as the
    whole range, so the bounds stay ordered.
    """
    scale = float(np.std(values))
    scale = scale if scale > 0 else 1.0
    low = (float(floor) / scale) ** 2
    return low, max(NOISE_UPPER, 2.0 * low)


@dataclass
class GPFeatureEmulator:
    """One GP per feature over ``space`` (design coordinates), with a fitted noise term.

    Attributes
    ----------
    space : ParameterSpace
    gps : list of GPSurrogate or None
        In :data:`cohesion_sa.gap.features.FEATURES` order; None for a feature not emulated
        (the fracture offset of a library trained without it).
    replicate_sd : ndarray (p,)
        The fitted noise standard deviation of each feature: the model's specimen scatter.
    """

    space: ParameterSpace
    gps: list
    replicate_sd: np.ndarray

    @classmethod
    def fit(cls, space: ParameterSpace, X_physical, curves, fractures=None, *,
            random_state: int = 0, n_restarts_optimizer: int = 2) -> GPFeatureEmulator:
        """Fit on physical points ``X``, their (n_i, 2) curves (mm, N) and, if given, their
        runs' fracture offsets (mm, NaN where a run recorded none).

        Runs whose feature is undefined (NaN) are left out of that feature's GP only. Without
        fracture offsets (or with fewer than 2 d runs that recorded one) that feature has no
        GP: it is predicted NaN (not emulated), its ``replicate_sd`` is NaN, and a diagnosis
        leaves it out.
        """
        F = feature_matrix([_from_zero(c) for c in curves], fractures)
        n = np.atleast_2d(X_physical).shape[0]
        if F.shape[0] != n:
            raise ValueError(f"{n} points but {F.shape[0]} curves")
        return cls.fit_features(space, X_physical, F, random_state=random_state,
                                n_restarts_optimizer=n_restarts_optimizer)

    @classmethod
    def fit_features(cls, space: ParameterSpace, X_physical, F, *, random_state: int = 0,
                     n_restarts_optimizer: int = 2) -> GPFeatureEmulator:
        """Fit on physical points ``X`` (n, d) and their features ``F`` (n, p) in
        :data:`cohesion_sa.gap.features.FEATURES` order (NaN: undefined on that run), as
        :meth:`fit` does from curves."""
        X = space.to_design(space.check_matrix(X_physical))
        F = np.atleast_2d(np.asarray(F, dtype=float))
        if F.shape != (X.shape[0], len(FEATURES)):
            raise ValueError(f"F has shape {F.shape}; need ({X.shape[0]}, {len(FEATURES)}): "
                             "one row of features per run")
        gps, sds = [], []
        for j, name in enumerate(FEATURES):
            ok = np.isfinite(F[:, j])
            if name == FRACTURE and ok.sum() < 2 * space.dim:
                # not recorded (or on too few runs to fit): this feature is not emulated
                gps.append(None)
                sds.append(np.nan)
                continue
            if ok.sum() < 2 * space.dim:
                raise ValueError(f"feature {name!r} is defined on {int(ok.sum())} of "
                                 f"{F.shape[0]} training runs; need at least {2 * space.dim}")
            gp = GPSurrogate(bounds=space.design_bounds, noise=True,
                             noise_bounds=noise_bounds(F[ok, j], NOISE_FLOOR[j]),
                             length_scale_bounds=FEATURE_LENGTH_SCALES,
                             n_restarts_optimizer=n_restarts_optimizer,
                             random_state=random_state).fit(X[ok], F[ok, j])
            gps.append(gp)
            sds.append(np.sqrt(gp.noise_variance_))
        return cls(space, gps, np.array(sds))

    def with_runs(self, X_physical, F) -> GPFeatureEmulator:
        """This emulator conditioned on further DEM runs: ``X`` (n, d) physical, their features
        ``F`` (n, p) in :data:`cohesion_sa.gap.features.FEATURES` order (NaN: left out of that
        feature's GP). Each GP keeps its kernel and noise (:meth:`cohesion_sa.surrogates.
        GPSurrogate.with_runs`), so ``replicate_sd`` is unchanged."""
        X = self.space.to_design(self.space.check_matrix(X_physical))
        F = np.atleast_2d(np.asarray(F, dtype=float))
        if F.shape != (X.shape[0], len(FEATURES)):
            raise ValueError(f"F has shape {F.shape}; need ({X.shape[0]}, {len(FEATURES)}): "
                             "one row of features per run")
        gps = []
        for j, gp in enumerate(self.gps):
            ok = np.isfinite(F[:, j])
            gps.append(gp if gp is None or not ok.any() else gp.with_runs(X[ok], F[ok, j]))
        return GPFeatureEmulator(self.space, gps, self.replicate_sd)

    def predict_features(self, X_physical) -> tuple[np.ndarray, np.ndarray]:
        """Latent mean (n, p) of each feature and its sd (the emulator's own uncertainty)."""
        X = self.space.to_design(np.atleast_2d(np.asarray(X_physical, dtype=float)))
        nan = np.full(X.shape[0], np.nan)
        out = [(nan, nan) if gp is None else gp.latent(X) for gp in self.gps]
        return (np.column_stack([m for m, _ in out]), np.column_stack([s for _, s in out]))


@dataclass
class ModelEmulator:
    """A model's feature emulator (judged) and curve emulator (drawn) over one space.

    ``level`` (p,), if given, is a constant feature offset added to the feature emulator's mean
    everywhere, and ``level_sd`` (p,) its uncertainty, added to the emulator's sd in
    quadrature: the level correction of :mod:`cohesion_sa.gap.level`, which moves an emulator
    trained on a few packings to the mean of a population of packings. None: no correction
    (the libraries built before it load as such). The curve emulator, which only draws, is not
    moved.
    """

    features: GPFeatureEmulator
    curves: SurrogateEmulator | None = None
    level: np.ndarray | None = None
    level_sd: np.ndarray | None = None

    @property
    def space(self) -> ParameterSpace:
        return self.features.space

    @property
    def replicate_sd(self) -> np.ndarray:
        return self.features.replicate_sd

    def with_level(self, level, level_sd) -> ModelEmulator:
        """This emulator with the level correction ``level`` +- ``level_sd`` (each (p,) in
        :data:`cohesion_sa.gap.features.FEATURES` order, finite, ``level_sd`` >= 0) in place of
        any it had."""
        level = np.asarray(level, dtype=float)
        level_sd = np.asarray(level_sd, dtype=float)
        for name, v in (("level", level), ("level_sd", level_sd)):
            if v.shape != (len(FEATURES),) or not np.all(np.isfinite(v)):
                raise ValueError(f"{name} must be {len(FEATURES)} finite values (one per "
                                 f"feature of {FEATURES}), got {v.tolist()}")
        if np.any(level_sd < 0):
            raise ValueError(f"level_sd must be >= 0, got {level_sd.tolist()}")
        return ModelEmulator(self.features, self.curves, level, level_sd)

    def predict_features(self, X_physical):
        mu, sd = self.features.predict_features(X_physical)
        if self.level is None:
            return mu, sd
        return mu + self.level, np.sqrt(sd ** 2 + self.level_sd ** 2)

    def with_runs(self, X_physical, F) -> ModelEmulator:
        """The feature emulator conditioned on further runs (:meth:`GPFeatureEmulator.
        with_runs`; a level correction is taken off the runs first and kept); the curve
        emulator, which only draws, as it is."""
        if self.level is not None:
            F = np.atleast_2d(np.asarray(F, dtype=float)) - self.level
        return ModelEmulator(self.features.with_runs(X_physical, F), self.curves, self.level,
                             self.level_sd)

    def predict_curves(self, X_physical, grid):
        if self.curves is None:
            raise ValueError("this emulator has no curve emulator")
        return self.curves.predict_curves(X_physical, grid)
