"""Session 35: Huber's location of the level runs' residuals (statsmodels RLM, HuberT) against
their mean and its error: the trial that was not taken (cohesion_sa/gap/level.py says why).

    python docs/results/blind_check_s35/level_huber.py > level_huber.txt
"""

import warnings

import numpy as np
import statsmodels.api as sm

MODELS = ("baseline", "weibull", "weak_plane", "compliance", "viscosity", "residual")

if __name__ == "__main__":
    warnings.filterwarnings("ignore")
    d = np.load("out/s35/level_residuals.npz")
    for m in MODELS:
        R = d[m + "_F"] - d[m + "_mu"]
        loc, se, mean_se = [], [], []
        for j in range(R.shape[1]):
            r = R[np.isfinite(R[:, j]), j]
            fit = sm.RLM(r, np.ones(r.size), M=sm.robust.norms.HuberT()).fit()
            loc.append(fit.params[0])
            se.append(fit.bse[0])
            mean_se.append(r.std(ddof=1) / np.sqrt(r.size))
        print(m, "huber", np.round(loc, 3), "\n   se", np.round(se, 3), "mean-se",
              np.round(mean_se, 3))
