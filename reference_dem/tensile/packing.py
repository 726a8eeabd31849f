"""Sphere generation in the mould, carving to the sample shape, and the packing cache.

* :func:`loose_packing` -- a loose random packing of polydisperse spheres in the prism mould by
  random sequential addition (RSA): radii drawn from the size distribution, placed largest first
  at uniformly random points, a candidate rejected when it overlaps a placed sphere or a wall.
  The random stream comes from ``numpy.random.default_rng(seed)`` in Python; the compiled RSA
  only consumes it, so a seed fixes the packing on every machine.
* :func:`carve` -- which particles of a compacted prism belong to the waisted / notched shape
  (centre inside the shape).
* :class:`PackingCache` -- compacted packings as small text files (``x y z r`` in metres, 7
  significant digits, YADE SpherePack-compatible) with a ``#`` header, keyed by the mould
  geometry, size distribution, preparation settings and seed. A freshly made packing is written
  and read back before use, so a run on a fresh packing and a run on the cached one are
  bit-identical.

Coordinates: metres, x along the bar from 0 to the compacted length, y and z centred on 0.
"""

from __future__ import annotations

import hashlib
import json
import os
from pathlib import Path
from typing import NamedTuple

import numpy as np
from numba import njit

from .config import Geometry, TensileConfig

PACKING_VERSION = 2
"""Bumped whenever generation or compaction changes the spheres a key stands for."""

DEFAULT_CACHE = Path(__file__).resolve().parents[2] / "data" / "packings"
MM = 1e-3


class Packing(NamedTuple):
    """A compacted prism packing.

    Attributes
    ----------
    positions : ndarray (N, 3)
        Centres (m), sorted along x.
    radii : ndarray (N,)
        Radii (m).
    box : ndarray (3, 2)
        Mould interior (m): rows x, y, z; columns low, high (x high = compacted length).
    meta : dict
        Header fields (key, seed, solid fraction, ...).
    """

    positions: np.ndarray
    radii: np.ndarray
    box: np.ndarray
    meta: dict


@njit(cache=True)
def _rsa(radii, lo, hi, candidates, cell):
    """Place spheres sequentially at candidate points; return (placed count, positions, used).

    ``candidates`` (M, 3) are uniform in [0, 1); sphere k (in the given order) takes the next
    candidate that, scaled into its admissible box, overlaps no placed sphere.
    """
    n = radii.shape[0]
    pos = np.zeros((n, 3))
    dims = np.empty(3, np.int64)
    for d in range(3):
        dims[d] = max(1, int((hi[d] - lo[d]) / cell))
    head = -np.ones(dims[0] * dims[1] * dims[2], np.int64)
    nxt = -np.ones(n, np.int64)
    c = 0
    placed = 0
    m = candidates.shape[0]
    for k in range(n):
        r = radii[k]
        ok = False
        while c < m:
            p0 = lo[0] + r + candidates[c, 0] * (hi[0] - lo[0] - 2 * r)
            p1 = lo[1] + r + candidates[c, 1] * (hi[1] - lo[1] - 2 * r)
            p2 = lo[2] + r + candidates[c, 2] * (hi[2] - lo[2] - 2 * r)
            c += 1
            i0 = min(dims[0] - 1, int((p0 - lo[0]) / cell))
            i1 = min(dims[1] - 1, int((p1 - lo[1]) / cell))
            i2 = min(dims[2] - 1, int((p2 - lo[2]) / cell))
            clear = True
            for a in range(max(0, i0 - 1), min(dims[0], i0 + 2)):
                for b in range(max(0, i1 - 1), min(dims[1], i1 + 2)):
                    for e in range(max(0, i2 - 1), min(dims[2], i2 + 2)):
                        j = head[(a * dims[1] + b) * dims[2] + e]
                        while j >= 0:
                            dx = pos[j, 0] - p0
                            dy = pos[j, 1] - p1
                            dz = pos[j, 2] - p2
                            rr = radii[j] + r
                            if dx * dx + dy * dy + dz * dz < rr * rr:
                                clear = False
                                break
                            j = nxt[j]
                        if not clear:
                            break
                    if not clear:
                        break
                if not clear:
                    break
            if clear:
                pos[k, 0] = p0
                pos[k, 1] = p1
                pos[k, 2] = p2
                cidx = (i0 * dims[1] + i1) * dims[2] + i2
                nxt[k] = head[cidx]
                head[cidx] = k
                placed += 1
                ok = True
                break
        if not ok:
            break
    return placed, pos, c


@njit(cache=True)
def _relax(pos, rad, lo, hi, cell, sweeps, tol):
    """Gauss--Seidel overlap removal: push overlapping pairs apart, clamp into the box.

    Returns (the largest remaining overlap (m), sweeps used). Geometry only, no dynamics.
    """
    n = rad.shape[0]
    dims = np.empty(3, np.int64)
    for d in range(3):
        dims[d] = max(1, int((hi[d] - lo[d]) / cell))
    worst = 0.0
    for sweep in range(sweeps):
        head = -np.ones(dims[0] * dims[1] * dims[2], np.int64)
        nxt = -np.ones(n, np.int64)
        cid = np.empty((n, 3), np.int64)
        for k in range(n):
            for d in range(3):
                cid[k, d] = min(dims[d] - 1, max(0, int((pos[k, d] - lo[d]) / cell)))
            c = (cid[k, 0] * dims[1] + cid[k, 1]) * dims[2] + cid[k, 2]
            nxt[k] = head[c]
            head[c] = k
        worst = 0.0
        for k in range(n):
            for a in range(max(0, cid[k, 0] - 1), min(dims[0], cid[k, 0] + 2)):
                for b in range(max(0, cid[k, 1] - 1), min(dims[1], cid[k, 1] + 2)):
                    for e in range(max(0, cid[k, 2] - 1), min(dims[2], cid[k, 2] + 2)):
                        j = head[(a * dims[1] + b) * dims[2] + e]
                        while j >= 0:
                            if j > k:
                                dx = pos[j, 0] - pos[k, 0]
                                dy = pos[j, 1] - pos[k, 1]
                                dz = pos[j, 2] - pos[k, 2]
                                dist = np.sqrt(dx * dx + dy * dy + dz * dz)
                                ov = rad[j] + rad[k] - dist
                                if ov > 0.0 and dist > 0.0:
                                    worst = max(worst, ov)
                                    h = 0.5 * ov / dist
                                    pos[j, 0] += h * dx
                                    pos[j, 1] += h * dy
                                    pos[j, 2] += h * dz
                                    pos[k, 0] -= h * dx
                                    pos[k, 1] -= h * dy
                                    pos[k, 2] -= h * dz
                            j = nxt[j]
            for d in range(3):
                pos[k, d] = min(hi[d] - rad[k], max(lo[d] + rad[k], pos[k, d]))
        if worst < tol:
            return worst, sweep + 1
    return worst, sweeps


def jam_packing(pos, rad, box, *, shrink=0.99, tol_factor=2e-3, sweeps=50):
    """Compress a loose packing geometrically between the end pistons until it jams.

    The pistons (x faces of ``box``) close in small affine steps (positions scaled with the
    box, then overlaps removed by :func:`_relax`); when the overlaps can no longer be removed
    to ``tol_factor * r_min`` within ``sweeps`` sweeps, the last overlap-free state is the
    jammed, frictionless random packing. The step halves at each failure down to 1e-4 of the
    length. This replaces the slow approach phase of a dynamic compaction (hundreds of thousands
    of steps); the stress is then applied dynamically on the engine.

    Returns positions (m), box (m) with x from 0 to the jammed length, and the number of
    accepted steps.
    """
    pos = np.array(pos, dtype=float)
    box = np.array(box, dtype=float)
    tol = tol_factor * float(rad.min())
    cell = 2.0 * float(rad.max())
    lo, hi = box[:, 0].copy(), box[:, 1].copy()
    step = 1.0 - shrink
    accepted = 0
    while step > 1e-4:
        trial = pos.copy()
        new_len = (hi[0] - lo[0]) * (1.0 - step)
        trial[:, 0] = lo[0] + (trial[:, 0] - lo[0]) * (1.0 - step)
        new_hi = hi.copy()
        new_hi[0] = lo[0] + new_len
        worst, _ = _relax(trial, rad, lo, new_hi, cell, sweeps, tol)
        if worst < tol:
            pos, hi = trial, new_hi
            accepted += 1
        else:
            step *= 0.5
    box[:, 0], box[:, 1] = lo, hi
    return pos, box, accepted


def sample_radii(config: TensileConfig, n: int, rng: np.random.Generator) -> np.ndarray:
    """``n`` radii (m) from the configuration's size distribution."""
    s = config.sizes
    return rng.uniform(s.r_min, s.r_max, n) * MM


def loose_packing(config: TensileConfig, seed: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Loose random packing in the (elongated) mould; returns positions (m), radii (m), box (m).

    The particle count is :meth:`TensileConfig.expected_particles`; the mould is the sample's
    section and ``length * target_fraction / generation_fraction`` long, so that uniaxial
    compaction to ``target_fraction`` gives about the sample's length.
    """
    seed = _check_seed(seed)
    g, prep = config.geometry, config.preparation
    n = config.expected_particles()
    rng = np.random.default_rng(seed)
    radii = np.sort(sample_radii(config, n, rng))[::-1].copy()  # largest first fills best
    length = g.length * prep.target_fraction / prep.generation_fraction
    box = np.array([[0.0, length], [-g.width / 2, g.width / 2], [-g.height / 2, g.height / 2]]) * MM
    lo, hi = box[:, 0].copy(), box[:, 1].copy()
    cell = 2 * radii.max()
    chunks = []
    placed_total = 0
    pos_all = np.zeros((n, 3))
    # RSA consumes candidates in batches; restarting the placement with a longer stream would
    # change nothing already placed, so we simply give it more candidates until done.
    budget = 200 * n
    while True:
        chunks.append(rng.random((budget, 3)))
        cand = np.concatenate(chunks)
        placed_total, pos_all, used = _rsa(radii, lo, hi, cand, cell)
        if placed_total == n:
            break
        if cand.shape[0] > 5000 * n:
            raise ValueError(
                f"random sequential addition placed only {placed_total} of {n} spheres at "
                f"generation_fraction = {prep.generation_fraction}; lower it"
            )
    order = np.argsort(pos_all[:, 0], kind="stable")
    return pos_all[order], radii[order], box


def carve(positions: np.ndarray, geometry: Geometry, length: float) -> np.ndarray:
    """Boolean mask of the particles whose centre lies inside the sample shape.

    Parameters
    ----------
    positions : ndarray (N, 3)
        Centres (m) of a compacted prism whose x runs from 0 to ``length`` (m).
    geometry : Geometry
        The shape; the waist profile and notches are scaled to the actual compacted length.
    length : float
        Compacted length (m).
    """
    x = positions[:, 0] / length * geometry.length  # in mm of the nominal geometry
    y = positions[:, 1] / MM
    keep = np.abs(y) <= geometry.half_width(x)
    if geometry.shape == "notched":
        depth = geometry.notch_depth * geometry.width
        dx = np.abs(x - 0.5 * geometry.length)
        # a 90 degree V: the notch occupies |y| > w/2 - depth + |dx|
        keep &= np.abs(y) <= 0.5 * geometry.width - depth + dx
    return keep


def solid_fraction(radii: np.ndarray, box: np.ndarray) -> float:
    """Sphere volume / mould volume."""
    vol = float(np.prod(box[:, 1] - box[:, 0]))
    return float(np.sum(4 / 3 * np.pi * radii**3)) / vol


def _check_seed(seed) -> int:
    if isinstance(seed, bool) or not isinstance(seed, int | np.integer) or seed < 0:
        raise ValueError(f"seed = {seed!r}; allowed: an integer >= 0")
    return int(seed)


# -- the cache ------------------------------------------------------------------------------
def packing_key(config: TensileConfig, seed: int) -> dict:
    """Everything that fixes a compacted prism packing (JSON-able)."""
    g, s, p = config.geometry, config.sizes, config.preparation
    return {
        "version": PACKING_VERSION,
        "mould_mm": [g.length, g.width, g.height],
        "sizes": {"mean_radius_mm": s.mean_radius, "spread": s.spread,
                  "distribution": s.distribution},
        "prestress_kPa": p.prestress,
        "density": p.density,
        "generation_fraction": p.generation_fraction,
        "target_fraction": p.target_fraction,
        "reference_modulus_MPa": p.reference_modulus,
        "damping": p.damping,
        "seed": _check_seed(seed),
    }


def packing_filename(key: dict) -> str:
    """A readable file name ending in a hash of the whole key."""
    digest = hashlib.sha256(json.dumps(key, sort_keys=True).encode()).hexdigest()[:10]
    L, W, H = key["mould_mm"]
    r = key["sizes"]["mean_radius_mm"]
    return (f"prism{L:g}x{W:g}x{H:g}_r{r:g}_p{key['prestress_kPa']:g}kPa_"
            f"seed{key['seed']}_{digest}.txt")


def write_packing_file(path: Path, positions, radii, box, meta: dict) -> None:
    """Write a packing: ``#`` header lines (JSON), then ``x y z r`` (m, 7 significant digits)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    head = {"key": meta.get("key"), "box_m": np.asarray(box).tolist(),
            **{k: v for k, v in meta.items() if k != "key"}}
    lines = ["# cohesion-sa tensile packing", "# " + json.dumps(head, sort_keys=True)]
    lines += [f"{x:.7g} {y:.7g} {z:.7g} {r:.7g}" for (x, y, z), r in zip(positions, radii,
                                                                          strict=True)]
    # a name of this process's own: two processes that make the same packing at once do not
    # write into one temporary file
    tmp = path.with_name(f"{path.name}.{os.getpid()}.tmp")
    tmp.write_text("\n".join(lines) + "\n")
    tmp.replace(path)  # atomic: a concurrent reader never sees half a file


def read_packing_file(path: Path) -> Packing:
    """Read a file written by :func:`write_packing_file`."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"packing file {str(path)!r} not found")
    header = None
    rows = []
    for lineno, line in enumerate(path.read_text().splitlines(), start=1):
        if line.startswith("# {"):
            header = json.loads(line[2:])
            continue
        if not line.strip() or line.startswith("#"):
            continue
        parts = line.split()
        if len(parts) != 4:
            raise ValueError(f"packing {path}, line {lineno}: {len(parts)} columns; need x y z r")
        try:
            rows.append([float(v) for v in parts])
        except ValueError:
            raise ValueError(f"packing {path}, line {lineno}: not numeric: {line!r}") from None
    if header is None or "box_m" not in header:
        raise ValueError(f"packing {path}: no JSON header line with the mould box")
    data = np.array(rows, dtype=float).reshape(-1, 4)
    return Packing(np.ascontiguousarray(data[:, :3]), np.ascontiguousarray(data[:, 3]),
                   np.array(header.pop("box_m"), dtype=float), header)


class PackingCache:
    """Compacted packings on disk, one small text file per key.

    Parameters
    ----------
    folder : str or Path, optional
        Where the files live; default ``data/packings`` of the repository.
    """

    def __init__(self, folder=None):
        self.folder = Path(folder) if folder is not None else DEFAULT_CACHE

    def path(self, config: TensileConfig, seed: int) -> Path:
        return self.folder / packing_filename(packing_key(config, seed))

    def get(self, config: TensileConfig, seed: int, make) -> tuple[Packing, bool]:
        """The cached packing, or ``make(config, seed) -> (positions, radii, box, meta)`` written
        and read back. Returns ``(packing, was_cached)``."""
        key = packing_key(config, seed)
        path = self.folder / packing_filename(key)
        if path.is_file():
            pk = read_packing_file(path)
            if pk.meta.get("key") != key:
                raise ValueError(f"packing {path}: header key differs from the requested key; "
                                 "delete the file to rebuild it")
            return pk, True
        positions, radii, box, meta = make(config, seed)
        write_packing_file(path, positions, radii, box, {"key": key, **meta})
        return read_packing_file(path), False

