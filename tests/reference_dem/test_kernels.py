"""The vectorised bond and contact kernels against the scalar ones, and the branch-free
tangential rotation against the branching one (same laws, so they must agree to rounding)."""

from pathlib import Path

import numpy as np
import pytest
from dem_helpers import RHO, R

from reference_dem import BondParams, ContactParams, Simulation, make_particles, read_packing
from reference_dem.bondforce import BLK, LARGE_TURN, bond_block_chunk, bond_chunk
from reference_dem.contact_block import BLK as CONTACT_BLK
from reference_dem.contact_block import contact_block_chunk
from reference_dem.contacts import contact_chunk
from reference_dem.integrator import N_CH_ACC
from reference_dem.laws import rotate_tangential, rotate_tangential_series

PACKING = (Path(__file__).resolve().parents[2] / "data" / "packings"
           / "prism50x20x20_r1.8_p20kPa_seed0_ce38ef271d.txt")


def _sheared_block(moments, damping, n_side=5):
    """A bonded block set spinning and shearing (a few bonds break), stepped a while."""
    rng = np.random.default_rng(11)
    g = np.arange(n_side) * 2.0 * R * 0.999
    pos = np.array(np.meshgrid(g, g, g, indexing="ij")).reshape(3, -1).T
    pos += rng.normal(0, 0.01 * R, pos.shape)
    vel = rng.normal(0, 0.02, pos.shape)
    om = rng.normal(0, 30.0, pos.shape)
    p = make_particles(pos, R * rng.uniform(0.97, 1.0, len(pos)), RHO, velocities=vel, omega=om)
    sim = Simulation(p, contact=ContactParams(E=40e6),
                     bond=BondParams(k_n=1e10, k_t=1e10, sigma_max=2e5, tau_max=2e5,
                                     moments=moments, damping=damping))
    sim.activate_bonds(0.05)
    sim.step(150)
    return sim


def _state(sim):
    B, P = sim._B, sim._P
    return [a.copy() for a in (P.force, P.torque, B.s_t, B.theta_t, B.theta_n, B.intact,
                               B.mode, B.break_pos, B.out_f, B.out_tj, B.residual_dmax)]


def _restore(sim, saved):
    B, P = sim._B, sim._P
    for a, s in zip((P.force, P.torque, B.s_t, B.theta_t, B.theta_n, B.intact, B.mode,
                     B.break_pos, B.out_f, B.out_tj, B.residual_dmax), saved, strict=True):
        a[...] = s


def _large_turns(sim, npb, dt):
    """Bonds whose history turns by more than the series covers in one step of ``dt`` (the
    block kernel hands them to the scalar one): the mean spin about the axis, 1e-3 rad or
    more, with a history already there."""
    B, P = sim._B, sim._P
    i, j = B.i[:npb], B.j[:npb]
    d = P.pos[:, j] - P.pos[:, i]
    n = d / np.linalg.norm(d, axis=0)
    spin = 0.5 * dt * ((P.omega[:, i] + P.omega[:, j]) * n).sum(axis=0)
    has = (B.s_t[:, :npb] ** 2).sum(axis=0) > 0
    return int(((np.abs(spin) > 1e-3) & has & (B.intact[:npb] == 1)).sum())


@pytest.mark.parametrize(("moments", "damping", "spun"),
                         [(True, 0.0, False), (False, 0.3, False), (True, 0.0, True),
                          (False, 0.3, True)])
def test_block_bond_kernel_equals_scalar_kernel(moments, damping, spun):
    sim = _sheared_block(moments, damping)
    B, P, W = sim._B, sim._P, sim._W
    npb = sim._n_particle_bonds
    assert npb > 2 * BLK  # several blocks and a partial one
    assert (B.intact[:npb] == 1).mean() > 0.5
    broken_before = int((B.intact[:npb] == 0).sum())
    prm = sim._params()
    if spun:
        # a few particles spun hard: their bonds' history turns by large angles in the step
        # (the block kernel's series does not cover them; the scalar law evaluates them)
        P.omega[:, ::5] *= 0.2 / (30.0 * prm.dt)
        assert _large_turns(sim, npb, prm.dt) > 5
    # weaken some bonds so that this evaluation breaks them in both kernels
    B.sigma_max[: npb // 3 : 7] = 1.0
    n = P.radius.shape[0]
    own = n // 2  # pretend the chunk ends half-way: bonds to j >= own are deferred
    saved = _state(sim)
    out = []
    for kernel in ("scalar", "block"):
        _restore(sim, saved)
        acc = np.zeros((1, N_CH_ACC))
        if kernel == "scalar":
            bond_chunk(0, npb, own, 0, P, B, W, prm, prm.dt, 1.0, acc)
        else:
            bond_block_chunk(0, npb, own, 0, P, B, W, prm, prm.dt, 1.0, acc)
        out.append(_state(sim) + [acc.copy()])
    _restore(sim, saved)
    scalar, block = out
    names = ("force", "torque", "s_t", "theta_t", "theta_n", "intact", "mode", "break_pos",
             "out_f", "out_tj", "residual_dmax", "acc")
    _assert_same_to_rounding(names, scalar, block)
    intact = block[5][:npb]
    assert int((intact == 0).sum()) > broken_before  # the weakened bonds broke here
    assert np.abs(block[8][:, :npb]).max() > 0  # some bonds were deferred


def _assert_same_to_rounding(names, scalar, block):
    for name, a, b in zip(names, scalar, block, strict=True):
        if a.dtype.kind in "iu":
            assert np.array_equal(a, b), name
        else:
            fin = np.isfinite(a)
            assert np.array_equal(fin, np.isfinite(b)), name
            # same formulas, differently contracted/vectorised: rounding of the largest entry
            scale = max(np.abs(a[fin]).max(), 1e-300) if fin.any() else 1.0
            assert np.allclose(a[fin], b[fin], rtol=0, atol=1e-12 * scale), name


def test_block_contact_kernel_equals_scalar_kernel():
    """Every branch of the contact laws in one evaluation: pairs that touch and pairs that came
    apart (their history reset), fresh contacts (zero history), sticking and sliding ones, a
    large turn of the normal, unloading onto the λ floor; several full blocks and a partial one;
    pairs deferred to a later chunk."""
    rng = np.random.default_rng(5)
    pos, r, _ = read_packing(PACKING)  # a compacted sample: ~2 contacts a particle
    p = make_particles(pos, r, RHO, velocities=rng.normal(0, 0.02, pos.shape),
                       omega=rng.normal(0, 20.0, pos.shape))
    sim = Simulation(p, contact=ContactParams(E=40e6, mu_s=0.3, mu_d=0.2, tension_floor=0.3))
    sim.step(10)
    P, C = sim._P, sim._C
    prm = sim._params()
    n = P.radius.shape[0]
    touching = C.touch.astype(bool)
    assert touching.sum() > 2 * CONTACT_BLK
    assert C.slide[touching].any() and not C.slide[touching].all()
    k = np.flatnonzero(touching)
    C.ft[:, k[::9]] = 0.0  # fresh contacts
    C.ft[:, k[4::17]] *= 50.0  # far past the Coulomb limit: these slide
    C.sn[k[1::13]] *= 3.0  # overlaps that shrank a lot: unloading onto the λ floor
    turned = k[2::23]  # histories out of the tangent plane: the large-turn branch
    C.ft[:, turned] = rng.normal(0.0, 1e-3, (3, turned.size))
    pairs_apart = (~touching).sum()
    stale = np.flatnonzero(~touching)[::3]  # contacts that have come apart: history reset
    C.touch[stale] = 1
    C.fn[stale] = 1e-3
    C.sn[stale] = 1e-6
    C.ft[:, stale] = 1e-4
    C.slide[stale] = 1
    assert pairs_apart > 0
    own = n // 2
    arrays = (P.force, P.torque, C.touch, C.fn, C.sn, C.ft, C.slide, C.out_f, C.out_tj)
    saved = [a.copy() for a in arrays]
    out = []
    for kernel in (contact_chunk, contact_block_chunk):
        for a, v in zip(arrays, saved, strict=True):
            a[...] = v
        acc = np.zeros((1, N_CH_ACC))
        kernel(0, n, own, 0, P, C, prm, prm.dt, acc)
        out.append([a.copy() for a in arrays] + [acc[:, 0].copy(), acc[:, 1].copy()])
    for a, v in zip(arrays, saved, strict=True):
        a[...] = v
    scalar, block = out
    _assert_same_to_rounding(("force", "torque", "touch", "fn", "sn", "ft", "slide", "out_f",
                              "out_tj", "hysteresis", "friction"), scalar, block)
    assert block[2].sum() % CONTACT_BLK != 0  # a partial last block
    assert not block[2][stale].any() and not block[6][stale].any()
    assert not np.any(block[4][stale]) and not np.any(block[5][:, stale])
    # unloading onto the λ floor where the overlaps shrank: F_n = λ K_nl s (λ = 0.3)
    shrunk = k[1::13][block[2][k[1::13]] == 1]
    assert shrunk.size > 5
    k_nl = 1.0 / (P.inv_k_particle[C.pi[shrunk]] + P.inv_k_particle[C.pj[shrunk]])
    assert np.allclose(block[3][shrunk], 0.3 * k_nl * block[4][shrunk], rtol=1e-12, atol=0)
    # the pushed ones slide (but those whose history was zero, or that came apart now)
    assert block[6][k[4::17]].mean() > 0.8
    assert np.abs(block[7]).max() > 0  # some pairs were deferred
    assert block[9][0] != 0.0 and block[10][0] != 0.0  # hysteresis and friction booked


def test_branch_free_rotation_matches():
    rng = np.random.default_rng(2)
    seen = {True: 0, False: 0}
    for _ in range(2000):
        t = rng.normal(size=3) * 10.0 ** rng.uniform(-9, 0)
        n = rng.normal(size=3)
        n /= np.linalg.norm(n)
        kind = rng.integers(4)
        if kind == 0:
            t -= (t @ n) * n  # already in the plane (every ordinary step)
            t += 1e-5 * np.linalg.norm(t) * n
        elif kind == 1:
            t = np.zeros(3)
        elif kind == 2:
            t = 3.0 * n  # along n: nothing left in the plane
        spin = rng.choice([0.0, 1e-6, 1e-3, 0.5]) * rng.choice([-1, 1])
        a = np.array(rotate_tangential(*t, *n, spin))
        *b, x_series = rotate_tangential_series(*t, *n, spin)
        b = np.array(b)
        assert np.all(np.isfinite(b))
        # x as the branching law computes it, where it takes the series (|x| < 1e-6)
        t2 = t @ t
        x = ((t @ n) ** 2 - spin**2 * (t2 - (t @ n) ** 2)) / t2 if t2 > 0 else 0.0
        assert x_series == pytest.approx(x, rel=1e-9, abs=1e-300), (t, n, spin)
        small = abs(x_series) < LARGE_TURN
        seen[small] += 1
        tol = 1e-12 * max(np.linalg.norm(t), 1e-300)
        if small:
            assert np.allclose(a, b, rtol=0, atol=tol), (t, n, spin, a, b)
        if kind == 2:
            # degenerate (a normal turned by 90 degrees in one step): only rounding noise is
            # left in the plane; finite and no longer than the history
            assert not small
            assert np.all(np.isfinite(a)) and np.linalg.norm(a) <= 3.0 * (1 + 1e-12)
            continue
        if np.linalg.norm(a) > 0:
            # the length is restored (objectivity)
            assert np.linalg.norm(a) == pytest.approx(np.linalg.norm(t), rel=1e-12)
    assert min(seen.values()) > 300  # both the series and the large turns are exercised


def _particle_pass_case():
    """A stepped block for the particle-pass tests: some driven particles among the free ones,
    one corrupted free particle (both passes must count it as NaN), and a domain that ends at
    the median x (both must count the same particles as lost). Returns the simulation, its
    particles, their count, the parameters and a copy of positions, velocities and spins."""
    sim = _sheared_block(moments=True, damping=0.0)
    P = sim._P
    P.fixed[::7] = 1
    P.fixed[3] = 0
    P.torque[:, 3] = np.nan
    prm = sim._params()._replace(gz=-9.81, local_damping=0.0, hi_x=float(np.median(P.pos[0])))
    return sim, P, P.radius.shape[0], prm, [a.copy() for a in (P.pos, P.vel, P.omega)]


@pytest.mark.parametrize("kick, drift", [(True, True), (True, False), (False, False)])
def test_undamped_kick_drift_equals_the_general_pass(kick, drift):
    """The particle pass without local damping (the fast path every undamped step takes) does
    the general pass's arithmetic at zero damping: velocities, spins and positions bit for bit,
    the books (gravity's work, the driven particles' work, NaN and lost counts, the largest
    displacement from the Verlet reference) to rounding; fixed particles keep their
    velocity."""
    from reference_dem.integrator import _kick_drift_undamped, kick_drift_chunk

    sim, P, n, prm, saved = _particle_pass_case()
    out = []
    for fn in (kick_drift_chunk, _kick_drift_undamped):
        for a, s in zip((P.pos, P.vel, P.omega), saved, strict=True):
            a[:] = s
        acc = np.zeros((1, N_CH_ACC))
        fn(0, n, 0, P, prm, sim.dt, kick, drift, acc)
        out.append([P.pos.copy(), P.vel.copy(), P.omega.copy(), acc])
    for general, fast in zip(out[0][:3], out[1][:3], strict=True):
        np.testing.assert_array_equal(fast, general)
    # the books are sums that fast-math may associate differently in the two loops: equal to
    # the rounding of a sum of ~100 terms (1e-10 relative leaves a wide margin over ~1e-14)
    # (column 6, the damping work, is 0 in the fast pass; the general one books 0 * NaN there)
    cols = [7, 8, 9, 10, 11]
    np.testing.assert_allclose(out[1][3][:, cols], out[0][3][:, cols], rtol=1e-10, atol=0.0)
    assert out[1][3][0, 6] == 0.0
    moved = out[1][1] != saved[1]
    assert moved[:, P.fixed == 0].any() == kick  # the pass did kick the free particles
    assert not moved[:, P.fixed == 1].any()
    books = out[1][3][0]
    assert books[10] == 1.0  # the NaN particle
    assert (books[11] > 0.0) == drift  # the particles beyond hi_x, after a drift
    assert np.isfinite(books[7:9]).all() and (books[7:9] != 0.0).all()  # gravity, driven


def test_vectorised_step_pass_equals_the_branching_one():
    """The ordinary step's particle pass (second half kick, the next first one, drift) in
    vectorised row passes does the branching pass's arithmetic, fused differently: velocities,
    spins and positions to the last bits (1e-14 relative), fixed particles' velocities and spins
    exactly kept, the books to rounding, the NaN and lost counts equal."""
    from reference_dem.integrator import _kick_drift_undamped, _kick_kick_drift

    sim, P, n, prm, saved = _particle_pass_case()
    out = []
    for run in (lambda acc: _kick_drift_undamped(0, n, 0, P, prm, sim.dt, True, True, acc),
                lambda acc: _kick_kick_drift(0, n, 0, P, prm, sim.dt, acc)):
        for a, s in zip((P.pos, P.vel, P.omega), saved, strict=True):
            a[:] = s
        acc = np.zeros((1, N_CH_ACC))
        run(acc)
        out.append([P.pos.copy(), P.vel.copy(), P.omega.copy(), acc])
    for branching, vectorised in zip(out[0][:3], out[1][:3], strict=True):
        np.testing.assert_allclose(vectorised, branching, rtol=1e-14, atol=0.0, equal_nan=True)
    fixed = P.fixed == 1
    assert np.array_equal(out[1][1][:, fixed], saved[1][:, fixed])
    assert np.array_equal(out[1][2][:, fixed], saved[2][:, fixed])
    assert (out[1][1][:, ~fixed] != saved[1][:, ~fixed]).any()
    cols = [7, 8, 9, 10, 11]
    np.testing.assert_allclose(out[1][3][:, cols], out[0][3][:, cols], rtol=1e-10, atol=0.0)
    books = out[1][3][0]
    assert books[10] == 1.0 and books[11] > 0.0
