"""Adaptive design on the DEM (issue #5): how many quick DEM runs the maximum-variance design
needs to reach a held-out error target, against one-shot Latin hypercubes of growing size.

Both routes fit the same GP (Matérn 5/2, anisotropic, noise term, log response: stiffness spans
two decades) on the paper's five parameters and are scored on one held-out Latin hypercube of
DEM runs that neither ever trains on. The target is a normalised RMSE (RMSE / sd of the
held-out responses) of 0.2236, i.e. R² = 0.95 on the response's own scale — the issue's
held-out target. All runs go through the run store, so the two routes share nothing but cached
runs at identical points, and a rerun recomputes nothing.

    python studies/adaptive_dem.py [--response stiffness] [--target 0.2236] [--max-runs 150]
                                   [--sizes 20,40,80,120,160] [--validation 40]
                                   [--store runs/quick_adaptive] [--out out/adaptive_dem]

Prints one JSON object (and writes it to OUT/adaptive.json with OUT/adaptive.png: the held-out
error against the number of runs for both routes).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np  # noqa: E402


def make_evaluate(model, store, response, workers):
    from cohesion_sa.execution import run_design

    def evaluate(design):
        frame = run_design(model, design, store, seeds=0, workers=workers, progress=False)
        y = frame[response].to_numpy(dtype=float)
        bad = ~np.isfinite(y) | (frame["status"] != "ok").to_numpy()
        if bad.any():
            # a failed run is not a response: the GP needs one per point. Report and stop rather
            # than impute (the study's runs have not failed so far)
            raise SystemExit(f"{int(bad.sum())} runs failed or have no {response}; see the "
                             f"store {store}")
        return y

    return evaluate


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--response", default="stiffness", choices=("F_max", "energy", "stiffness"))
    ap.add_argument("--target", type=float, default=0.2236)
    ap.add_argument("--initial", type=int, default=20)
    ap.add_argument("--batch", type=int, default=10)
    ap.add_argument("--max-runs", type=int, default=150)
    ap.add_argument("--sizes", default="20,40,80,120,160")
    ap.add_argument("--validation", type=int, default=40)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--store", default="runs/quick_adaptive")
    ap.add_argument("--out", default="out/adaptive_dem")
    args = ap.parse_args(argv)

    from cohesion_sa import designs
    from cohesion_sa.adaptive import adaptive_design, one_shot_size
    from cohesion_sa.models import make_model
    from cohesion_sa.space import paper_space
    from cohesion_sa.surrogates import GPSurrogate

    space = paper_space()
    model = make_model("dem_tensile", config="quick")
    evaluate = make_evaluate(model, args.store, args.response, args.workers)
    t0 = time.perf_counter()
    validation = designs.lhs(space, args.validation, seed=10_000 + args.seed)
    y_val = evaluate(validation)

    def make_surrogate():
        return GPSurrogate(bounds=space.design_bounds, log_y=True, n_restarts_optimizer=1,
                           random_state=args.seed)

    adaptive = adaptive_design(evaluate, space, (validation, y_val), target=args.target,
                               n_initial=args.initial, batch_size=args.batch,
                               max_runs=args.max_runs, make_surrogate=make_surrogate,
                               seed=args.seed)
    sizes = [int(s) for s in args.sizes.split(",")]
    oneshot = one_shot_size(evaluate, space, (validation, y_val), target=args.target,
                            sizes=sizes, make_surrogate=make_surrogate, seed=args.seed)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    result = {
        "response": args.response, "target_nrmse": args.target,
        "target_r2": 1 - args.target**2, "validation_runs": args.validation,
        "adaptive": {"reached": adaptive.reached, "runs": adaptive.n_runs,
                     "history": adaptive.history.to_dict("records")},
        "one_shot": {"runs_needed": oneshot.attrs["n_needed"],
                     "history": oneshot.to_dict("records")},
        "seconds": time.perf_counter() - t0,
    }

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 4))
    h = adaptive.history
    ax.plot(h["n_runs"], 1 - h["error"] ** 2, "o-", label="adaptive (max variance)")
    ax.plot(oneshot["n_runs"], 1 - oneshot["error"] ** 2, "s--", label="one-shot LHS")
    ax.axhline(1 - args.target**2, color="k", ls=":", lw=1, label="target")
    ax.set_xlabel("DEM runs (quick)")
    ax.set_ylabel(f"held-out R² of {args.response} ({args.validation} runs)")
    ax.set_ylim(max(-0.5, min(ax.get_ylim()[0], 0.5)), 1.0)
    ax.legend(fontsize=8)
    fig.tight_layout()
    result["png"] = str(out / "adaptive.png")
    fig.savefig(result["png"], dpi=120)
    (out / "adaptive.json").write_text(json.dumps(result, indent=2, default=float))
    print(json.dumps(result, default=float))
    return result


if __name__ == "__main__":
    sys.exit(0 if main() else 1)
