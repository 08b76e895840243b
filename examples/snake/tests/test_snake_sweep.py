"""Sweeps on Dask (issue 12): a real scheduler and two workers on loopback give the table
a local cluster and one worker give; a killed sweep rerun has every run once; a failing
run is a row; a bad spec is refused by name."""

from __future__ import annotations

import math
import os
import re
import signal
import subprocess
import sys
from pathlib import Path

import pytest
from hybridkit_snake.cli import main
from hybridkit_snake.sweep_report import wilson_interval
from hybridkit_snake.sweep_spec import load_sweep_spec
from polling import wait_for

from hybridkit import read_sweep
from hybridkit.errors import ConfigurationError

TIMING = {"wall_s", "wall_time_s", "decision_time_ms_median"}
BIN = Path(sys.executable).parent


def write_spec(folder: Path, body: str) -> Path:
    path = folder / "spec.toml"
    path.write_text(body)
    return path


SMALL = """
[sweep]
scenario = "paper"
runs = 2
seed = 7
strategies = ["fixed", "random", "optimal"]

[vary]
"obstacle.radius" = { uniform = [0.01, 0.06] }
"obstacle.velocity" = { choice = [[0.0055, 0.0045], [0.011, 0.009]] }
"simulation.duration" = [4.0]
"""


def table(folder: Path) -> list[dict]:
    return [
        {k: v for k, v in row.items() if k not in TIMING}
        for row in read_sweep(folder / "runs.parquet")
    ]


def test_a_cluster_a_local_cluster_and_one_worker_give_one_table(tmp_path):
    spec = write_spec(tmp_path, SMALL)
    file = tmp_path / "scheduler.json"
    environment = {**os.environ, "OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1"}
    scheduler = subprocess.Popen(
        [
            str(BIN / "dask"),
            "scheduler",
            "--host",
            "127.0.0.1",
            "--port",
            "0",
            "--no-dashboard",
            "--scheduler-file",
            str(file),
        ],
        env=environment,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    workers = []
    try:
        assert wait_for(file.exists, 60)
        assert wait_for(lambda: "tcp://" in file.read_text(), 10)
        address = __import__("json").loads(file.read_text())["address"]
        workers = [
            subprocess.Popen(
                [str(BIN / "dask"), "worker", address, "--nthreads", "1", "--no-dashboard"],
                env=environment,
                stdout=subprocess.DEVNULL,
                stderr=subprocess.DEVNULL,
            )
            for _ in range(2)
        ]
        from distributed import Client

        with Client(address) as client:
            assert wait_for(lambda: len(client.scheduler_info()["workers"]) == 2, 60)
        assert (
            main(["sweep", str(spec), "--out", str(tmp_path / "cluster"), "--scheduler", address])
            == 0
        )
    finally:
        for process in [*workers, scheduler]:
            process.terminate()
        for process in [*workers, scheduler]:
            process.wait(timeout=30)
    assert main(["sweep", str(spec), "--out", str(tmp_path / "local"), "--workers", "2"]) == 0
    assert main(["sweep", str(spec), "--out", str(tmp_path / "one"), "--workers", "1"]) == 0
    cluster = table(tmp_path / "cluster")
    assert len(cluster) == 6
    assert {row["status"] for row in cluster} == {"ok"}
    assert cluster == table(tmp_path / "local") == table(tmp_path / "one")
    report = (tmp_path / "cluster" / "report.md").read_text()
    assert report.startswith("# Sweep report")
    assert "## Paired differences" in report
    assert "| fixed | optimal | 2 |" in report  # both scenes, paired
    # the strategies played the same drawn scenes
    radius = {(row["strategy"], row["run_id"][-6:]): row["obstacle.radius"] for row in cluster}
    for scene in ("000000", "000001"):
        assert radius["fixed", scene] == radius["random", scene] == radius["optimal", scene]


def test_a_sweep_killed_half_way_and_run_again_has_every_run_once(tmp_path):
    spec = write_spec(
        tmp_path,
        SMALL.replace("runs = 2", "runs = 6").replace(
            '"simulation.duration" = [4.0]', '"simulation.duration" = [12.0]'
        ),
    )
    out = tmp_path / "out"
    child = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "hybridkit_snake.cli",
            "sweep",
            str(spec),
            "--out",
            str(out),
            "--workers",
            "2",
        ],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        start_new_session=True,  # its local cluster's workers die with it
    )
    dataset = out / "runs.parquet"
    assert wait_for(lambda: dataset.is_dir() and len(list(dataset.glob("*.parquet"))) >= 3, 120)
    os.killpg(child.pid, signal.SIGKILL)
    child.wait(timeout=30)
    before = {p.stem for p in dataset.glob("*.parquet")}
    assert 3 <= len(before) < 18
    assert main(["sweep", str(spec), "--out", str(out), "--workers", "2"]) == 0
    rows = read_sweep(dataset)
    expected = {run.run_id for run in load_sweep_spec(spec).sweep_runs()}
    assert len(rows) == len(expected) == 18
    assert {row["run_id"] for row in rows} == expected
    kept = [p for p in dataset.glob("*.parquet") if p.stem in before]
    assert len(kept) == len(before)  # what was done before the kill was not redone
    assert not list(dataset.glob(".*.tmp"))


def test_a_failing_run_is_a_row_with_its_error(tmp_path, capsys):
    spec = write_spec(
        tmp_path,
        """
[sweep]
scenario = "paper"
runs = 1
strategies = ["optimal"]

[vary]
"simulation.duration" = [2.0]
"initial.joints" = [
    [-0.5235987756, -0.5235987756, 0.5235987756, 0.5235987756, 0.5235987756],
    [-0.5235987755982988, 0.5235987755982988, 0.5235987755982988, 0.5235987755982988,
     0.5235987755982988],
]
""",
    )
    assert main(["sweep", str(spec), "--out", str(tmp_path / "out"), "--workers", "1"]) == 0
    rows = read_sweep(tmp_path / "out" / "runs.parquet")
    assert [row["status"] for row in rows] == ["ok", "failed"]
    assert rows[1]["error"].startswith("ConfigurationError: initial.joints: the start is singular")
    assert "1 failed" in capsys.readouterr().out
    assert main(["sweep-report", str(tmp_path / "out")]) == 0
    assert (
        "| optimal-000001 | ConfigurationError: initial.joints"
        in (tmp_path / "out" / "report.md").read_text()
    )


@pytest.mark.parametrize(
    ("vary", "message"),
    [
        ('"obstacle.radiu" = [0.02]', r"obstacle\.radiu: unknown key"),
        ('"obstacle.radius" = { uniform = [0.06, 0.01] }', "uniform needs low < high"),
        ('"obstacle.radius" = { normal = [0.01, 0.05] }', r"obstacle\.radius: must be > 0, got -"),
        (
            '"obstacle.radius" = { poisson = [1, 2] }',
            "expected one of \\['uniform', 'normal', 'choice'\\]",
        ),
        ('"simulation.seed" = [1, 2]', "strategy and seed come from \\[sweep\\]"),
        ('"obstacle.radius" = []', "a grid needs at least one value"),
    ],
)
def test_a_bad_spec_is_refused_by_name_before_any_run(vary, message, tmp_path):
    spec = write_spec(tmp_path, f'[sweep]\nscenario = "paper"\nruns = 20\n\n[vary]\n{vary}\n')
    with pytest.raises(ConfigurationError, match=message):
        load_sweep_spec(spec)
    assert main(["sweep", str(spec), "--out", str(tmp_path / "out")]) == 2
    assert not (tmp_path / "out" / "runs.parquet").exists()


def test_unknown_strategies_and_tables_are_refused(tmp_path):
    for body, message in (
        ('[sweep]\nscenario = "paper"\nstrategies = ["greedy"]\n', r"sweep\.strategies: must list"),
        ('[sweep]\nscenario = "paper"\n[extra]\n', "extra: unknown table"),
        ('[sweep]\nscenario = "nowhere"\n', r"sweep\.scenario: 'nowhere' cannot be read"),
    ):
        with pytest.raises(ConfigurationError, match=message):
            load_sweep_spec(write_spec(tmp_path, body))


def test_worker_counts_are_checked_before_anything_runs(tmp_path, capsys):
    spec = write_spec(tmp_path, SMALL)
    assert main(["sweep", str(spec), "--out", str(tmp_path / "a"), "--workers", "0"]) == 2
    assert "--workers: must be >= 1, got 0" in capsys.readouterr().err
    command = ["sweep", str(spec), "--out", str(tmp_path / "b"), "--workers", "2"]
    assert main([*command, "--scheduler", "tcp://127.0.0.1:1"]) == 2
    assert "--workers: is for a local cluster" in capsys.readouterr().err
    assert not (tmp_path / "a").exists()


@pytest.mark.parametrize(
    ("key", "message"),
    [
        ("obstacle.start.2", r"expected an index of obstacle\.start from 0 to 1, got '2'"),
        ("obstacle.start.x", r"expected an index of obstacle\.start from 0 to 1, got 'x'"),
        ("obstacle.start.-1", r"expected an index of obstacle\.start from 0 to 1, got '-1'"),
        ("obstacle.radius.0", r"obstacle\.radius is 0\.03, not a vector"),
        ("obstacle.start.0.1", r"expected TABLE\.KEY or TABLE\.KEY\.INDEX"),
    ],
)
def test_a_vector_index_that_names_no_entry_is_refused(key, message, tmp_path):
    spec = write_spec(tmp_path, f'[sweep]\nscenario = "paper"\n\n[vary]\n"{key}" = [0.1]\n')
    with pytest.raises(ConfigurationError, match=rf"vary\.{re.escape(key)}: {message}"):
        load_sweep_spec(spec)


def test_a_folder_of_another_spec_is_refused_unless_restarted(tmp_path, capsys):
    one = """
[sweep]
scenario = "paper"
seed = 3
strategies = ["fixed"]

[vary]
"obstacle.radius" = [RADIUS]
"simulation.duration" = [1.0]
"""
    out = str(tmp_path / "out")
    first = write_spec(tmp_path, one.replace("RADIUS", "0.01"))
    assert main(["sweep", str(first), "--out", out, "--workers", "1"]) == 0
    capsys.readouterr()
    other = write_spec(tmp_path, one.replace("RADIUS", "0.25"))
    assert main(["sweep", str(other), "--out", out, "--workers", "1"]) == 2
    assert "holds the runs of another sweep" in capsys.readouterr().err
    assert {row["obstacle.radius"] for row in table(tmp_path / "out")} == {0.01}
    assert main(["sweep", str(other), "--out", out, "--workers", "1", "--restart"]) == 0
    assert {row["obstacle.radius"] for row in table(tmp_path / "out")} == {0.25}


@pytest.mark.parametrize(
    ("address", "message"),
    [
        ("nowhere", "is not a scheduler address such as tcp://HOST:8786"),
        ("tcp://127.0.0.1:99999", "is not a scheduler address"),
        ("tcp://127.0.0.1:9", "no Dask scheduler answered at 'tcp://127.0.0.1:9' within 10 s"),
    ],
)
def test_a_scheduler_that_is_not_one_is_refused_by_name(address, message, tmp_path, capsys):
    spec = write_spec(tmp_path, SMALL)
    status = main(["sweep", str(spec), "--out", str(tmp_path / "o"), "--scheduler", address])
    assert status == 2
    error = capsys.readouterr().err
    assert f"--scheduler: '{address}' " in error or f"answered at '{address}'" in error
    assert message in error
    assert not (tmp_path / "o" / "runs.parquet").exists()


def wilson_closed_form(successes, count, z=1.959963984540054):
    p = successes / count
    centre = (p + z * z / (2 * count)) / (1 + z * z / count)
    half = z * math.sqrt(p * (1 - p) / count + z * z / (4 * count**2)) / (1 + z * z / count)
    return centre - half, centre + half


@pytest.mark.parametrize(("successes", "count"), [(0, 10), (10, 10), (3, 10), (1, 1), (37, 60)])
def test_the_wilson_interval_holds_its_proportion_inside_0_1(successes, count):
    low, high = wilson_interval(successes, count)
    expected = wilson_closed_form(successes, count)
    assert low == pytest.approx(max(expected[0], 0.0), abs=1e-12)
    assert high == pytest.approx(min(expected[1], 1.0), abs=1e-12)
    assert 0.0 <= low <= successes / count <= high <= 1.0
