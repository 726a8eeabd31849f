"""High-cov Weibull labs the diagnosis calls "unexplained": the lab's mean features against the
Weibull emulator and the DEM at the lab's true point (check packings 8..17), in lab sd units."""
import json
import sys

import numpy as np

from cohesion_sa.gap.calibrate import LabFeatures
from cohesion_sa.gap.features import FEATURES, feature_matrix
from cohesion_sa.gap.pipeline import EmulatorLibrary, _dem_runs, check_seeds
from cohesion_sa.gap.synth import read_lab


def main():
    lib = EmulatorLibrary.load("runs/gap_library/library_quick.joblib")
    for item in sys.argv[1:]:
        setdir, case = item.split(":")
        spec = next(s for s in json.load(open(f"{setdir}/specs.json")) if s["name"] == case)
        curves, offs = read_lab(f"{setdir}/cases/{case}.csv", None)
        lab = LabFeatures.from_curves(curves, offs)
        truth = dict(spec["params"], weibull_cov=spec["magnitude"])
        em = lib.candidates["weibull"]
        x = np.array([[truth[n] for n in em.space.names]])
        mu, sd = em.predict_features(x)
        c, f = _dem_runs("quick", "weibull", truth, check_seeds(10), store="runs/gap_library")
        F = feature_matrix(c, f)
        se = np.sqrt(lab.sd**2 / lab.k + F.std(axis=0, ddof=1) ** 2 / F.shape[0])
        print(item, "cov", round(spec["magnitude"], 3))
        for j, name in enumerate(FEATURES):
            dem, dem_sd = F[:, j].mean(), max(F[:, j].std(ddof=1), 1e-9)
            print(f"  {name:16s} lab {lab.mean[j]:8.3f}  DEM@truth {dem:8.3f} "
                  f"(z {(lab.mean[j] - dem) / se[j]:5.2f})  emulator {mu[0, j]:8.3f} "
                  f"(DEM - em {(dem - mu[0, j]) / dem_sd:5.2f} sd)")


if __name__ == "__main__":
    main()
