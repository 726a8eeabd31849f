"""Plain-text packings: one sphere a line, ``x y z r`` in metres, optional 5th column.

The format is YADE's ``SpherePack`` text file (``../shared/peers/packs/*.spheres``): the optional
fifth column (``-1`` there) is read as an integer tag (e.g. a clump or group id).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np


def read_packing(path) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
    """Read a packing file.

    Parameters
    ----------
    path : str or Path
        Text file; blank lines and lines starting with ``#`` are skipped.

    Returns
    -------
    positions : ndarray (N, 3), m
    radii : ndarray (N,), m
    tags : ndarray (N,) int or None
        The fifth column where every line has one, else None.
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"packing file {str(path)!r} does not exist")
    rows = []
    ncols = set()
    with path.open() as fh:
        for lineno, line in enumerate(fh, 1):
            s = line.strip()
            if not s or s.startswith("#"):
                continue
            parts = s.split()
            if len(parts) not in (4, 5):
                raise ValueError(
                    f"packing {path}: line {lineno} has {len(parts)} columns; need 4 (x y z r) or 5"
                )
            try:
                rows.append([float(v) for v in parts])
            except ValueError:
                raise ValueError(f"packing {path}: line {lineno} is not numeric: {s!r}") from None
            ncols.add(len(parts))
    if not rows:
        raise ValueError(f"packing {path}: no spheres")
    if len(ncols) == 1 and 5 in ncols:
        data = np.array(rows)
        tags = data[:, 4].astype(np.int64)
    else:
        data = np.array([r[:4] for r in rows])
        tags = None
    positions = np.ascontiguousarray(data[:, :3])
    radii = np.ascontiguousarray(data[:, 3])
    if not np.all(np.isfinite(data[:, :4])):
        raise ValueError(f"packing {path}: non-finite coordinates or radii")
    if np.any(radii <= 0):
        k = int(np.argmin(radii))
        raise ValueError(f"packing {path}: radius {radii[k]!r} of sphere {k}; radii must be > 0")
    return positions, radii, tags


def write_packing(path, positions, radii, tags=None) -> None:
    """Write ``x y z r [tag]`` lines (metres, full double precision) to ``path``."""
    positions = np.asarray(positions, dtype=float)
    radii = np.asarray(radii, dtype=float)
    if positions.ndim != 2 or positions.shape[1] != 3:
        raise ValueError(f"positions has shape {positions.shape}; need (N, 3)")
    if radii.shape != (positions.shape[0],):
        raise ValueError(f"radii has shape {radii.shape}; need ({positions.shape[0]},)")
    with Path(path).open("w") as fh:
        for k in range(positions.shape[0]):
            x, y, z = positions[k]
            line = f"{float(x)!r} {float(y)!r} {float(z)!r} {float(radii[k])!r}"
            if tags is not None:
                line += f" {int(tags[k])}"
            fh.write(line + "\n")
