"""The DEM tensile test extended by effects, as a :class:`cohesion_sa.model.Model`.

``EffectTensileModel("quick", effects=("weibull",))`` takes the five paper parameters plus each
effect's magnitude parameter (``weibull_cov``, ...) by name, so a design over the baseline space
extended by the effects' parameters (:func:`effect_space`) runs the extended model directly --
what the gap diagnosis needs to emulate and to confirm a candidate effect. Its ``config()``
names the effects and their settings, so its runs never share a store key with the baseline
model's.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

from . import EFFECTS, make_effect

PAPER_PARAMETERS = ("YM", "NS", "NSL", "TS", "TSL")


def effect_space(space, effects: Sequence[str]):
    """``space`` (a :class:`cohesion_sa.space.ParameterSpace`) extended by the effects'
    magnitude parameters."""
    return space.with_parameters([make_effect(n).parameters[0] for n in effects])


class EffectTensileModel:
    """Model protocol wrapper of ``run_tensile_test(..., effects=...)``.

    Parameters
    ----------
    config : {"quick", "standard", "fine"}
    effects : sequence of str
        Effect names of :data:`reference_dem.effects.EFFECTS` (distinct).
    settings : mapping of effect name to dict, optional
        Fixed settings of an effect (e.g. ``{"weak_plane": {"position": 0.3}}``).
    packings : str or None
        Packing cache folder (default: the repository's ``data/packings``).
    """

    name = "dem_tensile"
    response_names = ("F_max", "energy", "stiffness")

    def __init__(self, config: str = "quick", effects: Sequence[str] = (),
                 settings: Mapping[str, Mapping] | None = None, packings: str | None = None):
        from reference_dem.tensile.config import get_config

        if not isinstance(config, str):
            raise ValueError(f"config = {config!r}; allowed: quick, standard, fine")
        self._config = get_config(config)
        self.config_name = config
        self.effects = tuple(effects)
        if len(set(self.effects)) != len(self.effects):
            raise ValueError(f"effects = {self.effects!r}; each effect at most once")
        self.settings = {k: dict(v) for k, v in dict(settings or {}).items()}
        for k in self.settings:
            if k not in self.effects:
                raise ValueError(f"settings for {k!r}, which is not among effects "
                                 f"{', '.join(self.effects) or '(none)'}")
        # validates names and settings now, not at the first run
        self._templates = [make_effect(n, 0.0, **self.settings.get(n, {})) for n in self.effects]
        self.packings = packings

    @property
    def parameters(self) -> tuple[str, ...]:
        return PAPER_PARAMETERS + tuple(e.parameter_name for e in self._templates)

    @property
    def version(self) -> str:
        from reference_dem import __version__ as engine
        from reference_dem.tensile.packing import PACKING_VERSION
        from reference_dem.tensile.test import TENSILE_VERSION

        return f"engine{engine}-tensile{TENSILE_VERSION}-packing{PACKING_VERSION}-effects1"

    def config(self) -> dict:
        return {"config": self.config_name, "settings": self._config.to_dict(),
                "effects": [{k: v for k, v in e.settings().items() if k != e.parameter_name}
                            for e in self._templates]}

    def make_effects(self, params: Mapping[str, float]):
        """The effects at the magnitudes in ``params`` (every effect parameter is required)."""
        missing = [e.parameter_name for e in self._templates if e.parameter_name not in params]
        if missing:
            raise ValueError(f"missing effect parameter(s) {', '.join(missing)}; this model "
                             f"takes {', '.join(self.parameters)}")
        return [make_effect(e.name, float(params[e.parameter_name]),
                            **self.settings.get(e.name, {})) for e in self._templates]

    def evaluate(self, params: Mapping[str, float], seed: int):
        from cohesion_sa.model import ModelResult
        from reference_dem.tensile import test as tensile_test
        from reference_dem.tensile.packing import PackingCache

        extra = sorted(set(params) - set(self.parameters))
        if extra:
            raise ValueError(f"unknown parameter(s) {', '.join(extra)}; this model takes "
                             f"{', '.join(self.parameters)}")
        effects = self.make_effects(params)
        base = {k: params[k] for k in PAPER_PARAMETERS if k in params}
        cache = PackingCache(self.packings) if self.packings else None
        r = tensile_test.run_tensile_test(base, self._config, seed, cache=cache, frames=False,
                                          effects=effects)
        return ModelResult(responses=dict(r.responses), curve=r.curve, meta=r.meta)


__all__ = ["EFFECTS", "EffectTensileModel", "effect_space"]
