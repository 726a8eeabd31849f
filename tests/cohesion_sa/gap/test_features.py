"""Curve features on hand-made curves whose values are known in closed form."""

import numpy as np
import pytest

from cohesion_sa.gap.features import (
    DROP_LEVEL,
    FEATURES,
    REGION_OF,
    count_drops,
    curve_features,
)


def brittle(k=10.0, f_p=15.0, soft=0.4, n=2001, u_end=None):
    """Linear rise with slope k to f_p, then a linear drop to zero over `soft` mm."""
    u_p = f_p / k
    u = np.linspace(0.0, u_end or (u_p + soft), n)
    f = np.where(u <= u_p, k * u, np.maximum(f_p * (1 - (u - u_p) / soft), 0.0))
    return np.column_stack([u, f])


def named(curve):
    return dict(zip(FEATURES, curve_features(curve), strict=True))


def test_every_feature_has_a_region():
    assert set(REGION_OF) == set(FEATURES)


def test_linear_brittle_curve_closed_forms():
    k, f_p, soft = 10.0, 15.0, 0.4
    f = named(brittle(k, f_p, soft))
    u_p = f_p / k
    # grid spacing 1e-3 mm: the peak and the 0.2 F_max crossing are located to that, i.e. to
    # ~1e-3 relative on u_p = 1.5 mm and on the 0.32 mm softening travel
    assert f["log_stiffness"] == pytest.approx(np.log(k), abs=1e-9)
    assert f["nonlinearity"] == pytest.approx(1.0, abs=2e-3)
    assert f["drops"] == 0.0
    assert f["log_F_max"] == pytest.approx(np.log(f_p), abs=1e-3)
    # work to failure: the rise (F_p u_p / 2) and the drop down to 0.2 F_p (0.8 soft of it)
    energy = 0.5 * f_p * u_p + 0.8 * soft * (f_p + 0.2 * f_p) / 2
    assert f["log_energy"] == pytest.approx(np.log(energy * 1e-3), abs=2e-3)
    assert f["log_ductility"] == pytest.approx(np.log(0.8 * soft / u_p), abs=5e-3)


def test_pre_peak_nonlinearity_is_below_one_for_a_bent_rise():
    c = brittle()
    u_p = 1.5
    x = np.clip(c[:, 0] / u_p, 0, 1)
    bent = c.copy()
    pre = c[:, 0] <= u_p
    bent[pre, 1] = 15.0 * (2 * x[pre] - x[pre] ** 2) ** 0.5 * x[pre] ** 0.5
    f = named(bent)
    assert f["nonlinearity"] < 0.9


def test_load_drops_are_counted_and_noise_is_not():
    rng = np.random.default_rng(0)
    c = brittle()
    # three saw-teeth of 6 % of the peak on the rise, and 0.5 % force noise everywhere
    for u0 in (0.6, 0.9, 1.2):
        sel = (c[:, 0] > u0) & (c[:, 0] < u0 + 0.05)
        c[sel, 1] -= 0.06 * 15.0
    noisy = c.copy()
    noisy[:, 1] += 0.005 * 15.0 * rng.standard_normal(len(c))
    assert named(c)["drops"] == pytest.approx(np.log1p(3))
    assert named(noisy)["drops"] == pytest.approx(np.log1p(3))
    clean = brittle()
    clean[:, 1] += 0.005 * 15.0 * rng.standard_normal(len(clean))
    assert named(clean)["drops"] == 0.0


def test_count_drops_is_a_hysteresis_count():
    # one long fall counts once; a fall smaller than the level never counts
    assert count_drops([0, 1, 2, 1.5, 1.0, 0.5, 0.0], 0.4) == 1
    assert count_drops([0, 1, 0.8, 1.2, 1.0, 1.4], 0.25) == 0
    assert count_drops([0, 1, 0.5, 1.5, 1.0, 2.0, 1.5], 0.5) == 3
    assert DROP_LEVEL > 0


def test_a_curve_that_never_fails_gets_a_lower_bound_ductility():
    c = brittle(u_end=1.2)  # ends on the rise: the peak is its last point
    f = named(c)
    assert np.isfinite(f["log_F_max"])
    assert f["log_ductility"] == pytest.approx(np.log(1e-4))
