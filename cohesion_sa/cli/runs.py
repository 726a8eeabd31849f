"""``cohesion-sa run STUDY.toml`` and ``cohesion-sa status STUDY.toml``."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Annotated

import typer

StudyPath = Annotated[Path, typer.Argument(help="Study file (TOML).")]
JsonFlag = Annotated[bool, typer.Option("--json", help="Print the result as JSON.")]


def _summary(frame) -> dict:
    failed = frame[frame["status"] == "failed"]
    return {
        "total": int(len(frame)),
        "cached": int(frame["cached"].sum()),
        "computed": int((~frame["cached"]).sum()),
        "ok": int((frame["status"] == "ok").sum()),
        "failed": int(len(failed)),
        "reasons": failed["reason"].value_counts().head(5).to_dict(),
    }


def run(
    study: StudyPath,
    workers: Annotated[int | None, typer.Option(
        "--workers", "-w", min=1,
        help="Worker processes (default: from the study file, else all cores).")] = None,
    backend: Annotated[str | None, typer.Option(
        "--backend", help="local | serial | dask (default: from the study file).")] = None,
    address: Annotated[str | None, typer.Option(
        "--address", help="Dask scheduler address.")] = None,
    retry_failed: Annotated[bool, typer.Option(
        "--retry-failed", help="Recompute runs stored as failed.")] = False,
    progress: Annotated[bool, typer.Option(
        "--progress/--no-progress", help="Show a progress bar with ETA.")] = True,
    as_json: JsonFlag = False,
) -> None:
    """Execute a study's design, reusing finished runs; write STORE/<name>.parquet."""
    from cohesion_sa.study import load_study

    s = load_study(study)
    frame = s.execute(progress=progress, retry_failed=retry_failed, workers=workers,
                      backend=backend, address=address)
    summary = {"study": s.name, "store": str(s.store_path), "table": str(s.results_path),
               **_summary(frame)}
    if as_json:
        typer.echo(json.dumps(summary, indent=2))
        return
    typer.echo(f"{s.name}: {summary['total']} runs ({summary['cached']} reused, "
               f"{summary['computed']} computed), {summary['ok']} ok, "
               f"{summary['failed']} failed")
    for reason, n in summary["reasons"].items():
        typer.echo(f"  failed x{n}: {reason}")
    typer.echo(f"table: {s.results_path}")


def status(study: StudyPath, as_json: JsonFlag = False) -> None:
    """Show how many of a study's runs are done, failed and missing."""
    from cohesion_sa.study import load_study

    counts = load_study(study).status()
    if as_json:
        typer.echo(json.dumps(counts, indent=2))
        return
    typer.echo(f"{counts['study']}: {counts['done']} done, {counts['failed']} failed, "
               f"{counts['missing']} missing of {counts['total']} runs (store {counts['store']})")


def register(app: typer.Typer) -> None:
    app.command("run")(run)
    app.command("status")(status)
