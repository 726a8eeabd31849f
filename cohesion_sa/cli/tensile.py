"""``cohesion-sa tensile``: one DEM tensile test, its responses, curve CSV, pictures and VTK."""

from __future__ import annotations

import json
import math
from pathlib import Path

import typer


def tensile(
    config: str = typer.Option("quick", "--config", help="quick | standard | fine."),
    YM: float = typer.Option(40.0, "--YM", help="Young's modulus (MPa)."),
    NS: float = typer.Option(1e9, "--NS", help="Bond normal stiffness (N/m^3)."),
    NSL: float = typer.Option(500.0, "--NSL", help="Bond normal stress limit (kPa)."),
    TS: float = typer.Option(1e9, "--TS", help="Bond tangential stiffness (N/m^3)."),
    TSL: float = typer.Option(500.0, "--TSL", help="Bond tangential stress limit (kPa)."),
    seed: int = typer.Option(0, "--seed", help="Packing seed."),
    out: Path = typer.Option(None, "--out", help="Folder for curve.csv, PNGs and VTK files."),  # noqa: B008
    as_json: bool = typer.Option(False, "--json", help="Print the responses as JSON."),
) -> None:
    """Run one tensile test and print F_max (N), energy (J) and stiffness (N/mm)."""
    from reference_dem.tensile.curves import write_curves
    from reference_dem.tensile.pictures import plot_curve, plot_sample
    from reference_dem.tensile.test import run_tensile_test
    from reference_dem.tensile.vtk import write_frame_vtk

    params = {"YM": YM, "NS": NS, "NSL": NSL, "TS": TS, "TSL": TSL}
    r = run_tensile_test(params, config, seed, frames=out is not None)
    files = []
    if out is not None:
        out.mkdir(parents=True, exist_ok=True)
        meta = {"config": config, "seed": seed, **params}
        files.append(write_curves(out / "curve.csv", r.curve, meta=meta))
        title = f"{config}: YM {YM:g} MPa, NS {NS:g}, NSL {NSL:g} kPa, TS {TS:g}, TSL {TSL:g} kPa"
        files.append(plot_curve(r.curve, out / "curve.png", title=title))
        if r.frames:
            files.append(plot_sample(r.frames, out / "sample.png", title=title))
            for stem, fr in zip(("peak", "end"), r.frames, strict=False):
                files += write_frame_vtk(out, fr, stem)
    summary = {
        "responses": {k: (None if isinstance(v, float) and math.isnan(v) else v)
                      for k, v in r.responses.items()},
        "units": {"F_max": "N", "energy": "J", "stiffness": "N/mm"},
        "meta": r.meta,
        "files": [str(f) for f in files],
    }
    if as_json:
        typer.echo(json.dumps(summary, indent=2, default=str))
        return
    resp = r.responses
    typer.echo(f"F_max     {resp['F_max']:.4g} N")
    typer.echo(f"energy    {resp['energy']:.4g} J")
    typer.echo(f"stiffness {resp['stiffness']:.4g} N/mm")
    typer.echo(f"({r.meta['n_particles']} particles, {r.meta['bonds']}, "
               f"{r.meta['stopped']}, {r.meta['wall_seconds']:.1f} s)")
    for f in files:
        typer.echo(f"wrote {f}")


def register(app: typer.Typer) -> None:
    app.command(name="tensile")(tensile)
