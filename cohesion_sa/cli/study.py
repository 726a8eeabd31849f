"""``cohesion-sa study``: the paper's sensitivity study, runs to report."""

from __future__ import annotations

import json
from pathlib import Path

import typer


def study(
    study_file: Path | None = typer.Argument(
        None, help="Study TOML (e.g. studies/paper.toml). Without it: the paper's study on the "
        "quick DEM configuration (Table 1 factorial + held-out LHS, GP Sobol indices)."),
    out: Path = typer.Option(Path("out/study"), "--out", help="Directory for the report."),
    store: Path | None = typer.Option(
        None, "--store", help="Run store directory (default: the study file's, or runs/quick)."),
    workers: int | None = typer.Option(None, "--workers", help="Worker processes (default: all "
                                       "cores)."),
    backend: str = typer.Option("local", "--backend", help="local, serial or dask."),
    address: str | None = typer.Option(None, "--address", help="Dask scheduler address."),
    seed: int = typer.Option(0, "--seed", help="Packing seed of every run (common random "
                             "numbers) and seed of the analyses."),
    as_json: bool = typer.Option(False, "--json", help="Print the summary as JSON."),
    no_progress: bool = typer.Option(False, "--no-progress", help="Hide progress bars."),
) -> None:
    """Run a sensitivity study and write its HTML report (resumable: finished runs are reused)."""
    from cohesion_sa.paper_study import plan_from_study, quick_plan, run_study

    if study_file is None:
        plan = quick_plan(seed=seed)
        store_path = store or Path("runs/quick")
    else:
        from cohesion_sa.study import load_study

        loaded = load_study(study_file)
        plan = plan_from_study(loaded)
        store_path = store or loaded.store_path
    summary = run_study(plan, store_path, out, workers=workers, backend=backend,
                        address=address, progress=not no_progress, seed=seed)
    if as_json:
        typer.echo(json.dumps(summary, indent=2, default=float))
    else:
        typer.echo(f"report: {summary['report']}")
        typer.echo(f"runs: {summary['runs']} ({summary['failed']} failed), "
                   f"{summary['wall_seconds']} s")
        for row in summary["validation"]:
            typer.echo(f"held-out {row.get('response')}: R2 {row.get('r2', float('nan')):.3f}, "
                       f"95% coverage {row.get('coverage', float('nan')):.0%}")


def register(app: typer.Typer) -> None:
    app.command("study")(study)
