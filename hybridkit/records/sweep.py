"""Parameter sweeps on Dask: many deterministic runs, resumable, on a laptop or a cluster.

A sweep applies one picklable, deterministic function ``run(parameters, seed) -> row``
(a scenario run's summary) to a list of [`SweepRun`][hybridkit.records.sweep.SweepRun]
on a ``distributed`` client, and writes each finished run as it finishes: one Parquet
file per run in a dataset folder, written under a temporary name and renamed. So:

- an interrupted sweep (Ctrl-C, a killed worker, a killed client) loses no finished run,
  and running it again skips what is done and does only the rest
  ([`run_sweep`][hybridkit.records.sweep.run_sweep]);
- a run that raises is a row with ``status = "failed"`` and its ``error``, not a lost
  sweep;
- seeds come from one ``numpy.random.SeedSequence``
  ([`spawn_seeds`][hybridkit.records.sweep.spawn_seeds]), so the table is the same
  whatever the number of workers or their order.

Every row has ``run_id``, ``run_key`` (a hash of the run's parameters and seed), the
run's parameters (as named), ``seed``, ``status`` (``"ok"``/``"failed"``), ``error`` and
``wall_s``, then what the function returned. A run counts as done only if its file holds
a readable row of that run id *and* that key, so a resumed sweep whose runs changed does
them again. The folder remembers which sweep made it (``identity``, in
``sweep.json``): another sweep is refused unless told to start over, and a lock keeps two
sweeps from writing one folder at once. A run that kills its worker, returns a value a
table cannot hold or a reserved column name is a failed row too.

[`local_client`][hybridkit.records.sweep.local_client] starts a ``LocalCluster`` of
single-threaded worker processes whose BLAS uses one thread each, as a sweep wants.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import math
import os
import tempfile
import time
import warnings
from collections.abc import Callable, Iterable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from hybridkit.errors import ParameterError, SweepDatasetError, SweepDataWarning
from hybridkit.validation import require_module, user_stacklevel

Row = dict[str, Any]

RESERVED = ("run_id", "run_key", "seed", "status", "error", "wall_s")
"""Columns every row has; a run function may not return them."""

MANIFEST = "sweep.json"
LOCK = ".lock"
RunFunction = Callable[[Mapping[str, Any], int], Mapping[str, Any]]

ONE_BLAS_THREAD = dict.fromkeys(("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"), "1")
"""Environment that keeps each worker's linear algebra on one thread."""


@dataclass(frozen=True)
class SweepRun:
    """One run of a sweep: its id (unique, a file name), parameters and seed."""

    run_id: str
    parameters: Mapping[str, Any] = field(default_factory=dict)
    seed: int = 0


@dataclass(frozen=True)
class SweepProgress:
    """How far a sweep is: runs done (this time and before), failed, and to do."""

    done: int
    failed: int
    total: int
    skipped: int


def spawn_seeds(master: int, count: int) -> list[int]:
    """``count`` independent seeds from ``numpy.random.SeedSequence(master)``, in order."""
    return [
        int(child.generate_state(1)[0]) for child in np.random.SeedSequence(master).spawn(count)
    ]


def run_key(run: SweepRun) -> str:
    """A hash of ``run``'s parameters and seed: what its row was computed from."""
    text = json.dumps([_jsonable(run.parameters), int(run.seed)], sort_keys=True)
    return hashlib.sha256(text.encode()).hexdigest()[:20]


def _jsonable(value: Any) -> Any:
    if isinstance(value, Mapping):
        return {str(k): _jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_jsonable(v) for v in value]
    if isinstance(value, np.generic):
        return value.item()
    return value


def _base_row(run: SweepRun) -> Row:
    return {"run_id": run.run_id, "run_key": run_key(run), **run.parameters, "seed": run.seed}


def failed_row(run: SweepRun, error: str, wall_s: float = math.nan) -> Row:
    """The row of a run that did not finish (``error`` says why)."""
    return {**_base_row(run), "status": "failed", "error": error, "wall_s": wall_s}


def execute(function: RunFunction, run: SweepRun) -> Row:
    """``function(run.parameters, run.seed)`` as a row; an exception, a reserved column or a
    value no table can hold becomes a failed row."""
    started = time.perf_counter()
    try:
        result = dict(function(run.parameters, run.seed))
    except Exception as error:  # a failed run is data, not the end of the sweep
        return failed_row(run, f"{type(error).__name__}: {error}", time.perf_counter() - started)
    problem = _unstorable(result, run.parameters)
    if problem:
        return failed_row(run, problem, time.perf_counter() - started)
    row = {**_base_row(run), "status": "ok", "error": "", **result}
    row["wall_s"] = time.perf_counter() - started
    return row


def _storable(value: Any) -> bool:
    if value is None or isinstance(value, (bool, int, float, str, np.bool_, np.number)):
        return not isinstance(value, np.complexfloating)
    if isinstance(value, (list, tuple)):
        return all(_storable(v) and not isinstance(v, (list, tuple)) for v in value)
    return False


def _unstorable(result: Mapping[str, Any], parameters: Mapping[str, Any]) -> str:
    """Why ``result`` cannot be a row ("" if it can)."""
    clashes = sorted(k for k in result if k in RESERVED)
    if clashes:
        return (
            f"the run returned {clashes}, which are the sweep's own columns "
            f"({', '.join(RESERVED)}); rename them"
        )
    changed = sorted(k for k in result if k in parameters and result[k] != parameters[k])
    if changed:
        return (
            f"the run returned {changed} with other values than its parameters "
            f"({', '.join(f'{k} = {result[k]!r}, not {parameters[k]!r}' for k in changed)})"
        )
    for key, value in result.items():
        if not isinstance(key, str):
            return f"the run returned a key {key!r}; expected text"
        if not _storable(value):
            return (
                f"the run returned {key} = {value!r} ({type(value).__name__}), which a table "
                "cannot hold: expected a number, text, a bool, None or a list of them"
            )
    return ""


def _stored_row(path: Path) -> Row | None:
    """The one row of ``path``, or None if the file is not one readable row of its run."""
    pq = require_module("pyarrow.parquet", "hybridkit[sweep]", "a sweep dataset")

    try:
        rows = pq.read_table(path).to_pylist()
    except Exception:
        return None
    if len(rows) != 1 or str(rows[0].get("run_id")) != path.stem:
        return None  # several rows, or another run's file copied over this name
    row: Row = rows[0]
    return row


def completed_runs(dataset: Path) -> dict[str, str]:
    """``run_id -> run_key`` of the runs whose file in ``dataset`` is whole and theirs."""
    if not dataset.is_dir():
        return {}
    done = {}
    for path in dataset.glob("*.parquet"):
        row = _stored_row(path)
        if row is not None:
            done[path.stem] = str(row.get("run_key"))
    return done


def write_row(dataset: Path, row: Row) -> Path:
    """One row as ``dataset/<run_id>.parquet``, written atomically (a temporary name of
    its own, then renamed).

    Raises:
        SweepDatasetError: if it cannot be written (a full disk, no permission); the
            rows written before are kept.
    """
    pa = require_module("pyarrow", "hybridkit[sweep]", "a sweep dataset")
    pq = require_module("pyarrow.parquet", "hybridkit[sweep]", "a sweep dataset")

    path = dataset / f"{row['run_id']}.parquet"
    try:
        dataset.mkdir(parents=True, exist_ok=True)
        handle, temporary = tempfile.mkstemp(
            dir=dataset, prefix=f".{row['run_id']}.", suffix=".tmp"
        )
        os.close(handle)
        try:
            pq.write_table(pa.Table.from_pylist([_plain(row)]), temporary)
            os.replace(temporary, path)
        finally:
            with contextlib.suppress(FileNotFoundError):
                os.unlink(temporary)
    except OSError as error:
        raise SweepDatasetError(
            f"cannot write {path}: {error.strerror or error}; every run written before is "
            "kept: make room and run the same sweep again to do the rest"
        ) from error
    return path


def read_sweep(dataset: Path | str) -> list[Row]:
    """Every row of a sweep dataset, sorted by ``run_id``. A file that is not one
    readable row of its run (truncated, garbage, another run's copied over it) is left
    out, with one [`SweepDataWarning`][hybridkit.errors.SweepDataWarning] naming
    them."""
    folder = Path(dataset)
    rows: list[Row] = []
    skipped = []
    for path in sorted(folder.glob("*.parquet")):
        row = _stored_row(path)
        if row is None:
            skipped.append(path.name)
        else:
            rows.append(row)
    if skipped:
        warnings.warn(
            f"{folder}: {len(skipped)} file(s) are not a readable row of their run and are "
            f"left out (the sweep redoes them): {', '.join(skipped[:5])}",
            SweepDataWarning,
            stacklevel=user_stacklevel(),
        )
    return sorted(rows, key=lambda row: str(row["run_id"]))


@contextlib.contextmanager
def dataset_lock(folder: Path) -> Iterator[None]:
    """Hold ``folder``'s lock for the block; another sweep holding it is refused.

    Raises:
        SweepDatasetError: if another process holds it.
    """
    try:
        import fcntl
    except ImportError:  # pragma: no cover - not POSIX: no lock
        yield
        return
    folder.mkdir(parents=True, exist_ok=True)
    with (folder / LOCK).open("a+") as handle:
        try:
            fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            raise SweepDatasetError(
                f"{folder} is being written by another sweep right now; wait for it or "
                "choose another folder"
            ) from None
        try:
            yield
        finally:
            fcntl.flock(handle, fcntl.LOCK_UN)


def claim_dataset(folder: Path, identity: str, restart: bool) -> None:
    """Make ``folder`` this sweep's: record ``identity``, or check the one recorded; a
    row a killed sweep left half written (its temporary file) is removed.

    Raises:
        SweepDatasetError: if another sweep made the folder and ``restart`` is false.
    """
    manifest = folder / MANIFEST
    recorded = None
    if manifest.is_file():
        try:
            recorded = json.loads(manifest.read_text()).get("identity")
        except (OSError, ValueError, AttributeError):
            recorded = "(unreadable)"
    has_rows = any(folder.glob("*.parquet"))
    if restart:
        for path in folder.glob("*.parquet"):
            path.unlink()
    elif has_rows and recorded != identity:
        made_by = "another sweep" if recorded is not None else "a sweep that recorded no identity"
        raise SweepDatasetError(
            f"{folder} holds the runs of {made_by} ({recorded!r}; this one is {identity!r}): "
            "choose another folder, or start over (which deletes those runs)"
        )
    folder.mkdir(parents=True, exist_ok=True)
    for stale in folder.glob(".*.tmp"):  # a row half written by a sweep that was killed
        stale.unlink(missing_ok=True)  # (under the lock: no other sweep is writing)
    manifest.write_text(json.dumps({"identity": identity}) + "\n")


def run_sweep(
    function: RunFunction,
    runs: Sequence[SweepRun],
    dataset: Path | str,
    client: Any,
    progress: Callable[[SweepProgress], None] | None = None,
    identity: str = "",
    restart: bool = False,
) -> SweepProgress:
    """Run every run not yet in ``dataset`` on ``client``; write each as it finishes.

    Args:
        function: Picklable and deterministic: ``function(parameters, seed) -> mapping``.
        runs: The sweep; run ids must be unique.
        dataset: The folder of one Parquet file per finished run.
        client: A ``distributed.Client`` (local or connected to a cluster).
        progress: Called after each finished run.
        identity: What makes this sweep itself (a hash of its specification); a folder
            made by a sweep of another identity is refused.
        restart: Delete the folder's runs first and start over.

    Raises:
        ParameterError: if two runs share an id.
        SweepDatasetError: if the folder belongs to another sweep, is being written by
            one, or cannot be written.
    """
    ids = [run.run_id for run in runs]
    if len(set(ids)) != len(ids):
        repeated = sorted({i for i in ids if ids.count(i) > 1})
        raise ParameterError(f"run ids must be unique; repeated: {repeated[:5]}")
    folder = Path(dataset)
    with dataset_lock(folder):
        claim_dataset(folder, identity, restart)
        done = completed_runs(folder)
        todo = [run for run in runs if done.get(run.run_id) != run_key(run)]
        state = SweepProgress(0, 0, len(runs), len(runs) - len(todo))
        if not todo:
            return state
        as_completed = require_module("distributed", "hybridkit[sweep]", "a sweep").as_completed

        futures = client.map(execute, [function] * len(todo), todo, pure=False)
        of = {future.key: run for future, run in zip(futures, todo, strict=True)}
        for future in as_completed(futures):
            try:
                row = future.result()
            except Exception as error:  # the worker died under the run (KilledWorker ...)
                row = failed_row(of[future.key], f"{type(error).__name__}: {error}")
            write_row(folder, row)
            failed = state.failed + (row["status"] != "ok")
            state = SweepProgress(state.done + 1, failed, state.total, state.skipped)
            if progress is not None:
                progress(state)
    return state


def local_client(workers: int) -> Any:
    """A ``distributed.Client`` on a new ``LocalCluster`` of ``workers`` single-threaded
    processes, each with one BLAS thread."""
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
        raise ParameterError(f"workers must be an integer >= 1, got {workers!r}")
    distributed = require_module("distributed", "hybridkit[sweep]", "a sweep")
    Client, LocalCluster = distributed.Client, distributed.LocalCluster

    cluster = LocalCluster(
        n_workers=workers,
        threads_per_worker=1,
        processes=True,
        dashboard_address=":0",  # a free port: sweeps side by side do not clash
        env=dict(ONE_BLAS_THREAD),
    )
    return Client(cluster)


def _plain(row: Row) -> Row:
    """Values Parquet can store: lists become space-separated text, NaN-free floats."""
    plain: Row = {}
    for key, value in row.items():
        if isinstance(value, (list, tuple)):
            plain[key] = " ".join(map(str, value))
        elif isinstance(value, np.generic):
            plain[key] = value.item()
        elif isinstance(value, float) and math.isnan(value):
            plain[key] = None
        else:
            plain[key] = value
    return plain


def grid(values: Mapping[str, Iterable[Any]]) -> list[dict[str, Any]]:
    """Every combination of the listed values, in order (``{}`` for no key)."""
    combinations: list[dict[str, Any]] = [{}]
    for key, options in values.items():
        combinations = [{**c, key: option} for c in combinations for option in options]
    return combinations
