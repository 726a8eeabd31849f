"""Surrogate validation study: held-out scores, learning curve, query timings, adaptive vs
one-shot, and GP-route vs direct Sobol' indices. Prints one JSON object; writes PNGs to --out.

Analytic models now (Ishigami, Sobol' G and a closed-form three-response/curve model);
``--store`` hooks for DEM data are left to the run-store API once it exists.

    python studies/surrogate_validation.py --out /tmp/sv
"""

from __future__ import annotations

import argparse
import json
import time
import warnings
from pathlib import Path

import numpy as np
from threadpoolctl import threadpool_limits

from cohesion_sa import designs
from cohesion_sa.adaptive import adaptive_design, one_shot_size
from cohesion_sa.analytic import Ishigami, SobolG
from cohesion_sa.queries import forward, inverse, inverse_curve
from cohesion_sa.sensitivity import sobol_direct, sobol_gp
from cohesion_sa.space import Parameter, ParameterSpace
from cohesion_sa.surrogates import GPSurrogate, SurrogateSet
from cohesion_sa.validation import (
    learning_curve,
    learning_curve_plot,
    parity_plot,
    validate,
    validate_set,
)

SPACE = ParameterSpace((Parameter("E", 10, 50, "MPa"),
                        Parameter("K", 1e8, 1e10, "N/m^3", scale="log10"),
                        Parameter("S", 100, 1000, "kPa")))


def closed_form(X):
    """Three responses and a curve with exact answers (no physics)."""
    E, lk, S = SPACE.to_design(X).T
    F = 0.02 * S * (1 + 0.1 * (lk - 9))
    k = 0.5 * E + 0.1 * np.sqrt(S)
    return {"F_max": F, "stiffness": k, "energy": F**2 / k}


def closed_form_curves(X):
    r = closed_form(X)
    out = []
    for F, k in zip(r["F_max"], r["stiffness"], strict=True):
        u = np.linspace(0, 3 * F / k, 80)
        out.append(np.column_stack([u, F * (u * k / F) * np.exp(1 - u * k / F)]))
    return out


def sobol_study(model, n_train, seed):
    space, exact = model.space(), model.exact_indices()
    direct_design = designs.saltelli(space, 1024, seed=seed)
    direct = sobol_direct(direct_design, model(direct_design.X), seed=seed)
    train = designs.lhs(space, n_train, seed=seed)
    gp = GPSurrogate(bounds=space.design_bounds, random_state=seed).fit(
        train.X_design, model(train.X))
    t = time.perf_counter()
    via_gp = sobol_gp(gp, space, N=2048, n_draws=100, n_train=n_train, seed=seed)
    return {"model": model.name, "direct_runs": len(direct_design), "gp_runs": n_train,
            "gp_seconds": time.perf_counter() - t,
            "max_abs_err_direct": float(max(np.abs(direct.S1 - exact["S1"]).max(),
                                            np.abs(direct.ST - exact["ST"]).max())),
            "max_abs_err_gp": float(max(np.abs(via_gp.S1 - exact["S1"]).max(),
                                        np.abs(via_gp.ST - exact["ST"]).max())),
            "max_abs_gp_minus_direct": float(max(np.abs(via_gp.S1 - direct.S1).max(),
                                                 np.abs(via_gp.ST - direct.ST).max())),
            "exact_inside_gp_interval": float(np.mean(np.r_[
                (via_gp.S1_low <= exact["S1"]) & (exact["S1"] <= via_gp.S1_high),
                (via_gp.ST_low <= exact["ST"]) & (exact["ST"] <= via_gp.ST_high)]))}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=Path("surrogate_validation_out"))
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    warnings.filterwarnings("ignore")
    out = {}
    with threadpool_limits(1):
        # 1. held-out validation of a response set, and the learning curve
        train = designs.lhs(SPACE, 60, seed=args.seed)
        test = designs.lhs(SPACE, 200, seed=args.seed + 100)
        s = SurrogateSet.fit(SPACE, train.X, closed_form(train.X), random_state=args.seed)
        s.fit_curves(train.X, closed_form_curves(train.X), n_grid=48)
        val = validate_set(s, test.X, closed_form(test.X))
        out["held_out"] = [v.scores() for v in val]
        parity_plot(val, args.out / "parity_closed_form.png")
        ish = Ishigami()
        tr = designs.sobol_points(ish.space(), 256, seed=args.seed)
        te = designs.lhs(ish.space(), 500, seed=args.seed + 1)
        lc = learning_curve(lambda: GPSurrogate(bounds=ish.space().design_bounds,
                                                random_state=args.seed),
                            tr.X_design, ish(tr.X), te.X_design, ish(te.X),
                            [16, 32, 64, 128, 256])
        out["learning_curve_ishigami"] = lc.to_dict(orient="records")
        learning_curve_plot({"ishigami": lc}, args.out / "learning_curve.png")
        g = GPSurrogate(bounds=ish.space().design_bounds, random_state=args.seed).fit(
            tr.X_design, ish(tr.X))
        out["held_out_ishigami_256"] = validate(g, te.X_design, ish(te.X)).scores()

        # 2. query timings (single point forward; inverse from targets and from a curve)
        p = {"E": 30.0, "K": 1e9, "S": 500.0}
        forward(s, p)
        t = time.perf_counter()
        for _ in range(500):
            forward(s, p)
        out["forward_ms_per_point"] = (time.perf_counter() - t) / 500 * 1e3
        Xb = designs.lhs(SPACE, 10000, seed=3).X
        t = time.perf_counter()
        s.predict(Xb)
        out["forward_ms_per_point_batch10000"] = (time.perf_counter() - t) / 10000 * 1e3
        truth = {k: float(v[0]) for k, v in closed_form(np.array([[30.0, 1e9, 500.0]])).items()}
        t = time.perf_counter()
        inv = inverse(s, {"F_max": truth["F_max"], "stiffness": truth["stiffness"]},
                      rel_sigma=0.02, seed=args.seed)
        out["inverse_seconds"] = time.perf_counter() - t
        out["inverse_best"] = inv.best
        t = time.perf_counter()
        invc = inverse_curve(s, closed_form_curves(np.array([[30.0, 1e9, 500.0]]))[0],
                             seed=args.seed)
        out["inverse_curve_seconds"] = time.perf_counter() - t
        out["inverse_curve_best"] = invc.best

        # 3. adaptive vs one-shot (Ishigami, target normalised RMSE 0.15, i.e. R2 ~ 0.98)
        val_d = designs.lhs(ish.space(), 500, seed=99)
        val_y = ish(val_d.X)
        ad = adaptive_design(lambda d: ish(d.X), ish.space(), (val_d, val_y), target=0.15,
                             n_initial=20, batch_size=10, max_runs=300, seed=args.seed)
        shot = one_shot_size(lambda d: ish(d.X), ish.space(), (val_d, val_y), target=0.15,
                             sizes=range(20, 301, 20), seed=args.seed)
        out["adaptive"] = {"target_nrmse": 0.15, "adaptive_runs": ad.n_runs,
                           "reached": ad.reached, "one_shot_runs": shot.attrs["n_needed"]}

        # 4. Sobol' indices: GP route (200 runs) vs direct Saltelli (N = 1024)
        out["sobol"] = [sobol_study(m, 200, args.seed) for m in (Ishigami(), SobolG())]
    print(json.dumps(out, default=float))


if __name__ == "__main__":
    main()
