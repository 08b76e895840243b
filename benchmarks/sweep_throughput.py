"""Sweep throughput benchmark (issue 12): runs per second at 1 and 2 workers, against a
plain loop over the same runs in one process.

Parallel efficiency is ``throughput(2) / (2 throughput(1))``; the per-run overhead is
``(wall(1 worker) - wall(plain loop)) / runs`` with every worker warm (it has run one run:
imports done, compiled model loaded); ``worker_warm_up_s`` is that one-time cost. The
runs are the paper scenario with optimal switching, shortened so the benchmark takes
about a minute.

Usage: ``python benchmarks/sweep_throughput.py [--runs 24] [--duration 8] [--json]``.
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
from pathlib import Path

from hybridkit_snake.sweep import SnakeSweepRun, warm_cache
from hybridkit_snake.sweep_spec import parse_sweep_spec

from hybridkit import local_client, run_sweep


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--runs", type=int, default=24)
    parser.add_argument("--duration", type=float, default=8.0)
    parser.add_argument("--json", action="store_true")
    arguments = parser.parse_args()
    spec = parse_sweep_spec(
        {
            "sweep": {"scenario": "paper", "runs": arguments.runs, "seed": 1},
            "vary": {
                "obstacle.radius": {"uniform": [0.01, 0.06]},
                "simulation.duration": [arguments.duration],
            },
        }
    )
    runs = spec.sweep_runs()
    function = SnakeSweepRun(spec.base, spec.scenario_name)
    warm_cache(spec)
    started = time.perf_counter()
    for run in runs:
        function(run.parameters, run.seed)
    plain = time.perf_counter() - started
    walls, warm_up = {}, {}
    for workers in (1, 2):
        client = local_client(workers)
        try:
            client.submit(sum, [1]).result()  # workers up before the clock starts
            started = time.perf_counter()
            client.run(function, runs[0].parameters, runs[0].seed)  # imports, models
            warm_up[workers] = time.perf_counter() - started
            with tempfile.TemporaryDirectory() as folder:
                started = time.perf_counter()
                run_sweep(function, runs, Path(folder), client)
                walls[workers] = time.perf_counter() - started
        finally:
            client.close()
    report = {
        "runs": len(runs),
        "plain_loop_s": plain,
        "runs_per_s_1": len(runs) / walls[1],
        "runs_per_s_2": len(runs) / walls[2],
        "parallel_efficiency_2": walls[1] / (2 * walls[2]),
        "overhead_ms_per_run": 1e3 * (walls[1] - plain) / len(runs),
        "worker_warm_up_s": warm_up[1],
    }
    if arguments.json:
        print(json.dumps(report, indent=2))
        return
    for key, value in report.items():
        print(f"{key} {value:.4g}" if isinstance(value, float) else f"{key} {value}")


if __name__ == "__main__":
    main()
