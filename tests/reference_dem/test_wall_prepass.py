"""The gather's wall pre-pass (reference_dem.integrator.gather_chunk): it only decides which
particles the exact wall-contact code visits, so it must never leave out a particle the exact
code would act on -- a contact overlapping by a hair, in any chunk, a history to forget once the
particle has left, a non-finite position to flag."""

import numpy as np
import pytest
from dem_helpers import RHO, R

from reference_dem import ContactParams, NaNError, Simulation, Wall, make_particles

N = np.array([1.0, 2.0, 2.0]) / 3.0  # an oblique unit normal
T = np.array([2.0, -1.0, 0.0]) / np.sqrt(5.0)  # a direction in the wall's plane


@pytest.mark.parametrize("nch", [1, 3])
def test_a_hairline_wall_contact_is_seen_in_any_chunk(nch):
    # eight fixed particles clear of an oblique wall, a ninth (in the last chunk) overlapping it
    # by 1e-9 r: its Walton-Braun force k s must be there (a pre-pass margin of the wrong sign
    # misses it)
    s = 1e-9 * R
    pos = [N * 3 * R + T * 3 * R * k for k in range(8)] + [N * (R - s) + T * 30 * R]
    p = make_particles(pos, [R] * 9, RHO, fixed=[True] * 9)
    sim = Simulation(p, contact=ContactParams(E=40e6, E_boundary=120e6),
                     walls=[Wall(point=(0, 0, 0), normal=tuple(N))], threads=min(nch, 2))
    sim._set_chunks(nch)
    last = sim._internal([8])[0]
    if nch > 1:
        assert last >= sim._P.radius.shape[0] // nch  # not in the first chunk
    kp, kb = 40e6 * 2 * R, 120e6 * 2 * R
    k = kp * kb / (kp + kb)
    # rel 1e-4: s is 1e-12 m, recovered from positions of ~1e-3 m (rounding ~1e-19 m)
    assert sim.wall_force(0) @ N == pytest.approx(-k * s, rel=1e-4)
    assert (sim._W.sn[0] > 0).sum() == 1 and sim._W.sn[0, last] > 0


@pytest.mark.parametrize("nch", [1, 3])
def test_the_wall_history_is_forgotten_after_a_rebound(nch):
    # particles hit an oblique wall with friction (a tangential history) and fly off: once clear
    # of it, no history, no reaction and no stored energy may be left with the wall (a pre-pass
    # that skips particles with a history but no overlap leaves them behind)
    pos = [N * (R + 1e-5) + T * 4 * R * k for k in range(6)]
    vel = [-0.1 * N + 0.05 * T] * 6
    p = make_particles(pos, [R] * 6, RHO, velocities=vel)
    sim = Simulation(p, contact=ContactParams(E=40e6, restitution=0.5),
                     walls=[Wall(point=(0, 0, 0), normal=tuple(N))], threads=min(nch, 2))
    sim._set_chunks(nch)
    W = sim._W
    touched = np.zeros(6, bool)
    for _ in range(300):
        sim.step(10)
        touched |= W.sn[0] > 0
        gap = sim._P.pos.T @ N - sim._P.radius
        if touched.all() and (gap > 0.1 * R).all():
            break
    assert touched.all() and (gap > 0.1 * R).all()
    assert np.all(W.sn == 0) and np.all(W.fn == 0) and np.all(W.ft == 0)
    assert np.all(W.slide == 0)
    assert np.all(sim.wall_force(0) == 0)
    assert sim.energies()["contact_elastic"] == 0.0


@pytest.mark.parametrize("bad", [np.nan, np.inf])
def test_a_non_finite_position_near_a_wall_is_flagged_at_once(bad):
    # a corrupted position makes the wall distance NaN: the pre-pass must count it as near, so
    # the contact turns the force NaN and the step that saw it raises (not one step later)
    p = make_particles([[0, 0, 2 * R], [5 * R, 0, 3 * R]], [R, R], RHO)
    sim = Simulation(p, walls=[Wall(point=(0, 0, 0), normal=(0, 0, 1))])
    sim.step(1)
    sim._P.pos[0, 0] = bad
    sim._forces_valid = False
    with pytest.raises(NaNError):
        sim.step(1)
