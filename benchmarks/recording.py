"""What recording a sample costs, and what it costs a whole run (issue 25, in part).

``python benchmarks/recording.py [--json] [--samples 300] [--duration 120]`` measures,
in one process on the paper scene (n = 6, optimal switching):

- ``margins_ms``: every flow guard's margin at one state, compiled (the glue's
  ``guard_margins``) and numpy (each guard's ``margin``), medians of ``--samples``;
- ``record_ms``: one ``Recorder.sample`` (margins, the snake's channels and the rest),
  with compiled and with numpy margins;
- ``scenario_realtime_factor``: simulated seconds per wall second of ``simulate``, with
  compiled and with numpy margins (the decisions compiled in both): the median of
  three runs each, alternating, after one of each; and their ratio.

No test asserts a time.
"""

from __future__ import annotations

import argparse
import statistics
import time
import tomllib

from hybridkit_snake import build_experiment, parse_scenario
from hybridkit_snake.cli import bundled_scenario
from hybridkit_snake.experiment import run_experiment
from report import print_rows

import hybridkit.running.hybrid_loop as hybrid_loop
from hybridkit import Recorder, SwitchingController, warm_up
from hybridkit.backend import flow_margins


def numpy_margins(system):
    """The numpy margins whatever the backend (what every run recorded before)."""
    import numpy as np

    def margins(kinematics, t):
        return np.array([guard.margin(kinematics, t) for guard in system.flow_guards])

    return margins


def median_ms(call, samples: int) -> float:
    times = []
    for _ in range(samples):
        started = time.perf_counter()
        call()
        times.append(time.perf_counter() - started)
    return 1e3 * statistics.median(times)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--json", action="store_true")
    parser.add_argument("--samples", type=int, default=300)
    parser.add_argument("--duration", type=float, default=120.0)
    arguments = parser.parse_args()
    data = tomllib.loads(bundled_scenario("paper").read_text())
    data["simulation"]["duration"] = arguments.duration
    experiment = build_experiment(parse_scenario(data))
    system = experiment.system
    warm_up(system)
    controller = SwitchingController(system, experiment.initial_mode)
    controller.command(experiment.initial_mode, 0.0)
    evaluation = controller.evaluate(experiment.q0, 0.0)
    compiled, reference = flow_margins(system), numpy_margins(system)
    rows = []
    for name, margins in (("compiled", compiled), ("numpy", reference)):
        recorder = Recorder(system, experiment.channels())
        recorder._flow_margins = margins  # the margins this row measures
        rows.append(
            {
                "margins": name,
                "margins_ms": median_ms(
                    lambda m=margins: m(evaluation.kinematics, 0.0), arguments.samples
                ),
                "record_ms": median_ms(
                    lambda r=recorder: r.sample(0.0, evaluation), arguments.samples
                ),
            }
        )
    factors: dict[str, list[float]] = {"compiled": [], "numpy": []}
    original = hybrid_loop.flow_margins
    for repeat in range(4):  # alternating; the first pair warms both paths up
        for name, make in (("compiled", flow_margins), ("numpy", numpy_margins)):
            hybrid_loop.flow_margins = make
            try:
                run = run_experiment(experiment)
            finally:
                hybrid_loop.flow_margins = original
            if repeat:
                factors[name].append(run.result.times[-1] / run.wall_time_s)
    median = {name: statistics.median(values) for name, values in factors.items()}
    for row in rows:
        row["scenario_realtime_factor"] = median[str(row["margins"])]
    rows.append(
        {
            "margins": "ratio",
            "margins_ms": rows[1]["margins_ms"] / rows[0]["margins_ms"],
            "record_ms": rows[1]["record_ms"] / rows[0]["record_ms"],
            "scenario_realtime_factor": median["compiled"] / median["numpy"],
        }
    )
    print_rows(rows, arguments.json)


if __name__ == "__main__":
    main()
