"""``cohesion-sa synth`` (one synthetic lab case: replicate curves + hidden label) and
``cohesion-sa diagnose`` (the sim-to-real gap of a lab file)."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Annotated

import typer


def synth(
    effect: Annotated[str, typer.Option("--effect", help="Effect name, or 'none'.")],
    out: Annotated[Path, typer.Option("--out", help="CASE.csv; the label goes to CASE.json.")],
    magnitude: Annotated[float, typer.Option("--magnitude", help="The effect's magnitude.")] = 0.0,
    replicates: Annotated[int, typer.Option("--replicates", help="Replicates (2..50).")] = 5,
    seed: Annotated[int, typer.Option("--seed", help="Case seed (packings seed..seed+K-1).")] = 0,
    config: Annotated[str, typer.Option("--config", help="quick | standard | fine.")] = "quick",
    YM: Annotated[float, typer.Option("--YM", help="Young's modulus (MPa).")] = 40.0,
    NS: Annotated[float, typer.Option("--NS", help="Bond normal stiffness (N/m^3).")] = 1e9,
    NSL: Annotated[float, typer.Option("--NSL", help="Bond normal stress limit (kPa).")] = 500.0,
    TS: Annotated[float, typer.Option("--TS", help="Bond tangential stiffness (N/m^3).")] = 1e9,
    TSL: Annotated[float, typer.Option("--TSL", help="Bond tangential limit (kPa).")] = 500.0,
    setting: Annotated[list[str] | None, typer.Option(
        "--setting", help="Effect setting KEY=VALUE (repeatable), e.g. position=0.3.")] = None,
    as_json: Annotated[bool, typer.Option("--json", help="Print the label as JSON.")] = False,
) -> None:
    """Make replicate DEM curves with one effect (or none) and measurement noise."""
    from cohesion_sa.gap import synth as S
    from reference_dem.effects import EFFECTS

    if effect != S.NO_EFFECT and effect not in EFFECTS:
        raise ValueError(f"--effect {effect!r} is unknown; allowed: none, {', '.join(EFFECTS)}")
    if Path(out).suffix.lower() != ".csv":
        raise ValueError(f"--out {str(out)!r}; the case file must end in .csv")
    settings = {}
    for item in setting or []:
        key, sep, value = item.partition("=")
        if not sep or not key:
            raise ValueError(f"--setting {item!r}; need KEY=VALUE, e.g. position=0.3")
        try:
            settings[key.strip()] = float(value)
        except ValueError:
            raise ValueError(f"--setting {item!r}: {value!r} is not a number") from None
    params = {"YM": YM, "NS": NS, "NSL": NSL, "TS": TS, "TSL": TSL}
    case = S.synth_case(effect, magnitude, replicates=replicates, seed=seed, config=config,
                        params=params, settings=settings or None, runner=S.default_runner())
    csv, lab = S.write_case(out, case)
    fx = S.fractures_path(csv) if case.fractures is not None else None
    if as_json:
        typer.echo(json.dumps({"csv": str(csv), "label": str(lab),
                               "fractures": None if fx is None else str(fx), **case.label},
                              indent=2))
        return
    typer.echo(f"wrote {csv} ({len(case.curves)} replicates), its label {lab}"
               + (f" and where each specimen broke, {fx}" if fx else ""))


def diagnose(
    lab: Annotated[Path, typer.Argument(help="Lab CSV: displacement_mm, force_N, replicate.")],
    fractures: Annotated[Path | None, typer.Option(
        "--fractures", help="Where each specimen broke: CSV of replicate,fracture_offset_mm "
        "(distance from mid-length); default LAB.fractures.csv if it exists.")] = None,
    no_fractures: Annotated[bool, typer.Option(
        "--no-fractures", help="Judge the curves alone, even if fracture positions exist.")]
        = False,
    effects: Annotated[str | None, typer.Option(
        "--effects", help="Comma-separated candidate effects (default: all in the library).")]
        = None,
    features: Annotated[str | None, typer.Option(
        "--features", help="Comma-separated curve features to judge (default: all the lab "
        "has): log_stiffness, nonlinearity, drops, log_F_max, log_energy, log_ductility, "
        "fracture_offset. Leave out one the lab's test does not share with the DEM's, e.g. "
        "log_ductility for a lab pulled far slower.")] = None,
    library: Annotated[Path, typer.Option("--library", help="Emulator library file.")] = Path(
        "runs/gap_library/library_quick.joblib"),
    build: Annotated[bool, typer.Option(
        "--build-library/--no-build-library",
        help="Build the library (DEM runs, reused from the store) if it does not exist.")] = True,
    config: Annotated[str, typer.Option("--config", help="DEM configuration of a new "
                                        "library.")] = "quick",
    level_runs: Annotated[int | None, typer.Option(
        "--level-runs", help="With a new library: move each model's emulator to the mean of "
        "this many runs on packings 200-299 (10 to 100; 0: no level correction; default "
        "100, the library the blind checks score; cohesion_sa.gap.level). An existing "
        "library is used as it was built (a --level-runs other than its own is refused).",
        show_default=False)] = None,
    level_refit: Annotated[bool | None, typer.Option(
        "--level-refit/--no-level-refit", help="With a new level-corrected library: refit "
        "each model's emulator on its training runs and its level runs together "
        "(cohesion_sa.gap.level.refit_on_level: closer to held-out DEM runs, not better on "
        "the blind sets) or only shift it to their level (default, the library the blind "
        "checks score). An existing library is used as it was built.",
        show_default=False)] = None,
    workers: Annotated[int | None, typer.Option("--workers", help="Worker processes.")] = None,
    no_confirm: Annotated[bool, typer.Option(
        "--no-confirm", help="Skip the confirming DEM runs (emulated gaps only).")] = False,
    no_refine: Annotated[bool, typer.Option(
        "--no-refine", help="Skip the DEM-refined calibrations: the refined gap before and "
        "after of an explained answer, the check of a gap only the DEM runs show (which "
        "can turn a 'no gap' into a gap), and the second look before the DEM turns a named "
        "effect down.")] = False,
    directed: Annotated[str, typer.Option(
        "--directed", help="off | report | decide: a lab left at 'no gap' also gets a DEM test "
        "aimed at each candidate (on 20 packings: ~110 DEM runs more at K = 5), reported "
        "beside the verdict ('report') or deciding it where it sees a gap ('decide': the "
        "candidate it points to is run and explains the gap or not; the default, as the "
        "blind checks score the diagnosis).")] = "decide",
    dem_specimens: Annotated[int | None, typer.Option(
        "--dem-specimens", help="Packings of the DEM check per model (default: twice the "
        "lab's replicates, 6 to 24).")] = None,
    packing_base: Annotated[int | None, typer.Option(
        "--packing-base", help="First of the model packings the DEM runs take (default: "
        "drawn from the lab's own data in 8..99, so the same file always takes the same "
        "packings).")] = None,
    out: Annotated[Path | None, typer.Option("--out", help="Folder for diagnosis.json and "
                                             "overlay.png.")] = None,
    seed: Annotated[int, typer.Option("--seed", help="Calibration seed.")] = 0,
    as_json: Annotated[bool, typer.Option("--json", help="Print the diagnosis as JSON.")] = False,
) -> None:
    """Where the model misses the lab curve, which effect explains it, and by how much."""
    from cohesion_sa.gap.level import LEVEL_RUNS
    from cohesion_sa.gap.pipeline import (
        DEFAULT_CANDIDATES,
        EmulatorLibrary,
        build_library,
        diagnose_lab,
    )

    names = [e.strip() for e in effects.split(",") if e.strip()] if effects else None
    if library.is_file():
        lib = EmulatorLibrary.load(library)
        have = lib.level_runs
        if level_runs is not None and level_runs != have:
            raise typer.BadParameter(
                f"--level-runs {level_runs} applies to a new library, and {library} exists "
                f"({f'level-corrected on {have} runs a model' if have else 'not level-corrected'}"
                "): level it with studies/level_library.py, or name a new --library",
                param_hint="--level-runs")
        if level_refit is not None and level_refit != lib.level_refit:
            built = ("refitted on its level runs" if lib.level_refit else
                     "shifted to its level runs" if have else "not level-corrected")
            raise typer.BadParameter(
                f"--{'' if level_refit else 'no-'}level-refit applies to a new library, and "
                f"{library} exists ({built}): level it with studies/level_library.py, or "
                "name a new --library", param_hint="--level-refit")
    elif build:
        typer.echo(f"building the emulator library {library} (DEM runs; once)", err=True)
        runs = LEVEL_RUNS if level_runs is None else level_runs
        if level_refit and not runs:
            raise typer.BadParameter("--level-refit needs level runs (--level-runs > 0)",
                                     param_hint="--level-refit")
        lib = build_library(config, names or DEFAULT_CANDIDATES, store=library.parent,
                            workers=workers, level_runs=runs,
                            level_refit=bool(level_refit))
        lib.save(library)
    else:
        raise FileNotFoundError(f"emulator library {library} does not exist "
                                "(drop --no-build-library to build it)")
    # the confirming DEM runs are kept in the library's run store (a rerun reuses them)
    result = diagnose_lab(lab, lib, effects=names, confirm_runs=not no_confirm, seed=seed,
                          out_dir=out or lab.with_suffix(""), store=library.parent,
                          fractures=fractures, use_fractures=not no_fractures,
                          dem_specimens=dem_specimens, refine_runs=not no_refine,
                          directed=directed, packing_base=packing_base,
                          features=([f.strip() for f in features.split(",") if f.strip()]
                                    if features is not None else None))
    if as_json:
        typer.echo(json.dumps(result, indent=2, default=float))
        return
    typer.echo(result["summary"])
    typer.echo(f"report: {result.get('report_md')}  overlay: {result.get('overlay_png')}")


def register(app: typer.Typer) -> None:
    app.command(name="synth")(synth)
    app.command(name="diagnose")(diagnose)
