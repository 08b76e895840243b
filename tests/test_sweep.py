"""The sweep engine: seeds independent of execution, failed runs as rows, resumable."""

from __future__ import annotations

import pytest

from hybridkit import SweepRun, read_sweep, run_sweep, spawn_seeds, sweep_grid
from hybridkit.errors import ParameterError
from hybridkit.sweep import execute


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
    resumed = run_sweep(area, runs, tmp_path / "data", client)
    assert (resumed.done, resumed.skipped) == (1, 5)

    def untimed(table):
        return [{k: v for k, v in row.items() if k != "wall_s"} for row in table]

    assert untimed(read_sweep(tmp_path / "data")) == untimed(rows)


def test_run_ids_must_be_unique(client, tmp_path):
    runs = [SweepRun("same", {"width": 1.0, "height": 1.0}), SweepRun("same")]
    with pytest.raises(ParameterError, match=r"run ids must be unique; repeated: \['same'\]"):
        run_sweep(area, runs, tmp_path, client)
