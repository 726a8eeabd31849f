"""The sensitivity report: one self-contained HTML page (PNG figures embedded as base64).

:func:`build_report` takes explicit result objects — Sobol' results, direct-vs-surrogate
comparisons, polynomial fits, validation results, a factorial design with its responses for
main-effect plots — and writes one page; any section without inputs is left out. It is called
by ``studies/sensitivity_report.py`` and by the coordinator's ``cohesion-sa study`` command.
"""

from __future__ import annotations

import base64
import html
import io
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np
import pandas as pd

from .designs import Design
from .polynomials import PolynomialFit, compare_with_paper, effect_ranking, polynomial_table
from .sensitivity import SobolResult
from .validation import ValidationResult, validation_table


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _png(fig) -> str:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=100)
    _plt().close(fig)
    return base64.b64encode(buf.getvalue()).decode("ascii")


def _img(b64: str, alt: str) -> str:
    return f'<img alt="{html.escape(alt)}" src="data:image/png;base64,{b64}">'


def sobol_figure(results: Sequence[SobolResult]) -> str:
    """Bar chart of S1 and ST with intervals, one panel per result; base64 PNG."""
    plt = _plt()
    fig, axes = plt.subplots(1, len(results), figsize=(4.5 * len(results), 3.4), squeeze=False)
    for ax, r in zip(axes[0], results, strict=True):
        x = np.arange(len(r.names))
        for off, idx, color in ((-0.18, "S1", "tab:blue"), (0.18, "ST", "tab:orange")):
            v = getattr(r, idx)
            err = np.vstack([v - getattr(r, f"{idx}_low"), getattr(r, f"{idx}_high") - v])
            ax.bar(x + off, v, 0.36, yerr=np.maximum(err, 0), capsize=3, color=color,
                   label=idx)
        ax.set_xticks(x, r.names)
        ax.set_ylim(min(0.0, ax.get_ylim()[0]), max(1.0, ax.get_ylim()[1]))
        ax.set_title(f"{r.response} — {r.method} ({r.n_evals} runs)", fontsize=10)
        ax.legend(fontsize=8)
    fig.tight_layout()
    return _png(fig)


def anova_figure(fits: Mapping[str, PolynomialFit], top: int = 8) -> str:
    """Horizontal bars of the largest effects' variance shares (the paper's Fig. 5)."""
    plt = _plt()
    fits = dict(fits)
    fig, axes = plt.subplots(1, len(fits), figsize=(4.3 * len(fits), 3.6), squeeze=False)
    for ax, (name, fit) in zip(axes[0], fits.items(), strict=True):
        rank = effect_ranking(fit).head(top)[::-1]
        colors = ["tab:purple" if k == "interaction" else "tab:green" for k in rank["kind"]]
        ax.barh(rank["effect"], rank["share"], color=colors)
        ax.set_xlabel("share of response variance")
        ax.set_title(f"{name} (R²={fit.r2:.3f})", fontsize=10)
    fig.tight_layout()
    return _png(fig)


def parity_figure(results: Sequence[ValidationResult]) -> str:
    from .validation import parity_plot

    buf = io.BytesIO()
    parity_plot(results, buf)
    return base64.b64encode(buf.getvalue()).decode("ascii")


def main_effects_figure(design: Design, frame: pd.DataFrame, responses: Sequence[str]) -> str:
    """seaborn point plots of each response's mean (95 % CI) against each parameter's level."""
    import seaborn as sns

    plt = _plt()
    names = list(design.space.names)
    data = pd.DataFrame(design.X, columns=names)
    for r in responses:
        data[r] = np.asarray(frame[r], dtype=float)
    fig, axes = plt.subplots(len(responses), len(names),
                             figsize=(2.6 * len(names), 2.3 * len(responses)), squeeze=False)
    for i, r in enumerate(responses):
        for j, n in enumerate(names):
            ax = axes[i, j]
            levels = np.unique(data[n])
            if len(levels) > 6:  # continuous design: bin into quintiles
                binned = pd.qcut(data[n], 5, duplicates="drop")
                sub = data.assign(level=binned.apply(lambda iv: f"{iv.mid:.3g}"))
            else:
                sub = data.assign(level=data[n].map(lambda v: f"{v:.3g}"))
            sns.pointplot(data=sub, x="level", y=r, ax=ax, errorbar=("ci", 95), color="k",
                          markersize=4, linewidth=1)
            ax.set_xlabel(f"{n} [{design.space[n].unit}]" if design.space[n].unit else n,
                          fontsize=8)
            ax.set_ylabel(r if j == 0 else "", fontsize=8)
            ax.tick_params(labelsize=7)
    fig.tight_layout()
    return _png(fig)


def _table(frame: pd.DataFrame) -> str:
    return frame.to_html(float_format=lambda v: f"{v:.4g}", border=0, classes="t")


_CSS = """body{font-family:sans-serif;max-width:1200px;margin:auto;padding:1em;color:#222}
h1{font-size:1.5em}h2{font-size:1.2em;border-bottom:1px solid #ccc;margin-top:1.6em}
table.t{border-collapse:collapse;font-size:0.85em;margin:0.5em 0}
table.t td,table.t th{border:1px solid #ddd;padding:2px 6px;text-align:right}
img{max-width:100%}.agree{color:#1a7f37}.disagree{color:#b42318}.note{color:#555}"""


def build_report(path, *, title: str = "Sensitivity report",
                 sobol: Sequence[SobolResult] = (),
                 comparisons: Mapping[str, pd.DataFrame] | None = None,
                 paper_fits: Mapping[str, PolynomialFit] | None = None,
                 quadratic_fits: Mapping[str, PolynomialFit] | None = None,
                 validation: Sequence[ValidationResult]
                 | Mapping[str, Sequence[ValidationResult]] = (),
                 main_effects: tuple[Design, pd.DataFrame, Sequence[str]] | None = None,
                 notes: Sequence[str] = ()) -> Path:
    """Write the report to ``path`` (HTML, self-contained) and return the path.

    Parameters
    ----------
    sobol : SobolResult sequence
        Bar charts and tables (direct and/or GP route).
    comparisons : {label: DataFrame}
        Tables from :func:`cohesion_sa.sensitivity.compare_indices`.
    paper_fits : {response: PolynomialFit}
        The paper's forms; R² table next to the paper's values and coefficient tables.
    quadratic_fits : {response: PolynomialFit}
        Full quadratics; ANOVA effect charts and the agreement statements with the paper.
    validation : ValidationResult sequence, or {label: sequence}
        Held-out scores and parity plots (one section per labelled set; empty sets are left out).
    main_effects : (design, frame, responses)
        seaborn main-effect plots of ``frame[responses]`` over the design's parameters.
    notes : str sequence
        Free text shown at the top (provenance: model, version, design sizes).
    """
    parts = [f"<h1>{html.escape(title)}</h1>"]
    parts += [f'<p class="note">{html.escape(n)}</p>' for n in notes]
    if sobol:
        parts.append("<h2>Sobol' indices</h2>")
        parts.append(_img(sobol_figure(sobol), "Sobol indices"))
        for r in sobol:
            parts.append(f"<h3>{html.escape(r.response)} — {r.method} "
                         f"({r.n_evals} runs, {r.conf_level:.0%} intervals)</h3>")
            parts.append(_table(r.to_frame()))
    for label, frame in (comparisons or {}).items():
        parts.append(f"<h2>Comparison: {html.escape(label)}</h2>")
        parts.append(_table(frame))
    if paper_fits:
        parts.append("<h2>The paper's polynomial forms (OLS)</h2>")
        parts.append(_table(polynomial_table(paper_fits.values())))
        for name, fit in paper_fits.items():
            parts.append(f"<h3>{html.escape(name)}: <code>{html.escape(fit.formula)}</code> "
                         f"({fit.coding} coordinates)</h3>")
            parts.append(_table(fit.coefficients))
    if quadratic_fits:
        parts.append("<h2>ANOVA effects (full quadratic in log space, coded units)</h2>")
        parts.append(_img(anova_figure(quadratic_fits), "ANOVA effects"))
        parts.append("<h3>Agreement with the paper's effect ranking</h3><ul>")
        for a in compare_with_paper(dict(quadratic_fits)):
            cls = "agree" if a.agrees else "disagree"
            parts.append(f'<li class="{cls}">{html.escape(a.sentence())}</li>')
        parts.append("</ul>")
        for name, fit in quadratic_fits.items():
            parts.append(f"<h3>{html.escape(name)} — ANOVA (type II)</h3>")
            parts.append(_table(fit.anova))
    sets = validation if isinstance(validation, Mapping) else {"held-out runs": validation}
    for label, results in sets.items():
        if not results:
            continue
        parts.append(f"<h2>Surrogate validation on {html.escape(label)}</h2>")
        parts.append(_table(validation_table(results)))
        parts.append(_img(parity_figure(results), f"parity plots, {label}"))
    if main_effects is not None:
        design, frame, responses = main_effects
        parts.append("<h2>Main effects</h2>")
        parts.append(_img(main_effects_figure(design, frame, list(responses)), "main effects"))
    page = (f"<!DOCTYPE html><html><head><meta charset='utf-8'><title>{html.escape(title)}"
            f"</title><style>{_CSS}</style></head><body>{''.join(parts)}</body></html>")
    path = Path(path)
    path.write_text(page, encoding="utf-8")
    return path
