"""ParaView files (pyevtk, VTK XML unstructured grids) of a :class:`~.frames.Frame`.

Per frame, three files ``{stem}_particles.vtu``, ``{stem}_bonds.vtu``, ``{stem}_breaks.vtu``:

* particles: points with ``radius`` (m) -- in ParaView apply *Glyph* (type Sphere, radius 1,
  scale array ``radius``, scale factor 1) to see the spheres at their size;
* bonds: one line cell per bond (intact and broken), cell data ``normal_force`` (N, tension > 0),
  ``intact`` (1/0), ``mode`` (0 intact, 1 tension, 2 shear), ``grip`` (-1 particle bond, else
  the grip index);
* breaks: the break positions of broken bonds as points with ``mode``.

Open the three files together in ParaView; colour the bonds by ``normal_force``.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from pyevtk.hl import pointsToVTK, unstructuredGridToVTK
from pyevtk.vtk import VtkLine

from .frames import Frame


def _c(a) -> np.ndarray:
    return np.ascontiguousarray(a, dtype=np.float64)


def write_frame_vtk(folder, frame: Frame, stem: str) -> list[Path]:
    """Write the three VTU files of one frame; return their paths."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    p = frame.positions
    out = [Path(pointsToVTK(str(folder / f"{stem}_particles"), _c(p[:, 0]), _c(p[:, 1]),
                            _c(p[:, 2]), data={"radius": _c(frame.radii)}))]
    seg = frame.bond_segments().reshape(-1, 3)  # consecutive point pairs are one line each
    if len(frame.bond_i):
        # unstructuredGridToVTK rather than pyevtk's linesToVTK, which writes the cell count as
        # a float ("302.0") into the XML header
        nb = len(frame.bond_i)
        out.append(Path(unstructuredGridToVTK(
            str(folder / f"{stem}_bonds"), _c(seg[:, 0]), _c(seg[:, 1]), _c(seg[:, 2]),
            connectivity=np.arange(2 * nb, dtype=np.int64),
            offsets=2 * np.arange(1, nb + 1, dtype=np.int64),
            cell_types=np.full(nb, VtkLine.tid, dtype=np.uint8),
            cellData={"normal_force": _c(frame.normal_force),
                      "intact": _c(frame.intact.astype(float)),
                      "mode": _c(frame.mode),
                      "grip": _c(frame.bond_wall)})))
    broken = ~frame.intact
    if broken.any():
        b = frame.break_position[broken]
        out.append(Path(pointsToVTK(str(folder / f"{stem}_breaks"), _c(b[:, 0]), _c(b[:, 1]),
                                    _c(b[:, 2]), data={"mode": _c(frame.mode[broken])})))
    return out
