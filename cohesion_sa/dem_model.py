"""The reference DEM tensile test as a :class:`~cohesion_sa.model.Model`.

``TensileModel(config="quick").evaluate({"YM": 40, "NS": 1e9, "NSL": 500, "TS": 1e9,
"TSL": 500}, seed=0)`` prepares (or loads from the packing cache) the seed's sample and pulls
it (:func:`reference_dem.tensile.test.run_tensile_test`). Parameters are in the paper's units;
any extra keys are refused, so a typo never runs silently at a default.
"""

from __future__ import annotations

from collections.abc import Mapping

from .model import ModelResult

PARAMETERS = ("YM", "NS", "NSL", "TS", "TSL")


class TensileModel:
    """Model protocol wrapper of the DEM tensile test.

    Parameters
    ----------
    config : {"quick", "standard", "fine"}
        Preset of :data:`reference_dem.tensile.config.CONFIGS`.
    packings : str or None
        Packing cache folder (default: the repository's ``data/packings``).
    """

    name = "dem_tensile"
    response_names = ("F_max", "energy", "stiffness")

    def __init__(self, config: str = "quick", packings: str | None = None):
        from reference_dem.tensile.config import get_config

        if not isinstance(config, str):
            raise ValueError(f"config = {config!r}; allowed: quick, standard, fine")
        self._config = get_config(config)
        self.config_name = config
        self.packings = packings

    @property
    def version(self) -> str:
        from reference_dem import __version__ as engine
        from reference_dem.tensile.packing import PACKING_VERSION
        from reference_dem.tensile.test import TENSILE_VERSION

        return f"engine{engine}-tensile{TENSILE_VERSION}-packing{PACKING_VERSION}"

    def config(self) -> dict:
        return {"config": self.config_name, "settings": self._config.to_dict()}

    def evaluate(self, params: Mapping[str, float], seed: int) -> ModelResult:
        from reference_dem.tensile.packing import PackingCache
        from reference_dem.tensile.test import run_tensile_test

        extra = sorted(set(params) - set(PARAMETERS))
        if extra:
            raise ValueError(f"unknown parameter(s) {', '.join(extra)}; "
                             f"the DEM tensile model takes {', '.join(PARAMETERS)}")
        cache = PackingCache(self.packings) if self.packings else None
        r = run_tensile_test(params, self._config, seed, cache=cache, frames=False)
        return ModelResult(responses=dict(r.responses), curve=r.curve, meta=r.meta)
