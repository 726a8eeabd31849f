"""Study files: a small TOML document that fixes a space, a design, a model and a store.

Example (``studies/ishigami.toml``)::

    name = "ishigami"                 # optional; default: the file name without .toml
    description = "Sobol indices of the Ishigami function"

    [model]
    name = "ishigami"                 # a name from cohesion_sa.models (make_model)
    config = { a = 7.0, b = 0.1 }     # keyword configuration of the model

    [space]
    preset = "model"                  # "paper" (Table 1's five) or "model" (model.space())
    # only = ["x1", "x2"]             # keep only these preset parameters
    # [space.parameters.f_ac]         # explicit parameters: appended, or replace a preset one
    # low = 0.01
    # high = 0.1
    # unit = ""                       # optional: unit, scale, levels, description
    # [space.fixed]                   # inputs held constant, passed to the model with every run
    # f_ac = 0.05

    [design]
    scheme = "saltelli"               # factorial | saltelli | lhs | sobol_qmc | morris | given
    size = 256                        # saltelli: N; lhs/sobol_qmc: n; morris: trajectories
    seed = 1                          # seed of the random scheme
    options = { calc_second_order = false }   # saltelli: calc_second_order; morris: num_levels
    # points = [[0.1, 0.2, 0.3]]      # scheme = "given": physical points, space order

    [run]                             # optional; how the runs are seeded and executed
    seed = 0                          # study seed, shared by every run (common random numbers)
    replicates = 1                    # seeds seed, seed+1, ..., one replicate each
    independent = false               # true: each (point, replicate) its own derived seed
    backend = "local"                 # local | serial | dask
    # workers = 2                     # default: every available core
    # address = "tcp://scheduler:8786"

    [store]
    path = "../runs/ishigami"         # relative to this file

    [analyses]                        # free table for the analysis stage; kept, not interpreted
    sobol = { response = "y", conf_level = 0.95 }

Every error names the file, the table and key, and the offending value. Several studies may share
one store: runs are keyed by model, configuration, parameters and seed, so a validation study
reuses the runs a training study already made.
"""

from __future__ import annotations

import math
import tomllib
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path

from . import designs
from .execution import BACKENDS, design_frame, design_status, replicate_seeds, run_design
from .models import make_model
from .space import Parameter, ParameterSpace, paper_space
from .store import DirectoryStore, MemoryStore

__all__ = ["RunOptions", "Study", "StudyError", "load_study"]

PRESETS = ("paper", "model")
_TOP_KEYS = ("name", "description", "model", "space", "design", "run", "store", "analyses")
_SIZE_OPTION = {"saltelli": "N", "lhs": "n", "sobol_qmc": "n", "morris": "trajectories"}
_SCHEME_OPTIONS = {"saltelli": ("calc_second_order",), "morris": ("num_levels",),
                   "lhs": (), "sobol_qmc": (), "factorial": (), "given": ()}


class StudyError(ValueError):
    """A study file is malformed or holds a value outside what is allowed."""


@dataclass(frozen=True)
class RunOptions:
    """How a study's runs are seeded and executed (the ``[run]`` table)."""

    seed: int = 0
    replicates: int = 1
    independent: bool = False
    backend: str = "local"
    workers: int | None = None
    address: str | None = None

    @property
    def seeds(self) -> tuple[int, ...]:
        return replicate_seeds(self.seed, self.replicates)


@dataclass(frozen=True, eq=False)
class Study:
    """A loaded study file (see the module docstring for the format)."""

    path: Path
    name: str
    description: str
    model_name: str
    model_config: dict
    model: object
    space: ParameterSpace
    design: designs.Design
    run: RunOptions
    store_path: Path
    analyses: dict = field(default_factory=dict)

    def open_store(self) -> DirectoryStore:
        """The study's on-disk run store (created if absent)."""
        return DirectoryStore(self.store_path)

    @property
    def results_path(self) -> Path:
        """Where :meth:`execute` writes the study's table: ``STORE/<name>.parquet``."""
        return self.store_path / f"{self.name}.parquet"

    def execute(self, *, progress: bool = True, retry_failed: bool = False, **overrides):
        """Run the design (reusing stored runs), write :attr:`results_path`, return the table.

        ``overrides`` replace ``[run]`` execution settings (``backend``, ``workers``,
        ``address``) or pass further :func:`~cohesion_sa.execution.run_design` options.
        """
        opts = {"backend": self.run.backend, "workers": self.run.workers,
                "address": self.run.address}
        opts.update({k: v for k, v in overrides.items() if v is not None})
        if opts["backend"] != "dask":
            opts.pop("address")
        frame = run_design(self.model, self.design, self.open_store(), seeds=self.run.seeds,
                           independent=self.run.independent, retry_failed=retry_failed,
                           progress=progress, **opts)
        from .store import _atomic_write

        _atomic_write(self.results_path, lambda f: frame.to_parquet(f, index=False))
        return frame

    def results(self):
        """The study's table from the store as it is now (missing runs: ``status="missing"``)."""
        store = self.open_store() if self.store_path.exists() else MemoryStore()
        return design_frame(self.model, self.design, store, self.run.seeds,
                            independent=self.run.independent)

    def status(self) -> dict:
        """``{"study", "store", "total", "done", "failed", "missing"}`` for the design's runs."""
        # asking for the status creates nothing: a store not yet made holds no runs
        store = self.open_store() if self.store_path.exists() else MemoryStore()
        counts = design_status(self.model, self.design, store, self.run.seeds,
                               independent=self.run.independent)
        return {"study": self.name, "store": str(self.store_path), **counts}


# -- parsing helpers --------------------------------------------------------------------------
class _Ctx:
    def __init__(self, path: Path):
        self.path = path

    def fail(self, where: str, msg: str) -> StudyError:
        return StudyError(f"{self.path}: [{where}] {msg}")

    def table(self, doc: Mapping, key: str, where: str, required: bool = False) -> dict:
        if key not in doc:
            if required:
                raise self.fail(where, f"missing table [{_join(where, key)}]")
            return {}
        value = doc[key]
        if not isinstance(value, Mapping):
            raise self.fail(where, f"{key} = {value!r}: must be a table")
        return dict(value)

    def keys(self, table: Mapping, allowed, where: str) -> None:
        unknown = [k for k in table if k not in allowed]
        if unknown:
            raise self.fail(where, f"unknown key(s) {', '.join(map(repr, unknown))}; "
                                   f"allowed: {', '.join(allowed)}")

    def string(self, table, key, where, default=None, required=False, choices=None):
        if key not in table:
            if required:
                raise self.fail(where, f"missing key {key!r}")
            return default
        v = table[key]
        if not isinstance(v, str):
            raise self.fail(where, f"{key} = {v!r}: must be a string")
        if choices is not None and v not in choices:
            raise self.fail(where, f"{key} = {v!r}: allowed: {', '.join(choices)}")
        return v

    def integer(self, table, key, where, default=None, minimum=None, required=False):
        if key not in table:
            if required:
                raise self.fail(where, f"missing key {key!r}")
            return default
        v = table[key]
        if isinstance(v, bool) or not isinstance(v, int):
            raise self.fail(where, f"{key} = {v!r}: must be an integer")
        if minimum is not None and v < minimum:
            raise self.fail(where, f"{key} = {v!r}: must be >= {minimum}")
        return v

    def number(self, table, key, where, default=None, required=False):
        if key not in table:
            if required:
                raise self.fail(where, f"missing key {key!r}")
            return default
        v = table[key]
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
            raise self.fail(where, f"{key} = {v!r}: must be a finite number")
        return float(v)

    def boolean(self, table, key, where, default=False):
        v = table.get(key, default)
        if not isinstance(v, bool):
            raise self.fail(where, f"{key} = {v!r}: must be true or false")
        return v


def _join(where: str, key: str) -> str:
    return f"{where}.{key}" if where else key


def _parse_parameter(ctx: _Ctx, name: str, table, where: str) -> Parameter:
    if not isinstance(table, Mapping):
        raise ctx.fail(where, f"must be a table with low, high (got {table!r})")
    ctx.keys(table, ("low", "high", "unit", "scale", "levels", "description"), where)
    low = ctx.number(table, "low", where, required=True)
    high = ctx.number(table, "high", where, required=True)
    levels = table.get("levels")
    if levels is not None:
        if not isinstance(levels, list) or not levels:
            raise ctx.fail(where, f"levels = {levels!r}: must be a non-empty list of numbers")
        for v in levels:
            if isinstance(v, bool) or not isinstance(v, (int, float)):
                raise ctx.fail(where, f"levels = {levels!r}: {v!r} is not a number")
    try:
        return Parameter(name, low, high,
                         unit=ctx.string(table, "unit", where, ""),
                         scale=ctx.string(table, "scale", where, "linear"),
                         levels=None if levels is None else tuple(levels),
                         description=ctx.string(table, "description", where, ""))
    except ValueError as err:
        raise ctx.fail(where, str(err)) from None


def _parse_space(ctx: _Ctx, doc: Mapping, model) -> ParameterSpace:
    tab = ctx.table(doc, "space", "", required=True)
    ctx.keys(tab, ("preset", "only", "parameters", "fixed"), "space")
    preset = ctx.string(tab, "preset", "space", choices=PRESETS)
    params: list[Parameter] = []
    if preset == "paper":
        params = list(paper_space().parameters)
    elif preset == "model":
        if not callable(getattr(model, "space", None)):
            raise ctx.fail("space", f"preset = 'model': model {model.name!r} has no space()")
        params = list(model.space().parameters)
    if "only" in tab:
        only = tab["only"]
        if preset is None:
            raise ctx.fail("space", "only = ...: needs a preset to choose from")
        names = [p.name for p in params]
        if not isinstance(only, list) or not only or not all(isinstance(n, str) for n in only):
            raise ctx.fail("space", f"only = {only!r}: must be a non-empty list of names")
        bad = [n for n in only if n not in names]
        if bad:
            raise ctx.fail("space", f"only = {only!r}: {', '.join(bad)} not in preset {preset!r} "
                                    f"({', '.join(names)})")
        params = [p for p in params if p.name in only]
    explicit = ctx.table(tab, "parameters", "space")
    for name, ptab in explicit.items():
        where = f"space.parameters.{name}"
        p = _parse_parameter(ctx, name, ptab, where)
        idx = [i for i, q in enumerate(params) if q.name == name]
        if idx:
            params[idx[0]] = p
        else:
            params.append(p)
    if not params:
        raise ctx.fail("space", "no parameters: give preset = 'paper' | 'model' or "
                                "[space.parameters.NAME] tables")
    fixed = ctx.table(tab, "fixed", "space")
    for k in fixed:
        ctx.number(fixed, k, "space.fixed")
    try:
        space = ParameterSpace(tuple(params), fixed={k: float(v) for k, v in fixed.items()})
    except ValueError as err:
        raise ctx.fail("space", str(err)) from None
    if callable(getattr(model, "space", None)):
        needed = set(model.space().names)
        missing = sorted(needed - set(space.names) - set(space.fixed))
        if missing:
            raise ctx.fail("space", f"model {model.name!r} needs parameter(s) "
                                    f"{', '.join(missing)}; vary them or fix them in "
                                    "[space.fixed]")
    return space


def _parse_design(ctx: _Ctx, doc: Mapping, space: ParameterSpace) -> designs.Design:
    tab = ctx.table(doc, "design", "", required=True)
    ctx.keys(tab, ("scheme", "size", "seed", "options", "points"), "design")
    scheme = ctx.string(tab, "scheme", "design", required=True, choices=designs.SCHEMES)
    size_opt = _SIZE_OPTION.get(scheme)
    if size_opt is None and "size" in tab:
        raise ctx.fail("design", f"size = {tab['size']!r}: a {scheme!r} design takes no size")
    size = ctx.integer(tab, "size", "design", required=size_opt is not None, minimum=1)
    if scheme in ("factorial", "given") and "seed" in tab:
        raise ctx.fail("design", f"seed = {tab['seed']!r}: a {scheme!r} design is not random")
    seed = ctx.integer(tab, "seed", "design", default=0, minimum=0)
    options = ctx.table(tab, "options", "design")
    ctx.keys(options, _SCHEME_OPTIONS[scheme] or ("(none)",), "design.options")
    if "calc_second_order" in options:
        ctx.boolean(options, "calc_second_order", "design.options")
    if "num_levels" in options:
        ctx.integer(options, "num_levels", "design.options", minimum=2)
    if scheme != "given" and "points" in tab:
        raise ctx.fail("design", "points = ...: only for scheme = 'given'")
    try:
        if scheme == "factorial":
            return designs.factorial(space)
        if scheme == "given":
            points = tab.get("points")
            if not isinstance(points, list) or not points:
                raise ctx.fail("design", f"points = {points!r}: scheme 'given' needs a non-empty "
                                         "list of points")
            for i, row in enumerate(points):
                if (not isinstance(row, list) or len(row) != space.dim
                        or not all(isinstance(v, (int, float)) and not isinstance(v, bool)
                                   for v in row)):
                    raise ctx.fail("design", f"points[{i}] = {row!r}: need {space.dim} numbers "
                                             f"({', '.join(space.names)})")
            return designs.given(space, points)
        func = {"saltelli": designs.saltelli, "lhs": designs.lhs,
                "sobol_qmc": designs.sobol_points, "morris": designs.morris}[scheme]
        return func(space, size, seed=seed, **options)
    except StudyError:
        raise
    except ValueError as err:
        raise ctx.fail("design", str(err)) from None


def _parse_run(ctx: _Ctx, doc: Mapping) -> RunOptions:
    tab = ctx.table(doc, "run", "")
    ctx.keys(tab, ("seed", "replicates", "independent", "backend", "workers", "address"), "run")
    address = ctx.string(tab, "address", "run")
    backend = ctx.string(tab, "backend", "run", "local", choices=BACKENDS)
    if address is not None and backend != "dask":
        raise ctx.fail("run", f"address = {address!r}: needs backend = 'dask' "
                              f"(backend is {backend!r})")
    return RunOptions(seed=ctx.integer(tab, "seed", "run", 0, minimum=0),
                      replicates=ctx.integer(tab, "replicates", "run", 1, minimum=1),
                      independent=ctx.boolean(tab, "independent", "run"),
                      backend=backend,
                      workers=ctx.integer(tab, "workers", "run", None, minimum=1),
                      address=address)


def load_study(path) -> Study:
    """Read and validate a study file; every error is a :class:`StudyError` naming file and key."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"study file {str(path)!r} not found")
    ctx = _Ctx(path)
    try:
        doc = tomllib.loads(path.read_text(encoding="utf-8"))
    except tomllib.TOMLDecodeError as err:
        raise StudyError(f"{path}: invalid TOML: {err}") from None
    except UnicodeDecodeError as err:
        raise StudyError(f"{path}: not UTF-8 text: {err}") from None
    ctx.keys(doc, _TOP_KEYS, "")
    name = ctx.string(doc, "name", "", path.stem)
    if not name or not all(c.isalnum() or c in "-_." for c in name):
        raise ctx.fail("", f"name = {name!r}: use letters, digits, '-', '_' or '.'")

    mtab = ctx.table(doc, "model", "", required=True)
    ctx.keys(mtab, ("name", "config"), "model")
    model_name = ctx.string(mtab, "name", "model", required=True)
    model_config = ctx.table(mtab, "config", "model")
    try:
        model = make_model(model_name, **model_config)
    except ValueError as err:
        raise ctx.fail("model", str(err)) from None

    space = _parse_space(ctx, doc, model)
    design = _parse_design(ctx, doc, space)
    run = _parse_run(ctx, doc)

    stab = ctx.table(doc, "store", "", required=True)
    ctx.keys(stab, ("path",), "store")
    store_rel = ctx.string(stab, "path", "store", required=True)
    if not store_rel.strip():
        raise ctx.fail("store", "path = '': must name a directory")
    store_path = (path.parent / store_rel).resolve()
    if store_path.exists() and not store_path.is_dir():
        raise ctx.fail("store", f"path = {store_rel!r}: {store_path} exists and is not a directory")

    return Study(path=path.resolve(), name=name,
                 description=ctx.string(doc, "description", "", ""),
                 model_name=model_name, model_config=model_config, model=model, space=space,
                 design=design, run=run, store_path=store_path,
                 analyses=ctx.table(doc, "analyses", ""))
