"""Sample preparation on the DEM engine: compaction, bonding under prestress, release.

Stages
------
1. **Compaction (cached).** A loose RSA packing (:func:`.packing.loose_packing`) in the prism
   mould is compacted uniaxially by the two end pistons -- which later become the grips -- to the
   axial prestress, frictionless (a dense, even packing) and at the reference modulus
   ``Preparation.reference_modulus``. The compacted spheres are cached
   (:class:`.packing.PackingCache`).
2. **Re-equilibration at the run's modulus.** *How a run's Young's modulus meets a shared
   packing:* the cached geometry is carved to the sample shape, put back in the mould, and the
   pistons are servo-controlled to the same prestress with the run's own contact law (its E,
   Table 1 friction). Prestress overlaps are ~p d^2 / (E d) ~ 1 um, a hundredth of the bond
   activation gap f_ac (r_i + r_j) ~ 0.1 mm, so re-equilibration moves the spheres by micrometres:
   the cached geometry serves every modulus, and the locked-in overlaps (s ~ 1/E) and contact
   forces (~ prestress) are the run's own, as if the sample had been compacted at that E
   (tested in ``tests/reference_dem/tensile/test_preparation.py``).
3. **Bonding at t_ac** while prestressed: particle pairs with gap < f_ac (r_i + r_j) and
   particle--grip bonds (gap < 2 f_ac r) with the run's NS, TS, NSL, TSL.
4. **Release.** The four side walls are removed and the pistons servo the axial force to zero
   (the sample leaves the mould unloaded, as a lab sample does), with damping until at rest.
   The grip displacement is measured from here.

Walls: 0 the fixed grip (x = 0, normal +x), 1 the moving grip (x = L, normal -x), 2..5 the side
walls of the mould (y = -+W/2, z = -+H/2).
"""

from __future__ import annotations

import math
import time
from typing import NamedTuple

import numpy as np

from .config import TensileConfig
from .packing import (
    Packing,
    PackingCache,
    carve,
    jam_packing,
    loose_packing,
    solid_fraction,
)

FIXED_GRIP, MOVING_GRIP = 0, 1
SIDE_WALLS = (2, 3, 4, 5)


class MicroParams(NamedTuple):
    """The paper's five micro-parameters in SI (from :func:`micro_params`)."""

    E: float  # Pa
    k_n: float  # N/m^3
    sigma_max: float  # Pa
    k_t: float  # N/m^3
    tau_max: float  # Pa


PAPER_NAMES = ("YM", "NS", "NSL", "TS", "TSL")
_LIMITS = {"YM": (0.1, 1e4, "MPa"), "NS": (1e5, 1e13, "N/m^3"), "NSL": (1e-3, 1e5, "kPa"),
           "TS": (1e5, 1e13, "N/m^3"), "TSL": (1e-3, 1e5, "kPa")}


def micro_params(params) -> MicroParams:
    """Validate ``{YM MPa, NS N/m3, NSL kPa, TS N/m3, TSL kPa}`` and convert to SI.

    The admissible ranges are wide (well beyond Table 1) but finite, so that a unit slip (Pa for
    kPa, 4e7 for 40 MPa) is refused rather than simulated.
    """
    missing = [n for n in PAPER_NAMES if n not in params]
    if missing:
        raise ValueError(
            f"missing parameter(s) {', '.join(missing)}; need {', '.join(PAPER_NAMES)}"
        )
    vals = {}
    for n in PAPER_NAMES:
        lo, hi, unit = _LIMITS[n]
        try:
            v = float(params[n])
        except (TypeError, ValueError):
            raise ValueError(f"parameter {n} = {params[n]!r} is not a number") from None
        if not (math.isfinite(v) and lo <= v <= hi):
            raise ValueError(f"parameter {n} = {v!r} {unit}; allowed: {lo:g} to {hi:g} {unit}")
        vals[n] = v
    return MicroParams(E=vals["YM"] * 1e6, k_n=vals["NS"], sigma_max=vals["NSL"] * 1e3,
                       k_t=vals["TS"], tau_max=vals["TSL"] * 1e3)


def mould_walls(box: np.ndarray):
    """The six walls of the mould around ``box`` (m): grips 0, 1 then the side walls."""
    from reference_dem import Wall

    (x0, x1), (y0, y1), (z0, z1) = box
    return [
        Wall(point=(x0, 0, 0), normal=(1, 0, 0)),
        Wall(point=(x1, 0, 0), normal=(-1, 0, 0)),
        Wall(point=(0, y0, 0), normal=(0, 1, 0)),
        Wall(point=(0, y1, 0), normal=(0, -1, 0)),
        Wall(point=(0, 0, z0), normal=(0, 0, 1)),
        Wall(point=(0, 0, z1), normal=(0, 0, -1)),
    ]


def axial_compression(sim) -> float:
    """Mean compressive force (N) of the particles on the two grips (> 0 in compression)."""
    f0 = sim.wall_force(FIXED_GRIP)[0]  # pushed towards -x in compression
    f1 = sim.wall_force(MOVING_GRIP)[0]  # pushed towards +x in compression
    return 0.5 * (f1 - f0)


def servo_chunk(sim, length: float, modulus: float, density: float) -> int:
    """Steps in two compression-wave transits of the sample, c = sqrt(E / rho) (at least 50).

    The servo waits this long between corrections so that the wall force it reads has felt the
    whole sample.
    """
    return max(50, int(math.ceil(2.0 * length * math.sqrt(density / modulus) / sim.dt)))


def servo_grips(sim, target: float, area: float, *, chunk: int, v_max: float,
                tol: float = 0.02, settle: int = 3, max_chunks: int = 400,
                move_fixed: bool = True, gain: float = 0.5) -> dict:
    """Move the grips until the axial compressive stress is ``target`` (Pa), and at rest.

    An adaptive secant servo: after each chunk of ``chunk`` steps the axial stiffness
    dsigma/dx is estimated from the last two readings (floored at ``scale / (0.02 L)``, i.e.
    the stress scale reached within 2 % strain, so a loose packing is closed in big steps), and
    the grips move at the speed that closes ``gain`` of the stress error in one chunk, at most
    ``v_max``. Done after ``settle`` consecutive chunks with ``|error| < tol * scale``,
    ``scale = max(target, 1 kPa)``. Raises ``RuntimeError`` when it does not converge.
    """
    scale = max(target, 1e3)
    length = _grip_x(sim, MOVING_GRIP) - _grip_x(sim, FIXED_GRIP)
    k_floor = scale / (0.02 * length)
    t_chunk = chunk * sim.dt
    movers = 2.0 if move_fixed else 1.0
    ok = 0
    prev = None
    sigma = axial_compression(sim) / area
    for it in range(1, max_chunks + 1):  # noqa: B007 (it is reported below)
        sigma = axial_compression(sim) / area
        gap = _grip_x(sim, MOVING_GRIP) - _grip_x(sim, FIXED_GRIP)
        k_est = k_floor
        if prev is not None and gap != prev[0]:
            k_est = max(k_floor, abs((sigma - prev[1]) / (gap - prev[0])))
        prev = (gap, sigma)
        err = target - sigma
        ok = ok + 1 if abs(err) < tol * scale else 0
        if ok >= settle:
            break
        closing = gain * err / k_est  # gap change (m) wanted, > 0 means close
        v = float(np.clip(closing / t_chunk / movers, -v_max, v_max))
        sim.set_wall(MOVING_GRIP, velocity=(-v, 0.0, 0.0))
        sim.set_wall(FIXED_GRIP, velocity=(v if move_fixed else 0.0, 0.0, 0.0))
        sim.step(chunk)
    else:
        raise RuntimeError(
            f"servo did not reach the axial stress {target:.4g} Pa within {max_chunks} x "
            f"{chunk} steps (last {sigma:.4g} Pa)"
        )
    sim.set_wall(MOVING_GRIP, velocity=(0.0, 0.0, 0.0))
    sim.set_wall(FIXED_GRIP, velocity=(0.0, 0.0, 0.0))
    return {"chunks": it, "stress_Pa": float(sigma)}


def _grip_x(sim, k: int) -> float:
    return float(sim.wall_point(k)[0])


def set_local_damping(sim, alpha: float) -> None:
    """Change the Cundall local damping of a running simulation.

    The engine takes it at construction only; until it has a public setter this sets the
    attribute its step parameters are read from (they are rebuilt at every ``step``).
    """
    if hasattr(sim, "set_local_damping"):
        sim.set_local_damping(alpha)
    else:
        sim._local_damping = float(alpha)


def compact(config: TensileConfig, seed: int):
    """Stage 1: make the cached packing; returns ``(positions, radii, box, meta)``.

    RSA loose packing, geometric jamming between the pistons (:func:`.packing.jam_packing`),
    then the engine: frictionless spheres at the reference modulus, pistons servo-controlled
    first fast to half the prestress, then slowly to the prestress and rest.
    """
    from reference_dem import ContactParams, Simulation, make_particles

    t0 = time.perf_counter()
    prep = config.preparation
    pos, rad, box = loose_packing(config, seed)
    pos, box, _ = jam_packing(pos, rad, box)
    area = float((box[1, 1] - box[1, 0]) * (box[2, 1] - box[2, 0]))
    contact = ContactParams(E=prep.reference_modulus * 1e6, mu_s=0.0, mu_d=0.0,
                            mu_s_wall=0.0, mu_d_wall=0.0)
    sim = Simulation(make_particles(pos, rad, prep.density), contact=contact,
                     walls=mould_walls(box), local_damping=prep.damping)
    chunk = servo_chunk(sim, box[0, 1] - box[0, 0], contact.E, prep.density)
    info = servo_grips(sim, prep.prestress * 1e3, area, chunk=chunk, v_max=0.2)
    x0, x1 = _grip_x(sim, FIXED_GRIP), _grip_x(sim, MOVING_GRIP)
    q = np.array(sim.particles.positions, dtype=float)
    q[:, 0] -= x0
    order = np.argsort(q[:, 0], kind="stable")
    new_box = box.copy()
    new_box[0] = (0.0, x1 - x0)
    r = np.array(sim.particles.radius, dtype=float)[order]
    meta = {"n": int(len(r)), "solid_fraction": solid_fraction(r, new_box),
            "compaction_steps": int(sim.step_count), "servo_chunks": info["chunks"],
            "stress_Pa": info["stress_Pa"], "seconds": round(time.perf_counter() - t0, 2)}
    return q[order], r, new_box, meta


class Prepared(NamedTuple):
    """A bonded, released sample ready to pull."""

    sim: object  # reference_dem.Simulation
    packing: Packing
    keep: np.ndarray  # which cached spheres form the carved sample
    meta: dict


def prepare(config: TensileConfig, micro: MicroParams, seed: int,
            cache: PackingCache | None = None, *, bond=None, contact=None) -> Prepared:
    """Stages 2--4 for one run: re-equilibrate at the run's E, bond, carve, release.

    ``bond`` (a :class:`reference_dem.BondParams`) replaces the bond parameters made from
    ``micro`` (NS, TS, NSL, TSL) -- how an effect gives the bonds e.g. viscous damping -- and
    ``contact`` (a :class:`reference_dem.ContactParams`) the contact law made from ``micro.E``
    (its ``E`` must be ``micro.E``).
    """
    from reference_dem import BondParams, ContactParams, Simulation, make_particles

    prep = config.preparation
    cache = cache or PackingCache()
    t0 = time.perf_counter()
    packing, cached = cache.get(config, seed, compact)
    length = float(packing.box[0, 1] - packing.box[0, 0])
    keep = carve(packing.positions, config.geometry, length)
    pos, rad = packing.positions, packing.radii
    area = float((packing.box[1, 1] - packing.box[1, 0]) * (packing.box[2, 1] - packing.box[2, 0]))
    contact = contact or ContactParams(E=micro.E)
    if contact.E != micro.E:
        raise ValueError(f"contact.E = {contact.E!r} Pa differs from the run's YM "
                         f"({micro.E!r} Pa); the modulus is set by YM")
    sim = Simulation(make_particles(pos, rad, prep.density), contact=contact,
                     bond=bond or BondParams(k_n=micro.k_n, k_t=micro.k_t,
                                             sigma_max=micro.sigma_max, tau_max=micro.tau_max),
                     walls=mould_walls(packing.box), local_damping=prep.damping,
                     dt_safety=prep.dt_safety)
    chunk = servo_chunk(sim, length, micro.E, prep.density)
    equil = servo_grips(sim, prep.prestress * 1e3, area, chunk=chunk, v_max=0.05)
    t_ac = float(sim.time)
    overlap = contact_overlaps(sim, keep)
    counts = sim.activate_bonds(f_ac=prep.f_ac, walls=(FIXED_GRIP, MOVING_GRIP))
    # carving: the whole prism was equilibrated and bonded (a carved prism in the mould creeps
    # into the cut-away space and the servo never settles); now the cut-away particles lose
    # their bonds and are driven out sideways as fixed particles, like a trimmed lab sample
    cut = np.flatnonzero(~keep)
    b = sim.bonds()
    cut_bonds = (~keep[b.i]) | ((b.j >= 0) & ~keep[np.maximum(b.j, 0)])
    if cut.size:
        sim.bond_limits(sigma_max=np.where(cut_bonds, 1e-9, b.sigma_max),
                        tau_max=np.where(cut_bonds, 1e-9, b.tau_max))
        sim.set_fixed(cut, True)
        side = np.sign(pos[cut, 1])[:, None] * np.array([[0.0, 1.0, 0.0]])
        sim.set_particle_velocity(cut, velocity=0.5 * side)
    for w in SIDE_WALLS:
        sim.set_wall(w, active=False)
    # unload axially with the fixed grip held: the sample leaves the mould stress-free
    release = servo_grips(sim, 0.0, area, chunk=chunk, v_max=0.05,
                          tol=0.02 * prep.prestress, move_fixed=False)
    if cut.size:
        sim.set_particle_velocity(cut, velocity=np.zeros(3))
    counts = {"particle": int(np.sum(~cut_bonds & (b.j >= 0))),
              "wall": int(np.sum(~cut_bonds & (b.j < 0)))}
    meta = {
        "packing": cache.path(config, seed).name,
        "packing_cached": cached,
        "n_particles": int(keep.sum()),
        "solid_fraction_mould": packing.meta.get("solid_fraction"),
        "length_m": length,
        "t_ac_s": t_ac,
        "prestress_Pa_at_bonding": equil["stress_Pa"],
        "mean_overlap_m": float(overlap.mean()) if overlap.size else 0.0,
        "bonds": {k: int(v) for k, v in counts.items()},
        "release_stress_Pa": release["stress_Pa"],
        "preparation_steps": int(sim.step_count),
        "preparation_seconds": round(time.perf_counter() - t0, 3),
    }
    return Prepared(sim, packing, keep, meta)


def contact_overlaps(sim, keep=None) -> np.ndarray:
    """Overlaps (m) of all touching pairs among the ``keep`` particles (k-d tree query)."""
    from scipy.spatial import cKDTree

    pos = np.asarray(sim.particles.positions, dtype=float)
    rad = np.asarray(sim.particles.radius, dtype=float)
    if keep is not None:
        pos, rad = pos[keep], rad[keep]
    pairs = cKDTree(pos).query_pairs(2 * rad.max(), output_type="ndarray")
    if len(pairs) == 0:
        return np.zeros(0)
    i, j = pairs[:, 0], pairs[:, 1]
    s = rad[i] + rad[j] - np.linalg.norm(pos[i] - pos[j], axis=1)
    return s[s > 0]
