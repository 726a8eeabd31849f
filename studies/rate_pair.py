"""Would a second pull speed tell bond viscosity from residual cohesion? (issue #6)

On the curve features of one pull speed a viscous bond and capillary bridges imitate each other
(both raise the softening, neither moves the peak or the rupture). Viscosity is the one that
should depend on the loading rate, so a lab could pull a second set of specimens faster. This
study measures, before any such format change, what a faster pull does to each model's
features: every model at Table 1's middle levels on the same packings, at the test's speed
(``--transits`` first value: loading to the estimated failure strain in that many elastic wave
transits of the bar) and at the other speeds, the change of each feature paired by packing.

Prints one JSON object and writes it to ``--out`` (rate_pair.json): per model and speed the
mean and sd of each feature; per model the paired change (faster minus the first speed), mean
and sd over the packings; seconds.

    python studies/rate_pair.py [--transits 80,20] [--packings 8] [--workers 2]
                                [--viscosity 1.5] [--residual 0.3] [--out out/rate_pair]
"""

from __future__ import annotations

import argparse
import json
import os
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")

import numpy as np  # noqa: E402


def _run(job):
    from cohesion_sa.gap.features import curve_features, run_fracture_offset
    from cohesion_sa.space import PAPER_MIDDLE
    from reference_dem.effects import make_effect
    from reference_dem.tensile.config import get_config
    from reference_dem.tensile.test import run_tensile_test

    effect, magnitude, transits, seed = job
    config = get_config("quick").replace(pull__transits=float(transits))
    effects = () if effect is None else (make_effect(effect, magnitude),)
    r = run_tensile_test(dict(PAPER_MIDDLE), config, seed, frames=False, effects=effects)
    return curve_features(r.curve, run_fracture_offset(r.meta)).tolist()


def _stats(a: np.ndarray, names) -> dict:
    return {n: [float(np.nanmean(a[:, i])), float(np.nanstd(a[:, i], ddof=1))]
            for i, n in enumerate(names)}


def main(argv=None) -> dict:
    from cohesion_sa.gap.features import FEATURES

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--transits", default="80,20",
                    help="pull speeds as wave transits to failure; the first is the reference")
    ap.add_argument("--packings", type=int, default=8, help="packings 0 .. n-1 per model")
    ap.add_argument("--viscosity", type=float, default=1.5, help="bond_damping of the model")
    ap.add_argument("--residual", type=float, default=0.3, help="residual_fraction")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--out", default="out/rate_pair")
    args = ap.parse_args(argv)
    speeds = [float(t) for t in args.transits.split(",")]
    if len(speeds) < 2 or any(not t > 0 for t in speeds):
        raise SystemExit(f"--transits {args.transits!r}: need two or more positive numbers")
    if args.packings < 2:
        raise SystemExit(f"--packings {args.packings}: need at least 2 (an sd)")
    models = {"baseline": (None, 0.0), "viscosity": ("viscosity", args.viscosity),
              "residual": ("residual", args.residual)}
    jobs = [(m, t, s) for m in models for t in speeds for s in range(args.packings)]
    t0 = time.perf_counter()
    with ProcessPoolExecutor(args.workers) as pool:
        feats = list(pool.map(_run, [(*models[m], t, s) for m, t, s in jobs]))
    by = {}
    for (m, t, _), f in zip(jobs, feats, strict=True):
        by.setdefault((m, t), []).append(f)
    result = {"transits": speeds, "packings": args.packings,
              "magnitudes": {m: v[1] for m, v in models.items()}, "features": {},
              "change": {}, "seconds": None}
    for m in models:
        ref = np.array(by[m, speeds[0]])
        result["features"][m] = {f"{t:g}": _stats(np.array(by[m, t]), FEATURES)
                                 for t in speeds}
        result["change"][m] = {f"{t:g}": _stats(np.array(by[m, t]) - ref, FEATURES)
                               for t in speeds[1:]}
    result["seconds"] = time.perf_counter() - t0
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "rate_pair.json").write_text(json.dumps(result, indent=1))
    print(json.dumps(result))
    return result


if __name__ == "__main__":
    main()
