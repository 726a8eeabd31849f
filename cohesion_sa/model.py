"""The one interface through which cohesion_sa sees a simulator.

Everything in cohesion_sa (designs, execution, store, sensitivity, surrogates, gap diagnosis)
talks to a :class:`Model`: parameters in, responses (and optionally a force–displacement curve)
out. The reference DEM tensile test is one implementation (:mod:`cohesion_sa.dem_model`); the
analytic test functions in :mod:`cohesion_sa.analytic` are others, so every analysis is tested on
models whose exact answers are known.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import NamedTuple, Protocol, runtime_checkable

import numpy as np


class ModelResult(NamedTuple):
    """What one model evaluation returns.

    Attributes
    ----------
    responses : dict of str to float
        Scalar responses, e.g. ``{"F_max": 12.3, "energy": 0.004, "stiffness": 8.1}``.
    curve : ndarray of shape (n, 2) or None
        Force–displacement curve, column 0 displacement (mm), column 1 force (N); ``None`` for
        models without a curve.
    meta : dict
        JSON-able extras (step counts, wall time, broken bonds, ...).
    """

    responses: dict
    curve: np.ndarray | None = None
    meta: dict = {}


@runtime_checkable
class Model(Protocol):
    """Protocol every simulator implements.

    Attributes
    ----------
    name : str
        Short identifier (used in store keys and reports).
    version : str
        Bumped whenever the model's numbers can change; part of every store key, so results of an
        older model version are never reused.
    response_names : tuple of str
        Keys of :attr:`ModelResult.responses`.
    """

    name: str
    version: str
    response_names: tuple[str, ...]

    def config(self) -> dict:
        """JSON-able configuration that, with the parameters and seed, fixes the result."""
        ...

    def evaluate(self, params: Mapping[str, float], seed: int) -> ModelResult:
        """Run the model at one physical parameter point with an explicit seed."""
        ...
