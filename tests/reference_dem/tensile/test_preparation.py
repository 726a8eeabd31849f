"""Compaction of a small packing on the engine: prestress reached, spheres in the mould,
deterministic."""

import numpy as np
import pytest

from reference_dem.tensile.config import Geometry, Sizes, TensileConfig
from reference_dem.tensile.preparation import compact, micro_params

TINY = TensileConfig(name="tiny", geometry=Geometry(length=20, width=12, height=12,
                                                    shape="prism"),
                     sizes=Sizes(mean_radius=1.5))


def test_compaction_reaches_the_prestress_and_is_deterministic():
    pos, rad, box, meta = compact(TINY, 5)
    # the servo stops within 2 % of the target
    assert meta["stress_Pa"] == pytest.approx(TINY.preparation.prestress * 1e3, rel=0.02)
    assert box[0, 0] == 0.0 and np.all(np.diff(pos[:, 0]) >= 0)
    # centres inside the mould (overlaps with the walls are micrometres)
    assert np.all(pos >= box[:, 0]) and np.all(pos <= box[:, 1])
    # a jammed random packing between walls: solid fraction well above the loose 0.3
    assert 0.45 < meta["solid_fraction"] < 0.66
    pos2, rad2, box2, _ = compact(TINY, 5)
    np.testing.assert_array_equal(pos, pos2)
    np.testing.assert_array_equal(box, box2)


def test_micro_params_convert_to_SI():
    m = micro_params({"YM": 40, "NS": 1e9, "NSL": 500, "TS": 2e9, "TSL": 250})
    assert m == (40e6, 1e9, 500e3, 2e9, 250e3)
