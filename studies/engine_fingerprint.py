"""Bit-for-bit fingerprint of the engine, for changes that must not move any number.

Records the state of the benchmark's N2000 packing (studies/benchmark_dem.py) after 600 steps on
one and on two threads (positions, velocities, particle forces, the energy books) and four quick
tensile runs of the same parameters -- plain, bond viscosity, residual cohesion, rolling
resistance -- (curves and responses), into one .npz. Compare two fingerprints to see whether a
change of the engine changed any number: the stored runs of the studies are keyed by the
engine's version, so a change that moves a number needs a version bump (and their re-runs), one
that does not can land without.

Run: ``python studies/engine_fingerprint.py --out before.npz``, change the engine, then
``python studies/engine_fingerprint.py --out after.npz --compare before.npz``; prints one JSON
line (``identical`` true/false, and for each differing entry its largest absolute difference).
About 20 s on this machine once the JIT cache is warm.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

PARAMS = {"YM": 40.0, "NS": 5e8, "NSL": 500.0, "TS": 5e8, "TSL": 500.0}
EFFECTS = {"plain": None, "visc": ("viscosity", 0.3), "resid": ("residual", 0.2),
           "rolling": ("rolling", 0.1)}


def fingerprint() -> dict[str, np.ndarray]:
    from benchmark_dem import build

    from reference_dem.effects import make_effect
    from reference_dem.tensile.test import run_tensile_test

    out: dict[str, np.ndarray] = {}
    for threads in (1, 2):
        sim = build(2000, threads)
        sim.step(600)
        out[f"bench{threads}_pos"] = sim.particles.positions.copy()
        out[f"bench{threads}_vel"] = sim.particles.velocities.copy()
        out[f"bench{threads}_force"] = sim.particle_forces().copy()
        for k, v in sim.energies().items():
            out[f"bench{threads}_E_{k}"] = np.float64(v)
    for name, eff in EFFECTS.items():
        effects = () if eff is None else (make_effect(*eff),)
        r = run_tensile_test(PARAMS, "quick", 1, effects=effects, frames=False)
        out[f"{name}_curve"] = np.asarray(r.curve, dtype=float)
        out[f"{name}_responses"] = np.array([r.responses[k] for k in sorted(r.responses)])
    return out


def compare(new: dict[str, np.ndarray], old_path: Path) -> dict:
    old = np.load(old_path)
    differ = {}
    for k in sorted(set(old.files) | set(new)):
        if k not in old.files or k not in new:
            differ[k] = "missing in one"
        elif old[k].shape != new[k].shape:
            differ[k] = f"shape {old[k].shape} vs {new[k].shape}"
        elif not np.array_equal(old[k], new[k], equal_nan=True):
            differ[k] = float(np.nanmax(np.abs(old[k] - new[k])))
    return {"identical": not differ, "differ": differ}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, required=True, help="where to write this fingerprint")
    ap.add_argument("--compare", type=Path, help="an earlier fingerprint to compare against")
    args = ap.parse_args(argv)
    if args.compare is not None and not args.compare.is_file():
        ap.error(f"--compare {args.compare}: no such file")
    fp = fingerprint()
    np.savez(args.out, **fp)
    result = {"out": str(args.out), "entries": len(fp)}
    if args.compare is not None:
        result.update(compare(fp, args.compare))
    print(json.dumps(result))
    return 0 if result.get("identical", True) else 1


if __name__ == "__main__":
    sys.exit(main())
