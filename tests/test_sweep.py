"""The sweep engine: seeds independent of execution, failed runs as rows, resumable."""

from __future__ import annotations

import os
import re

import pytest

from hybridkit import SweepRun, read_sweep, run_sweep, spawn_seeds, sweep_grid
from hybridkit.errors import ParameterError, SweepDatasetError, SweepDataWarning
from hybridkit.records.sweep import dataset_lock, execute


def area(parameters, seed):
    if parameters["width"] < 0:
        raise ValueError(f"width {parameters['width']} < 0")
    return {"area": parameters["width"] * parameters["height"], "tags": [seed % 7, 1]}


@pytest.fixture(scope="module")
def client():
    from distributed import Client

    with Client(processes=False, n_workers=1, threads_per_worker=2, dashboard_address=None) as c:
        yield c


def test_seeds_come_from_one_seed_sequence_whatever_the_count():
    assert spawn_seeds(1, 5) == spawn_seeds(1, 12)[:5]
    assert len(set(spawn_seeds(1, 1000))) == 1000
    assert spawn_seeds(1, 3) != spawn_seeds(2, 3)


def test_a_failing_run_is_a_row_with_its_error():
    row = execute(area, SweepRun("r-1", {"width": -1.0, "height": 2.0}, 3))
    assert row["status"] == "failed"
    assert row["error"] == "ValueError: width -1.0 < 0"
    ok = execute(area, SweepRun("r-2", {"width": 2.0, "height": 3.0}, 3))
    assert (ok["status"], ok["error"], ok["area"], ok["seed"]) == ("ok", "", 6.0, 3)
    assert ok["wall_s"] >= 0


def test_a_sweep_writes_every_run_and_a_rerun_does_nothing(client, tmp_path):
    points = sweep_grid({"width": [1.0, -2.0, 3.0], "height": [1.0, 10.0]})
    seeds = spawn_seeds(4, len(points))
    runs = [SweepRun(f"run-{i}", p, s) for i, (p, s) in enumerate(zip(points, seeds, strict=True))]
    seen = []
    first = run_sweep(area, runs, tmp_path / "data", client, seen.append)
    assert (first.done, first.failed, first.skipped, first.total) == (6, 2, 0, 6)
    assert [s.done for s in seen] == [1, 2, 3, 4, 5, 6]
    rows = read_sweep(tmp_path / "data")
    assert [r["run_id"] for r in rows] == [f"run-{i}" for i in range(6)]
    by_id = {r["run_id"]: r for r in rows}
    assert by_id["run-1"]["area"] == 10.0
    assert by_id["run-2"]["status"] == "failed"
    assert by_id["run-0"]["tags"] == f"{seeds[0] % 7} 1"  # lists stored as text
    again = run_sweep(area, runs, tmp_path / "data", client)
    assert (again.done, again.skipped) == (0, 6)
    (tmp_path / "data" / "run-4.parquet").unlink()
    stale = tmp_path / "data" / ".run-4.k1ll3d.tmp"  # what a sweep killed mid-write leaves
    stale.write_bytes(b"PAR1 half a row")
    resumed = run_sweep(area, runs, tmp_path / "data", client)
    assert (resumed.done, resumed.skipped) == (1, 5)
    assert not stale.exists()

    def untimed(table):
        return [{k: v for k, v in row.items() if k != "wall_s"} for row in table]

    assert untimed(read_sweep(tmp_path / "data")) == untimed(rows)


def test_run_ids_must_be_unique(client, tmp_path):
    runs = [SweepRun("same", {"width": 1.0, "height": 1.0}), SweepRun("same")]
    with pytest.raises(ParameterError, match=r"run ids must be unique; repeated: \['same'\]"):
        run_sweep(area, runs, tmp_path, client)


def small_runs(height=1.0):
    return [SweepRun(f"run-{i}", {"width": float(i), "height": height}, i) for i in range(4)]


def test_a_resumed_sweep_redoes_runs_whose_parameters_changed(client, tmp_path):
    data = tmp_path / "data"
    run_sweep(area, small_runs(1.0), data, client, identity="spec-a")
    changed = run_sweep(
        area, small_runs(1.0)[:2] + small_runs(5.0)[2:], data, client, identity="spec-a"
    )
    assert (changed.done, changed.skipped) == (2, 2)  # same ids, other parameters: redone
    assert [r["area"] for r in read_sweep(data)] == [0.0, 1.0, 10.0, 15.0]


def test_a_folder_made_by_another_sweep_is_refused_unless_started_over(client, tmp_path):
    data = tmp_path / "data"
    run_sweep(area, small_runs(1.0), data, client, identity="spec-a")
    with pytest.raises(SweepDatasetError, match=r"holds the runs of another sweep \('spec-a'"):
        run_sweep(area, small_runs(2.0), data, client, identity="spec-b")
    fresh = run_sweep(area, small_runs(2.0), data, client, identity="spec-b", restart=True)
    assert (fresh.done, fresh.skipped) == (4, 0)
    assert [r["area"] for r in read_sweep(data)] == [0.0, 2.0, 4.0, 6.0]


def test_damaged_or_foreign_files_are_left_out_and_redone(client, tmp_path):
    data = tmp_path / "data"
    runs = small_runs()
    run_sweep(area, runs, data, client)
    whole = (data / "run-1.parquet").read_bytes()
    (data / "run-1.parquet").write_bytes(whole[: len(whole) // 2])  # truncated
    (data / "run-2.parquet").write_bytes(b"PAR1 not really parquet")  # garbage
    (data / "run-3.parquet").write_bytes((data / "run-0.parquet").read_bytes())  # copied over
    with pytest.warns(SweepDataWarning, match="3 file"):
        rows = read_sweep(data)
    assert [r["run_id"] for r in rows] == ["run-0"]  # run-0 counted once, not twice
    again = run_sweep(area, runs, data, client)
    assert (again.done, again.skipped) == (3, 1)
    assert [r["area"] for r in read_sweep(data)] == [0.0, 1.0, 2.0, 3.0]


def test_two_sweeps_into_one_folder_do_not_race(client, tmp_path):
    data = tmp_path / "data"
    with (
        dataset_lock(data),  # another sweep is writing it
        pytest.raises(SweepDatasetError, match="being written by another sweep"),
    ):
        run_sweep(area, small_runs(), data, client)
    assert run_sweep(area, small_runs(), data, client).done == 4
    assert not list(data.glob("*.tmp"))


RESULTS = ({"z": 1 + 2j}, {"run_id": "elsewhere"}, {"nested": [[1, 2]]})


def returns(parameters, seed):
    return RESULTS[parameters["case"]]


@pytest.mark.parametrize(
    ("case", "message"),
    [
        (0, r"returned z = \(1\+2j\) \(complex\), which a table cannot hold"),
        (1, r"returned \['run_id'\], which are the sweep's own columns"),
        (2, "which a table cannot hold"),
    ],
)
def test_a_run_returning_what_a_row_cannot_hold_is_a_failed_row(client, tmp_path, case, message):
    runs = [SweepRun("only", {"case": case}, 0)]
    run_sweep(returns, runs, tmp_path / "data", client)
    (row,) = read_sweep(tmp_path / "data")
    assert row["run_id"] == "only"
    assert row["status"] == "failed"
    assert re.search(message, row["error"])


def test_a_full_disk_is_one_error_and_keeps_the_rows_written(client, tmp_path, monkeypatch):
    import pyarrow.parquet as pq

    data = tmp_path / "data"
    run_sweep(area, small_runs()[:2], data, client)
    original = pq.write_table

    def full(*arguments, **keywords):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(pq, "write_table", full)
    with pytest.raises(SweepDatasetError, match=r"No space left on device; every run written"):
        run_sweep(area, small_runs(), data, client)
    monkeypatch.setattr(pq, "write_table", original)
    assert [r["run_id"] for r in read_sweep(data)] == ["run-0", "run-1"]
    assert not list(data.glob("*.tmp"))


def dies(parameters, seed):
    if parameters["die"]:
        os._exit(3)  # the worker process dies under the run
    return {"fine": 1}


def test_a_run_that_kills_its_worker_is_a_failed_row(tmp_path):
    import dask
    from distributed import Client, LocalCluster

    with (
        dask.config.set({"distributed.scheduler.allowed-failures": 0}),
        LocalCluster(n_workers=1, threads_per_worker=1, dashboard_address=None) as cluster,
        Client(cluster) as killing,
    ):
        runs = [SweepRun("b", {"die": True}, 0)]
        state = run_sweep(dies, runs, tmp_path / "data", killing)
        again = run_sweep(dies, runs, tmp_path / "data", killing)
    assert (state.done, state.failed) == (1, 1)
    assert (again.done, again.skipped) == (0, 1)  # recorded: a rerun does not meet it again
    (row,) = read_sweep(tmp_path / "data")
    assert row["status"] == "failed"
    assert "KilledWorker" in row["error"]
