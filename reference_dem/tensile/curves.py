"""Force--displacement curve files (CSV), for simulated and measured tensile tests alike.

Format::

    # any: metadata lines start with '#', as "# key: value"
    displacement_mm,force_N,replicate
    0.0,0.0,A
    0.01,0.12,A
    ...

The header row is optional; when present its first two names must start with ``displacement``
and ``force`` and, if they carry units, the units must be mm and N (``displacement_mm``,
``force (N)``); a third column ``replicate`` (any text id) holds several replicate curves in one
file. Without a replicate column the file holds one curve, id ``"0"``. Fields are separated by
commas (spaces around them are ignored). A malformed line is reported by its line number.
"""

from __future__ import annotations

import re
from collections.abc import Mapping
from pathlib import Path

import numpy as np

HEADER = ("displacement_mm", "force_N", "replicate")
_UNIT = re.compile(r"^(displacement|force)[\s_]*[\(\[]?\s*([A-Za-z]*)\s*[\)\]]?$", re.IGNORECASE)
_WANT_UNIT = {"displacement": "mm", "force": "n"}


def _as_mapping(curves) -> dict[str, np.ndarray]:
    if isinstance(curves, Mapping):
        items = {str(k): np.asarray(v, dtype=float) for k, v in curves.items()}
    else:
        items = {"0": np.asarray(curves, dtype=float)}
    for k, c in items.items():
        if c.ndim != 2 or c.shape[1] != 2:
            raise ValueError(
                f"curve {k!r} has shape {c.shape}; need (n, 2): displacement mm, force N"
            )
        if "," in k or "\n" in k:
            raise ValueError(f"replicate id {k!r} must not contain a comma or a newline")
    return items


def write_curves(path, curves, *, meta: Mapping[str, object] | None = None) -> Path:
    """Write one curve, or a mapping of replicate id to curve, as CSV.

    Parameters
    ----------
    path : str or Path
        File to write (parent folders are created).
    curves : ndarray of shape (n, 2) or mapping of str to ndarray
        Displacement (mm) and force (N). A mapping writes a ``replicate`` column.
    meta : mapping, optional
        Written as ``# key: value`` comment lines.
    """
    items = _as_mapping(curves)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with_rep = isinstance(curves, Mapping)
    lines = [f"# {k}: {v}" for k, v in (meta or {}).items()]
    lines.append(",".join(HEADER if with_rep else HEADER[:2]))
    for rep, c in items.items():
        for u, f in c:
            u, f = repr(float(u)), repr(float(f))
            lines.append(f"{u},{f},{rep}" if with_rep else f"{u},{f}")
    path.write_text("\n".join(lines) + "\n")
    return path


def _check_header(fields: list[str], where: str) -> bool:
    """True when the fields have a replicate column; raise on a wrong name or unit."""
    if len(fields) not in (2, 3):
        raise ValueError(
            f"{where}: header has {len(fields)} columns; need 2 or 3 ({', '.join(HEADER)})"
        )
    for name, want in zip(fields[:2], ("displacement", "force"), strict=True):
        m = _UNIT.match(name.strip())
        if not m or m.group(1).lower() != want:
            raise ValueError(
                f"{where}: column {name!r} should be {want!r} (header {', '.join(HEADER)})"
            )
        unit = m.group(2).lower()
        if unit and unit != _WANT_UNIT[want]:
            raise ValueError(
                f"{where}: column {name!r} is in {m.group(2)!r}; "
                f"{want} must be in {'mm' if want == 'displacement' else 'N'}"
            )
    if len(fields) == 3 and not fields[2].strip().lower().startswith("replicate"):
        raise ValueError(f"{where}: third column {fields[2]!r} should be 'replicate'")
    return len(fields) == 3


def read_curves(path) -> dict[str, np.ndarray]:
    """Read a curve CSV; return ``{replicate id: (n, 2) array}`` in order of appearance.

    Raises
    ------
    FileNotFoundError
        When the file does not exist.
    ValueError
        Naming the file and line of the first malformed line.
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"curve file {str(path)!r} not found")
    rows: dict[str, list[tuple[float, float]]] = {}
    n_cols = None
    for lineno, raw in enumerate(path.read_text().splitlines(), start=1):
        line = raw.strip()
        if not line or line.startswith("#"):
            continue
        fields = [s.strip() for s in line.split(",")]
        where = f"{path}, line {lineno}"
        if n_cols is None and not _is_number(fields[0]):
            n_cols = 3 if _check_header(fields, where) else 2
            continue
        if n_cols is None:
            n_cols = len(fields) if len(fields) in (2, 3) else 2
        if len(fields) != n_cols:
            raise ValueError(f"{where}: {len(fields)} fields; expected {n_cols}: {raw!r}")
        try:
            u, f = float(fields[0]), float(fields[1])
        except ValueError:
            raise ValueError(f"{where}: not a number in {raw!r}") from None
        if not (np.isfinite(u) and np.isfinite(f)):
            raise ValueError(f"{where}: non-finite value in {raw!r}")
        rep = fields[2] if n_cols == 3 else "0"
        if n_cols == 3 and not rep:
            raise ValueError(f"{where}: empty replicate id in {raw!r}")
        rows.setdefault(rep, []).append((u, f))
    if not rows:
        raise ValueError(f"{path}: no data lines")
    out = {}
    for rep, r in rows.items():
        c = np.array(r, dtype=float)
        if len(c) < 2:
            raise ValueError(f"{path}: replicate {rep!r} has {len(c)} point(s); need at least 2")
        out[rep] = c
    return out


def _is_number(s: str) -> bool:
    try:
        float(s)
    except ValueError:
        return False
    return True
