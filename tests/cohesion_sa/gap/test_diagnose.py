"""The diagnosis on an analytic curve family whose effects are known by construction.

The family (a test double, like Ishigami for the sensitivity code): a linear rise with slope k to
the peak F_p, a linear drop over `soft` mm to a residual force. Effects: `residual` carries
c·F_p after rupture (like capillary cohesion); `rounding` bends the loading branch (like
heterogeneous bond strength, bonds failing before the peak). The emulators compute the curve
features of the exact family curves (emulator sd 0, no scatter of their own: the lab's replicates
alone give it).
"""

import numpy as np
import pytest

from cohesion_sa.gap.diagnose import diagnose
from cohesion_sa.gap.features import feature_matrix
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


GRID = np.linspace(0.0, 4.0, 400)


def family_curve(k, f_p, soft, **effect):
    """(u, F) of the family on GRID with its peak point u_p = F_p / k added (where it lies on
    GRID's span). The double stands for an emulator, which is smooth in its parameters; on GRID
    alone a peak between two grid points is cut off (by up to ~0.5 % of F_max at the labs'
    point, a quarter of a five-replicate lab's standard error), so F_max, the energy and the
    ductility would be sawtooths of the parameters, whose kinks stop the gradient search at
    points that depend on rounding (five test_fracture tests failed so on one CPU and passed
    on others)."""
    u_p = f_p / k
    grid = np.union1d(GRID, [u_p]) if u_p < GRID[-1] else GRID
    return np.column_stack([grid, family(grid, k, f_p, soft, **effect)])


class FamilyEmulator:
    replicate_sd = None

    def __init__(self, effect=None):
        self.effect = effect
        params = BASE + ((EFFECTS[effect],) if effect else ())
        self.space = ParameterSpace(params)

    def _effect(self, row):
        if self.effect == "residual":
            return {"c": row[3]}
        if self.effect == "rounding":
            return {"a": row[3]}
        return {}

    def predict_features(self, X):
        X = np.atleast_2d(X)
        F = feature_matrix([family_curve(*row[:3], **self._effect(row)) for row in X])
        return F, np.zeros_like(F)

    def predict_curves(self, X, grid):
        X = np.atleast_2d(X)
        out = np.empty((X.shape[0], grid.size))
        for i, row in enumerate(X):
            out[i] = family(grid, row[0], row[1], row[2], **self._effect(row))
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
    assert d.baseline.significant_regions


def test_an_effect_missing_from_the_library_is_unexplained():
    data = lab(2, c=0.25)
    d = diagnose(data, FamilyEmulator(), {"rounding": CANDIDATES["rounding"]}, seed=0)
    assert d.verdict == "unexplained", d.to_dict()
    # A 25 % residual never falls below 0.2 F_max: the record "travels on" past its peak, so
    # the gap lies in the softening (ductility, |z| ~ 25). The baseline's best compromise bends
    # the other features towards it (its peak and energy, and its stiffness just past the
    # threshold, |z| 3.7 against 3.3), so the softening is where the gap is largest, not the
    # only region flagged.
    assert "softening" in d.baseline.significant_regions
    z = {name: abs(f.z) for name, f in d.baseline.features.items() if np.isfinite(f.z)}
    worst = max(z, key=z.get)
    assert d.baseline.features[worst].region == "softening", z


def test_responses_report_lab_and_model_values():
    d = diagnose(lab(3), FamilyEmulator(), {}, seed=0)
    r = d.baseline.responses
    assert set(r) == {"F_max", "energy", "stiffness"}
    # five replicates with 5 % scatter around 15 N and 10 N/mm: means within 3 standard errors
    assert r["F_max"]["lab"] == pytest.approx(15.0, rel=0.07)
    assert r["stiffness"]["lab"] == pytest.approx(10.0, rel=0.07)
    assert not any(v["significant"] for v in r.values())


def test_a_candidate_closes_the_gap_only_at_the_stricter_closing_level():
    from cohesion_sa.gap.diagnose import CLOSE_LEVEL, GAP_LEVEL, CandidateResult, ModelFit

    assert CLOSE_LEVEL > GAP_LEVEL  # a selected candidate must fit better than a bare model

    def cand(p):
        return CandidateResult(ModelFit("weibull", None, p, {}, 0.3), 50.0, 0.0002, 0.01)

    # p 0.03: no gap by the baseline's yardstick, but too close to it for a selected candidate
    assert cand(0.03).fit.fits and not cand(0.03).closes_gap
    assert cand(CLOSE_LEVEL).closes_gap and cand(0.5).closes_gap


def test_features_left_out_are_not_judged():
    """A 25 % residual force keeps the record above 0.2 F_max: the baseline misses it in the
    softening (ductility). Judged without log_ductility, the softening has no feature left and
    the calibration does not see one; the selection is what the calibration uses."""
    from cohesion_sa.gap.features import CURVE_FEATURES, FEATURES

    data = lab(2, c=0.25)
    rounding = {"rounding": CANDIDATES["rounding"]}
    full = diagnose(data, FamilyEmulator(), rounding, seed=0)
    assert "softening" in full.baseline.significant_regions
    keep = [f for f in CURVE_FEATURES if f != "log_ductility"]
    d = diagnose(data, FamilyEmulator(), rounding, seed=0, features=keep)
    used = [f for f, m in zip(FEATURES, d.baseline.calibration.mask, strict=True) if m]
    assert used == keep
    assert "softening" not in d.baseline.significant_regions
    assert not d.baseline.regions["softening"]


@pytest.mark.parametrize("features, message", [
    (["log_F_max", "peak_force"], "unknown 'peak_force'"),
    (["log_F_max", "log_F_max"], "a name repeated"),
    ([], "none given"),
    (["log_stiffness", "log_F_max", "log_energy", "log_ductility"],
     "4 feature.* for models of up to 4 calibrated parameters"),
])
def test_a_bad_feature_selection_is_named(features, message):
    with pytest.raises(ValueError, match=message):
        diagnose(lab(0), FamilyEmulator(), CANDIDATES, seed=0, features=features)


def test_the_gap_level_decides_a_mild_misfit_and_nothing_else():
    """A 4 % rounding in lab 1: the baseline's misfit p ~0.04 and rounding's ratio p ~0.003. At
    the default 1 % there is no gap, and rounding alone would need the evidence level (0.001)
    to claim one; at the levelled 5 % the gap is declared, rounding is supported at the
    explaining level (0.01) and closes it. The level moves the decision, not the test."""
    from cohesion_sa.gap.diagnose import GAP_LEVEL, LEVELLED_GAP_LEVEL

    data = lab(1, a=0.04)
    raw = diagnose(data, FamilyEmulator(), CANDIDATES, seed=0)
    lev = diagnose(data, FamilyEmulator(), CANDIDATES, seed=0, gap_level=LEVELLED_GAP_LEVEL)
    assert raw.baseline.p_value == lev.baseline.p_value
    assert GAP_LEVEL <= raw.baseline.p_value < LEVELLED_GAP_LEVEL
    assert raw.verdict == "no_gap" and raw.baseline.fits
    assert not lev.baseline.fits
    assert (lev.verdict, lev.best) == ("explained", "rounding")
    assert raw.to_dict()["baseline"]["level"] == GAP_LEVEL
    assert lev.to_dict()["baseline"]["level"] == LEVELLED_GAP_LEVEL


@pytest.mark.parametrize("level", [0.0, -0.01, 0.5, float("nan"), True, "0.05"])
def test_a_bad_gap_level_is_named(level):
    with pytest.raises(ValueError, match=r"gap_level = .*allowed: a p-value in \(0, 0.2\]"):
        diagnose(lab(0), FamilyEmulator(), CANDIDATES, seed=0, gap_level=level)
