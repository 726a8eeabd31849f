"""Do the synthetic lab's measurement noise and gains move the curve features? DEM curves of the
library's store, features with and without add_noise (Noise() defaults), per model."""

from collections import defaultdict

import numpy as np

from cohesion_sa.gap.features import FEATURES, curve_features
from cohesion_sa.gap.synth import Noise, add_noise
from cohesion_sa.store import open_store

st = open_store("runs/gap_library")
keys = st.keys()
rng = np.random.default_rng(5)
by = defaultdict(list)
recs = st.records(keys, curve=False)
for rec in recs:
    if rec.status != "ok":
        continue
    d = rec.to_dict() if hasattr(rec, "to_dict") else rec.__dict__
    p = d.get("params") or {}
    model = next(
        (
            e
            for e, n in [
                ("weibull", "weibull_cov"),
                ("weak_plane", "plane_reduction"),
                ("compliance", "compliance"),
                ("viscosity", "bond_damping"),
                ("residual", "residual_fraction"),
            ]
            if n in p
        ),
        "baseline",
    )
    if len(by[model]) >= 60:
        continue
    c = st.curve(rec.key)
    if c is None:
        continue
    f0 = curve_features(c)[:6]
    diffs = [curve_features(add_noise(c, Noise(), rng))[:6] - f0 for _ in range(4)]
    by[model].append(np.mean(diffs, axis=0))
for m, rows in by.items():
    a = np.array(rows)
    print(
        m,
        len(rows),
        "mean shift",
        dict(zip(FEATURES[:6], np.round(np.nanmean(a, axis=0), 4), strict=True)),
        "sd",
        dict(zip(FEATURES[:6], np.round(np.nanstd(a, axis=0), 4), strict=True)),
    )
