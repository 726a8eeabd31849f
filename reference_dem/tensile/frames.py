"""Frames: what a picture or a VTK file needs of the sample at one instant.

A :class:`Frame` is plain arrays, so pictures and VTK output can be made (and tested) without a
simulation; :func:`frame_from_simulation` captures one from a running
:class:`reference_dem.Simulation`.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np


class Frame(NamedTuple):
    """The sample at one instant.

    Attributes
    ----------
    positions : ndarray (N, 3)
        Particle centres (m).
    radii : ndarray (N,)
        Radii (m).
    bond_i, bond_j : ndarray (B,) int
        Bonded particles; ``bond_j = -1`` for a particle--grip bond.
    bond_wall : ndarray (B,) int
        Grip index (0 fixed, 1 moving) of a particle--grip bond, else -1.
    intact : ndarray (B,) bool
    mode : ndarray (B,) int
        0 intact, 1 broken in tension, 2 broken in shear.
    normal_force : ndarray (B,)
        Bond normal force (N), tension positive; 0 for broken bonds.
    break_position : ndarray (B, 3)
        Where each broken bond broke (m); NaN for intact ones.
    grip_x : ndarray (2,)
        x of the fixed and the moving grip (m).
    label : str
        Caption, e.g. ``"before rupture (peak)"``.
    """

    positions: np.ndarray
    radii: np.ndarray
    bond_i: np.ndarray
    bond_j: np.ndarray
    bond_wall: np.ndarray
    intact: np.ndarray
    mode: np.ndarray
    normal_force: np.ndarray
    break_position: np.ndarray
    grip_x: np.ndarray
    label: str = ""

    def bond_segments(self) -> np.ndarray:
        """(B, 2, 3) end points (m) of every bond; a grip bond ends on its grip plane."""
        a = self.positions[self.bond_i]
        b = np.empty_like(a)
        pp = self.bond_j >= 0
        b[pp] = self.positions[self.bond_j[pp]]
        wall = ~pp
        b[wall] = a[wall]
        b[wall, 0] = self.grip_x[np.clip(self.bond_wall[wall], 0, 1)]
        return np.stack([a, b], axis=1)


def frame_from_simulation(sim, grip_walls=(0, 1), label: str = "", keep=None) -> Frame:
    """Capture a :class:`Frame` from a simulation (bond forces signed tension-positive).

    ``keep`` (bool per particle) selects the sample's particles; bonds with an end outside it
    are left out and the particle indices renumbered.
    """
    bonds = sim.bonds()
    pos = np.array(sim.particles.positions, dtype=float)
    rad = np.array(sim.particles.radius, dtype=float)
    if keep is not None:
        keep = np.asarray(keep, dtype=bool)
        new = np.cumsum(keep) - 1
        jj = np.maximum(bonds.j, 0)
        sel = keep[bonds.i] & ((bonds.j < 0) | keep[jj])
        bonds = bonds._replace(**{f: np.asarray(getattr(bonds, f))[sel]
                                  for f in bonds._fields})
        bonds = bonds._replace(i=new[bonds.i], j=np.where(bonds.j >= 0,
                                                          new[np.maximum(bonds.j, 0)], -1))
        pos, rad = pos[keep], rad[keep]
    wall = np.asarray(bonds.wall, dtype=np.int64)
    grip_index = np.full_like(wall, -1)
    for k, w in enumerate(grip_walls):
        grip_index[wall == w] = k
    grip_x = np.array([sim.wall_point(w)[0] for w in grip_walls], dtype=float)
    intact = np.asarray(bonds.intact, dtype=bool)
    bp = np.array(bonds.break_position, dtype=float)
    bp[intact] = np.nan
    return Frame(
        positions=pos,
        radii=rad,
        bond_i=np.asarray(bonds.i, dtype=np.int64),
        bond_j=np.asarray(bonds.j, dtype=np.int64),
        bond_wall=grip_index,
        intact=intact,
        mode=np.asarray(bonds.mode, dtype=np.int64),
        normal_force=np.where(intact, np.asarray(bonds.normal_force, dtype=float), 0.0),
        break_position=bp,
        grip_x=grip_x,
        label=label,
    )
