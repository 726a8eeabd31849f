"""Analytic test models with known Sobol indices (Ishigami; Sobol' G).

They implement the :class:`cohesion_sa.model.Model` protocol, so designs, execution, stores,
estimators and surrogates are verified against exact answers before they touch the DEM.

References
----------
Ishigami, T. & Homma, T. (1990). An importance quantification technique in uncertainty analysis
for computer models. ISUMA '90.
Saltelli, A. et al. (2010). Variance based sensitivity analysis of model output. Design and
estimator for the total sensitivity index. Comput. Phys. Commun. 181, 259–270 (G function).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np

from .model import ModelResult
from .space import Parameter, ParameterSpace


@dataclass(frozen=True)
class Ishigami:
    """f(x) = sin x1 + a sin² x2 + b x3⁴ sin x1, x_i ~ U(−π, π)."""

    a: float = 7.0
    b: float = 0.1
    name: str = "ishigami"
    version: str = "1"
    response_names: tuple[str, ...] = ("y",)

    def space(self) -> ParameterSpace:
        return ParameterSpace(tuple(Parameter(f"x{i}", -math.pi, math.pi) for i in (1, 2, 3)))

    def config(self) -> dict:
        return {"a": self.a, "b": self.b}

    def __call__(self, X) -> np.ndarray:
        X = np.atleast_2d(np.asarray(X, dtype=float))
        x1, x2, x3 = X[:, 0], X[:, 1], X[:, 2]
        return np.sin(x1) + self.a * np.sin(x2) ** 2 + self.b * x3**4 * np.sin(x1)

    def evaluate(self, params: Mapping[str, float], seed: int = 0) -> ModelResult:
        y = float(self([[params["x1"], params["x2"], params["x3"]]])[0])
        return ModelResult({"y": y})

    def exact_indices(self) -> dict[str, np.ndarray]:
        """Exact first-order S1 and total-order ST, in the order x1, x2, x3."""
        a, b, pi = self.a, self.b, math.pi
        v1 = 0.5 * (1 + b * pi**4 / 5) ** 2
        v2 = a**2 / 8
        v13 = b**2 * pi**8 * (1 / 18 - 1 / 50)
        var = v1 + v2 + v13
        s1 = np.array([v1, v2, 0.0]) / var
        st = np.array([v1 + v13, v2, v13]) / var
        return {"S1": s1, "ST": st}


@dataclass(frozen=True)
class SobolG:
    """G(x) = Π_i (|4 x_i − 2| + a_i)/(1 + a_i), x_i ~ U(0, 1)."""

    a: Sequence[float] = field(default=(0.0, 1.0, 4.5, 9.0, 99.0, 99.0))
    name: str = "sobol_g"
    version: str = "1"
    response_names: tuple[str, ...] = ("y",)

    def space(self) -> ParameterSpace:
        return ParameterSpace(tuple(Parameter(f"x{i + 1}", 0.0, 1.0) for i in range(len(self.a))))

    def config(self) -> dict:
        return {"a": list(self.a)}

    def __call__(self, X) -> np.ndarray:
        X = np.atleast_2d(np.asarray(X, dtype=float))
        a = np.asarray(self.a, dtype=float)
        return np.prod((np.abs(4 * X - 2) + a) / (1 + a), axis=1)

    def evaluate(self, params: Mapping[str, float], seed: int = 0) -> ModelResult:
        x = [params[f"x{i + 1}"] for i in range(len(self.a))]
        return ModelResult({"y": float(self([x])[0])})

    def exact_indices(self) -> dict[str, np.ndarray]:
        """Exact S1 and ST: V_i = 1/(3(1+a_i)²), V = Π(1+V_i) − 1."""
        a = np.asarray(self.a, dtype=float)
        vi = 1.0 / (3.0 * (1.0 + a) ** 2)
        var = np.prod(1 + vi) - 1
        s1 = vi / var
        st = vi * np.array([np.prod(np.delete(1 + vi, i)) for i in range(len(a))]) / var
        return {"S1": s1, "ST": st}
