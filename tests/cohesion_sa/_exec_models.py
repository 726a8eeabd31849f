"""Small models for the execution, store and CLI tests (imported by tests and by worker processes).

Each is an Ishigami function with one twist: it counts or logs its calls, fails on purpose, depends
on its seed, or kills its own process. Exact responses come from :class:`Ishigami`.
"""

from __future__ import annotations

import json
import os
import time
from dataclasses import dataclass, field

import numpy as np

from cohesion_sa.analytic import Ishigami
from cohesion_sa.model import ModelResult

_ISHIGAMI = Ishigami()


def exact(params) -> float:
    """The Ishigami value at ``params`` (a = 7, b = 0.1)."""
    return float(_ISHIGAMI([[params["x1"], params["x2"], params["x3"]]])[0])


@dataclass
class Counting:
    """Ishigami that counts its calls in this process (serial backend only)."""

    name: str = "counting_ishigami"
    version: str = "1"
    response_names: tuple = ("y",)
    calls: list = field(default_factory=list)

    def space(self):
        return _ISHIGAMI.space()

    def config(self):
        return {"a": 7.0, "b": 0.1}

    def evaluate(self, params, seed):
        self.calls.append(dict(params))
        curve = np.column_stack([np.linspace(0, 1, 5), exact(params) * np.linspace(0, 1, 5)])
        return ModelResult({"y": exact(params)}, curve, {"seed_seen": seed})


@dataclass(frozen=True)
class Flaky:
    """Raises for x1 < -2, returns NaN for -2 <= x1 < -1, omits y for -1 <= x1 < -0.5."""

    name: str = "flaky"
    version: str = "1"
    response_names: tuple = ("y",)

    def config(self):
        return {}

    def evaluate(self, params, seed):
        x1 = params["x1"]
        if x1 < -2:
            raise RuntimeError(f"DEM unstable: lost particle at x1={x1:.3f}")
        if x1 < -1:
            return ModelResult({"y": float("nan")})
        if x1 < -0.5:
            return ModelResult({"z": 1.0})
        return ModelResult({"y": exact(params)})


@dataclass(frozen=True)
class Noisy:
    """y = Ishigami + N(0, 1) noise drawn from ``default_rng(seed)``: seed-dependent."""

    name: str = "noisy"
    version: str = "1"
    response_names: tuple = ("y",)

    def config(self):
        return {}

    def evaluate(self, params, seed):
        noise = np.random.default_rng(seed).normal()
        return ModelResult({"y": exact(params) + noise},
                           meta={"threads": os.environ.get("NUMBA_NUM_THREADS")})


@dataclass(frozen=True)
class Suicidal:
    """Kills its own process (as a segfaulting DEM would) when x1 > ``threshold``."""

    threshold: float = 2.5
    name: str = "suicidal"
    version: str = "1"
    response_names: tuple = ("y",)

    def config(self):
        return {"threshold": self.threshold}

    def evaluate(self, params, seed):
        if params["x1"] > self.threshold:
            os._exit(17)
        return ModelResult({"y": exact(params)})


@dataclass(frozen=True)
class Logged:
    """Sleeps ``seconds``, appends one JSON line {"pid", "params"} to ``log``, returns Ishigami.

    The log is opened in append mode per call, so lines from several processes do not interleave
    (each line is one small write).
    """

    log: str
    seconds: float = 0.15
    name: str = "logged_ishigami"
    version: str = "1"
    response_names: tuple = ("y",)

    def config(self):  # the log path is not part of the result
        return {"seconds": self.seconds}

    def evaluate(self, params, seed):
        time.sleep(self.seconds)
        line = json.dumps({"pid": os.getpid(), "params": dict(params)}) + "\n"
        with open(self.log, "a") as f:
            f.write(line)
        return ModelResult({"y": exact(params)})
