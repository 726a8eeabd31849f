"""What the blind check's labs can show at all: an oracle two-sample test per case (issue #6).

The diagnosis must first see a gap before it can name an effect (top-1) or call it
"unexplained" (the removal score): a lab whose effect leaves no gap the data can show is a
miss for both scores whatever the decision rules are. This study bounds that share with the
DEM itself, not with the emulators (blind_check's ``predicted_power`` is the emulators' belief):
for each case of a finished blind set it runs the **baseline at the case's true parameters** on
``m`` packings of the blind pool that the lab's specimens did not use, through the same
synthetic rig (:func:`cohesion_sa.gap.synth.synth_case`, effect ``none``: the same noise model,
its own noise stream), and compares the lab's K replicates with those m specimens on the
diagnosis' features (:func:`cohesion_sa.gap.features.feature_matrix`, fracture offsets
included) by an exact permutation test (:func:`oracle_p_value`).

The oracle knows what no diagnosis knows -- the true parameters -- and needs no emulator, so it
is an upper bound on what a test on these features can detect: the diagnosis must also
calibrate the baseline to the lab, and a calibration absorbs part of any gap. Read per case:
``oracle_p < alpha`` (alpha = 0.01, the diagnosis' gap level) where the effect is visible to
such a test. The summary line gives the oracle's detection rate by effect, the bound it sets on
top-1 and on "unexplained when removed" (each at most the share of in-library labs whose gap
can be seen: a lab the oracle passes is, for a test on these features, as the baseline would
make it), and its rejection rate on the effect-free labs (the test's level, ~alpha if it is
exact; a check of the study itself).

Two more bounds per in-library case, from paired DEM runs of the effect on the oracle's
packings (same rig noise): the **Neyman-Pearson power** of the most powerful test of the
baseline against this effect at this magnitude, both known (:func:`neyman_pearson`: the bound
for any test or rule on these features), and the same for the part of the effect's shift that
a recalibration of the baseline cannot take up (:func:`calibrated_neyman_pearson`, the library
baseline's derivatives at the true point): the gap that is left to find. Their sums over the
cases are the expected numbers of labs such tests would see.

    python studies/detectability_oracle.py SET_DIR [SET_DIR ...] [--specimens 20]
        [--alpha 0.01] [--permutations 4000] [--workers 2] [--out FILE.jsonl]
        [--library runs/gap_library/library_quick.joblib | none] [--plot FILE.png]

SET_DIR: a blind set's output folder (``specs.json``, ``cases/``, ``cases.csv``, and the
packing pool the set used: seeds 1000 .. 1000 + P - 1 from its ``scores.json``). One JSON line
per case (to stdout and ``--out``, reused when the study is run again), then a summary line.
"""

from __future__ import annotations

import argparse
import json
import sys
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

from cohesion_sa.gap.directed import baseline_jacobian, recalibration_metric
from cohesion_sa.gap.features import FEATURES, SD_FLOOR, feature_matrix

POOL_BASE = 1000  # blind_check's pool seeds start here
ORACLE_NOISE_OFFSET = 7_000_000
"""Added to a case's seed for the oracle's noise stream, so that no oracle specimen shares a
noise draw with a lab replicate."""


def _statistics(X: np.ndarray, k: int, floor_sq: np.ndarray) -> tuple[float, float]:
    """(Hotelling-type T², diagonal chi-square-type sum) of the first ``k`` rows of X (the lab)
    against the rest (the oracle's runs). Both standardise by the pooled within-group
    covariance plus ``floor_sq`` on its diagonal (the columns' smallest admitted variances: a
    feature on which every record agrees would otherwise divide by zero); T² takes the full
    covariance (correlated features counted once), the diagonal sum each feature on its own
    (robust where the covariance is poorly estimated)."""
    a, b = X[:k], X[k:]
    m = len(b)
    diff = a.mean(axis=0) - b.mean(axis=0)
    ra, rb = a - a.mean(axis=0), b - b.mean(axis=0)
    S = (ra.T @ ra + rb.T @ rb) / (k + m - 2)
    S = S + np.diag(floor_sq)
    scale = 1.0 / k + 1.0 / m
    t2 = float(diff @ np.linalg.solve(S * scale, diff))
    diag = float(np.sum(diff ** 2 / (np.diag(S) * scale)))
    return t2, diag


def oracle_p_value(lab: np.ndarray, model: np.ndarray, *, permutations: int = 4000,
                   seed: int = 0, floor: np.ndarray | None = None) -> dict:
    """Exact permutation test of "the lab's rows and the model's rows come from one
    distribution" on the columns finite in every row of both.

    Two statistics (:func:`_statistics`) are combined by their smaller permutation p-value,
    and that minimum is itself referred to its permutation distribution, so the returned p is
    exact at any level (no multiple-test inflation). ``floor``: the columns' smallest admitted
    standard deviations (default :data:`SD_FLOOR` of the features used). Returns ``p``, the two
    statistics' own p-values and the columns used.
    """
    lab = np.asarray(lab, dtype=float)
    model = np.asarray(model, dtype=float)
    if lab.ndim != 2 or model.ndim != 2 or lab.shape[1] != model.shape[1]:
        raise ValueError(f"lab {lab.shape} and model {model.shape}: need two 2-D arrays with "
                         "the same number of columns")
    k, m = len(lab), len(model)
    if k < 2 or m < 2:
        raise ValueError(f"lab has {k} rows and model {m}; the test needs at least 2 each")
    if not (isinstance(permutations, int) and permutations >= 99):
        raise ValueError(f"permutations = {permutations!r}; allowed: an integer >= 99")
    X = np.vstack([lab, model])
    cols = np.all(np.isfinite(X), axis=0)
    if not cols.any():
        raise ValueError("no column is finite in every row")
    X = X[:, cols]
    fl = SD_FLOOR[: len(cols)] if floor is None else np.asarray(floor, float)
    if fl.shape != cols.shape or not np.all(fl > 0):
        raise ValueError(f"floor has shape {fl.shape}; need {cols.shape}, every value > 0")
    floor_sq = fl[cols] ** 2
    rng = np.random.default_rng(seed)
    stats = np.empty((permutations + 1, 2))
    stats[0] = _statistics(X, k, floor_sq)
    for r in range(1, permutations + 1):
        stats[r] = _statistics(X[rng.permutation(k + m)], k, floor_sq)
    # each permutation's p-value under each statistic (the observed arrangement included)
    ranks = np.empty_like(stats)
    for c in range(2):
        order = np.sort(stats[:, c])
        ranks[:, c] = (len(order) - np.searchsorted(order, stats[:, c], side="left")) / len(order)
    p_min = ranks.min(axis=1)
    p = float(np.mean(p_min <= p_min[0]))
    return {"p": p, "p_hotelling": float(ranks[0, 0]), "p_diagonal": float(ranks[0, 1]),
            "columns": int(cols.sum())}


def _paired_power(baseline, effect, k, alpha, jacobian=None, floor=None, lab=None):
    """(lam, plug-in delta' A delta, the lab's p or None) of the Neyman-Pearson test of
    :func:`neyman_pearson` (``jacobian`` None) or :func:`calibrated_neyman_pearson`."""
    from scipy.stats import norm

    B = np.asarray(baseline, dtype=float)
    E = np.asarray(effect, dtype=float)
    if B.shape != E.shape or B.ndim != 2:
        raise ValueError(f"baseline {B.shape} and effect {E.shape}: need two (m, p) arrays "
                         "of one shape (the same packings)")
    m = len(B)
    cols = np.all(np.isfinite(B), axis=0) & np.all(np.isfinite(E), axis=0)
    q = int(cols.sum())
    if m < q + 3:
        raise ValueError(f"{m} specimens for {q} features: need at least {q + 3}")
    fl = SD_FLOOR[: B.shape[1]] if floor is None else np.asarray(floor, float)
    B, E = B[:, cols], E[:, cols]
    S = np.cov(B, rowvar=False) + np.diag(fl[cols] ** 2)
    J = np.zeros((q, 0)) if jacobian is None else np.asarray(jacobian, float)[cols]
    A = recalibration_metric(S, J)
    diff = E - B
    delta = diff.mean(axis=0)
    raw = float(delta @ A @ delta)
    D = np.cov(diff, rowvar=False)
    lam = max(0.0, k * (m - q - 2) / (m - 1) * (raw - float(np.trace(A @ D)) / m))
    lab_p = None
    if lab is not None:
        L = np.asarray(lab, dtype=float)[:, cols]
        if np.all(np.isfinite(L)):
            r = L.mean(axis=0) - B.mean(axis=0)
            scale = np.sqrt(max(raw, 1e-300) * (1.0 / len(L) + 1.0 / m))
            lab_p = float(norm.sf(float(r @ A @ delta) / scale))
    return lam, raw, lab_p


def _power(lam: float, alpha: float) -> float:
    from scipy.stats import norm

    return float(norm.cdf(np.sqrt(lam) - norm.ppf(1.0 - alpha)))


def neyman_pearson(baseline: np.ndarray, effect: np.ndarray, k: int, alpha: float,
                   floor: np.ndarray | None = None) -> dict:
    """The power of the most powerful test of "no effect" against "this effect at this
    magnitude", both models known, on the mean features of ``k`` lab replicates (Gaussian
    features with the baseline's covariance): Phi(sqrt(lam) - z_(1 - alpha)), lam = k
    delta' Sigma^-1 delta. ``baseline`` and ``effect``: (m, p) features of the two models on the
    same m packings through the same rig noise (paired), so delta is estimated from the
    specimens' differences; Sigma from the baseline's rows plus ``floor`` squared on its
    diagonal (default :data:`SD_FLOOR`).

    lam is estimated without the two biases of plugging in estimates: delta' S^-1 delta
    overstates it by tr(S^-1 D)/m (D the differences' covariance: the noise in delta) and
    S^-1 overstates Sigma^-1 by (m - 1)/(m - q - 2) (q columns; the Wishart mean), so
    lam = k (m - q - 2)/(m - 1) (delta' S^-1 delta - tr(S^-1 D)/m), floored at 0. The
    Gaussian, known-covariance premise is the generous side: no test on these features, and
    no diagnosis (which must also calibrate the baseline and does not know the effect),
    detects more often in expectation."""
    lam, raw, _ = _paired_power(baseline, effect, k, alpha, floor=floor)
    return {"np_lambda": lam, "np_power": _power(lam, alpha), "np_lambda_plugin": k * raw}


def calibrated_neyman_pearson(baseline: np.ndarray, effect: np.ndarray, k: int, alpha: float,
                              jacobian: np.ndarray, floor: np.ndarray | None = None,
                              lab: np.ndarray | None = None) -> dict:
    """:func:`neyman_pearson` for the part of the effect's shift that no recalibration of the
    baseline can take up: delta's component orthogonal (in the Sigma^-1 metric) to the columns
    of ``jacobian`` (the baseline's feature derivatives by its parameters, local-linear), i.e.
    the gap that is left once the baseline is fitted to the lab -- what the diagnosis is asked
    to find. lam = k (delta' A delta - tr(A D)/m) (m - q - 2)/(m - 1) with A
    (:func:`cohesion_sa.gap.directed.recalibration_metric`) = Sigma^-1 - Sigma^-1 J (J'
    Sigma^-1 J)^-1 J' Sigma^-1; still generous (the models and the covariance known, the
    calibration's own noise ignored).

    With ``lab`` (its k rows of features) also the one-sided p-value of that test on this lab:
    z = (lab mean - baseline mean)' A delta / sqrt(delta' A delta (1/k + 1/m)), blind to any
    shift a recalibration makes (A J = 0), so the true parameters need not be known to first
    order -- what the best test aimed at this effect says of this lab's replicates."""
    lam, _, lab_p = _paired_power(baseline, effect, k, alpha, jacobian, floor, lab)
    out = {"np_cal_lambda": lam, "np_cal_power": _power(lam, alpha)}
    if lab is not None:
        out["np_cal_lab_p"] = lab_p
    return out


def oracle_runs(label: dict, effect: str, lab_seeds, pool: int, specimens: int,
                runner=None, base: int = POOL_BASE) -> np.ndarray:
    """Features (m, p) of the model -- the baseline (``effect`` "none") or the label's effect at
    its magnitude and settings -- at the label's parameters on ``specimens`` packings of the
    pool that the lab did not use (the lowest seeds first), through the synthetic rig with the
    oracle's noise stream (one stream for both models: their specimens are paired); the pool's
    seeds ``base`` .. ``base + pool - 1`` (the set's ``specimen_base``)."""
    from cohesion_sa.gap.synth import Noise, synth_case

    free = [s for s in range(base, base + pool) if s not in set(lab_seeds)]
    if len(free) < specimens:
        raise ValueError(f"specimens = {specimens}: the pool of {pool} leaves only {len(free)} "
                         "packings the lab did not use")
    if effect == "none":
        magnitude, settings = 0.0, None
    else:
        magnitude = label["magnitude"]
        settings = {k: v for k, v in (label.get("effect_settings") or {}).items()
                    if k not in ("effect", label.get("parameter"))}
    case = synth_case(effect, magnitude, replicates=specimens,
                      seed=int(label["seed"]) + ORACLE_NOISE_OFFSET, config=label["config"],
                      params=label["params"], noise=Noise(**label["noise"]),
                      settings=settings, runner=runner, packing_seeds=free[:specimens])
    names = list(case.curves)
    fr = None if case.fractures is None else [case.fractures[n] for n in names]
    return feature_matrix([case.curves[n] for n in names], fr)


def _rounded(a: np.ndarray) -> list:
    return [[None if not np.isfinite(v) else round(float(v), 5) for v in row] for row in a]


def _add_evidence(row: dict, set_dir: Path | None) -> None:
    """The diagnosis' own view of the lab (full library), where its JSON is on disk: the
    baseline's emulated misfit p and the true effect's evidence p (its likelihood ratio's)."""
    if set_dir is None:
        return
    path = set_dir / "diagnoses" / f"{row['case']}_full" / "diagnosis.json"
    if not path.is_file():
        return
    d = json.loads(path.read_text())
    row["baseline_p"] = d.get("baseline", {}).get("p_value")
    for c in d.get("candidates", []):
        if c.get("name") == row["effect"]:
            row["evidence_p_true"] = c.get("evidence_p")


def _lab_features(set_dir: Path, name: str) -> np.ndarray:
    """(k, p) features of a blind set's lab file (curves and fracture offsets)."""
    from cohesion_sa.gap.synth import read_lab

    curves, fractures = read_lab(Path(set_dir) / "cases" / f"{name}.csv")
    reps = list(curves)
    return feature_matrix([curves[r] for r in reps],
                          None if fractures is None else [fractures[r] for r in reps])


def _case_job(job):
    set_dir, name, specimens, pool, permutations, alpha, *rest = job
    base = rest[0] if rest else POOL_BASE
    from cohesion_sa.gap.synth import DEMRunner

    label = json.loads((Path(set_dir) / "cases" / f"{name}.json").read_text())
    lab = _lab_features(Path(set_dir), name)
    reps = range(len(lab))
    runner = DEMRunner(keep=specimens)  # the effect's runs reuse the baseline's prepared samples
    model = oracle_runs(label, "none", label["packing_seeds"], pool, specimens, runner, base)
    test = oracle_p_value(lab, model, permutations=permutations, seed=int(label["seed"]))
    shift = (lab.mean(axis=0) - np.nanmean(model, axis=0)) / np.maximum(
        np.nanstd(model, axis=0, ddof=1), SD_FLOOR)
    row = {"set": Path(set_dir).name, "case": name, "effect": label["effect"],
           "magnitude": label["magnitude"], "replicates": len(reps), "specimens": specimens,
           "oracle_p": test["p"], "oracle_p_hotelling": test["p_hotelling"],
           "oracle_p_diagonal": test["p_diagonal"], "columns": test["columns"],
           "visible": bool(test["p"] < alpha),
           "shift_sd": {f: (None if not np.isfinite(v) else round(float(v), 3))
                        for f, v in zip(FEATURES, shift, strict=True)},
           "baseline_features": _rounded(model)}
    if label["effect"] != "none":
        ext = oracle_runs(label, label["effect"], label["packing_seeds"], pool, specimens,
                          runner, base)
        row.update(neyman_pearson(model, ext, len(reps), alpha))
        row["effect_features"] = _rounded(ext)
    return row


def _verdicts(set_dir: Path) -> dict:
    """(case, variant) -> (verdict, best, predicted power) from the set's cases.csv."""
    import pandas as pd

    path = set_dir / "cases.csv"
    if not path.is_file():
        return {}
    d = pd.read_csv(path)
    power = d["predicted_power"] if "predicted_power" in d else pd.Series(np.nan, d.index)
    return {(r.case, r.variant): (r.verdict, None if pd.isna(r.best) else r.best,
                                  None if pd.isna(w) else float(w))
            for r, w in zip(d.itertuples(), power, strict=True)}


def summary(rows: list[dict], alpha: float) -> dict:
    """The oracle's detection rate by effect and the bounds it sets (see the module text);
    with the diagnosis' verdicts where the rows carry them."""
    free = [r for r in rows if r["effect"] == "none"]
    inlib = [r for r in rows if r["effect"] != "none"]
    by_effect = {}
    for e in sorted({r["effect"] for r in inlib}):
        rs = [r for r in inlib if r["effect"] == e]
        by_effect[e] = {"cases": len(rs), "visible": int(sum(r["visible"] for r in rs)),
                        "median_oracle_p": float(np.median([r["oracle_p"] for r in rs]))}
        for key in ("np_power", "np_cal_power"):
            if all(key in r for r in rs):
                by_effect[e][f"{key}_sum"] = float(sum(r[key] for r in rs))
    out = {"summary": "detectability_oracle", "alpha": alpha, "cases": len(rows),
           "in_library": len(inlib), "effect_free": len(free), "by_effect": by_effect}
    if inlib:
        share = float(np.mean([r["visible"] for r in inlib]))
        out["visible_share"] = share
        out["top1_bound"] = share
        out["unexplained_when_removed_bound"] = share
        if all("np_power" in r for r in inlib):
            # the most powerful test's expected detection share: the bound for any rule
            out["np_expected_visible_share"] = float(np.mean([r["np_power"] for r in inlib]))
        if all("np_cal_power" in r for r in inlib):
            # the same for the gap left after the baseline's recalibration
            out["np_cal_expected_visible_share"] = float(np.mean([r["np_cal_power"]
                                                                  for r in inlib]))
    if free:
        out["oracle_rejects_effect_free"] = float(np.mean([r["visible"] for r in free]))
    seen = [r for r in inlib if r.get("np_cal_lab_p") is not None]
    if seen:
        out["np_cal_lab_sees"] = int(sum(r["np_cal_lab_p"] < alpha for r in seen))
        out["np_cal_lab_judged"] = len(seen)
        for e, b in by_effect.items():
            rs = [r for r in seen if r["effect"] == e]
            b["np_cal_lab_sees"] = int(sum(r["np_cal_lab_p"] < alpha for r in rs))
    judged = [r for r in inlib if "verdict_full" in r]
    if judged:
        def right(r):
            return r["verdict_full"] == "explained" and r["best_full"] == r["effect"]

        def removed(r):
            return r.get("verdict_removed") == "unexplained"

        def split(test):
            yes = [r for r in judged if test(r)]
            no = [r for r in judged if not test(r)]
            return {"cases": [len(yes), len(no)],
                    "top1": [None if not g else float(np.mean([right(r) for r in g]))
                             for g in (yes, no)],
                    "unexplained_when_removed": [
                        None if not g else float(np.mean([removed(r) for r in g]))
                        for g in (yes, no)]}
        # each split: [labs the test sees, labs it does not]
        out["diagnosis"] = {
            "top1": float(np.mean([right(r) for r in judged])),
            "unexplained_when_removed": float(np.mean([removed(r) for r in judged])),
            "by_oracle_permutation_test": split(lambda r: r["visible"])}
        if all(r.get("np_cal_lab_p") is not None for r in judged):
            out["diagnosis"]["by_best_test_on_the_lab"] = split(
                lambda r: r["np_cal_lab_p"] < alpha)
    return out


DEFAULT_LIBRARY = Path("runs/gap_library/library_quick.joblib")


def plot(rows: list[dict], path: Path, alpha: float) -> None:
    """One panel per effect: each in-library lab's bound (the calibrated Neyman-Pearson power,
    or the plain one where the calibrated is missing) against its magnitude, marked by what the
    diagnosis answered (right / wrong name / no gap or unexplained) and by the oracle
    permutation test (filled: it saw the lab's gap)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    inlib = [r for r in rows if r["effect"] != "none"]
    effects = sorted({r["effect"] for r in inlib})
    fig, axes = plt.subplots(1, len(effects), figsize=(3.2 * len(effects), 3.4), sharey=True,
                             squeeze=False)
    styles = {"right": ("tab:green", "o"), "wrong": ("tab:red", "X"),
              "missed": ("tab:grey", "s"), "unknown": ("k", ".")}
    for ax, e in zip(axes[0], effects, strict=True):
        for r in (r for r in inlib if r["effect"] == e):
            v = r.get("verdict_full")
            kind = ("unknown" if v is None else "right" if v == "explained"
                    and r.get("best_full") == e else "wrong" if v == "explained" else "missed")
            color, marker = styles[kind]
            y = r.get("np_cal_power", r.get("np_power", np.nan))
            ax.scatter(r["magnitude"], y, c=color if r["visible"] else "none",
                       edgecolors=color, marker=marker, s=36)
        ax.axhline(0.9, ls=":", c="k", lw=0.8)
        ax.set_title(e)
        ax.set_xlabel("magnitude")
        ax.set_ylim(-0.03, 1.03)
    axes[0][0].set_ylabel(f"best test's power at {alpha:g}\n(the gap after recalibration)")
    handles = [plt.Line2D([], [], ls="", marker=m, c=c, label=k)
               for k, (c, m) in styles.items() if k != "unknown"]
    handles.append(plt.Line2D([], [], ls="", marker="o", mfc="none", mec="k",
                              label="hollow: oracle test saw no gap"))
    fig.legend(handles=handles, loc="lower center", ncol=4, frameon=False)
    fig.tight_layout(rect=(0, 0.1, 1, 1))
    fig.savefig(path, dpi=120)
    plt.close(fig)


def _add_calibrated(rows: list[dict], set_dirs: dict, library: Path, alpha: float) -> None:
    """:func:`calibrated_neyman_pearson` of every in-library row, from its stored features and
    the library baseline's derivatives at the case's true parameters."""
    from cohesion_sa.gap.pipeline import EmulatorLibrary

    if not library.is_file():
        raise SystemExit(f"--library {library}: no such file (build the library, or pass "
                         "--library none)")
    baseline = EmulatorLibrary.load(library).baseline
    for r in rows:
        if r["effect"] == "none" or "effect_features" not in r or r["set"] not in set_dirs:
            continue
        label = json.loads((set_dirs[r["set"]] / "cases" / f"{r['case']}.json").read_text())
        J = baseline_jacobian(baseline, label["params"])
        B = np.array(r["baseline_features"], dtype=float)
        E = np.array(r["effect_features"], dtype=float)
        r.update(calibrated_neyman_pearson(B, E, r["replicates"], alpha, J,
                                           lab=_lab_features(set_dirs[r["set"]], r["case"])))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("sets", nargs="+", type=Path)
    ap.add_argument("--specimens", type=int, default=20)
    ap.add_argument("--alpha", type=float, default=0.01)
    ap.add_argument("--permutations", type=int, default=4000)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--effect-free", type=int, default=None,
                    help="at most this many effect-free cases a set (default: all)")
    ap.add_argument("--out", type=Path, default=None)
    ap.add_argument("--plot", type=Path, default=None, help="PNG of the bounds by case")
    ap.add_argument("--library", type=Path, default=DEFAULT_LIBRARY,
                    help="the emulator library whose baseline gives the recalibration's "
                         "directions (calibrated_neyman_pearson); 'none': leave it out")
    a = ap.parse_args(argv)
    if not 0.0 < a.alpha < 1.0:
        ap.error(f"--alpha = {a.alpha}; allowed: a number in (0, 1)")
    if a.specimens < 2:
        ap.error(f"--specimens = {a.specimens}; allowed: an integer >= 2")
    done = {}
    if a.out is not None and a.out.is_file():
        for line in a.out.read_text().splitlines():
            r = json.loads(line)
            if "case" in r and r.get("specimens") == a.specimens:
                done[(r["set"], r["case"])] = r
    jobs, verdicts = [], {}
    for s in a.sets:
        specs = json.loads((s / "specs.json").read_text())
        scores = json.loads((s / "scores.json").read_text())
        pool = int(scores.get("packing_pool") or 0)
        base = int(scores.get("specimen_base") or POOL_BASE)
        if pool <= 0:
            raise SystemExit(f"{s}: the set used no packing pool; the oracle draws its "
                             "packings from one")
        verdicts[s.name] = _verdicts(s)
        n_free = 0
        for spec in specs:
            if spec["effect"] == "none":
                n_free += 1
                if a.effect_free is not None and n_free > a.effect_free:
                    continue
            if (s.name, spec["name"]) not in done:
                jobs.append((str(s), spec["name"], a.specimens, pool, a.permutations, a.alpha,
                             base))
    rows = list(done.values())
    sink = a.out.open("a") if a.out is not None else None
    try:
        with ProcessPoolExecutor(max_workers=a.workers) as ex:
            for row in ex.map(_case_job, jobs):
                print(json.dumps(row), flush=True)
                if sink is not None:
                    sink.write(json.dumps(row) + "\n")
                    sink.flush()
                rows.append(row)
    finally:
        if sink is not None:
            sink.close()
    set_dirs = {s.name: s for s in a.sets}
    if str(a.library) != "none":
        _add_calibrated(rows, set_dirs, a.library, a.alpha)
    for r in rows:
        _add_evidence(r, set_dirs.get(r["set"]))
        v = verdicts.get(r["set"], {})
        if (r["case"], "full") in v:
            r["verdict_full"], r["best_full"], r["predicted_power"] = v[(r["case"], "full")]
        if (r["case"], "removed") in v:
            r["verdict_removed"], r["best_removed"], _ = v[(r["case"], "removed")]
    if a.plot is not None:
        plot(rows, a.plot, a.alpha)
    print(json.dumps(summary(rows, a.alpha)))
    return 0


if __name__ == "__main__":
    sys.exit(main())
