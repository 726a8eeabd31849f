"""The DEM tensile test on the quick configuration.

The runs here use the quick preset with a 4x faster pull (``transits = 10``) to keep the suite
short: they check qualitative facts (rupture, monotone trends, determinism) that do not need the
converged speed; convergence itself is shown by studies/convergence_tensile.py.
"""

import numpy as np
import pytest

from cohesion_sa.space import PAPER_MIDDLE
from reference_dem.tensile.config import get_config
from reference_dem.tensile.packing import PackingCache
from reference_dem.tensile.test import run_tensile_test

FAST = get_config("quick").replace(pull__transits=10.0)
_runs = {}


def run(**changes):
    key = tuple(sorted(changes.items()))
    if key not in _runs:
        _runs[key] = run_tensile_test({**PAPER_MIDDLE, **changes}, FAST, seed=0)
    return _runs[key]


def test_quick_test_breaks_away_from_the_grips():
    r = run()
    f = r.curve[:, 1]
    peak = int(np.argmax(f))
    assert 0 < peak < len(f) - 1
    # a peak, then a drop below the stop fraction of the peak: rupture
    assert r.meta["stopped"] == "rupture"
    assert f[peak:].min() < FAST.pull.stop_fraction * f[peak]
    assert np.isfinite(r.responses["stiffness"]) and r.responses["stiffness"] > 0
    # bonds broke, none at the grips, and the fracture runs through the waisted middle third
    assert r.meta["breaks"]["tension"] + r.meta["breaks"]["shear"] > 10
    assert r.meta["breaks"]["grip"] == 0
    L = r.meta["length_m"] * 1e3
    assert L / 3 < r.meta["fracture_x_mm"] < 2 * L / 3
    # energy bookkeeping over the pull: stored + dissipated + released - work stays within
    # 1 % of the work done (velocity-Verlet with the engine's dt_safety 0.2)
    e = r.meta["energies_pull"]
    assert abs(e["balance"]) < 0.01 * e["work_walls"]
    # the recorded curve's work equals the engine's wall work (the fixed grip does none) to
    # within the trapezoid error of ~400 records: 1 %
    assert r.meta["external_work_J"] == pytest.approx(e["work_walls"], rel=0.01)
    # frames: peak and end, with broken bonds only in the end frame
    peak_frame, end_frame = r.frames
    assert (~end_frame.intact).sum() > (~peak_frame.intact).sum()


def test_same_seed_is_bit_identical():
    a = run()
    b = run_tensile_test(dict(PAPER_MIDDLE), FAST, seed=0, frames=False)
    np.testing.assert_array_equal(a.curve, b.curve)
    assert a.responses == b.responses
    np.testing.assert_array_equal(a.breaks.position, b.breaks.position)


def test_F_max_rises_with_NSL():
    weak, mid, strong = run(NSL=250.0), run(), run(NSL=1000.0)
    assert weak.responses["F_max"] < mid.responses["F_max"] < strong.responses["F_max"]
    # in tension the peak is roughly proportional to the limit: 4x NSL gives > 2x F_max
    assert strong.responses["F_max"] > 2 * weak.responses["F_max"]


def test_stiffness_rises_with_NS_and_is_insensitive_to_YM():
    # in tension the load path is the bonds (contacts carry no tension), so the pre-peak slope
    # follows the bond stiffness NS ...
    assert run(NS=1e10).responses["stiffness"] > 3 * run().responses["stiffness"]
    # ... and the particles' modulus changes it only through the compressed contacts of the
    # locked-in prestress: YM 20 -> 60 MPa moves it by less than 15 % (measured: < 5 %).
    # (the paper found YM the main driver of stiffness; see the report of issue 3)
    s20, s60 = run(YM=20.0).responses["stiffness"], run(YM=60.0).responses["stiffness"]
    assert abs(s60 / s20 - 1) < 0.15


def test_stiffness_rises_with_YM_where_the_contacts_stay_closed():
    """Stiff, weak bonds (NS 1e10, NSL 100 kPa) break at a strain so small that the contacts
    compressed by the locked-in prestress are still closed over the whole 10-50 % window: they
    act in parallel with the bonds and the slope follows YM (measured 82 / 130 / 164 N/mm at
    YM 20 / 40 / 60 MPa). That is the regime where the paper's finding (YM drives stiffness)
    holds for this model; at the middle levels the contacts open first and it does not."""
    corner = {"NS": 1e10, "NSL": 100.0}
    s = [run(YM=ym, **corner).responses["stiffness"] for ym in (20.0, 40.0, 60.0)]
    assert s[0] < s[1] < s[2]
    assert s[2] > 1.5 * s[0]


@pytest.mark.parametrize(
    "params, match",
    [
        ({"YM": 40, "NS": 1e9, "NSL": 500, "TS": 1e9}, "missing parameter"),
        ({**PAPER_MIDDLE, "NSL": 5e5}, r"NSL = 500000.0 kPa; allowed"),
        ({**PAPER_MIDDLE, "YM": 4e7}, r"YM = 40000000.0 MPa; allowed"),
        ({**PAPER_MIDDLE, "NS": -1}, r"NS = -1.0"),
        ({**PAPER_MIDDLE, "TS": "stiff"}, r"TS = 'stiff' is not a number"),
    ],
)
def test_bad_parameters(params, match):
    with pytest.raises(ValueError, match=match):
        run_tensile_test(params, FAST, seed=0)


def test_bad_seed_and_config():
    with pytest.raises(ValueError, match="seed = -3"):
        run_tensile_test(PAPER_MIDDLE, FAST, seed=-3)
    with pytest.raises(ValueError, match="config = 'medium'"):
        run_tensile_test(PAPER_MIDDLE, "medium", seed=0)
    with pytest.raises(ValueError, match="too thin"):
        FAST.replace(geometry__width=5.0)


def test_cache_is_used(tmp_path):
    # the shipped cache already holds the quick seed-0 packing: no preparation from scratch
    assert PackingCache().path(FAST, 0).is_file()
    assert run().meta["packing_cached"]


def test_one_packing_serves_every_modulus():
    """The documented Young's-modulus choice (reference_dem/tensile/preparation.py): the cached
    geometry, re-equilibrated with each run's own contact law, bonds at the prestress with the
    same bond network whatever E."""
    metas = [run(YM=20.0).meta, run().meta, run(YM=60.0).meta]
    target = FAST.preparation.prestress * 1e3
    for m in metas:
        # the servo's own tolerance is 2 % of the prestress
        assert m["prestress_Pa_at_bonding"] == pytest.approx(target, rel=0.02)
        assert m["packing"] == metas[0]["packing"]
    # overlaps (~8 um) are a few percent of the activation gap f_ac (r_i + r_j) ~ 0.18 mm, so
    # the bond network hardly depends on E: counts within 2 % (measured 1.2 %: a few marginal
    # pairs), overlaps within 10 %
    counts = [m["bonds"]["particle"] for m in metas]
    assert max(counts) - min(counts) <= 0.02 * max(counts)
    ov = [m["mean_overlap_m"] for m in metas]
    assert max(ov) < 1.1 * min(ov)
    gap = FAST.preparation.f_ac * 2 * FAST.sizes.mean_radius * 1e-3
    assert max(ov) < 0.1 * gap


def test_drop_recording_settings_are_checked():
    from reference_dem.tensile.config import Pull

    with pytest.raises(ValueError, match="drop_fraction = 1"):
        Pull(drop_fraction=1.0)
    with pytest.raises(ValueError, match="drop_refine = 0"):
        Pull(drop_refine=0)


def test_break_detection_ends_the_record_before_the_recoil():
    """The record ends at the first point below stop_fraction x F_max, reached on the way down:
    no record of the recoil's negative swing (the fine recording of the drop sees it coming)."""
    r = run()
    f = r.curve[:, 1]
    peak = f.max()
    below = np.flatnonzero(f[int(np.argmax(f)):] < FAST.pull.stop_fraction * peak)
    assert below.size == 1 and below[0] == len(f) - 1 - int(np.argmax(f))
    assert f[-1] > -0.25 * peak


def test_notched_bar_breaks_at_the_notch_and_below_the_prism():
    """Two V notches at mid-length (15 % of the width each, < 1 diameter at the quick
    resolution) localise the fracture: it runs within two particle diameters (7.2 mm) of the
    middle and the peak falls below the unnotched prism's."""
    notched = FAST.replace(geometry__shape="notched")
    r = run_tensile_test(dict(PAPER_MIDDLE), notched, seed=0, frames=False)
    prism = run_tensile_test(dict(PAPER_MIDDLE), FAST.replace(geometry__shape="prism"), seed=0,
                             frames=False)
    assert r.meta["stopped"] == "rupture" and r.meta["breaks"]["grip"] == 0
    middle = 0.5 * r.meta["length_m"] * 1e3
    assert abs(r.meta["fracture_x_mm"] - middle) < 2 * 3.6
    assert r.responses["F_max"] < prism.responses["F_max"]
    assert r.meta["n_particles"] < prism.meta["n_particles"]


def test_release_noise_is_not_a_rupture():
    """Before the arming travel the force is the noise of the released sample: at this point of
    the space its first record (0.19 N at u = 0) once counted as the peak and the next as the
    rupture; armed at 10 % of the estimated failure displacement, the bar is pulled to its real
    peak (quick preset, seed 0)."""
    p = {"YM": 47.9762351885438, "NS": 1173233697.6999676, "NSL": 478.2897346653044,
         "TS": 595783143.4559892, "TSL": 493.71645310893655}  # a Saltelli point that failed
    r = run_tensile_test(p, get_config("quick"), seed=0, frames=False)
    assert r.meta["stopped"] == "rupture" and r.responses["F_max"] > 10.0
    assert np.isfinite(r.responses["stiffness"])
    u_est = r.meta["estimated_failure_strain"] * r.meta["length_m"] * 1e3
    assert r.meta["u_peak_mm"] > 0.1 * u_est


def _breaks(displacement, x):
    from reference_dem.tensile.test import Breaks

    n = len(displacement)
    pos = np.zeros((n, 3))
    pos[:, 0] = x
    return Breaks(time=np.arange(n, dtype=float), displacement=np.asarray(displacement, float),
                  position=pos, mode=np.ones(n, np.int64), grip=np.zeros(n, bool))


def test_fracture_position_is_where_the_bonds_broke_after_the_peak():
    from reference_dem.tensile.test import _fracture_x

    # rise to 10 N at 1.0 mm, drop; the last point below 0.9 F_max is at 0.8 mm
    curve = np.array([[0.0, 0.0], [0.5, 5.0], [0.8, 8.0], [0.9, 9.0], [1.0, 10.0],
                      [1.1, 2.0], [1.2, 0.5]])
    # bonds broken after the peak make the fracture; earlier damage does not count
    assert _fracture_x(_breaks([0.3, 0.6, 1.05, 1.1, 1.15], [5, 6, 20, 21, 22]), curve) == 21
    # every break before the grip force peaked (the unloading wave reaches the grip late): the
    # burst since the force last rose through 0.9 F_max (from its last point below) is the crack
    assert _fracture_x(_breaks([0.3, 0.6, 0.85, 0.92, 0.95, 0.98], [5, 6, 17, 18, 19, 40]),
                       curve) == 18.5
    assert _fracture_x(_breaks([0.3, 0.6], [5, 6]), curve) is None
    assert _fracture_x(_breaks([], []), curve) is None
