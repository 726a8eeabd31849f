"""Sensitivity report from analytic data (self-contained HTML).

Sobol' indices of Ishigami and Sobol' G (direct Saltelli vs GP route, with exact values), the
paper's polynomial forms and ANOVA on the 3^5 factorial of Table 1 with *synthetic* responses
(closed-form test functions with the paper's effect structure, labelled as such in the report —
not DEM results), a held-out validation and main-effect plots. Once the run store exists, the
same build_report call takes the DEM factorial / Saltelli / LHS runs instead.

    python studies/sensitivity_report.py --out /tmp/report.html
"""

from __future__ import annotations

import argparse
import json
import warnings
from pathlib import Path

import numpy as np
import pandas as pd
from threadpoolctl import threadpool_limits

from cohesion_sa import designs
from cohesion_sa.analytic import Ishigami, SobolG
from cohesion_sa.polynomials import PAPER_FORMS, fit_full_quadratic, fit_paper_polynomial
from cohesion_sa.report import build_report
from cohesion_sa.sensitivity import compare_indices, sobol_direct, sobol_gp
from cohesion_sa.space import paper_space
from cohesion_sa.surrogates import GPSurrogate
from cohesion_sa.validation import validate


def synthetic_factorial(seed: int):
    """Table 1 factorial with closed-form responses shaped like the paper's findings."""
    fac = designs.factorial(paper_space())
    c = 2 * fac.space.to_unit(fac.X_design) - 1  # coded YM, NS, NSL, TS, TSL
    rng = np.random.default_rng(seed)
    f_max = 12 + 4 * c[:, 2] + 2.5 * c[:, 1] + 1.5 * c[:, 1] * c[:, 2] + 0.2 * c[:, 3] \
        + rng.normal(0, 0.4, len(c))
    energy = 0.02 * f_max**2 / 10 + rng.normal(0, 0.05, len(c))
    stiffness = 20 + 6 * c[:, 0] - 1.5 * c[:, 0] ** 2 + 3 * c[:, 4] + rng.normal(0, 0.3, len(c))
    return fac, pd.DataFrame({"F_max": f_max, "energy": energy, "stiffness": stiffness})


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=Path("sensitivity_report.html"))
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    warnings.filterwarnings("ignore")
    with threadpool_limits(1):
        sobol, comparisons, val = [], {}, []
        for model in (Ishigami(), SobolG()):
            space = model.space()
            d = designs.saltelli(space, 1024, seed=args.seed)
            direct = sobol_direct(d, model(d.X), response=model.name, seed=args.seed)
            train = designs.lhs(space, 200, seed=args.seed)
            gp = GPSurrogate(bounds=space.design_bounds, random_state=args.seed).fit(
                train.X_design, model(train.X))
            via_gp = sobol_gp(gp, space, response=model.name, N=2048, n_train=200,
                              seed=args.seed)
            sobol += [direct, via_gp]
            comparisons[f"{model.name}: direct vs GP (exact values added)"] = compare_indices(
                direct, via_gp, exact=model.exact_indices())
            test = designs.lhs(space, 300, seed=args.seed + 1)
            val.append(validate(gp, test.X_design, model(test.X), response=model.name))
        fac, frame = synthetic_factorial(args.seed)
        paper = {r: fit_paper_polynomial(fac, frame[r], r) for r in PAPER_FORMS}
        quad = {r: fit_full_quadratic(fac, frame[r], r) for r in PAPER_FORMS}
        path = build_report(
            args.out, title="cohesion-sa sensitivity report (analytic data)", sobol=sobol,
            comparisons=comparisons, paper_fits=paper, quadratic_fits=quad, validation=val,
            main_effects=(fac, frame, list(PAPER_FORMS)),
            notes=["Sobol' sections: Ishigami and Sobol' G test functions, exact indices known.",
                   "Polynomial, ANOVA and main-effect sections: SYNTHETIC closed-form responses "
                   "on the Table 1 factorial (not DEM runs), built with the paper's effect "
                   "structure to exercise the pipeline."])
    print(json.dumps({"report": str(path), "bytes": path.stat().st_size,
                      "paper_r2": {r: f.r2 for r, f in paper.items()}}))


if __name__ == "__main__":
    main()
