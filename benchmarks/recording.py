"""What recording a sample costs, and what it costs a whole run (issue 25, in part).

``python benchmarks/recording.py [--json] [--samples 300] [--duration 120]`` measures,
in one process on the paper scene (n = 6, optimal switching, compiled):

- ``sample_ms``: one sample of a simulation, what it evaluates and records: the
  closed loop at one state (eqs. (2), (5) and (3)) and ``Recorder.sample`` (the flow
  guards' margins, the snake's channels and the rest). ``compiled``: the compiled
  loop's ``sample`` (one kernel call, ``CompiledClosedLoop.sample``); ``numpy``: the
  controller's numpy ``evaluate`` (what every sample ran before); medians of
  ``--samples``;
- ``scenario_realtime_factor``: simulated seconds per wall second of the whole run with
  compiled samples and with numpy ones (everything else compiled in both: the
  decisions, the flow, the stop guards), the median of three runs each, alternating,
  after one of each; and their ratio. Both record the same run (``same_run``: equal
  decisions and stop).

No test asserts a time.
"""

from __future__ import annotations

import argparse
import statistics
import time
import tomllib
from collections.abc import Callable

from hybridkit_snake import build_experiment, parse_scenario
from hybridkit_snake.cli import bundled_scenario
from hybridkit_snake.experiment import run_experiment
from report import print_rows

from hybridkit import Recorder, SwitchingController, warm_up
from hybridkit.backend import closed_loop
from hybridkit.kernels.closed_loop import CompiledClosedLoop


def median_ms(call: Callable[[], object], samples: int) -> float:
    times = []
    for _ in range(samples):
        started = time.perf_counter()
        call()
        times.append(time.perf_counter() - started)
    return 1e3 * statistics.median(times)


def numpy_samples() -> Callable[[], None]:
    """Make every compiled loop's ``sample`` answer None (the caller's numpy path);
    returns what restores it."""
    original = CompiledClosedLoop.sample
    CompiledClosedLoop.sample = lambda self, q, t, mode: None  # type: ignore[method-assign]

    def restore() -> None:
        CompiledClosedLoop.sample = original  # type: ignore[method-assign]

    return restore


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
    mode, q, t = experiment.initial_mode, experiment.q0, 0.0
    controller = SwitchingController(system, mode)
    controller.command(mode, t)
    loop = closed_loop(system)
    if loop is None:
        raise SystemExit(
            f"the paper's system does not run compiled here: {system.backend_report()}"
        )
    recorder = Recorder(system, experiment.channels())

    def compiled_sample() -> None:
        sampled = loop.sample(q, t, mode)
        if sampled is None:
            raise SystemExit("the compiled sample refused the paper's start")
        recorder.sample(t, sampled[0])

    def numpy_sample() -> None:
        recorder.sample(t, controller.evaluate(q, t))

    rows: list[dict[str, object]] = [
        {"samples": "compiled", "sample_ms": median_ms(compiled_sample, arguments.samples)},
        {"samples": "numpy", "sample_ms": median_ms(numpy_sample, arguments.samples)},
    ]
    factors: dict[str, list[float]] = {"compiled": [], "numpy": []}
    outcomes: dict[str, object] = {}
    for repeat in range(4):  # alternating; the first pair warms both paths up
        for name in ("compiled", "numpy"):
            restore = numpy_samples() if name == "numpy" else (lambda: None)
            try:
                run = run_experiment(experiment)
            finally:
                restore()
            outcomes[name] = (
                [d.to_mode for d in run.result.decisions],
                run.result.stopped_by,
                float(run.result.times[-1]),
            )
            if repeat:
                factors[name].append(run.result.times[-1] / run.wall_time_s)
    median = {name: statistics.median(values) for name, values in factors.items()}
    for row in rows:
        row["scenario_realtime_factor"] = median[str(row["samples"])]
    rows.append(
        {
            "samples": "ratio",
            "sample_ms": float(rows[1]["sample_ms"]) / float(rows[0]["sample_ms"]),  # type: ignore[arg-type]
            "scenario_realtime_factor": median["compiled"] / median["numpy"],
            "same_run": outcomes["compiled"] == outcomes["numpy"],
        }
    )
    print_rows(rows, arguments.json)


if __name__ == "__main__":
    main()
