"""How far two hard effects stand from the baseline in the diagnosis' curve features, per DEM
configuration (issue #6): is the effect visible above the specimen-to-specimen scatter at all?

At one parameter point (Table 1's middle levels by default) each model -- the baseline, residual
cohesion, a weak plane -- runs on the same packings; per feature the script prints the baseline's
replicate standard deviation and each effect's shift in pooled standard deviations, d, with
sum d^2 (what K replicates multiply into a chi^2 separation). No recalibration: a baseline
elsewhere may imitate part of a shift (the identifiability study, studies/identifiability.py,
judges that); a shift that is small here is invisible to any diagnosis.

    python studies/feature_scatter.py [--config quick|standard] [--seeds 100-105]
                                      [--residual 0.3] [--weak-plane 0.55]

Prints one JSON object. Standard is ~18 s a run (18 runs: ~6 min on one core).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time

os.environ.setdefault("OMP_NUM_THREADS", "1")

import numpy as np  # noqa: E402

MIDDLE = {"YM": 40.0, "NS": 1e9, "NSL": 500.0, "TS": 1e9, "TSL": 500.0}


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--config", default="quick")
    ap.add_argument("--seeds", default="100-105", help="first-last packing seeds")
    ap.add_argument("--residual", type=float, default=0.3)
    ap.add_argument("--weak-plane", type=float, default=0.55)
    args = ap.parse_args(argv)
    lo, hi = (int(x) for x in args.seeds.split("-"))
    if hi - lo < 2:
        raise SystemExit(f"--seeds {args.seeds}: need at least 3 packings")
    seeds = list(range(lo, hi + 1))

    from cohesion_sa.gap.features import FEATURES, feature_matrix
    from cohesion_sa.gap.pipeline import effect_model as _model

    t0 = time.perf_counter()
    F = {}
    for effect, magnitude in ((None, None), ("residual", args.residual),
                              ("weak_plane", args.weak_plane)):
        model = _model(args.config, effect)
        params = dict(MIDDLE)
        if effect:
            params[model.parameters[-1]] = magnitude
        F[effect or "baseline"] = feature_matrix([model.evaluate(params, s).curve
                                                  for s in seeds])
    base = F["baseline"]
    out = {"config": args.config, "seeds": seeds, "params": MIDDLE,
           "baseline_sd": dict(zip(FEATURES, np.nanstd(base, axis=0, ddof=1).tolist(),
                                   strict=True))}
    for name in ("residual", "weak_plane"):
        e = F[name]
        sd = np.sqrt(0.5 * (np.nanvar(base, axis=0, ddof=1) + np.nanvar(e, axis=0, ddof=1)))
        with np.errstate(invalid="ignore", divide="ignore"):
            d = (np.nanmean(e, axis=0) - np.nanmean(base, axis=0)) / sd
        d = np.where(sd > 0, d, np.nan)  # a feature that never varies (no drops at all)
        out[name] = {"magnitude": args.residual if name == "residual" else args.weak_plane,
                     "d": dict(zip(FEATURES, d.tolist(), strict=True)),
                     "sum_d2": float(np.nansum(d**2))}
    out["seconds"] = round(time.perf_counter() - t0, 1)
    print(json.dumps(out))
    return out


if __name__ == "__main__":
    sys.exit(0 if main() else 1)
