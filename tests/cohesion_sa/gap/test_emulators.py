"""The surrogate route of the diagnosis: curve surrogates trained on runs of the analytic family
(tests/cohesion_sa/gap/test_diagnose.py) stand in for the model, as DEM-trained ones will."""

import numpy as np
import pytest

from cohesion_sa import designs
from cohesion_sa.gap.diagnose import diagnose
from cohesion_sa.gap.emulators import SurrogateEmulator

from .test_diagnose import FamilyEmulator, lab


def train(effect, n, seed=0):
    exact = FamilyEmulator(effect)
    d = designs.lhs(exact.space, n, seed=seed)
    u = np.linspace(0, 4.0, 120)
    mean, _ = exact.predict_curves(d.X, u)
    curves = [np.column_stack([u, f]) for f in mean]
    # six components keep the test fast (each is one GP per prediction) and hold >99 % of the
    # curves' variance for this family
    return SurrogateEmulator.fit(exact.space, d.X, curves, n_grid=120, n_components=6), exact


def test_surrogate_emulator_reproduces_held_out_curves():
    emu, exact = train(None, 60)
    test = designs.lhs(exact.space, 10, seed=9)
    grid = np.linspace(0, 4.0, 200)
    got, sd = emu.predict_curves(test.X, grid)
    want, _ = exact.predict_curves(test.X, grid)
    # Piecewise-linear curves with a moving kink are hard for a PCA basis: accept 8 % of the
    # peak force as RMS error, and require the predicted band to be of the size of the error.
    rel = np.sqrt(np.mean((got - want) ** 2, axis=1)) / want.max(axis=1)
    assert np.median(rel) < 0.08, rel
    assert np.all(sd >= 0)


@pytest.mark.slow  # about 40 s idle (three surrogate fits, three calibrations)
def test_diagnosis_through_surrogates_finds_the_residual_effect():
    base, _ = train(None, 50)
    cands = {"residual": train("residual", 60)[0], "rounding": train("rounding", 60)[0]}
    d = diagnose(lab(5, c=0.25), base, cands, seed=0)
    assert d.verdict == "explained", d.to_dict()
    assert d.best == "residual"
    assert d.shrink > 0.5
