"""The diagnosis on an analytic curve family whose effects are known by construction.

The family (a test double, like Ishigami for the sensitivity code): a linear rise with slope k to
the peak F_p, a linear drop over `soft` mm to a residual force. Effects: `residual` carries
c·F_p after rupture (like capillary cohesion); `rounding` bends the loading branch (like
heterogeneous bond strength, bonds failing before the peak).
"""

import numpy as np
import pytest

from cohesion_sa.gap.diagnose import diagnose, response_gaps
from cohesion_sa.space import Parameter, ParameterSpace

BASE = (Parameter("k", 5.0, 20.0, "N/mm"), Parameter("F_p", 8.0, 25.0, "N"),
        Parameter("soft", 0.1, 1.0, "mm"))
EFFECTS = {"residual": Parameter("c", 0.0, 0.4), "rounding": Parameter("a", 0.0, 1.0)}


def family(grid, k, f_p, soft, c=0.0, a=0.0):
    u_p = f_p / k
    x = np.clip(grid / u_p, 0.0, 1.0)
    rise = f_p * ((1 - a) * x + a * (2 * x - x**2))
    tail = c * f_p
    drop = np.maximum(f_p - (f_p - tail) * (grid - u_p) / soft, tail)
    return np.where(grid <= u_p, rise, drop)


class FamilyEmulator:
    def __init__(self, effect=None):
        self.effect = effect
        params = BASE + ((EFFECTS[effect],) if effect else ())
        self.space = ParameterSpace(params)

    def predict_curves(self, X, grid):
        X = np.atleast_2d(X)
        out = np.empty((X.shape[0], grid.size))
        for i, row in enumerate(X):
            kw = {}
            if self.effect == "residual":
                kw["c"] = row[3]
            elif self.effect == "rounding":
                kw["a"] = row[3]
            out[i] = family(grid, row[0], row[1], row[2], **kw)
        return out, np.zeros_like(out)


def lab(seed, k_rep=5, **effect):
    """Replicates: 5 % scatter in k and F_p, 10 % in soft, 0.1 N measurement noise."""
    rng = np.random.default_rng(seed)
    u = np.linspace(0, 4.0, 200)
    curves = {}
    for r in range(k_rep):
        f = family(u, 10 * (1 + 0.05 * rng.standard_normal()),
                   15 * (1 + 0.05 * rng.standard_normal()),
                   0.4 * (1 + 0.1 * rng.standard_normal()), **effect)
        curves[f"rep{r}"] = np.column_stack([u, f + 0.1 * rng.standard_normal(u.size)])
    return curves


CANDIDATES = {name: FamilyEmulator(name) for name in EFFECTS}


def test_effect_free_data_gives_no_gap():
    d = diagnose(lab(0), FamilyEmulator(), CANDIDATES, seed=0)
    assert d.verdict == "no_gap", d.to_dict()


@pytest.mark.parametrize("effect, kw", [("residual", {"c": 0.25}), ("rounding", {"a": 0.8})])
def test_the_effect_put_in_the_data_ranks_first_and_closes_the_gap(effect, kw):
    d = diagnose(lab(1, **kw), FamilyEmulator(), CANDIDATES, seed=0)
    assert d.verdict == "explained", d.to_dict()
    assert d.best == effect
    best = d.candidates[0]
    # The recalibrated effect parameter recovers the magnitude within 20 %: replicate scatter
    # (5-10 %) and noise limit how well five replicates pin it.
    true = next(iter(kw.values()))
    got = best.calibration.params[EFFECTS[effect].name]
    assert abs(got - true) < 0.2 * true
    assert d.shrink > 0.8


def test_an_effect_missing_from_the_library_is_unexplained():
    data = lab(2, c=0.25)
    d = diagnose(data, FamilyEmulator(), {"rounding": CANDIDATES["rounding"]}, seed=0)
    assert d.verdict == "unexplained", d.to_dict()
    # A 25 % residual never drops below the 10 % tail level: all post-peak is "softening".
    assert "softening" in d.baseline_gap.significant_regions
    assert not d.baseline_gap.regions["pre_peak"].significant


def test_response_gap_interval_contains_a_replicate_like_model():
    data = lab(3)
    gaps = response_gaps(next(iter(data.values())), data)
    assert not any(g.significant for g in gaps.values())
    strong = next(iter(data.values())).copy()
    strong[:, 1] *= 1.5
    assert response_gaps(strong, data)["F_max"].significant
