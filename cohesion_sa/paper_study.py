"""The paper's study, end to end: the Table 1 factorial, surrogates, Sobol indices, the report.

Stages (each hands the next an explicit object):

1. **runs** — the main design (by default the 3⁵ factorial at Table 1's levels) and a held-out
   Latin hypercube, executed into the run store (:func:`cohesion_sa.execution.run_design`;
   finished runs are reused, so an interrupted study resumes where it stopped);
2. **polynomials** — the paper's forms and a full quadratic in log space, fitted by OLS on the
   factorial runs, with ANOVA effects and the comparison with the paper's effect ranking;
3. **surrogates** — one GP per response (log response: all three are positive and vary over
   decades), fitted on the main design's runs and validated on the held-out runs;
4. **sensitivity** — Sobol first/total indices from the GPs with their posterior uncertainty
   (Marrel et al. 2009); optionally also directly from a DEM Saltelli design, side by side;
5. **report** — a self-contained HTML page, the surrogates (for ``cohesion-sa predict`` and
   ``estimate``), and a JSON summary.
"""

from __future__ import annotations

import json
import time
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd

from . import designs
from .designs import Design
from .execution import run_design
from .space import ParameterSpace, paper_space

RESPONSES = ("F_max", "energy", "stiffness")


@dataclass(frozen=True)
class StudyPlan:
    """What a sensitivity study runs and analyses.

    Attributes
    ----------
    model : Model
    space : ParameterSpace
    design : Design
        The main design (factorial for the paper's polynomials; any design trains the GPs).
    training : Design or None
        Space-filling runs added to the main design's for fitting the GPs. A factorial alone is a
        poor GP design: with three levels per parameter the length scales are not identified
        (a GP fitted on the 243 factorial runs alone predicted held-out F_max with R² 0.3).
    validation : Design or None
        Held-out runs for surrogate validation (never used in fitting).
    saltelli : Design or None
        A DEM Saltelli design for the direct Sobol estimate beside the GP route.
    responses : tuple of str
    seeds : int or sequence of int
        Packing seed(s) for every run (common random numbers).
    gp_sobol_N : int
        Base samples of the Saltelli set evaluated on the GP posterior.
    gp_draws : int
        GP posterior draws carried into the index intervals.
    y_transform : {"log", "boxcox"}
        The GPs' fitted scale: the log of every response, or a Box–Cox exponent per response
        picked by cross-validation on the training runs (response-scale RMSE,
        :func:`cohesion_sa.surrogates.select_boxcox_lambda`; about a minute per response).
    intervals : {"cv", "gaussian"}
        The GPs' predictive intervals: calibrated by 3 × 5-fold cross-validation on the
        training runs (conformal quantiles of the standardised residuals; DEM responses have
        heavier tails than a Gaussian: on 3,584 held-out quick runs the Gaussian 95 % intervals
        covered 91.2 / 90.0 / 93.8 % of F_max / energy / stiffness, the calibrated ones 95.0 /
        94.3 / 96.3 %), or Gaussian on the fitted scale. "cv" needs at least 20 runs to fit on
        (the study refuses fewer before running any).
    """

    model: object
    space: ParameterSpace
    design: Design
    training: Design | None = None
    validation: Design | None = None
    saltelli: Design | None = None
    responses: tuple[str, ...] = RESPONSES
    seeds: object = 0
    gp_sobol_N: int = 1024
    gp_draws: int = 64
    y_transform: str = "log"
    intervals: str = "cv"
    title: str = "Sensitivity of the bonded-particle tensile test"
    extra_notes: tuple[str, ...] = field(default_factory=tuple)


def quick_plan(config: str = "quick", *, seed: int = 0, n_training: int = 48,
               n_validation: int = 24) -> StudyPlan:
    """The main job's plan on the given DEM configuration: the factorial, a training LHS for the
    GPs and a held-out LHS."""
    from .dem_model import TensileModel

    space = paper_space()
    return StudyPlan(
        model=TensileModel(config=config),
        space=space,
        design=designs.factorial(space),
        training=designs.lhs(space, n_training, seed=seed + 2),
        validation=designs.lhs(space, n_validation, seed=seed + 1),
        seeds=seed,
    )


ANALYSES_KEYS = ("responses", "training", "validation", "saltelli", "gp_sobol_N", "gp_draws",
                 "anova", "sobol", "y_transform", "intervals")
Y_TRANSFORMS = ("log", "boxcox")


def _lhs_option(study, a: Mapping, key: str, size: int, seed: int) -> Design | None:
    val = a.get(key, {"size": size, "seed": seed})
    if not isinstance(val, Mapping):
        raise ValueError(f"{study.path}: [analyses].{key} must be a table like "
                         f"{{size = {size}, seed = {seed}}}, got {val!r}")
    n = int(val.get("size", size))
    return designs.lhs(study.space, n, seed=int(val.get("seed", seed))) if n > 0 else None


def plan_from_study(study, *, default_training: int = 48,
                    default_validation: int = 24) -> StudyPlan:
    """A plan from a loaded study file (:func:`cohesion_sa.study.load_study`).

    ``[analyses]`` keys: ``responses`` (list; default the model's), ``training`` and
    ``validation`` ({size, seed}: Latin hypercubes; size 0 for none), ``saltelli`` ({N, seed}: a
    direct Sobol design beside the main one), ``gp_sobol_N``, ``gp_draws``, ``y_transform``
    ("log" or "boxcox"), ``intervals`` ("cv" or "gaussian", see :class:`StudyPlan`). A main
    design of scheme ``saltelli`` gets direct Sobol indices too.
    """
    a = dict(study.analyses)
    if "sobol" in a and "responses" not in a:  # [analyses] sobol = {responses = [...]}
        a["responses"] = list(a["sobol"].get("responses", study.model.response_names))
    a.setdefault("responses", list(study.model.response_names))
    unknown = sorted(set(a) - set(ANALYSES_KEYS))
    if unknown:
        raise ValueError(f"{study.path}: [analyses] has unknown key(s) {', '.join(unknown)}; "
                         f"allowed: {', '.join(ANALYSES_KEYS)}")
    training = _lhs_option(study, a, "training", default_training, 2)
    validation = _lhs_option(study, a, "validation", default_validation, 1)
    y_transform = a.get("y_transform", "log")
    if y_transform not in Y_TRANSFORMS:
        raise ValueError(f"{study.path}: [analyses].y_transform = {y_transform!r}; allowed: "
                         f"{', '.join(Y_TRANSFORMS)}")
    from .surrogates import INTERVALS

    intervals = a.get("intervals", "cv")
    if intervals not in INTERVALS:
        raise ValueError(f"{study.path}: [analyses].intervals = {intervals!r}; allowed: "
                         f"{', '.join(sorted(INTERVALS))}")
    sal = a.get("saltelli")
    saltelli = (designs.saltelli(study.space, int(sal["N"]), seed=int(sal.get("seed", 0)))
                if sal else None)
    return StudyPlan(
        model=study.model, space=study.space, design=study.design, training=training,
        validation=validation,
        saltelli=saltelli, responses=tuple(a.get("responses", RESPONSES)),
        seeds=study.run.seeds if len(study.run.seeds) > 1 else study.run.seeds[0],
        gp_sobol_N=int(a.get("gp_sobol_N", 1024)), gp_draws=int(a.get("gp_draws", 64)),
        y_transform=y_transform, intervals=intervals, title=study.description or study.name,
    )


def _scale_name(lam) -> str:
    return "identity" if lam is None else "log" if lam == 0.0 else f"boxcox {lam:g}"


def _transform_note(surrogates) -> str:
    """One line on the GPs' fitted scales (and how a Box–Cox exponent was chosen)."""
    line = "GP fitted scale: " + ", ".join(f"{r}: {_scale_name(m._lambda)}"
                                           for r, m in surrogates.models.items()) + "."
    sel = surrogates.meta.get("boxcox")
    if sel:
        any_sel = next(iter(sel.values()))
        line += (f" Exponents chosen from {', '.join(any_sel['cv_rmse'])} by "
                 f"{any_sel['repeats']}×{any_sel['folds']}-fold cross-validation of "
                 "response-scale RMSE on the training runs.")
    cal = surrogates.meta.get("intervals")
    if cal and all(c.get("multiplier_95") is not None for c in cal.values()):
        one = next(iter(cal.values()))
        line += (f" Predictive 95 % intervals calibrated by {one['repeats']}×{one['folds']}-fold "
                 "cross-validation on the training runs (conformal quantile of the standardised "
                 "residuals): mean ± q·sd on the fitted scale with q = "
                 + ", ".join(f"{c['multiplier_95']:.2f} ({r})" for r, c in cal.items())
                 + " in place of the Gaussian 1.96 (whose cross-validated coverage was "
                 + ", ".join(f"{c['cv_coverage_gaussian_95']:.1%} ({r})" for r, c in cal.items())
                 + ").")
    return line


def _ok_rows(frame: pd.DataFrame, design: Design, responses) -> tuple[np.ndarray, pd.DataFrame]:
    """Rows of ``frame`` that finished with finite responses, and their design points."""
    ok = frame["status"].eq("ok")
    for r in responses:
        ok &= np.isfinite(frame[r].to_numpy(dtype=float))
    good = frame[ok].sort_values(["point", "replicate"], kind="stable")
    return design.X[good["point"].to_numpy()], good


def run_study(plan: StudyPlan, store, out_dir, *, workers: int | None = None,
              backend: str = "local", progress: bool = True, address: str | None = None,
              seed: int = 0) -> dict:
    """Execute ``plan`` into ``store`` and write the report under ``out_dir``; returns a summary.

    Files written: ``report.html``, ``surrogates.pkl``, ``summary.json``, ``runs.parquet``,
    ``validation.parquet``, ``parity.png``.
    """
    from .polynomials import fit_full_quadratic, fit_paper_polynomial
    from .report import build_report
    from .sensitivity import compare_indices, sobol_direct, sobol_gp
    from .surrogates import SurrogateSet
    from .validation import parity_plot, validate_set, validation_table

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    run_opts = {"backend": backend, "workers": workers, "progress": progress}
    if address:
        run_opts["address"] = address

    stages: dict[str, float] = {}

    def lap(name: str, since: list = [t0]) -> None:  # noqa: B006 (a clock kept between calls)
        now = time.perf_counter()
        stages[name] = round(now - since[0], 2)
        since[0] = now

    # The GPs learn from the main design's runs too, except from a Saltelli design: that one is
    # for the direct estimator, and the GP route's point is to need a tenth of its runs (and a GP
    # on thousands of points costs minutes to fit).
    on_main = plan.design.scheme != "saltelli"
    if plan.intervals == "cv":  # refuse before any run, not after them all
        from .surrogates import MIN_CV_RUNS

        per_point = int(np.size(plan.seeds))
        planned = ((len(plan.design) if on_main else 0)
                   + (len(plan.training) if plan.training is not None else 0)) * per_point
        if planned < MIN_CV_RUNS:
            raise ValueError(f"the GPs would learn from {planned} runs; intervals = 'cv' needs "
                             f"at least {MIN_CV_RUNS} (more training runs, or [analyses] "
                             "intervals = \"gaussian\")")
    frame = run_design(plan.model, plan.design, store, seeds=plan.seeds, **run_opts)
    frame.to_parquet(out / "runs.parquet", index=False)
    lap("main_design_runs")
    X, good = _ok_rows(frame, plan.design, plan.responses)
    n_failed = int(len(frame) - len(good))
    if len(good) < 2 * plan.space.dim + 2:
        raise ValueError(f"only {len(good)} of {len(frame)} runs finished; too few to analyse "
                         f"(see {out / 'runs.parquet'} for the failure reasons)")
    Y = {r: good[r].to_numpy(dtype=float) for r in plan.responses}

    # The polynomial forms do not depend on how the points were sampled: with failed runs (or
    # replicates) they are fitted on the finished rows as a 'given' design.
    fit_design = (plan.design if n_failed == 0 and len(good) == len(plan.design)
                  else designs.given(plan.space, X))
    paper_fits, quad_fits = {}, {}
    if set(paper_space().names) <= set(plan.space.names):
        for r in plan.responses:
            try:
                paper_fits[r] = fit_paper_polynomial(fit_design, Y[r], r)
            except ValueError:
                pass  # no paper form for a custom response
            quad_fits[r] = fit_full_quadratic(fit_design, Y[r], r)
    lap("polynomials")

    X_fit, Y_fit, n_training = (X, Y, 0) if on_main else (X[:0], {r: Y[r][:0] for r in Y}, 0)
    if plan.training is not None:
        tr_frame = run_design(plan.model, plan.training, store, seeds=plan.seeds, **run_opts)
        tr_frame.to_parquet(out / "training.parquet", index=False)
        Xt, goodt = _ok_rows(tr_frame, plan.training, plan.responses)
        n_training = len(goodt)
        X_fit = np.vstack([X_fit, Xt])
        Y_fit = {r: np.concatenate([Y_fit[r], goodt[r].to_numpy(dtype=float)]) for r in Y}
        lap("training_runs")
    surrogates = SurrogateSet.fit(plan.space, X_fit, Y_fit, log_y=True, random_state=seed,
                                  boxcox="select" if plan.y_transform == "boxcox" else None,
                                  intervals=plan.intervals,
                                  meta={"model": plan.model.name, "version": plan.model.version,
                                        "config": plan.model.config()})
    surrogates.save(out / "surrogates.pkl")
    lap("gp_fit")

    validation, val_frame = [], None
    if plan.validation is not None:
        val_frame = run_design(plan.model, plan.validation, store, seeds=plan.seeds, **run_opts)
        val_frame.to_parquet(out / "validation.parquet", index=False)
        lap("validation_runs")
        Xv, goodv = _ok_rows(val_frame, plan.validation, plan.responses)
        if len(goodv):
            validation = validate_set(surrogates, Xv,
                                      {r: goodv[r].to_numpy(dtype=float) for r in plan.responses})
            parity_plot(validation, out / "parity.png")
        lap("validation")

    sobol, comparisons = [], {}
    gp_results = {r: sobol_gp(surrogates.models[r], plan.space, response=r, N=plan.gp_sobol_N,
                              n_draws=plan.gp_draws, n_train=len(X_fit), seed=seed)
                  for r in plan.responses}
    sobol += list(gp_results.values())
    lap("sobol_gp")
    direct_design, sal_frame = None, None
    if plan.design.scheme == "saltelli" and not plan.design.options.get("calc_second_order"):
        direct_design, sal_frame = plan.design, frame
    elif plan.saltelli is not None:
        direct_design = plan.saltelli
        sal_frame = run_design(plan.model, plan.saltelli, store, seeds=plan.seeds, **run_opts)
        sal_frame.to_parquet(out / "saltelli.parquet", index=False)
    validation_direct = []
    if direct_design is not None:
        sal_frame = sal_frame[sal_frame["replicate"] == sal_frame["replicate"].min()]
        sal_frame = sal_frame.sort_values("point")
        for r in plan.responses:
            y = sal_frame[r].to_numpy(dtype=float)
            if not np.all(np.isfinite(y)):
                continue
            direct = sobol_direct(direct_design, y, response=r, seed=seed)
            sobol.append(direct)
            comparisons[f"{r}: direct Saltelli vs GP"] = compare_indices(direct, gp_results[r])
            if not on_main:
                # The same GP drawn on the direct design's own points: the two estimates share
                # their Monte-Carlo sample, so the difference is the surrogate's error alone.
                paired = sobol_gp(surrogates.models[r], plan.space, response=r,
                                  n_draws=plan.gp_draws, n_train=len(X_fit), seed=seed,
                                  design=direct_design)
                comparisons[f"{r}: direct Saltelli vs GP on the same points"] = compare_indices(
                    direct, paired, labels=("direct", "gp_paired"))
        if not on_main:
            # the GPs never saw the direct design's runs: a second, large held-out set
            Xs, goods = _ok_rows(sal_frame, direct_design, plan.responses)
            if len(goods):
                validation_direct = validate_set(
                    surrogates, Xs, {r: goods[r].to_numpy(dtype=float) for r in plan.responses})
                parity_plot(validation_direct, out / "parity_direct.png")
        lap("sobol_direct")

    notes = (f"Model {plan.model.name} v{plan.model.version}, config "
             f"{json.dumps(plan.model.config(), default=str)[:300]}",
             f"Main design: {plan.design.scheme}, {len(plan.design)} points; "
             f"{len(good)} finished, {n_failed} failed; GPs fitted on "
             f"{'these and ' if on_main else ''}{n_training} Latin-hypercube training runs.",
             f"Held-out design: {len(plan.validation) if plan.validation is not None else 0} "
             "Latin-hypercube points, never used in fitting.",
             _transform_note(surrogates),
             *plan.extra_notes)
    validation_sets = {"held-out Latin-hypercube runs": validation}
    if validation_direct:
        validation_sets[f"the direct Saltelli design's {validation_direct[0].n} runs "
                        "(never used in fitting)"] = validation_direct
    report = build_report(out / "report.html", title=plan.title, sobol=sobol,
                          comparisons=comparisons, paper_fits=paper_fits,
                          quadratic_fits=quad_fits, validation=validation_sets,
                          main_effects=(plan.design, frame, list(plan.responses))
                          if plan.design.scheme == "factorial" else None,
                          notes=notes)
    lap("report")
    summary = {
        "report": str(report),
        "runs": len(frame), "failed": n_failed,
        "validation": (validation_table(validation).reset_index().to_dict(orient="records")
                       if validation else []),
        "validation_direct": [v.scores() for v in validation_direct],
        "comparisons": {label: {f"{idx}({name})": float(row[f"{idx}_diff"])
                                for name, row in frame.iterrows() for idx in ("S1", "ST")}
                        for label, frame in comparisons.items()},
        "r2_paper_forms": {r: f.r2 for r, f in paper_fits.items()},
        "gp_scale": {r: _scale_name(m._lambda) for r, m in surrogates.models.items()},
        "boxcox_selection": surrogates.meta.get("boxcox", {}),
        "interval_calibration": surrogates.meta.get("intervals", {}),
        "sobol": [{"response": res.response, "method": res.method, "runs": res.n_evals,
                   "S1": dict(zip(res.names, map(float, res.S1), strict=True)),
                   "ST": dict(zip(res.names, map(float, res.ST), strict=True))}
                  for res in sobol],
        "sobol_gp": {r: {"S1": dict(zip(res.names, map(float, res.S1), strict=True)),
                         "ST": dict(zip(res.names, map(float, res.ST), strict=True))}
                     for r, res in gp_results.items()},
        "wall_seconds": round(time.perf_counter() - t0, 1),
        "stage_seconds": stages,
    }
    (out / "summary.json").write_text(json.dumps(summary, indent=2, default=float))
    return summary
