"""A closed-form test model with three responses and a curve, shared by the curve-surrogate
and query tests."""

import numpy as np

from cohesion_sa.space import Parameter, ParameterSpace

# A closed-form test model with three responses and a curve (no physics; exact answers):
# F(u) = F_max · (u/u_p) · exp(1 − u/u_p), u ∈ [0, 3 u_p]: peak F_max at u_p = F_max / k (mm),
# initial slope e·k. F_max = 0.02 S (1 + 0.1 (log10 K − 9)), k = 0.5 E + 0.1 √S, energy F_max²/k.

SPACE = ParameterSpace((Parameter("E", 10, 50, "MPa"),
                        Parameter("K", 1e8, 1e10, "N/m^3", scale="log10"),
                        Parameter("S", 100, 1000, "kPa")))


def responses(X):
    E, lk, S = SPACE.to_design(X).T
    F = 0.02 * S * (1 + 0.1 * (lk - 9))
    k = 0.5 * E + 0.1 * np.sqrt(S)
    return {"F_max": F, "stiffness": k, "energy": F**2 / k}


def curves(X, n=80):
    out = []
    r = responses(X)
    for F, k in zip(r["F_max"], r["stiffness"], strict=True):
        up = F / k
        u = np.linspace(0, 3 * up, n)
        out.append(np.column_stack([u, F * (u / up) * np.exp(1 - u / up)]))
    return out
