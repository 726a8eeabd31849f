"""Model registry: a name in a study file → a :class:`~cohesion_sa.model.Model`.

``make_model("ishigami", a=7, b=0.1)`` builds a model from its registry name and configuration.
Built in:

``ishigami``     :class:`cohesion_sa.analytic.Ishigami` (config ``a``, ``b``)
``sobol_g``      :class:`cohesion_sa.analytic.SobolG` (config ``a``: list of coefficients)
``delayed``      :class:`Delayed`: another registered model that sleeps a known time per run
                 (benchmarks of the execution overhead, crash tests)
``dem_tensile``  :class:`cohesion_sa.dem_model.TensileModel`, imported only when asked for, so
                 this module imports without the DEM

Users add models with :func:`register_model`.
"""

from __future__ import annotations

import importlib
import inspect
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field

from .model import Model, ModelResult

__all__ = ["Delayed", "available_models", "make_model", "model_factory", "register_model"]

_FACTORIES: dict[str, Callable[..., Model] | str] = {
    "ishigami": "cohesion_sa.analytic:Ishigami",
    "sobol_g": "cohesion_sa.analytic:SobolG",
    "delayed": "cohesion_sa.models:Delayed",
    "dem_tensile": "cohesion_sa.dem_model:TensileModel",
}


def register_model(name: str, factory: Callable[..., Model] | str) -> None:
    """Register ``factory`` (a callable, or ``"module:attribute"`` imported lazily) as ``name``."""
    if not isinstance(name, str) or not name.isidentifier():
        raise ValueError(f"model name {name!r} must be an identifier")
    if not (callable(factory) or (isinstance(factory, str) and ":" in factory)):
        raise ValueError(f"model factory {factory!r}: need a callable or 'module:attribute'")
    _FACTORIES[name] = factory


def available_models() -> tuple[str, ...]:
    """Registered model names (importable or not)."""
    return tuple(_FACTORIES)


def model_factory(name: str) -> Callable[..., Model]:
    """The factory registered as ``name``; ``ValueError`` if unknown or not importable."""
    try:
        factory = _FACTORIES[name]
    except KeyError:
        raise ValueError(
            f"model name {name!r} is not registered; known: {', '.join(_FACTORIES)}"
        ) from None
    if isinstance(factory, str):
        module, _, attr = factory.partition(":")
        try:
            factory = getattr(importlib.import_module(module), attr)
        except (ImportError, AttributeError) as err:
            raise ValueError(f"model {name!r} ({module}.{attr}) is not available: {err}") from None
    return factory


def make_model(name: str, **config) -> Model:
    """Build the model registered as ``name`` with keyword configuration ``config``.

    Unknown configuration keys give a ``ValueError`` that lists the accepted ones.
    """
    factory = model_factory(name)
    try:
        sig = inspect.signature(factory)
    except (TypeError, ValueError):  # builtins without a signature: let the call decide
        sig = None
    if sig is not None and not any(p.kind is p.VAR_KEYWORD for p in sig.parameters.values()):
        accepted = [n for n, p in sig.parameters.items()
                    if p.kind in (p.POSITIONAL_OR_KEYWORD, p.KEYWORD_ONLY)
                    and n not in ("name", "version", "response_names")]
        unknown = sorted(set(config) - set(accepted))
        if unknown:
            raise ValueError(
                f"model {name!r}: unknown configuration key(s) {', '.join(unknown)}; "
                f"accepted: {', '.join(accepted) or '(none)'}"
            )
    try:
        model = factory(**config)
    except TypeError as err:
        raise ValueError(f"model {name!r}: bad configuration {config!r}: {err}") from None
    for attr in ("name", "version", "response_names", "config", "evaluate"):
        if not hasattr(model, attr):
            raise ValueError(f"model {name!r} built by {factory!r} lacks {attr!r}")
    return model


@dataclass(frozen=True)
class Delayed:
    """A registered model that first sleeps ``seconds`` of wall time, then evaluates.

    Used to measure the execution overhead against a known model time, and to make designs slow
    enough to be interrupted in crash tests.

    Parameters
    ----------
    seconds : float
        Sleep per run, >= 0.
    inner : str
        Registry name of the wrapped model (default ``"ishigami"``).
    inner_config : mapping
        Its configuration.
    """

    seconds: float = 0.1
    inner: str = "ishigami"
    inner_config: Mapping = field(default_factory=dict)
    name: str = "delayed"
    version: str = "1"

    def __post_init__(self):
        s = float(self.seconds)
        if not s >= 0 or s == float("inf"):
            raise ValueError(f"Delayed: seconds={self.seconds!r}; need a finite value >= 0")
        if self.inner == "delayed":
            raise ValueError("Delayed: inner='delayed' would nest delays; name another model")
        object.__setattr__(self, "seconds", s)
        object.__setattr__(self, "inner_config", dict(self.inner_config))
        object.__setattr__(self, "_model", make_model(self.inner, **self.inner_config))

    @property
    def response_names(self) -> tuple[str, ...]:
        return tuple(self._model.response_names)

    def space(self):
        return self._model.space()

    def config(self) -> dict:
        m = self._model
        return {"seconds": self.seconds,
                "inner": {"name": m.name, "version": m.version, "config": m.config()}}

    def evaluate(self, params: Mapping[str, float], seed: int = 0) -> ModelResult:
        time.sleep(self.seconds)
        return self._model.evaluate(params, seed)
