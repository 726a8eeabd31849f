"""A weak plane (flaw): the bonds that cross a plane through the sample are weaker.

Lab samples carry flaws -- a drying crack, a layer boundary from compaction in lifts, a plane
left by trimming -- that the baseline's uniform bonding lacks. The plane passes through the
point x = ``position`` x L on the bar's axis (L the compacted length, from the grip at x = 0;
y = z = 0) with its normal in the x--y plane at ``angle_deg`` from the pull direction x. A
particle--particle bond crosses it when its two particle centres lie strictly on opposite sides;
the NSL and TSL of those bonds are multiplied by 1 - ``plane_reduction``. Grip bonds are not
touched. The default position 0.35 L is off-centre, inside the waisted part of the preset bar
(which otherwise breaks near its middle), so a flaw moves the rupture as well as weakening it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from cohesion_sa.space import Parameter

from .base import Effect


def plane_normal(angle_deg: float) -> np.ndarray:
    """Unit normal of the plane: (cos a, sin a, 0)."""
    a = math.radians(angle_deg)
    return np.array([math.cos(a), math.sin(a), 0.0])


def crossing_bonds(positions, bond_i, bond_j, point, normal) -> np.ndarray:
    """True for the bonds whose two particle centres lie strictly on opposite sides of the
    plane through ``point`` with ``normal``; grip bonds (``bond_j < 0``) never cross.

    positions (N, 3) m; bond_i, bond_j (B,) int; point, normal (3,).
    """
    pos = np.asarray(positions, dtype=float)
    bi = np.asarray(bond_i, dtype=np.int64)
    bj = np.asarray(bond_j, dtype=np.int64)
    side = (pos - np.asarray(point, dtype=float)) @ np.asarray(normal, dtype=float)
    inner = bj >= 0
    out = np.zeros(bi.shape[0], dtype=bool)
    out[inner] = side[bi[inner]] * side[bj[inner]] < 0.0
    return out


@dataclass(frozen=True)
class WeakPlane(Effect):
    """Bonds crossing a plane get their strength scaled by 1 - plane_reduction."""

    name = "weak_plane"
    parameters = (Parameter("plane_reduction", 0.0, 0.9, unit="-", description=(
        "fractional strength loss of the bonds crossing the weak plane")),)
    description = "a weak plane (flaw) across the sample"
    position: float = 0.35
    angle_deg: float = 0.0

    def _check_settings(self):
        if not (isinstance(self.position, int | float) and 0.0 < self.position < 1.0):
            raise ValueError(f"effect weak_plane: position = {self.position!r}; allowed: "
                             "0 < position < 1 (fraction of the sample length)")
        if not (isinstance(self.angle_deg, int | float) and -60.0 <= self.angle_deg <= 60.0):
            raise ValueError(f"effect weak_plane: angle_deg = {self.angle_deg!r}; allowed: "
                             "-60 to 60 degrees from the pull direction")

    def plane(self, x0: float, length: float) -> tuple[np.ndarray, np.ndarray]:
        """(point, normal) of the plane for a sample from x = ``x0`` to ``x0 + length`` (m)."""
        return np.array([x0 + self.position * length, 0.0, 0.0]), plane_normal(self.angle_deg)

    def selected(self, sim) -> np.ndarray:
        """Mask of the bonds of ``sim`` that cross the plane."""
        b = sim.bonds()
        point, normal = self.plane(*sample_span(sim))
        return crossing_bonds(sim.particles.positions, b.i, b.j, point, normal)

    def bond_limits(self, sim, rng):
        if not self.active:
            return None
        b = sim.bonds()
        scale = np.where(self.selected(sim), 1.0 - self.magnitude, 1.0)
        return np.asarray(b.sigma_max) * scale, np.asarray(b.tau_max) * scale


def sample_span(sim) -> tuple[float, float]:
    """(x0, length) in m: the fixed grip's x and the grip gap of a tensile sample (walls 0 and
    1); for a scene with fewer than two walls, the particles' extent along x."""
    if sim.n_walls >= 2:
        x0 = float(sim.wall_point(0)[0])
        return x0, float(sim.wall_point(1)[0]) - x0
    x = np.asarray(sim.particles.positions)[:, 0]
    return float(x.min()), float(x.max() - x.min())
