"""The three responses of a tensile test, computed the same way from any curve.

One function, :func:`curve_responses`, judges a simulated curve and a measured lab curve by the
same rules, so a gap between them is a gap in the physics and not in the post-processing.

Rules (all forces in N, displacements in mm):

F_max
    The largest recorded force (N). Noise is not smoothed away: a lab's peak load is the largest
    reading too. Pass ``smooth`` to apply a centred moving average first.
failure
    The first point *after the peak* where the force falls below ``failure_fraction * F_max``
    (default 0.2). The failure displacement ``u_failure`` is the linearly interpolated crossing.
    A curve that never falls that low after its peak has *not failed* (``failed=False``); its
    failure displacement is then its last displacement, so energy is a lower bound.
energy
    W = integral of F du from the first point to ``u_failure`` (trapezoid rule, the last interval
    cut at the interpolated crossing), converted from N mm to J (factor 1e-3). The paper calls
    it "power".
stiffness
    Least-squares slope (N/mm) of F against u over the pre-peak points whose force lies within
    ``stiffness_window`` of F_max (default 10 %..50 %). The lower bound skips the seating "toe" of
    lab curves and start-up ringing of simulations; the upper bound stays below the pre-peak
    softening where bonds start to break. Needs at least two distinct displacements in the
    window, else the stiffness is NaN and ``notes`` says why.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

FAILURE_FRACTION = 0.2
"""Default: failure is the first post-peak point with F < 0.2 F_max."""

STIFFNESS_WINDOW = (0.1, 0.5)
"""Default: stiffness is fitted on pre-peak points with 0.1 F_max <= F <= 0.5 F_max."""

N_MM_TO_J = 1e-3


class CurveResponses(NamedTuple):
    """Responses of one force--displacement curve.

    Attributes
    ----------
    F_max : float
        Peak force (N).
    energy : float
        Work up to failure (J).
    stiffness : float
        Pre-peak slope (N/mm); NaN when the window holds fewer than two displacements.
    u_peak : float
        Displacement at the peak (mm).
    u_failure : float
        Displacement at failure (mm), interpolated.
    failed : bool
        True when the force fell below ``failure_fraction * F_max`` after the peak.
    i_peak : int
        Index of the peak point.
    n_stiffness_points : int
        Points used in the stiffness fit.
    notes : str
        Empty, or why a response is NaN / a bound.
    """

    F_max: float
    energy: float
    stiffness: float
    u_peak: float
    u_failure: float
    failed: bool
    i_peak: int
    n_stiffness_points: int
    notes: str = ""

    def as_dict(self) -> dict:
        """The three scalar responses, ``{"F_max", "energy", "stiffness"}``."""
        return {"F_max": self.F_max, "energy": self.energy, "stiffness": self.stiffness}


def check_curve(curve, name: str = "curve", min_points: int = 3) -> np.ndarray:
    """The one check of a force--displacement curve, for every module that takes one.

    Returns ``curve`` as an (n, 2) float array (displacement mm, force N) with n >= ``min_points``,
    finite, and with non-decreasing displacement; otherwise raises ValueError naming ``name``
    and the first offending point.
    """
    c = np.asarray(curve, dtype=float)
    if c.ndim != 2 or c.shape[1] != 2:
        raise ValueError(
            f"{name} has shape {c.shape}; need (n, 2) with columns displacement (mm), force (N)"
        )
    if c.shape[0] < min_points:
        raise ValueError(f"{name} has {c.shape[0]} points; need at least {min_points}")
    u, f = c[:, 0], c[:, 1]
    bad = np.flatnonzero(~(np.isfinite(u) & np.isfinite(f)))
    if bad.size:
        raise ValueError(f"{name} point {bad[0]} is not finite: u={u[bad[0]]!r}, "
                         f"F={f[bad[0]]!r}")
    back = np.flatnonzero(np.diff(u) < 0)
    if back.size:
        k = back[0] + 1
        raise ValueError(
            f"{name} displacement decreases at point {k} ({u[k - 1]!r} -> {u[k]!r} mm); "
            "need non-decreasing displacement"
        )
    return c


def _check_curve(curve) -> tuple[np.ndarray, np.ndarray]:
    c = check_curve(curve)
    return c[:, 0], c[:, 1]


def _moving_average(f: np.ndarray, window: int) -> np.ndarray:
    half = window // 2
    padded = np.pad(f, half, mode="edge")
    kernel = np.ones(2 * half + 1) / (2 * half + 1)
    return np.convolve(padded, kernel, mode="valid")


def curve_responses(
    curve,
    *,
    failure_fraction: float = FAILURE_FRACTION,
    stiffness_window: tuple[float, float] = STIFFNESS_WINDOW,
    smooth: int = 1,
) -> CurveResponses:
    """F_max, energy and stiffness of a force--displacement curve (rules in the module docstring).

    Parameters
    ----------
    curve : array_like of shape (n, 2)
        Column 0 displacement (mm, non-decreasing), column 1 force (N, tension positive).
    failure_fraction : float
        Failure is the first post-peak point with F below this fraction of F_max; in (0, 1).
    stiffness_window : (float, float)
        Fractions of F_max bounding the pre-peak points of the stiffness fit; 0 <= lo < hi <= 1.
    smooth : int
        Odd width (points) of a centred moving average applied to the force first; 1 = none.

    Returns
    -------
    CurveResponses
    """
    u, f = _check_curve(curve)
    if not (0.0 < failure_fraction < 1.0):
        raise ValueError(f"failure_fraction = {failure_fraction!r}; allowed: 0 < value < 1")
    lo, hi = (float(v) for v in stiffness_window)
    if not (0.0 <= lo < hi <= 1.0):
        raise ValueError(f"stiffness_window = {stiffness_window!r}; need 0 <= low < high <= 1")
    if int(smooth) != smooth or smooth < 1 or smooth % 2 == 0:
        raise ValueError(f"smooth = {smooth!r}; allowed: an odd integer >= 1")
    if smooth > 1:
        f = _moving_average(f, int(smooth))

    i_peak = int(np.argmax(f))
    f_max = float(f[i_peak])
    if f_max <= 0.0:
        raise ValueError(f"curve has no tensile force: its largest force is {f_max!r} N")
    notes = []

    # failure: first post-peak point below the threshold, crossing interpolated linearly
    threshold = failure_fraction * f_max
    below = np.flatnonzero(f[i_peak:] < threshold)
    if below.size:
        k = i_peak + int(below[0])
        t = (f[k - 1] - threshold) / (f[k - 1] - f[k])
        u_fail = float(u[k - 1] + t * (u[k] - u[k - 1]))
        us = np.append(u[:k], u_fail)
        fs = np.append(f[:k], threshold)
        failed = True
    else:
        us, fs = u, f
        u_fail = float(u[-1])
        failed = False
        notes.append("no failure: force never fell below "
                     f"{failure_fraction:g} F_max after the peak; energy is a lower bound")
    energy = float(np.sum(0.5 * (fs[1:] + fs[:-1]) * np.diff(us))) * N_MM_TO_J

    # stiffness: least-squares slope on the pre-peak window
    pre_u, pre_f = u[: i_peak + 1], f[: i_peak + 1]
    sel = (pre_f >= lo * f_max) & (pre_f <= hi * f_max)
    n_sel = int(sel.sum())
    if n_sel >= 2 and np.ptp(pre_u[sel]) > 0:
        slope = float(np.polyfit(pre_u[sel], pre_f[sel], 1)[0])
    else:
        slope = float("nan")
        notes.append(f"stiffness undefined: {n_sel} pre-peak point(s) between "
                     f"{lo:g} and {hi:g} F_max")
    return CurveResponses(
        F_max=f_max,
        energy=energy,
        stiffness=slope,
        u_peak=float(u[i_peak]),
        u_failure=u_fail,
        failed=failed,
        i_peak=i_peak,
        n_stiffness_points=n_sel,
        notes="; ".join(notes),
    )
