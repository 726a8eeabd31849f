"""Designs that remember how they were made.

A :class:`Design` carries its parameter space, the scheme that produced it, its seed and options,
and the (n, d) matrix of physical points. Estimators check the scheme before they use a design
(a Saltelli estimator refuses an LHS design), so sampler and analyser cannot disagree silently.

Schemes
-------
``factorial``  full factorial at each parameter's ``levels`` (the paper's 3⁵ = 243 runs)
``saltelli``   SALib ``sample.sobol`` (Saltelli 2010 scheme) for first/total-order Sobol indices
``lhs``        Latin hypercube (scipy.stats.qmc), for surrogate training and validation
``sobol_qmc``  scrambled Sobol' low-discrepancy points (scipy.stats.qmc), for surrogate training
``morris``     Morris elementary-effects trajectories (SALib ``sample.morris``) for screening
``given``      points supplied by the user (e.g. adaptive additions)

All random schemes sample in design coordinates (log10 for log-scale parameters).
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass, field

import numpy as np
from scipy.stats import qmc

from .space import ParameterSpace

SCHEMES = ("factorial", "saltelli", "lhs", "sobol_qmc", "morris", "given")


@dataclass(frozen=True, eq=False)
class Design:
    """An (n, d) set of physical parameter points with its provenance.

    Attributes
    ----------
    space : ParameterSpace
    scheme : str
        One of :data:`SCHEMES`.
    X : ndarray of shape (n, d)
        Physical parameter values, columns in ``space.names`` order.
    seed : int or None
        Seed of the random scheme (``None`` for factorial / given).
    options : dict
        Scheme options, e.g. ``{"N": 64, "calc_second_order": False}`` for ``saltelli``.
    """

    space: ParameterSpace
    scheme: str
    X: np.ndarray
    seed: int | None = None
    options: dict = field(default_factory=dict)

    def __post_init__(self):
        if self.scheme not in SCHEMES:
            raise ValueError(f"design scheme {self.scheme!r}; allowed: {', '.join(SCHEMES)}")
        X = self.space.check_matrix(np.asarray(self.X, dtype=float))
        X = X.copy()
        X.flags.writeable = False
        object.__setattr__(self, "X", X)

    def __len__(self) -> int:
        return self.X.shape[0]

    @property
    def X_design(self) -> np.ndarray:
        """Points in design coordinates (log10 for log parameters)."""
        return self.space.to_design(self.X)

    def points(self) -> list[dict[str, float]]:
        """One ``{name: value}`` dict per row, including the space's fixed inputs."""
        return self.space.points(self.X)

    def require(self, scheme: str, **options) -> None:
        """Raise ``ValueError`` unless this design has ``scheme`` and the given options."""
        if self.scheme != scheme:
            raise ValueError(
                f"this estimator needs a {scheme!r} design; got a {self.scheme!r} design "
                f"of {len(self)} points"
            )
        for k, v in options.items():
            if self.options.get(k) != v:
                raise ValueError(
                    f"this estimator needs a {scheme!r} design with {k}={v!r}; "
                    f"the design has {k}={self.options.get(k)!r}"
                )

    def describe(self) -> dict:
        """JSON-able provenance (no points)."""
        return {"scheme": self.scheme, "seed": self.seed, "size": len(self), **self.options}

    def subset(self, rows) -> Design:
        """A ``given`` design of the rows ``rows`` (indices into this design), in that order."""
        rows = np.asarray(rows, dtype=int)
        if rows.ndim != 1 or (rows.size and (rows.min() < 0 or rows.max() >= len(self))):
            raise ValueError(f"rows={rows.tolist()!r}; need indices in [0, {len(self)})")
        return Design(self.space, "given", self.X[rows], None,
                      {"parts": [self.describe()], "rows": rows.tolist()})

    def concat(self, other: Design) -> Design:
        """A ``given`` design with the points of both (e.g. adaptive additions)."""
        if other.space.names != self.space.names:
            raise ValueError("cannot concatenate designs over different parameter spaces")
        return Design(self.space, "given", np.vstack([self.X, other.X]), None,
                      {"parts": [self.describe(), other.describe()]})


def _check_positive_int(name: str, value, minimum: int = 1) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < minimum:
        raise ValueError(f"{name}={value!r}; need an integer >= {minimum}")
    return int(value)


def factorial(space: ParameterSpace) -> Design:
    """Full factorial over every parameter's ``levels`` (first parameter varies slowest)."""
    missing = [p.name for p in space.parameters if not p.levels]
    if missing:
        raise ValueError(f"factorial design needs levels for: {', '.join(missing)}")
    X = np.array(list(itertools.product(*(p.levels for p in space.parameters))), dtype=float)
    levels = [list(p.levels) for p in space.parameters]
    return Design(space, "factorial", X, None, {"levels": levels})


def saltelli(space: ParameterSpace, N: int, *, calc_second_order: bool = False,
             seed: int = 0) -> Design:
    """Saltelli sampling for Sobol indices (SALib ``sample.sobol``).

    ``N`` base samples (a power of two) give ``N (d + 2)`` points, or ``N (2d + 2)`` with
    second-order indices.
    """
    from SALib.sample import sobol as salib_sobol

    N = _check_positive_int("N", N, 2)
    if N & (N - 1):
        raise ValueError(f"N={N}; Saltelli sampling needs a power of two (e.g. 64, 128, 256)")
    U = salib_sobol.sample({"num_vars": space.dim, "names": list(space.names),
                            "bounds": [[0.0, 1.0]] * space.dim},
                           N, calc_second_order=calc_second_order, scramble=True, seed=seed)
    X = space.to_physical(space.from_unit(U))
    return Design(space, "saltelli", X, seed, {"N": N, "calc_second_order": calc_second_order})


def lhs(space: ParameterSpace, n: int, *, seed: int = 0) -> Design:
    """Latin hypercube of ``n`` points (optimised against centred discrepancy)."""
    n = _check_positive_int("n", n)
    U = qmc.LatinHypercube(d=space.dim, seed=seed).random(n)
    return Design(space, "lhs", space.to_physical(space.from_unit(U)), seed, {"n": n})


def sobol_points(space: ParameterSpace, n: int, *, seed: int = 0) -> Design:
    """``n`` scrambled Sobol' points (a power of two keeps the balance properties)."""
    n = _check_positive_int("n", n)
    U = qmc.Sobol(d=space.dim, scramble=True, seed=seed).random(n)
    return Design(space, "sobol_qmc", space.to_physical(space.from_unit(U)), seed, {"n": n})


def morris(space: ParameterSpace, trajectories: int, *, num_levels: int = 4,
           seed: int = 0) -> Design:
    """Morris screening trajectories (SALib ``sample.morris``): ``trajectories (d + 1)`` points."""
    from SALib.sample import morris as salib_morris

    trajectories = _check_positive_int("trajectories", trajectories, 2)
    num_levels = _check_positive_int("num_levels", num_levels, 2)
    U = salib_morris.sample({"num_vars": space.dim, "names": list(space.names),
                             "bounds": [[0.0, 1.0]] * space.dim},
                            trajectories, num_levels=num_levels, seed=seed)
    X = space.to_physical(space.from_unit(U))
    return Design(space, "morris", X, seed,
                  {"trajectories": trajectories, "num_levels": num_levels})


def given(space: ParameterSpace, X, **options) -> Design:
    """A design of user-supplied physical points."""
    return Design(space, "given", np.asarray(X, dtype=float), None, dict(options))
