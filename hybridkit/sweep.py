"""Parameter sweeps on Dask: many deterministic runs, resumable, on a laptop or a cluster.

A sweep applies one picklable, deterministic function ``run(parameters, seed) -> row``
(a scenario run's summary) to a list of :class:`SweepRun` on a ``distributed`` client,
and writes each finished run as it finishes: one Parquet file per run in a dataset
folder, written under a temporary name and renamed. So:

- an interrupted sweep (Ctrl-C, a killed worker, a killed client) loses no finished run,
  and running it again skips what is done and does only the rest (:func:`run_sweep`);
- a run that raises is a row with ``status = "failed"`` and its ``error``, not a lost
  sweep;
- seeds come from one :class:`numpy.random.SeedSequence` (:func:`spawn_seeds`), so the
  table is the same whatever the number of workers or their order.

Every row has ``run_id``, the run's parameters (as named), ``seed``, ``status``
(``"ok"``/``"failed"``), ``error`` and ``wall_s``, then what the function returned.
:func:`local_client` starts a ``LocalCluster`` of single-threaded worker processes whose
BLAS uses one thread each, as a sweep wants.
"""

from __future__ import annotations

import math
import os
import time
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from hybridkit.errors import ParameterError

Row = dict[str, Any]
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


def execute(function: RunFunction, run: SweepRun) -> Row:
    """``function(run.parameters, run.seed)`` as a row; an exception becomes a failed row."""
    started = time.perf_counter()
    row: Row = {"run_id": run.run_id, **run.parameters, "seed": run.seed}
    try:
        result = dict(function(run.parameters, run.seed))
    except Exception as error:  # a failed run is data, not the end of the sweep
        row.update(status="failed", error=f"{type(error).__name__}: {error}")
    else:
        row.update(status="ok", error="")
        row.update(result)
    row["wall_s"] = time.perf_counter() - started
    return row


def completed_runs(dataset: Path) -> set[str]:
    """The run ids that already have their file in ``dataset``."""
    if not dataset.is_dir():
        return set()
    return {path.stem for path in dataset.glob("*.parquet")}


def write_row(dataset: Path, row: Row) -> Path:
    """One row as ``dataset/<run_id>.parquet``, written atomically."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    dataset.mkdir(parents=True, exist_ok=True)
    path = dataset / f"{row['run_id']}.parquet"
    temporary = dataset / f".{row['run_id']}.parquet.tmp"
    pq.write_table(pa.Table.from_pylist([_plain(row)]), temporary)
    os.replace(temporary, path)
    return path


def read_sweep(dataset: Path | str) -> list[Row]:
    """Every row of a sweep dataset, sorted by ``run_id``."""
    import pyarrow.parquet as pq

    folder = Path(dataset)
    rows: list[Row] = []
    for path in sorted(folder.glob("*.parquet")):
        rows.extend(pq.read_table(path).to_pylist())
    return sorted(rows, key=lambda row: str(row["run_id"]))


def run_sweep(
    function: RunFunction,
    runs: Sequence[SweepRun],
    dataset: Path | str,
    client: Any,
    progress: Callable[[SweepProgress], None] | None = None,
) -> SweepProgress:
    """Run every run not yet in ``dataset`` on ``client``; write each as it finishes.

    Args:
        function: Picklable and deterministic: ``function(parameters, seed) -> mapping``.
        runs: The sweep; run ids must be unique.
        dataset: The folder of one Parquet file per finished run.
        client: A ``distributed.Client`` (local or connected to a cluster).
        progress: Called after each finished run.

    Raises:
        ParameterError: if two runs share an id.
    """
    ids = [run.run_id for run in runs]
    if len(set(ids)) != len(ids):
        repeated = sorted({i for i in ids if ids.count(i) > 1})
        raise ParameterError(f"run ids must be unique; repeated: {repeated[:5]}")
    folder = Path(dataset)
    done = completed_runs(folder)
    todo = [run for run in runs if run.run_id not in done]
    state = SweepProgress(0, 0, len(runs), len(runs) - len(todo))
    if not todo:
        return state
    from distributed import as_completed

    futures = client.map(execute, [function] * len(todo), todo, pure=False)
    for future in as_completed(futures):  # type: ignore[no-untyped-call]
        row = future.result()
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
    from distributed import Client, LocalCluster

    cluster = LocalCluster(  # type: ignore[no-untyped-call]
        n_workers=workers,
        threads_per_worker=1,
        processes=True,
        dashboard_address=":0",  # a free port: sweeps side by side do not clash
        env=dict(ONE_BLAS_THREAD),
    )
    return Client(cluster)  # type: ignore[no-untyped-call]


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
