"""Two versions of the engine timed alternately in one process, on the benchmark's case (#2).

On this host a step's speed moves by 10-40 % between sittings, and a two-thread figure with the
host's placement of the two CPUs (docs/STATUS.md, #2 sessions 18-20), so a change of the engine
is judged against the old engine in the same process: both build the benchmark's case
(studies/benchmark_dem.py ``build``), warm up, and then step ``--rounds`` times ``--steps``
steps each, one after the other, so that whatever the host does falls on both alike.

The old engine is the ``reference_dem/`` of a git revision (``--old-rev``, default HEAD: the
working tree against its last commit) or of a directory (``--old-dir``, a checkout or a ``git
archive`` snapshot). It is copied once into $XDG_CACHE_HOME (or ~/.cache)/cohesion-sa/engine_ab/
as a package of its own name (the engine's imports are relative), where its numba cache then
stays: the first comparison against a revision compiles it (minutes), later ones start warm.

Prints one JSON line per case and thread count: old and new microseconds a step (median and
best of the rounds), ``ratio_new_over_old`` (the median of the per-round ratios: < 1 is
faster), its quartiles, and ``bit_identical`` (positions, velocities and spins of the two runs
after the last round: a change meant to move no number must keep it true; the full check is
studies/engine_fingerprint.py).

Run: ``python studies/engine_ab.py [--old-rev HEAD | --old-dir PATH] [--cases 2000]
[--threads 1] [--rounds 20] [--steps 400] [--warmup 300]``
"""

from __future__ import annotations

import argparse
import hashlib
import importlib
import io
import json
import os
import shutil
import subprocess
import sys
import tarfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from benchmark_dem import build  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]


def cache_dir() -> Path:
    """Where old engines are installed: $XDG_CACHE_HOME (or ~/.cache)/cohesion-sa/engine_ab."""
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "cohesion-sa" / "engine_ab"


def _sources_digest(pkg: Path) -> str:
    h = hashlib.sha256()
    for f in sorted(pkg.rglob("*.py")):
        h.update(str(f.relative_to(pkg)).encode())
        h.update(f.read_bytes())
    return h.hexdigest()[:12]


def _install(src_pkg: Path) -> str:
    """Copy the package directory ``src_pkg`` into the cache under a name of its own (from its
    sources' digest) and return that name."""
    name = f"reference_dem_ab_{_sources_digest(src_pkg)}"
    dest = cache_dir() / name
    if not dest.exists():
        tmp = cache_dir() / f".{name}.part"
        shutil.rmtree(tmp, ignore_errors=True)
        shutil.copytree(src_pkg, tmp, ignore=shutil.ignore_patterns("__pycache__"))
        tmp.rename(dest)
    return name


def old_engine(rev: str | None, directory: Path | None) -> str:
    """Import name of the old engine (installed into the cache on first use)."""
    cache_dir().mkdir(parents=True, exist_ok=True)
    if directory is not None:
        pkg = Path(directory) / "reference_dem"
        if not (pkg / "__init__.py").is_file():
            raise ValueError(f"--old-dir = {str(directory)!r}: no reference_dem/__init__.py there")
        return _install(pkg)
    try:
        blob = subprocess.run(["git", "-C", str(ROOT), "archive", rev, "reference_dem"],
                              check=True, capture_output=True).stdout
    except (OSError, subprocess.CalledProcessError) as err:
        detail = getattr(err, "stderr", b"") or b""
        raise ValueError(f"--old-rev = {rev!r}: git archive failed "
                         f"({detail.decode(errors='replace').strip() or err})") from None
    unpack = cache_dir() / ".unpack"
    shutil.rmtree(unpack, ignore_errors=True)
    with tarfile.open(fileobj=io.BytesIO(blob)) as tar:
        # the "data" filter (no links out, no device files) where tarfile has it (3.11.4+)
        tar.extractall(unpack, **({"filter": "data"} if hasattr(tarfile, "data_filter") else {}))
    name = _install(unpack / "reference_dem")
    shutil.rmtree(unpack, ignore_errors=True)
    return name


def compare(old_name: str, n: int, threads: int, rounds: int, steps: int, warmup: int) -> dict:
    if str(cache_dir()) not in sys.path:
        sys.path.insert(0, str(cache_dir()))
    engines = {"old": importlib.import_module(old_name),
               "new": importlib.import_module("reference_dem")}
    sims = {k: build(n, threads, engine=e) for k, e in engines.items()}
    for s in sims.values():
        s.step(warmup)
    us = {k: [] for k in sims}
    for _ in range(rounds):
        for k, s in sims.items():
            t = time.perf_counter()
            s.step(steps)
            us[k].append((time.perf_counter() - t) / steps * 1e6)
    o, w = np.array(us["old"]), np.array(us["new"])
    ratio = w / o
    po, pn = sims["old"]._P, sims["new"]._P
    same = all(np.array_equal(getattr(po, f), getattr(pn, f)) for f in ("pos", "vel", "omega"))
    return {"case": f"N{n}", "threads": threads, "rounds": rounds, "steps": steps,
            "old": old_name, "old_us_median": round(float(np.median(o)), 1),
            "new_us_median": round(float(np.median(w)), 1),
            "old_us_best": round(float(o.min()), 1), "new_us_best": round(float(w.min()), 1),
            "ratio_new_over_old": round(float(np.median(ratio)), 4),
            "ratio_quartiles": [round(float(q), 4) for q in np.percentile(ratio, [25, 75])],
            "bit_identical": bool(same)}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    src = ap.add_mutually_exclusive_group()
    src.add_argument("--old-rev", default=None, help="git revision of the old engine (HEAD)")
    src.add_argument("--old-dir", type=Path, default=None,
                     help="a directory holding the old engine's reference_dem/")
    ap.add_argument("--cases", default="2000", help="comma-separated particle counts (2000)")
    ap.add_argument("--threads", default="1", help="comma-separated thread counts (1)")
    ap.add_argument("--rounds", type=int, default=20)
    ap.add_argument("--steps", type=int, default=400)
    ap.add_argument("--warmup", type=int, default=300)
    a = ap.parse_args(argv)
    for name in ("rounds", "steps"):
        if getattr(a, name) < 1:
            ap.error(f"--{name} = {getattr(a, name)}; must be >= 1")
    if a.warmup < 0:
        ap.error(f"--warmup = {a.warmup}; must be >= 0")
    try:
        cases = [int(c) for c in a.cases.split(",")]
        threads = [int(t) for t in a.threads.split(",")]
    except ValueError:
        ap.error(f"--cases = {a.cases!r}, --threads = {a.threads!r}: integers, comma-separated")
    try:
        old = old_engine(a.old_rev or ("HEAD" if a.old_dir is None else None), a.old_dir)
    except ValueError as err:
        ap.error(str(err))
    for n in cases:
        for t in threads:
            print(json.dumps(compare(old, n, t, a.rounds, a.steps, a.warmup)), flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
