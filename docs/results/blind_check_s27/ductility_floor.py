"""What the synthetic rig's noise does to the ductility of the library's stored DEM runs, per
model: the share of clean (DEM) and noisy (lab-like) readings of (u_failure - u_peak) / u_peak
below a few floors, the record's spacing over the peak, and the noisy readings of the runs that
snap at their peak (ductility exactly 0). Chose MIN_DUCTILITY (session 27). Run from the
repository root with the library's store in runs/gap_library:
    python docs/results/blind_check_s27/ductility_floor.py \
        > docs/results/blind_check_s27/ductility_floor.log
"""

import json
from collections import defaultdict

import numpy as np

from cohesion_sa.gap.synth import Noise, add_noise
from cohesion_sa.store import open_store
from reference_dem.tensile.responses import curve_responses

PARAMETER_OF = {
    "weibull": "weibull_cov",
    "weak_plane": "plane_reduction",
    "compliance": "compliance",
    "viscosity": "bond_damping",
    "residual": "residual_fraction",
}
FLOORS = (0.01, 0.015, 0.02, 0.025, 0.03)
PER_MODEL = 400  # runs read per model (all of compliance's)
DRAWS = 3  # noise draws per run


def ductility(curve):
    r = curve_responses(curve)
    return (r.u_failure - r.u_peak) / r.u_peak, r.u_peak


def main():
    store = open_store("runs/gap_library")
    rng = np.random.default_rng(7)
    clean, noisy, spacing = defaultdict(list), defaultdict(list), defaultdict(list)
    for rec in store.records(store.keys(), curve=False):
        if rec.status != "ok":
            continue
        params = (rec.to_dict() if hasattr(rec, "to_dict") else rec.__dict__).get("params") or {}
        model = next((m for m, p in PARAMETER_OF.items() if p in params), "baseline")
        if model != "compliance" and len(clean[model]) >= PER_MODEL:
            continue
        curve = store.curve(rec.key)
        if curve is None:
            continue
        d0, u_peak = ductility(curve)
        clean[model].append(d0)
        spacing[model].append(float(np.median(np.diff(curve[:, 0]))) / u_peak)
        noisy[model] += [(ductility(add_noise(curve, Noise(), rng))[0], d0) for _ in range(DRAWS)]
    out = {}
    for model in clean:
        c, n = np.array(clean[model]), np.array(noisy[model])
        row = {
            "runs": len(c),
            "clean_below": {str(f): round(float(np.mean(c < f)), 4) for f in FLOORS},
            "noisy_below": {str(f): round(float(np.mean(n[:, 0] < f)), 4) for f in FLOORS},
            "clean_quantiles_0_5_50": np.round(np.quantile(c, [0, 0.05, 0.5]), 4).tolist(),
            "spacing_over_peak_quantiles_50_99_100": np.round(
                np.quantile(spacing[model], [0.5, 0.99, 1]), 4
            ).tolist(),
        }
        snapped = n[n[:, 1] == 0, 0]
        if snapped.size:
            row["snapping_runs"] = int(np.sum(c == 0))
            row["snapping_noisy_quantiles_50_90_95_99_100"] = np.round(
                np.quantile(snapped, [0.5, 0.9, 0.95, 0.99, 1]), 4
            ).tolist()
        out[model] = row
        print(json.dumps({"model": model, **row}), flush=True)


if __name__ == "__main__":
    main()
