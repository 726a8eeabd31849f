"""Adaptive additions against a one-shot design at a fixed budget, judged on thousands of
held-out DEM runs (issue #5).

The GP route to Sobol indices may use a tenth of a direct Saltelli design's runs (358 of the
N = 512 design's 3,584). This study spends that budget three ways on the quick DEM test and
scores every GP on the direct design's 3,584 runs, which none of them trains on (and on the main
job's 24 held-out LHS runs):

* ``lhs``       a one-shot Latin hypercube of the whole budget;
* ``fitted``    a 256-run Latin hypercube plus batches where the GPs' log-scale variance is
                largest (:func:`cohesion_sa.adaptive.augment_design`, ``scale="fitted"``);
* ``response``  the same on the responses' own scale (``scale="response"``, the scale R² is
                judged on).

    python studies/adaptive_budget.py [--budget 352] [--initial 256] [--batch 16]
                                      [--store runs/quick] [--out out/adaptive_budget]

Runs go through the store (the Saltelli study's runs are reused; on an empty store the held-out
design alone is 3,584 runs, ~45 min on 2 cores). Prints one JSON object and writes
OUT/adaptive_budget.json.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
import warnings
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

RESPONSES = ("F_max", "energy", "stiffness")


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--budget", type=int, default=352)
    ap.add_argument("--initial", type=int, default=256)
    ap.add_argument("--batch", type=int, default=16)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--store", default="runs/quick")
    ap.add_argument("--out", default="out/adaptive_budget")
    args = ap.parse_args(argv)
    if not 0 < args.initial <= args.budget:
        raise SystemExit(f"--initial {args.initial}: need 0 < initial <= budget {args.budget}")

    from cohesion_sa import designs
    from cohesion_sa.adaptive import augment_design
    from cohesion_sa.execution import run_design
    from cohesion_sa.models import make_model
    from cohesion_sa.space import paper_space
    from cohesion_sa.surrogates import GPSurrogate
    from cohesion_sa.validation import validate

    space = paper_space()
    model = make_model("dem_tensile", config="quick")
    t0 = time.perf_counter()

    def evaluate(design):
        frame = run_design(model, design, args.store, seeds=0, workers=args.workers,
                           progress=False).sort_values("point")
        bad = (frame["status"] != "ok").to_numpy()
        if bad.any():
            raise SystemExit(f"{int(bad.sum())} runs failed; see the store {args.store}")
        return {r: frame[r].to_numpy(dtype=float) for r in RESPONSES}

    # the held-out sets: the Saltelli study's direct design and the main job's validation LHS
    held_out = {"direct_saltelli": designs.saltelli(space, 512, seed=3, calc_second_order=False),
                "lhs24": designs.lhs(space, 24, seed=1)}
    truth = {k: evaluate(d) for k, d in held_out.items()}

    def make_surrogate():  # the Saltelli study's GP (the additions use augment_design's default)
        return GPSurrogate(bounds=space.design_bounds, log_y=True, random_state=0,
                           intervals="cv")

    start = designs.lhs(space, args.initial, seed=2)
    y_start = evaluate(start)
    routes = {"lhs": designs.lhs(space, args.budget, seed=2)}
    result = {"budget": args.budget, "initial": args.initial, "batch": args.batch, "routes": {}}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # inert inputs' length scales at their bound
        for scale in ("fitted", "response"):
            routes[scale] = augment_design(evaluate, space, start, y_start,
                                           runs=args.budget - args.initial,
                                           batch_size=args.batch, scale=scale, seed=0)[0]
        for name, design in routes.items():
            y = evaluate(design)
            scores = {}
            for r in RESPONSES:
                sur = make_surrogate().fit(design.X_design, y[r])
                scores[r] = {k: validate(sur, d.X_design, truth[k][r], response=r).scores()
                             for k, d in held_out.items()}
            result["routes"][name] = {"runs": len(design), "scores": scores}
    result["seconds"] = round(time.perf_counter() - t0, 1)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "adaptive_budget.json").write_text(json.dumps(result, indent=2, default=float))
    print(json.dumps(result, default=float))
    return result


if __name__ == "__main__":
    sys.exit(0 if main() else 1)
