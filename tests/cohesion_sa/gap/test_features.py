"""Curve features on hand-made curves whose values are known in closed form."""

import numpy as np
import pytest

from cohesion_sa.gap.features import (
    DROP_LEVEL,
    FEATURES,
    MIN_DUCTILITY,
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
    assert f["log_ductility"] == pytest.approx(np.log(MIN_DUCTILITY))


def test_a_snapping_record_reads_the_floor_with_or_without_the_rigs_noise():
    """A specimen that breaks in one record step past its peak (ductility 0, as over half the
    compliance effect's runs do) reads the floor recorded clean (a DEM run), and nearly always
    through the synthetic rig's noise (a lab): the noise cannot make a brittle lab differ from a
    brittle model by construction. Spacing over peak as the quick bar's compliance runs (0.03 mm
    at u_peak 3-30 mm: du / u_peak 0.001-0.01; theirs 0.0005-0.012, the rig's record is the
    DEM's). Of the library's 843 such runs read through the noise 95 % read under 1.0 %, 99 %
    under 2.4 % (docs/results/blind_check_s27/ductility_floor.py), so here at least 90 % of 150
    readings sit at the floor and none is above 3 %. With the floor at 1e-4 (before session 27)
    the median reading was 0.09 %, nine times that floor: this fails there."""
    from cohesion_sa.gap.synth import Noise, add_noise

    rng = np.random.default_rng(27)
    floor = np.log(MIN_DUCTILITY)
    readings = []
    for u_p in (3.0, 6.0, 30.0):
        k = 10.0 / u_p  # a peak of 10 N at u_p
        u = np.arange(0.0, u_p + 1.0, 0.03)
        f = np.where(u <= u_p + 1e-12, k * u, 0.0)
        clean = np.column_stack([u, f])
        assert named(clean)["log_ductility"] == pytest.approx(floor)
        readings += [named(add_noise(clean, Noise(), rng))["log_ductility"] for _ in range(50)]
    readings = np.array(readings)
    assert np.mean(np.isclose(readings, floor)) >= 0.9, np.sort(readings)[-20:]
    assert readings.max() <= np.log(0.03)
    # a ductile record is read as it is (ductility 0.21, far above the floor)
    assert named(brittle())["log_ductility"] > floor + 2.0
