"""Machine compliance: series-spring closed forms on exact curves."""

import numpy as np
import pytest

from reference_dem.effects import MachineCompliance, make_effect
from reference_dem.effects.compliance import series_curve
from reference_dem.tensile.responses import curve_responses


def _triangle(k=10.0, u_peak=2.0, soft=40.0, n=641):
    """Linear loading F = k u to u_peak, then linear softening of slope -soft to zero, on
    0..4 mm in steps of 1/160 mm (u_peak = 2 is a grid point)."""
    u = np.linspace(0.0, 4.0, n)
    f = np.where(u <= u_peak, k * u, np.maximum(k * u_peak - soft * (u - u_peak), 0.0))
    return np.column_stack([u, f])


def test_zero_magnitude_is_the_identity():
    c = _triangle()
    assert MachineCompliance().transform_curve(c) is c


def test_recorded_displacement_is_u_plus_f_over_k_machine():
    c = _triangle()
    k_m = 25.0
    out = make_effect("compliance", 1 / k_m).transform_curve(c)
    pre = c[:, 0] <= 2.0
    # exact where the test is stable (the loading branch): U = u + F / k_m, same force
    assert np.allclose(out[pre, 0], c[pre, 0] + c[pre, 1] / k_m, rtol=1e-14, atol=1e-14)
    assert np.array_equal(out[:, 1], c[:, 1])


def test_apparent_stiffness_is_the_series_spring():
    k, k_m = 10.0, 25.0
    r = curve_responses(make_effect("compliance", 1 / k_m).transform_curve(_triangle(k)))
    assert r.stiffness == pytest.approx(k * k_m / (k + k_m), rel=1e-12)
    assert r.F_max == pytest.approx(curve_responses(_triangle(k)).F_max, rel=0, abs=0)


def test_work_to_the_peak_adds_the_machine_spring_energy():
    """Trapezoids are exact on linear branches: W_rec(peak) = W_sample(peak) + F_p^2 / (2 k_m)."""
    k, k_m, u_p = 10.0, 25.0, 2.0
    c = _triangle(k, u_p)
    out = series_curve(c, 1 / k_m)
    i = int(np.argmax(c[:, 1]))
    w_rec = np.trapezoid(out[: i + 1, 1], out[: i + 1, 0])
    w_smp = np.trapezoid(c[: i + 1, 1], c[: i + 1, 0])
    f_p = c[i, 1]  # the recorded peak (u_p need not be a grid point)
    assert w_rec == pytest.approx(w_smp + f_p**2 / (2 * k_m), rel=1e-12)


def test_snap_back_drops_the_force_at_constant_crosshead_displacement():
    """Softening steeper than the machine (soft > k_m): U = u + F/k_m falls after the peak, so
    the machine holds U at its peak value U_p = u_p + F_p/k_m while the force drops, until the
    sample's own displacement passes U_p."""
    k, k_m, u_p, soft = 10.0, 25.0, 2.0, 40.0
    c = _triangle(k, u_p, soft)
    out = series_curve(c, 1 / k_m)
    assert np.all(np.diff(out[:, 0]) >= 0)
    u_cross = u_p + k * u_p / k_m
    held = (c[:, 0] > u_p) & (c[:, 0] <= u_cross)
    assert held.sum() > 10 and np.any(c[:, 0] > u_cross)
    assert np.allclose(out[held, 0], u_cross, rtol=1e-12)
    after = c[:, 0] > u_cross + 1e-9  # broken: F = 0, U = u
    assert np.allclose(out[after, 0], c[after, 0]) and np.all(c[after, 1] == 0)
    # a machine stiffer than the softening slope follows the branch: no hold
    stiff = series_curve(c, 1 / 100.0)
    post = c[:, 0] > u_p
    assert np.allclose(stiff[post, 0], c[post, 0] + c[post, 1] / 100.0)
