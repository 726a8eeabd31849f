"""Commands ``predict`` and ``estimate``: forward and inverse queries of a saved surrogate file.

``cohesion-sa predict FILE --param YM=40 --param NS=1e9 ... [--json]``
``cohesion-sa estimate FILE --target F_max=12 [--sigma F_max=0.5] [--curve lab.csv] [--json]``
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import typer


def _pairs(items: list[str] | None, what: str) -> dict[str, float]:
    out = {}
    for item in items or []:
        name, sep, value = item.partition("=")
        if not sep or not name.strip():
            raise ValueError(f"{what} {item!r}: expected NAME=VALUE")
        try:
            out[name.strip()] = float(value)
        except ValueError:
            raise ValueError(f"{what} {name.strip()}={value!r} is not a number") from None
    return out


def read_curve_csv(path) -> list[np.ndarray]:
    """Curves from a CSV of ``displacement_mm, force_N[, replicate]`` (optional header line).

    Returns one (n, 2) array per replicate id (a single curve without the third column).
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"curve file {str(path)!r} not found")
    lines = [ln for ln in path.read_text().splitlines() if ln.strip() and not ln.startswith("#")]
    if not lines:
        raise ValueError(f"curve file {path} is empty")
    try:
        [float(v) for v in lines[0].split(",")]
    except ValueError:
        lines = lines[1:]  # header
    try:
        rows = np.array([[float(v) for v in ln.split(",")] for ln in lines])
    except ValueError as err:
        raise ValueError(f"curve file {path}: {err}") from None
    if rows.ndim != 2 or rows.shape[1] not in (2, 3):
        raise ValueError(f"curve file {path}: need 2 or 3 columns (displacement mm, force N"
                         "[, replicate])")
    if rows.shape[1] == 2:
        return [rows]
    return [rows[rows[:, 2] == rid, :2] for rid in np.unique(rows[:, 2])]


def _jsonable(obj):
    if isinstance(obj, dict):
        return {k: _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_jsonable(v) for v in obj]
    if isinstance(obj, np.generic):
        obj = obj.item()
    if isinstance(obj, float) and not np.isfinite(obj):
        return None  # strict JSON has no NaN
    return obj


def register(app: typer.Typer) -> None:
    @app.command()
    def predict(
        surrogate: Path = typer.Argument(..., help="surrogate file written by SurrogateSet.save"),  # noqa: B008
        param: list[str] = typer.Option(None, "--param", "-p",  # noqa: B008
                                        help="NAME=VALUE in physical units; one per parameter"),
        json_out: bool = typer.Option(False, "--json", help="print JSON"),
    ) -> None:
        """Predict every response (mean, std, 95 % interval) at one parameter set."""
        from cohesion_sa.queries import forward
        from cohesion_sa.surrogates import SurrogateSet

        s = SurrogateSet.load(surrogate)
        values = _pairs(param, "--param")
        point = s.space.point(values)
        out = forward(s, {n: point[n] for n in s.space.names})
        if json_out:
            typer.echo(json.dumps({"params": values, "predictions": _jsonable(out)}))
            return
        for r, d in out.items():
            typer.echo(f"{r}: {d['mean']:.6g} ± {d['std']:.3g} "
                       f"(95 %: {d['low']:.6g} … {d['high']:.6g})")

    @app.command()
    def estimate(
        surrogate: Path = typer.Argument(..., help="surrogate file written by SurrogateSet.save"),  # noqa: B008
        target: list[str] = typer.Option(None, "--target", "-t",  # noqa: B008
                                         help="RESPONSE=VALUE to reach, e.g. F_max=12.5"),
        sigma: list[str] = typer.Option(None, "--sigma",  # noqa: B008
                                        help="RESPONSE=SD uncertainty of a target"),
        rel_sigma: float = typer.Option(0.05, help="target uncertainty as a fraction, where "
                                        "--sigma is not given"),
        curve: Path = typer.Option(None, help="CSV of a measured curve: displacement mm, force "  # noqa: B008
                                   "N[, replicate]"),
        seed: int = typer.Option(0, help="seed of the posterior sampling"),
        json_out: bool = typer.Option(False, "--json", help="print JSON"),
    ) -> None:
        """Estimate the parameter sets that reach target responses or a measured curve."""
        from cohesion_sa.queries import inverse, inverse_curve
        from cohesion_sa.surrogates import SurrogateSet

        if not 0 < rel_sigma < 1:
            raise ValueError(f"--rel-sigma={rel_sigma!r}; need 0 < rel_sigma < 1")
        targets = _pairs(target, "--target")
        if (curve is None) == (not targets):
            raise ValueError("give either --target RESPONSE=VALUE (one or more) or --curve FILE")
        s = SurrogateSet.load(surrogate)
        if curve is not None:
            res = inverse_curve(s, read_curve_csv(curve), rel_sigma=rel_sigma, seed=seed)
        else:
            res = inverse(s, targets, _pairs(sigma, "--sigma"), rel_sigma=rel_sigma, seed=seed)
        if json_out:
            typer.echo(json.dumps(_jsonable(res.to_dict())))
            return
        typer.echo("best: " + ", ".join(f"{k}={v:.4g}" for k, v in res.best.items())
                   + f"  (chi2 {res.best_misfit:.3g}, effective samples {res.ess:.0f})")
        typer.echo(res.summary.to_string(float_format=lambda v: f"{v:.4g}"))
