"""Curve features: what the diagnosis compares between lab replicates and the model.

A pointwise band on absolute displacement cannot judge a brittle test: once the first replicate
has broken, the mean and scatter at a given displacement mix broken (0 N) and intact replicates,
and every post-peak difference hides in that band. The diagnosis therefore compares a few
features of each curve, each computed by one rule for a lab record and a DEM record alike, and
each read in one region of the curve:

===================  =========  ===========================================================
feature              region     definition (F_max, u_peak, stiffness k, u_failure as in
                                :func:`reference_dem.tensile.responses.curve_responses`)
===================  =========  ===========================================================
``log_stiffness``    pre_peak   ln k (k in N/mm: the pre-peak slope, 10-50 % of F_max)
``nonlinearity``     pre_peak   F_max / (k u_peak): the secant at the peak over the slope;
                                1 for a linear rise, below 1 when bonds fail before the peak
``drops``            pre_peak   ln(1 + n), n the number of load drops of at least
                                :data:`DROP_LEVEL` F_max before the peak (bond-failure bursts)
``log_F_max``        peak       ln F_max (F_max in N)
``log_energy``       peak       ln W (W in J: the work to failure)
``log_ductility``    softening  ln((u_failure - u_peak) / u_peak): how far past its peak the
                                record travels before the force falls below 0.2 F_max
``fracture_offset``  rupture    distance (mm) of the rupture from the specimen's mid-length,
                                unsigned -- not a curve feature: measured on the broken
                                specimen (:func:`fracture_offset`); optional
===================  =========  ===========================================================

Logarithms make the specimen-to-specimen scatter of the positive quantities roughly Gaussian
and of one size over the parameter space (it is multiplicative). The tail beyond failure is not a
feature: the tensile test ends its record at the first point below 0.1 F_max, as a testing
machine's break detection does, so neither a DEM record nor a lab record carries a tail to
compare. A region of the curve is judged by its features (:data:`REGION_OF`).

Where the specimen broke is the one observable that is not on the curve, and the one that tells
a flaw from a weaker bond population: a weak plane fixes the rupture at the plane, specimen after
specimen, while the baseline bar (waisted) breaks near its middle wherever its packing is
weakest, and no bond parameter, viscosity or residual cohesion moves that. Labs note it (the
crack's distance from a mid-length mark, with a rule, on each broken specimen), so the lab format
takes it optionally (:func:`cohesion_sa.gap.synth.read_fractures`); a DEM run records it as the
median x of the bonds broken after the peak (``fracture_x_mm`` in its meta). It is unsigned --
which grip is which is often not kept on a specimen -- and in mm, not a logarithm (0 is a
possible value). A lab without it leaves the feature out (:attr:`LabFeatures.observed`).
"""

from __future__ import annotations

import numpy as np

from reference_dem.tensile.responses import check_curve, curve_responses

CURVE_FEATURES = ("log_stiffness", "nonlinearity", "drops", "log_F_max", "log_energy",
                  "log_ductility")
FRACTURE = "fracture_offset"
FEATURES = (*CURVE_FEATURES, FRACTURE)
REGION_OF = {"log_stiffness": "pre_peak", "nonlinearity": "pre_peak", "drops": "pre_peak",
             "log_F_max": "peak", "log_energy": "peak", "log_ductility": "softening",
             FRACTURE: "rupture"}
REGIONS = ("pre_peak", "peak", "softening", "rupture")

DROP_LEVEL = 0.03
"""A load drop counts when the force falls this fraction of F_max below the local maximum it
falls from. Three per cent is six times the 0.5 % force noise of a typical soil tensile rig at
this range (and of the synthetic cases), so noise alone does not count, while the bursts of a
heterogeneous bond population (several per cent each in the quick bar) do."""

SD_FLOOR = np.array([0.01, 0.01, 0.25, 0.01, 0.01, 0.01, 1.0])
"""Smallest replicate standard deviation admitted for each feature (FEATURES order): 1 % on the
log features, 0.01 on the nonlinearity, 1 mm on the fracture offset (a crack's position on a
broken soil specimen is read to about a millimetre: its faces are rough at the grain scale, and
the DEM's own estimate, a median over broken bonds, is resolved to a fraction of a particle
diameter), and 0.25 on the log drop count, whose values are the
integers' log1p (0, 0.69, 1.10, ...): a set of replicates that all show no drop still cannot
tell a mean of 0 from one of 0.2 drops per test (log1p of a Poisson count with mean 0.1 has
sd 0.21). Without a floor, features on which every record agrees exactly would divide by zero."""

MIN_DUCTILITY = 0.01
"""Floor of (u_failure - u_peak) / u_peak before the logarithm: the ductility a record can
resolve. A record whose force falls below 0.2 F_max within a point or two of its peak (a
specimen broken by the rig's stored energy: the compliance effect does this in over half of
its runs, at ductility exactly 0) reads anywhere from 0 to a few per cent once the rig's
displacement noise (2 um) and force noise (0.5 %) move its peak's point and its first point
below 0.2 F_max along a record spaced 0.02-0.04 mm at peaks of 2-30 mm: of 843 such DEM
records of the library, each read through the synthetic rig three times, 95 % read below
1.0 %, 99 % below 2.4 % (docs/results/blind_check_s27/ductility_floor.py). Below the floor a
value is what the noise drew, not a property of the specimen; the floor of 1e-4 before
session 27 made a lab's brittle records (ln -4.5 to -6.5 through the noise) and the model's
noise-free ones (ln 1e-4 = -9.2) differ by construction. No record of the other models reads
below 1.6 % (their 5 % quantiles 2.2-4 %), so the floor touches only the brittle, and it stays
a step below the baseline's lowest: at 1.5 % the contrast between a brittle lab and a baseline
calibrated to its lower tail (1.7-2 %) fell so far that three of twelve compliance labs of the
blind sets 2064-2067 lost the candidate's evidence (paired replay, docs/STATUS.md #6 session
27); at 1 % all twelve were named compliance by the emulators (against eleven at 1e-4)."""


def count_drops(force, level: float) -> int:
    """Number of falls of at least ``level`` (N) from a local maximum.

    A peak-valley count with hysteresis ``level`` both ways: a drop is counted when the force
    falls ``level`` below the highest force since the last reloading, and the next one can only
    be counted once the force has risen ``level`` above the lowest force since that drop. So one
    long fall counts once and noise smaller than ``level`` never counts.
    """
    f = np.asarray(force, dtype=float)
    if f.size == 0:
        return 0
    n, top, low, falling = 0, f[0], f[0], False
    for value in f[1:]:
        if falling:
            low = min(low, value)
            if value - low >= level:
                falling, top = False, value
        else:
            top = max(top, value)
            if top - value >= level:
                n, falling, low = n + 1, True, value
    return n


def fracture_offset(fracture_x_mm, length_mm) -> float:
    """The unsigned distance (mm) of a rupture at ``fracture_x_mm`` (from the fixed grip) from
    the mid-length of a specimen ``length_mm`` long; NaN when either is missing (a run that did
    not break after its peak records no position)."""
    if fracture_x_mm is None or length_mm is None:
        return float("nan")
    x, length = float(fracture_x_mm), float(length_mm)
    if not (np.isfinite(x) and np.isfinite(length) and length > 0):
        return float("nan")
    return abs(x - 0.5 * length)


def run_fracture_offset(meta) -> float:
    """:func:`fracture_offset` of a DEM tensile run from its meta (``fracture_x_mm``,
    ``length_m``: the grip gap, the fixed grip at x = 0)."""
    meta = meta or {}
    length = meta.get("length_m")
    return fracture_offset(meta.get("fracture_x_mm"),
                           None if length is None else 1e3 * float(length))


def curve_features(curve, fracture: float = np.nan) -> np.ndarray:
    """The :data:`FEATURES` of one force-displacement curve ((n, 2): mm, N), in that order, with
    ``fracture`` (the specimen's :func:`fracture_offset`, mm; NaN: not recorded) last.

    A feature that is undefined for the curve (no stiffness window, a peak at zero
    displacement) is NaN; a curve that never failed gets the ductility of its last point (a
    lower bound, as its energy is).
    """
    c = check_curve(curve, "curve", min_points=3)
    r = curve_responses(c)
    k, u_p = r.stiffness, r.u_peak
    nonlinearity = r.F_max / (k * u_p) if (np.isfinite(k) and k > 0 and u_p > 0) else np.nan
    ductility = (r.u_failure - u_p) / u_p if u_p > 0 else np.nan
    drops = count_drops(c[: r.i_peak + 1, 1], DROP_LEVEL * r.F_max)
    return np.array([
        np.log(k) if np.isfinite(k) and k > 0 else np.nan,
        nonlinearity,
        np.log1p(drops),
        np.log(r.F_max),
        np.log(r.energy) if r.energy > 0 else np.nan,
        np.log(max(ductility, MIN_DUCTILITY)) if np.isfinite(ductility) else np.nan,
        float(fracture) if fracture is not None else np.nan,
    ])


def feature_matrix(curves, fractures=None) -> np.ndarray:
    """(n, p) features of a sequence of curves; ``fractures``: their fracture offsets (mm, a
    sequence as long as ``curves``, NaN where not recorded), None: none recorded."""
    curves = list(curves)
    if fractures is None:
        fractures = [np.nan] * len(curves)
    fractures = list(fractures)
    if len(fractures) != len(curves):
        raise ValueError(f"{len(curves)} curves but {len(fractures)} fracture offsets")
    return np.vstack([curve_features(c, f) for c, f in zip(curves, fractures, strict=True)])
