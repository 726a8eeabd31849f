"""Run stores: every finished model run, keyed by what fixes its result.

One small interface, :class:`RunStore`, with two implementations (as emcee's memory and HDF5
backends):

* :class:`MemoryStore` — a dict in the current process (tests, notebooks, throw-away studies);
* :class:`DirectoryStore` — a directory on disk, crash-safe and safe for concurrent writers.

Run keys
--------
A run is identified by :func:`run_key`, the SHA-256 of a canonical JSON document holding the model
name, the model version, the model configuration, the parameters and the seed. Parameters are
sorted by name and each value is written with :data:`KEY_DIGITS` = 12 significant digits, so
values that differ only by floating-point noise (``10 ** 9.0`` against ``1e9``, a value read back
from CSV) get the same key, while any difference a user can type gets a different one. The model
configuration is written exactly (``json.dumps(..., sort_keys=True)``). Bumping the model version
therefore invalidates every stored run of that model.

On-disk layout (:class:`DirectoryStore`)
----------------------------------------
::

    ROOT/store.json              format marker
    ROOT/runs/ab/abcdef....json  one record per run (parameters, responses, status, reason, ...)
    ROOT/curves/ab/abcdef....npy its force-displacement curve, (n, 2) float64, if any

Each file is written to a unique temporary file in the target directory, flushed, ``fsync``-ed and
moved into place with :func:`os.replace` (atomic on POSIX and Windows). The curve is written
before the record, so a record's presence is the commit point: a run interrupted anywhere
(``kill -9`` included) is either completely stored or absent. Several processes can write at
once: each run has its own files, temporary names never collide, and two writers of the same key
write the same result (the last replace wins). Stale temporary files from killed writers start
with ``.tmp-`` and are ignored (:meth:`DirectoryStore.clean` removes them).
"""

from __future__ import annotations

import abc
import hashlib
import json
import math
import os
import tempfile
from collections.abc import Iterable, Iterator, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:  # pandas is imported only where frames are made (light worker processes)
    import pandas as pd

KEY_DIGITS = 12
"""Significant digits of each parameter value in a run key."""

STATUSES = ("ok", "failed")
FORMAT = "cohesion-sa run store"
FORMAT_VERSION = 1

__all__ = [
    "KEY_DIGITS",
    "DirectoryStore",
    "MemoryStore",
    "RunRecord",
    "RunStore",
    "open_store",
    "run_key",
]


def _json_default(obj):
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, (set, frozenset)):
        return sorted(obj)
    if isinstance(obj, Path):
        return str(obj)
    raise TypeError(f"not JSON-serialisable: {obj!r} ({type(obj).__name__})")


def _canonical_value(value) -> str:
    v = float(value)
    if not math.isfinite(v):
        raise ValueError(f"run key: parameter value {value!r} is not finite")
    v = v + 0.0  # -0.0 -> 0.0
    return format(v, f".{KEY_DIGITS - 1}e")


def run_key(model_name: str, model_version: str, config: Mapping, params: Mapping[str, float],
            seed: int) -> str:
    """SHA-256 hex digest identifying one run.

    Parameters
    ----------
    model_name, model_version : str
        The model's identity; a new version never reuses old runs.
    config : mapping
        The model's JSON-able configuration (:meth:`Model.config`), hashed exactly.
    params : mapping of str to float
        Physical parameter values (varied and fixed); order does not matter. Each value is
        rounded to :data:`KEY_DIGITS` significant digits.
    seed : int
        The run's seed.
    """
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)):
        raise ValueError(f"run key: seed={seed!r}; need an integer")
    doc = {
        "model": str(model_name),
        "version": str(model_version),
        "config": config,
        "params": {str(k): _canonical_value(params[k]) for k in sorted(params)},
        "seed": int(seed),
    }
    text = json.dumps(doc, sort_keys=True, separators=(",", ":"), default=_json_default)
    return hashlib.sha256(text.encode()).hexdigest()


@dataclass(frozen=True, eq=False)
class RunRecord:
    """One finished run (successful or failed).

    Attributes
    ----------
    key : str
        :func:`run_key` of the run.
    model, version : str
        Model name and version.
    params : dict of str to float
        Physical parameter values the model was called with.
    seed : int
    status : {"ok", "failed"}
    reason : str
        Why the run failed (exception type and message, or the non-finite responses); ``""`` if ok.
    responses : dict of str to float
        Scalar responses; NaN (or absent) for a failed run.
    wall_time : float
        Seconds spent in the model's ``evaluate``.
    curve : ndarray of shape (n, 2) or None
        Displacement (mm), force (N).
    meta : dict
        JSON-able extras from the model.
    """

    key: str
    model: str
    version: str
    params: dict
    seed: int
    status: str
    reason: str = ""
    responses: dict = field(default_factory=dict)
    wall_time: float = float("nan")
    curve: np.ndarray | None = None
    meta: dict = field(default_factory=dict)

    def __post_init__(self):
        if self.status not in STATUSES:
            raise ValueError(f"run status {self.status!r}; allowed: {', '.join(STATUSES)}")
        if self.status == "failed" and not self.reason:
            raise ValueError("a failed run needs a reason")
        if self.curve is not None:
            curve = np.asarray(self.curve, dtype=float)
            if curve.ndim != 2 or curve.shape[1] != 2:
                raise ValueError(f"run curve has shape {curve.shape}; need (n, 2)")
            object.__setattr__(self, "curve", curve)

    @property
    def ok(self) -> bool:
        return self.status == "ok"

    def to_json(self) -> dict:
        """The record without its curve, as a JSON-able dict (NaN written as null)."""
        return {
            "key": self.key,
            "model": self.model,
            "version": self.version,
            "params": {k: float(v) for k, v in self.params.items()},
            "seed": int(self.seed),
            "status": self.status,
            "reason": self.reason,
            "responses": {k: _finite_or_none(v) for k, v in self.responses.items()},
            "wall_time": _finite_or_none(self.wall_time),
            "has_curve": self.curve is not None,
            "meta": self.meta,
        }

    @classmethod
    def from_json(cls, doc: Mapping, curve: np.ndarray | None = None) -> RunRecord:
        return cls(
            key=doc["key"],
            model=doc["model"],
            version=doc["version"],
            params=dict(doc["params"]),
            seed=int(doc["seed"]),
            status=doc["status"],
            reason=doc.get("reason", ""),
            responses={k: (np.nan if v is None else float(v))
                       for k, v in doc.get("responses", {}).items()},
            wall_time=np.nan if doc.get("wall_time") is None else float(doc["wall_time"]),
            curve=curve,
            meta=dict(doc.get("meta", {})),
        )


def _finite_or_none(v):
    v = float(v)
    return v if math.isfinite(v) else None


class RunStore(abc.ABC):
    """Interface shared by every run store.

    Implementations provide :meth:`put`, :meth:`get`, :meth:`keys` and :meth:`discard`;
    everything else is built on those.
    """

    #: True when worker processes may write to the store themselves (a shared directory).
    shared: bool = False

    @abc.abstractmethod
    def put(self, record: RunRecord) -> None:
        """Store ``record`` at once, replacing any record with the same key."""

    @abc.abstractmethod
    def get(self, key: str, *, curve: bool = True) -> RunRecord | None:
        """The record for ``key`` (with its curve unless ``curve=False``), or ``None``."""

    @abc.abstractmethod
    def keys(self) -> list[str]:
        """Keys of every stored run."""

    @abc.abstractmethod
    def discard(self, key: str) -> None:
        """Remove the run ``key`` if present."""

    # -- built on the four methods above ------------------------------------------------------
    def __contains__(self, key: str) -> bool:
        return self.get(key, curve=False) is not None

    def __len__(self) -> int:
        return len(self.keys())

    def records(self, keys: Iterable[str] | None = None, *, curve: bool = False
                ) -> Iterator[RunRecord]:
        """Stored records for ``keys`` (all if ``None``); absent keys are skipped."""
        for k in self.keys() if keys is None else keys:
            rec = self.get(k, curve=curve)
            if rec is not None:
                yield rec

    def curve(self, key: str) -> np.ndarray | None:
        """The force–displacement curve of run ``key`` (``None`` if it has none)."""
        rec = self.get(key)
        if rec is None:
            raise KeyError(f"no run with key {key!r} in {self!r}")
        return rec.curve

    def status_of(self, keys: Iterable[str]) -> dict[str, str]:
        """``{key: "ok" | "failed" | "missing"}`` for each key."""
        out = {}
        for k in keys:
            rec = self.get(k, curve=False)
            out[k] = "missing" if rec is None else rec.status
        return out

    def to_frame(self, keys: Iterable[str] | None = None) -> pd.DataFrame:
        """Responses as a DataFrame, one row per stored run.

        Columns: parameter names, response names, ``status``, ``reason``, ``seed``, ``key``,
        ``wall_time``, ``model``, ``version``. Responses of failed runs are NaN.
        """
        return records_frame(self.records(keys))

    def to_parquet(self, path, keys: Iterable[str] | None = None) -> Path:
        """Write :meth:`to_frame` to a Parquet file (atomically) and return its path."""
        path = Path(path)
        frame = self.to_frame(keys)
        path.parent.mkdir(parents=True, exist_ok=True)
        _atomic_write(path, lambda f: frame.to_parquet(f, index=False))
        return path


META_COLUMNS = ("status", "reason", "seed", "key", "wall_time", "model", "version")


def records_frame(records: Iterable[RunRecord]) -> pd.DataFrame:
    """DataFrame of records: parameter columns, response columns, then :data:`META_COLUMNS`."""
    import pandas as pd

    records = list(records)
    pnames: dict[str, None] = {}
    rnames: dict[str, None] = {}
    for r in records:
        pnames.update(dict.fromkeys(r.params))
        rnames.update(dict.fromkeys(r.responses))
    clash = sorted(set(pnames) & set(rnames) | (set(pnames) | set(rnames)) & set(META_COLUMNS))
    if clash:
        raise ValueError(f"parameter/response names clash with store columns: {clash}")
    cols: dict[str, list] = {c: [] for c in (*pnames, *rnames, *META_COLUMNS)}
    for r in records:
        for p in pnames:
            cols[p].append(float(r.params.get(p, np.nan)))
        for q in rnames:
            cols[q].append(float(r.responses.get(q, np.nan)))
        for c in META_COLUMNS:
            cols[c].append(getattr(r, c))
    frame = pd.DataFrame(cols)
    frame["seed"] = frame["seed"].astype("int64")
    frame["wall_time"] = frame["wall_time"].astype(float)
    return frame


class MemoryStore(RunStore):
    """A run store held in this process's memory (not shared with worker processes)."""

    shared = False

    def __init__(self):
        self._runs: dict[str, RunRecord] = {}

    def put(self, record: RunRecord) -> None:
        self._runs[record.key] = record

    def get(self, key: str, *, curve: bool = True) -> RunRecord | None:
        return self._runs.get(key)

    def keys(self) -> list[str]:
        return list(self._runs)

    def discard(self, key: str) -> None:
        self._runs.pop(key, None)

    def __repr__(self) -> str:
        return f"MemoryStore({len(self._runs)} runs)"


def _fsync_dir(path: Path) -> None:
    try:
        fd = os.open(path, os.O_RDONLY)
    except OSError:  # e.g. Windows cannot open directories
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def _atomic_write(path: Path, write) -> None:
    """Call ``write(binary_file)`` on a temporary file, fsync it, and move it onto ``path``."""
    fd, tmp = tempfile.mkstemp(prefix=".tmp-", suffix=path.suffix, dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as f:
            write(f)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except FileNotFoundError:
            pass
        raise
    _fsync_dir(path.parent)


class DirectoryStore(RunStore):
    """A crash-safe run store in a directory (see the module docstring for the layout).

    Parameters
    ----------
    root : path-like
        Created if absent. An existing non-empty directory must be a run store.
    """

    shared = True

    def __init__(self, root):
        self.root = Path(root)
        marker = self.root / "store.json"
        if self.root.exists() and not self.root.is_dir():
            raise ValueError(f"run store path {str(self.root)!r} exists and is not a directory")
        if marker.exists():
            try:
                doc = json.loads(marker.read_text())
            except json.JSONDecodeError as err:
                raise ValueError(f"run store marker {str(marker)!r} is not valid JSON: {err}"
                                 ) from None
            if doc.get("format") != FORMAT or doc.get("version") != FORMAT_VERSION:
                raise ValueError(
                    f"{str(self.root)!r} is not a version-{FORMAT_VERSION} run store "
                    f"(store.json says {doc!r})"
                )
        else:
            if self.root.is_dir() and any(p.name != ".gitkeep" for p in self.root.iterdir()):
                raise ValueError(
                    f"run store path {str(self.root)!r} is a non-empty directory that is not a "
                    "run store (no store.json); choose an empty or new directory"
                )
            self.root.mkdir(parents=True, exist_ok=True)
            text = json.dumps({"format": FORMAT, "version": FORMAT_VERSION}).encode()
            _atomic_write(marker, lambda f: f.write(text))
        (self.root / "runs").mkdir(exist_ok=True)
        (self.root / "curves").mkdir(exist_ok=True)

    # pickled into worker processes as its path only
    def __reduce__(self):
        return (DirectoryStore, (str(self.root),))

    def __repr__(self) -> str:
        return f"DirectoryStore({str(self.root)!r})"

    def _record_path(self, key: str) -> Path:
        _check_key(key)
        return self.root / "runs" / key[:2] / f"{key}.json"

    def _curve_path(self, key: str) -> Path:
        _check_key(key)
        return self.root / "curves" / key[:2] / f"{key}.npy"

    def put(self, record: RunRecord) -> None:
        rpath, cpath = self._record_path(record.key), self._curve_path(record.key)
        if record.curve is not None:
            cpath.parent.mkdir(exist_ok=True)
            curve = np.ascontiguousarray(record.curve, dtype=np.float64)
            _atomic_write(cpath, lambda f: np.save(f, curve, allow_pickle=False))
        text = json.dumps(record.to_json(), default=_json_default, allow_nan=False).encode()
        rpath.parent.mkdir(exist_ok=True)
        _atomic_write(rpath, lambda f: f.write(text))  # the commit point

    def get(self, key: str, *, curve: bool = True) -> RunRecord | None:
        rpath = self._record_path(key)
        try:
            doc = json.loads(rpath.read_bytes())
        except FileNotFoundError:
            return None
        except json.JSONDecodeError as err:  # cannot happen with atomic writes; say so if it does
            raise ValueError(f"corrupt run record {str(rpath)!r}: {err}") from None
        arr = None
        if curve and doc.get("has_curve"):
            arr = np.load(self._curve_path(key), allow_pickle=False)
        return RunRecord.from_json(doc, arr)

    def __contains__(self, key: str) -> bool:
        return self._record_path(key).exists()

    def keys(self) -> list[str]:
        return sorted(p.stem for p in (self.root / "runs").glob("*/*.json")
                      if not p.name.startswith(".tmp-"))

    def discard(self, key: str) -> None:
        for p in (self._record_path(key), self._curve_path(key)):
            try:
                p.unlink()
            except FileNotFoundError:
                pass

    def clean(self) -> int:
        """Delete temporary files left by killed writers; returns how many were removed.

        Only call this while no writer is running.
        """
        n = 0
        for p in self.root.rglob(".tmp-*"):
            p.unlink(missing_ok=True)
            n += 1
        return n


def _check_key(key: str) -> None:
    if not (isinstance(key, str) and len(key) == 64 and all(c in "0123456789abcdef" for c in key)):
        raise ValueError(f"run key {key!r} is not a 64-character SHA-256 hex digest")


def open_store(store) -> RunStore:
    """A :class:`RunStore` as given, or a :class:`DirectoryStore` at a path."""
    if isinstance(store, RunStore):
        return store
    if isinstance(store, (str, os.PathLike)):
        return DirectoryStore(store)
    raise ValueError(f"store={store!r}; need a RunStore or a directory path")
