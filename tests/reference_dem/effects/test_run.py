"""The tensile test with effects (full DEM runs: slow)."""

import numpy as np
import pytest

from reference_dem.effects import EFFECTS, make_effect
from reference_dem.effects.run import prepare_sample, pull_sample
from reference_dem.tensile.test import run_tensile_test

PAPER = {"YM": 40.0, "NS": 1e9, "NSL": 500.0, "TS": 1e9, "TSL": 500.0}


@pytest.mark.slow
def test_zero_magnitude_effects_reproduce_the_baseline_bit_for_bit():
    sample = prepare_sample(PAPER, "quick", 0)
    base = pull_sample(sample)
    zero = pull_sample(sample, [make_effect(n, 0.0) for n in EFFECTS])
    assert np.array_equal(base.curve, zero.curve)
    # and the composed stages give the tensile test's own curve
    ref = run_tensile_test(PAPER, "quick", 0, frames=False)
    assert np.array_equal(base.curve, ref.curve)


@pytest.mark.slow
def test_strength_effects_weaken_the_bar():
    sample = prepare_sample(PAPER, "quick", 0)
    f0 = pull_sample(sample).responses["F_max"]
    weak = pull_sample(sample, [make_effect("weak_plane", 0.6, position=0.35)])
    assert weak.responses["F_max"] < 0.9 * f0
    # the rupture runs through the plane at 0.35 L (within two particle diameters)
    assert weak.meta["fracture_x_mm"] == pytest.approx(0.35 * 1e3 * weak.meta["length_m"],
                                                       abs=2 * 3.6)
    assert pull_sample(sample, [make_effect("weibull", 0.5)]).responses["F_max"] < f0
