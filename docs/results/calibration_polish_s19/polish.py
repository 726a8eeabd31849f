"""One-off (session 19): how far short of its optimum does calibrate()'s L-BFGS-B stop on the
GP library? Labs drawn from the emulators themselves (a random central point of each model in
turn, K = 10 replicates at the model's own replicate sd), every model calibrated to each, and
each calibration polished by Nelder-Mead from where it stopped; prints one JSON line a
calibration and a summary.

    PYTHONPATH=. python docs/results/calibration_polish_s19/polish.py 12
"""

import json
import sys

import numpy as np
from scipy.optimize import minimize as sp_min

import cohesion_sa.gap.calibrate as C
from cohesion_sa.gap.calibrate import LabFeatures, _misfit, calibrate
from cohesion_sa.gap.pipeline import EmulatorLibrary

messages = []
_minimize = C.minimize


def counted(*a, **k):
    r = _minimize(*a, **k)
    messages.append(str(r.message))
    return r


C.minimize = counted


def misfit_of(model, lab, cal):
    cov_k = cal.covariance / lab.k

    def J(v):
        X = model.space.to_physical(model.space.from_unit(np.clip(np.atleast_2d(v), 0, 1)))
        mu, sd = model.predict_features(X)
        return float(_misfit(np.asarray(mu, float), np.asarray(sd, float), lab.mean, cov_k,
                             cal.mask)[0][0])

    return J


def main(n_cases):
    lib = EmulatorLibrary.load("runs/gap_library/library_quick.joblib")
    models = {"baseline": lib.baseline, **lib.candidates}
    rng = np.random.default_rng(19)
    rows = []
    for case in range(n_cases):
        truth = list(models)[case % len(models)]
        em = models[truth]
        u = rng.uniform(0.2, 0.8, em.space.dim)
        mu, _ = em.predict_features(em.space.to_physical(em.space.from_unit(u[None])))
        sd = np.asarray(em.replicate_sd, float)
        vals = mu[0][None] + sd[None] * rng.standard_normal((10, mu.shape[1]))
        lab = LabFeatures(vals, tuple(f"r{i}" for i in range(10)))
        for name, model in models.items():
            messages.clear()
            cal = calibrate(model, lab, seed=0)
            res = sp_min(misfit_of(model, lab, cal), cal.unit, method="Nelder-Mead",
                         bounds=[(0, 1)] * model.space.dim,
                         options={"xatol": 1e-7, "fatol": 1e-10, "maxfev": 8000})
            row = {"case": case, "truth": truth, "model": name, "J": cal.misfit,
                   "J_polish": res.fun, "dJ": cal.misfit - res.fun,
                   "du": float(np.abs(res.x - cal.unit).max()),
                   "abnormal": sum("ABNORMAL" in m for m in messages),
                   "starts": len(messages)}
            rows.append(row)
            print(json.dumps(row), flush=True)
    d = np.array([r["dJ"] for r in rows])
    print(json.dumps({"n": len(rows), "dJ_median": float(np.median(d)),
                      "dJ_max": float(d.max()), "dJ_gt_0.1": int((d > 0.1).sum()),
                      "dJ_gt_0.01": int((d > 0.01).sum())}))


if __name__ == "__main__":
    main(int(sys.argv[1]) if len(sys.argv) > 1 else 12)
