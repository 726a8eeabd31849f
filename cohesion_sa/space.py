"""Parameter spaces: named parameters with bounds, units and scale.

A :class:`ParameterSpace` is the first explicit object of a study. Every other stage (designs,
stores, estimators, surrogates) receives one, so a sampler and an analyser cannot silently disagree
on names, order or scale (the failure mode of SALib's dict-typed problem, SALib issue 172).

Two coordinate systems are used throughout:

* **physical** values, in the units a user types (MPa, N·m⁻³, kPa), e.g. ``NS = 1e9``;
* **design** coordinates, where a ``log10`` parameter is represented by its base-10 logarithm
  (``NS = 9.0``). Designs are sampled, and surrogates are fitted, in design coordinates, because
  stiffnesses vary over decades.

The unit hypercube ``[0, 1]^d`` maps linearly onto the design-coordinate box.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np

SCALES = ("linear", "log10")


@dataclass(frozen=True)
class Parameter:
    """One named model parameter.

    Parameters
    ----------
    name : str
        Identifier used in designs, stores and on the command line (e.g. ``"NSL"``).
    low, high : float
        Physical bounds, ``low < high``; for ``scale="log10"`` both must be positive.
    unit : str
        Physical unit shown to users (e.g. ``"kPa"``).
    scale : {"linear", "log10"}
        Coordinate in which designs are sampled and surrogates fitted.
    levels : tuple of float, optional
        Physical values used by factorial designs (the paper's three levels). Must lie in bounds.
    description : str
        Human-readable meaning.
    """

    name: str
    low: float
    high: float
    unit: str = ""
    scale: str = "linear"
    levels: tuple[float, ...] | None = None
    description: str = ""

    def __post_init__(self):
        if not self.name or not self.name.isidentifier():
            raise ValueError(f"parameter name {self.name!r} must be a non-empty identifier")
        if self.scale not in SCALES:
            raise ValueError(
                f"parameter {self.name}: scale={self.scale!r}; allowed: {', '.join(SCALES)}"
            )
        low, high = float(self.low), float(self.high)
        if not (math.isfinite(low) and math.isfinite(high) and low < high):
            raise ValueError(
                f"parameter {self.name}: bounds low={self.low!r}, high={self.high!r}; "
                "need finite low < high"
            )
        if self.scale == "log10" and low <= 0:
            raise ValueError(
                f"parameter {self.name}: low={self.low!r} with scale='log10'; need low > 0"
            )
        object.__setattr__(self, "low", low)
        object.__setattr__(self, "high", high)
        if self.levels is not None:
            levels = tuple(float(v) for v in self.levels)
            for v in levels:
                if not (low <= v <= high):
                    raise ValueError(
                        f"parameter {self.name}: level {v!r} outside bounds [{low}, {high}]"
                    )
            object.__setattr__(self, "levels", levels)

    # -- coordinates -------------------------------------------------------------------------
    @property
    def design_bounds(self) -> tuple[float, float]:
        """Bounds in design coordinates (log10 of the physical bounds for log parameters)."""
        if self.scale == "log10":
            return (math.log10(self.low), math.log10(self.high))
        return (self.low, self.high)

    def to_design(self, physical):
        """Physical value(s) → design coordinate(s)."""
        v = np.asarray(physical, dtype=float)
        return np.log10(v) if self.scale == "log10" else v

    def to_physical(self, design):
        """Design coordinate(s) → physical value(s)."""
        v = np.asarray(design, dtype=float)
        return np.power(10.0, v) if self.scale == "log10" else v

    def check(self, value: float) -> float:
        """Return ``value`` as float, or raise ``ValueError`` naming the parameter and bounds.

        A relative slack of 1e-12 admits values that round-trip through log10.
        """
        try:
            v = float(value)
        except (TypeError, ValueError):
            raise ValueError(f"parameter {self.name}: value {value!r} is not a number") from None
        slack = 1e-12 * max(abs(self.low), abs(self.high))
        if not math.isfinite(v) or v < self.low - slack or v > self.high + slack:
            raise ValueError(
                f"parameter {self.name} = {v!r} {self.unit} is outside its bounds "
                f"[{self.low:g}, {self.high:g}] {self.unit}"
            )
        return v


@dataclass(frozen=True)
class ParameterSpace:
    """An ordered set of :class:`Parameter`.

    Parameters
    ----------
    parameters : sequence of Parameter
        Distinct names; the order is the column order of every design matrix.
    fixed : mapping of str to float
        Model inputs held constant in this study (e.g. ``{"f_ac": 0.05}``); passed to the model
        with every point but not varied or analysed.
    """

    parameters: tuple[Parameter, ...]
    fixed: Mapping[str, float] = field(default_factory=dict)

    def __post_init__(self):
        params = tuple(self.parameters)
        if not params:
            raise ValueError("a parameter space needs at least one parameter")
        names = [p.name for p in params]
        dupes = sorted({n for n in names if names.count(n) > 1})
        if dupes:
            raise ValueError(f"duplicate parameter names: {', '.join(dupes)}")
        clash = sorted(set(names) & set(self.fixed))
        if clash:
            raise ValueError(f"parameters both varied and fixed: {', '.join(clash)}")
        object.__setattr__(self, "parameters", params)
        object.__setattr__(self, "fixed", {k: float(v) for k, v in dict(self.fixed).items()})

    # -- basic access -------------------------------------------------------------------------
    @property
    def names(self) -> tuple[str, ...]:
        return tuple(p.name for p in self.parameters)

    @property
    def dim(self) -> int:
        return len(self.parameters)

    def __len__(self) -> int:
        return self.dim

    def __getitem__(self, name: str) -> Parameter:
        for p in self.parameters:
            if p.name == name:
                return p
        raise KeyError(f"no parameter {name!r}; known: {', '.join(self.names)}")

    @property
    def design_bounds(self) -> np.ndarray:
        """(d, 2) array of bounds in design coordinates."""
        return np.array([p.design_bounds for p in self.parameters], dtype=float)

    # -- conversions --------------------------------------------------------------------------
    def _as_matrix(self, X) -> np.ndarray:
        X = np.atleast_2d(np.asarray(X, dtype=float))
        if X.shape[1] != self.dim:
            raise ValueError(
                f"design matrix has {X.shape[1]} columns; this space has {self.dim} "
                f"({', '.join(self.names)})"
            )
        return X

    def to_design(self, X_physical) -> np.ndarray:
        """(n, d) physical values → design coordinates."""
        X = self._as_matrix(X_physical)
        return np.column_stack([p.to_design(X[:, i]) for i, p in enumerate(self.parameters)])

    def to_physical(self, X_design) -> np.ndarray:
        """(n, d) design coordinates → physical values."""
        X = self._as_matrix(X_design)
        return np.column_stack([p.to_physical(X[:, i]) for i, p in enumerate(self.parameters)])

    def from_unit(self, U) -> np.ndarray:
        """(n, d) points of the unit hypercube → design coordinates."""
        U = self._as_matrix(U)
        b = self.design_bounds
        return b[:, 0] + U * (b[:, 1] - b[:, 0])

    def to_unit(self, X_design) -> np.ndarray:
        """(n, d) design coordinates → unit hypercube."""
        X = self._as_matrix(X_design)
        b = self.design_bounds
        return (X - b[:, 0]) / (b[:, 1] - b[:, 0])

    def point(self, values: Mapping[str, float] | Sequence[float]) -> dict[str, float]:
        """Validate one physical point and return ``{name: value}`` including fixed inputs.

        Raises ``ValueError`` for unknown or missing names and out-of-bounds values.
        """
        if isinstance(values, Mapping):
            unknown = sorted(set(values) - set(self.names) - set(self.fixed))
            if unknown:
                raise ValueError(
                    f"unknown parameter(s) {', '.join(unknown)}; known: {', '.join(self.names)}"
                )
            missing = [n for n in self.names if n not in values]
            if missing:
                raise ValueError(f"missing parameter(s): {', '.join(missing)}")
            row = [values[n] for n in self.names]
        else:
            row = list(values)
            if len(row) != self.dim:
                raise ValueError(f"point has {len(row)} values; expected {self.dim}")
        out = {p.name: p.check(v) for p, v in zip(self.parameters, row, strict=True)}
        out.update(self.fixed)
        return out

    def points(self, X_physical) -> list[dict[str, float]]:
        """Validate an (n, d) physical matrix row by row."""
        return [self.point(row) for row in self._as_matrix(X_physical)]

    def check_matrix(self, X_physical) -> np.ndarray:
        """Raise ``ValueError`` naming the first row/parameter outside the bounds."""
        X = self._as_matrix(X_physical)
        for i, row in enumerate(X):
            for p, v in zip(self.parameters, row, strict=True):
                try:
                    p.check(v)
                except ValueError as err:
                    raise ValueError(f"row {i}: {err}") from None
        return X

    # -- SALib interoperability ---------------------------------------------------------------
    def to_salib(self) -> dict:
        """SALib problem dict in design coordinates (log10 for log parameters)."""
        return {
            "num_vars": self.dim,
            "names": list(self.names),
            "bounds": [list(p.design_bounds) for p in self.parameters],
        }

    @classmethod
    def from_salib(cls, problem: Mapping, units: Mapping[str, str] | None = None) -> ParameterSpace:
        """Build a linear-scale space from a SALib problem dict."""
        try:
            names, bounds = problem["names"], problem["bounds"]
        except KeyError as err:
            raise ValueError(f"SALib problem dict lacks key {err.args[0]!r}") from None
        if "num_vars" in problem and problem["num_vars"] != len(names):
            raise ValueError(
                f"SALib problem: num_vars={problem['num_vars']} but {len(names)} names"
            )
        units = units or {}
        return cls(
            tuple(
                Parameter(n, lo, hi, unit=units.get(n, ""))
                for n, (lo, hi) in zip(names, bounds, strict=True)
            )
        )

    def with_parameters(self, extra: Iterable[Parameter]) -> ParameterSpace:
        """A new space with ``extra`` parameters appended (e.g. an effect's magnitude)."""
        return ParameterSpace(self.parameters + tuple(extra), fixed=self.fixed)

    def subset(self, names: Sequence[str]) -> ParameterSpace:
        """A new space with only the named parameters; the others are dropped."""
        return ParameterSpace(tuple(self[n] for n in names), fixed=self.fixed)

    def to_dict(self) -> dict:
        """JSON-able description (used for hashing and study files)."""
        return {
            "parameters": [
                {
                    "name": p.name,
                    "low": p.low,
                    "high": p.high,
                    "unit": p.unit,
                    "scale": p.scale,
                    "levels": list(p.levels) if p.levels else None,
                    "description": p.description,
                }
                for p in self.parameters
            ],
            "fixed": dict(self.fixed),
        }

    @classmethod
    def from_dict(cls, d: Mapping) -> ParameterSpace:
        params = []
        for i, p in enumerate(d.get("parameters", [])):
            try:
                params.append(
                    Parameter(
                        p["name"],
                        p["low"],
                        p["high"],
                        unit=p.get("unit", ""),
                        scale=p.get("scale", "linear"),
                        levels=p.get("levels"),
                        description=p.get("description", ""),
                    )
                )
            except KeyError as err:
                raise ValueError(f"parameter #{i}: missing field {err.args[0]!r}") from None
        return cls(tuple(params), fixed=d.get("fixed", {}))


def paper_space() -> ParameterSpace:
    """The five micro-parameters of the seed paper's Table 1, in the paper's units.

    YM: bulk Young's modulus (MPa); NS, TS: bond normal / tangential stiffness per unit area
    (N·m⁻³, log10 scale); NSL, TSL: bond normal / tangential stress limits (kPa).
    """
    return ParameterSpace(
        (
            Parameter("YM", 20.0, 60.0, "MPa", levels=(20.0, 40.0, 60.0),
                      description="bulk Young's modulus of the particles"),
            Parameter("NS", 1e8, 1e10, "N/m^3", scale="log10", levels=(1e8, 1e9, 1e10),
                      description="bond normal stiffness per unit area"),
            Parameter("NSL", 100.0, 1000.0, "kPa", levels=(100.0, 500.0, 1000.0),
                      description="bond normal (tensile) stress limit"),
            Parameter("TS", 1e8, 1e10, "N/m^3", scale="log10", levels=(1e8, 1e9, 1e10),
                      description="bond tangential stiffness per unit area"),
            Parameter("TSL", 100.0, 1000.0, "kPa", levels=(100.0, 500.0, 1000.0),
                      description="bond tangential (shear) stress limit"),
        )
    )


PAPER_MIDDLE = {"YM": 40.0, "NS": 1e9, "NSL": 500.0, "TS": 1e9, "TSL": 500.0}
"""Table 1's middle levels, the default parameter set."""
