"""The paper scenario end to end, for paired before/after runs (issue 25).

``python benchmarks/end_to_end.py [--json] [--repeats 5] [--scenario paper]``: one run of
the scenario with optimal switching to load (or compile) the kernels, then ``--repeats``
more; prints the median ``scenario_realtime_factor`` (simulated seconds per wall
second), the median ``wall_s``, and what the run did (its decisions, where it stopped),
so that two versions can be seen to run the same run. It uses only what every version
of the snake example has (``build_experiment``, ``run_experiment``), so another
checkout's code can be timed with this file: ``PYTHONPATH=OTHER:OTHER/examples/snake
python benchmarks/end_to_end.py``. It only prints; no test asserts a time.
"""

from __future__ import annotations

import argparse
import statistics

from hybridkit_snake import build_experiment, load_scenario
from hybridkit_snake.cli import bundled_scenario
from hybridkit_snake.experiment import run_experiment
from report import print_rows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--json", action="store_true")
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--scenario", default="paper")
    arguments = parser.parse_args()
    experiment = build_experiment(load_scenario(bundled_scenario(arguments.scenario)))
    run_experiment(experiment, "optimal")  # load or compile the kernels
    runs = [run_experiment(experiment, "optimal") for _ in range(arguments.repeats)]
    result = runs[0].result
    print_rows(
        [
            {
                "scenario": arguments.scenario,
                "scenario_realtime_factor": statistics.median(
                    r.result.times[-1] / r.wall_time_s for r in runs
                ),
                "wall_s": statistics.median(r.wall_time_s for r in runs),
                "simulated_s": float(result.times[-1]),
                "decisions": len(result.decisions),
                "stopped_by": result.stopped_by[:60],
            }
        ],
        arguments.json,
    )


if __name__ == "__main__":
    main()
