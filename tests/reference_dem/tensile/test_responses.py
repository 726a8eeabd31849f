"""Responses of hand-made curves whose F_max, energy and stiffness are known exactly."""

import numpy as np
import pytest

from reference_dem.tensile.responses import curve_responses


def triangle():
    # F = 10 u up to the peak (10 N at 1 mm), then 10 (2 - u); grid holds the peak exactly
    u = np.linspace(0.0, 2.0, 201)
    f = np.where(u <= 1.0, 10.0 * u, 10.0 * (2.0 - u))
    return np.column_stack([u, f])


def bilinear():
    # slope 20 N/mm to 8 N at 0.4 mm, slope 5 N/mm to the 12 N peak at 1.2 mm, drop to 0 at 1.21
    u1 = np.linspace(0.0, 0.4, 401)
    u2 = np.linspace(0.4, 1.2, 801)[1:]
    u = np.concatenate([u1, u2, [1.21, 1.3]])
    f = np.concatenate([20.0 * u1, 8.0 + 5.0 * (u2 - 0.4), [0.0, 0.0]])
    return np.column_stack([u, f])


def test_triangle_exact():
    r = curve_responses(triangle())
    # piecewise-linear curves: trapezoid rule and linear crossing are exact (to rounding)
    assert r.F_max == pytest.approx(10.0, rel=1e-12)
    assert r.u_peak == pytest.approx(1.0, rel=1e-12)
    assert r.failed
    assert r.u_failure == pytest.approx(1.8, rel=1e-12)  # 0.2 F_max = 2 N at u = 1.8 mm
    # area up to 1.8 mm: 5 + 4.8 = 9.8 N mm = 9.8e-3 J
    assert r.energy == pytest.approx(9.8e-3, rel=1e-10)
    assert r.stiffness == pytest.approx(10.0, rel=1e-10)


def test_bilinear_exact():
    r = curve_responses(bilinear())
    assert r.F_max == pytest.approx(12.0, rel=1e-12)
    # window 1.2..6 N lies on the first branch only: slope 20 N/mm exactly
    assert r.stiffness == pytest.approx(20.0, rel=1e-10)
    # crossing of 2.4 N between (1.2, 12) and (1.21, 0) at u = 1.208
    assert r.u_failure == pytest.approx(1.208, rel=1e-12)
    # 1.6 + 8.0 + (12 + 2.4)/2 * 0.008 N mm
    assert r.energy == pytest.approx((1.6 + 8.0 + 0.0576) * 1e-3, rel=1e-10)


def test_failure_fraction_changes_only_the_tail():
    r = curve_responses(triangle(), failure_fraction=0.5)
    assert r.u_failure == pytest.approx(1.5, rel=1e-12)
    assert r.energy == pytest.approx((5.0 + 3.75) * 1e-3, rel=1e-10)


def test_noisy_bilinear_within_statistical_bounds():
    rng = np.random.default_rng(12345)
    c = bilinear()
    sigma = 0.1
    noisy = c.copy()
    noisy[:, 1] += rng.normal(0.0, sigma, len(c))
    r = curve_responses(noisy)
    # F_max: the true 12 N plus the largest of ~100 near-peak noise draws: within 5 sigma
    assert abs(r.F_max - 12.0) < 5 * sigma
    # stiffness: least-squares standard error sigma / sqrt(sum (u - mean)^2) over the window;
    # 5 standard errors (window edges move with the noise, a small extra scatter)
    u = c[:, 0][(c[:, 1] >= 1.2) & (c[:, 1] <= 6.0)]
    se = sigma / np.sqrt(np.sum((u - u.mean()) ** 2))
    assert abs(r.stiffness - 20.0) < 5 * se
    # energy: noise integrates to ~ sigma * du * sqrt(n) = 0.1 * 1e-3 * 35 N mm, far below 1 %
    assert r.energy == pytest.approx(9.6576e-3, rel=0.01)
    # smoothing over 21 points shrinks the noise on the peak by ~sqrt(21)
    rs = curve_responses(noisy, smooth=21)
    assert abs(rs.F_max - 12.0) < 5 * sigma / np.sqrt(21) + 0.05  # + the smoothing bias


def test_unbroken_curve_is_flagged():
    u = np.linspace(0, 1, 11)
    r = curve_responses(np.column_stack([u, 5 * u]))
    assert not r.failed
    assert r.u_failure == 1.0
    assert r.energy == pytest.approx(2.5e-3, rel=1e-12)
    assert "no failure" in r.notes


def test_too_few_window_points_gives_nan_and_a_note():
    r = curve_responses(np.array([[0.0, 0.0], [1.0, 10.0], [2.0, 0.0]]))
    assert np.isnan(r.stiffness)
    assert "stiffness undefined" in r.notes
    assert r.F_max == 10.0


@pytest.mark.parametrize(
    "curve, kw, match",
    [
        (np.zeros((5, 1)), {}, "shape"),
        (np.array([[0, 0], [1, 1.0]]), {}, "at least 3"),
        (np.array([[0, 0], [1, np.nan], [2, 0]]), {}, "point 1 is not finite"),
        (np.array([[0, 0], [2, 1.0], [1, 0]]), {}, "decreases at point 2"),
        (np.array([[0, 0], [1, -1.0], [2, 0]]), {}, "no tensile force"),
        (triangle(), {"failure_fraction": 1.5}, "failure_fraction = 1.5"),
        (triangle(), {"stiffness_window": (0.6, 0.5)}, "stiffness_window"),
        (triangle(), {"smooth": 4}, "smooth = 4"),
    ],
)
def test_bad_input(curve, kw, match):
    with pytest.raises(ValueError, match=match):
        curve_responses(curve, **kw)
