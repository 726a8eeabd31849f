"""Session 32: why the directed test's weights stay on the pooled covariance's diagonal
(cohesion_sa.gap.directed.SHRINK = 1). Synthetic labs under "no gap" at the diagnosis' sizes
(12 correlated unit features, a baseline and five candidates on the same 20 packings -- the
candidates' runs the baseline's own plus their shift and a little scatter, as paired DEM runs
are -- 5 lab replicates, 3 recalibration directions): z's sd and its tail past the Bonferroni
point 3.27, with weights from the diagonal (SHRINK 1) and from the full pooled covariance
(SHRINK 0). Paired runs make the pooled covariance little more than the baseline's own 19
degrees of freedom, so its inverse overweights its smallest directions and the variance of the
weighted sum, read from the same runs, falls short: sd 1.89 and 4 % past 3.27, against 1.13 and
0.27 % with the diagonal (t(19): 1.06 and 0.20 %). On session 30's real replay (ten packings,
weight_variants.txt) the full covariance's null sd was only 1.04 and its right candidate's mean z
2.67 -> 3.00, but a statistic whose level rests on how unpaired the effects' runs happen to be
is not taken.

    python docs/results/blind_check_s32/weight_null_sim.py
"""

from __future__ import annotations

import numpy as np
from scipy.stats import t as student_t

from cohesion_sa.gap import directed as dt

P, M, K = 12, 20, 5
LABS = 600


def main():
    rng = np.random.default_rng(1)
    mix = rng.standard_normal((P, P)) * 0.3 + np.eye(P)
    mix[1] += 2 * mix[0]
    mix[4] += 1.5 * mix[3]
    cov = mix @ mix.T
    sd = np.sqrt(np.diag(cov))
    chol = np.linalg.cholesky(cov / np.outer(sd, sd))
    jac = rng.standard_normal((P, 3))
    dirs = {c: rng.standard_normal(P) * 0.5 for c in "abcde"}
    floor = np.full(P, 1e-6)

    def draw(n):
        return rng.standard_normal((n, P)) @ chol.T

    null = {1.0: [], 0.0: []}
    power = {1.0: [], 0.0: []}
    for _ in range(LABS):
        B = draw(M)
        E = {c: B + 0.6 * d + 0.1 * draw(M) for c, d in dirs.items()}
        free, moved = draw(K), draw(K) + 1.5 * dirs["a"]
        for shrink in null:
            dt.SHRINK = shrink
            null[shrink] += list(dt.directed_z(free, B, E, jac, floor).values())
            power[shrink].append(dt.directed_z(moved, B, E, jac, floor)["a"])
    for shrink, z in null.items():
        z = np.array(z)
        print({"shrink": shrink, "null_sd": round(float(z.std()), 3),
               "null_mean": round(float(z.mean()), 3),
               "past_3.27": round(float((z > 3.27).mean()), 4),
               "moved_lab_z_mean": round(float(np.mean(power[shrink])), 3)})
    print({"t19_sd": round(float(np.sqrt(19 / 17)), 3),
           "t19_past_3.27": round(float(student_t.sf(3.27, 19)), 4)})


if __name__ == "__main__":
    main()
