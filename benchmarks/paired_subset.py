"""A short subset of ``mode_selection.py`` for paired before/after runs on a busy machine.

``python benchmarks/paired_subset.py [--json]``: the exact decisions at n = 6, 8 and 10
(compiled and numpy, three decision states each), the control step at n = 6 and 10, and
a 40 s ``paper-original`` run (the median of three, after one to warm). Run it for two
versions in turn (the other from its own checkout: ``PYTHONPATH=OTHER:OTHER/examples/snake
python OTHER/benchmarks/paired_subset.py``), twice each, interleaved, so that a change in
the machine's speed shows in both columns. It only prints; no test asserts a time.
"""

from __future__ import annotations

import argparse
import json
import statistics
import time
import tomllib

from hybridkit_snake import build_experiment, parse_scenario
from hybridkit_snake.cli import bundled_scenario
from hybridkit_snake.experiment import run_experiment
from mode_selection import control_step, decision


def paper_run_seconds(duration: float = 40.0, repeats: int = 3) -> float:
    """Median wall time of ``repeats`` optimal paper-original runs of ``duration`` [s]."""
    data = tomllib.loads(bundled_scenario("paper-original").read_text())
    data["simulation"]["duration"] = duration
    experiment = build_experiment(parse_scenario(data))
    run_experiment(experiment, "optimal")  # compile or load the kernels
    walls = []
    for _ in range(repeats):
        started = time.perf_counter()
        run_experiment(experiment, "optimal")
        walls.append(time.perf_counter() - started)
    return statistics.median(walls)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    arguments = parser.parse_args()
    report = {
        "decision": [decision(n, 3) for n in (6, 8, 10)],
        "control_step_us": [control_step(n) for n in (6, 10)],
        "paper_original_40s_run_s": paper_run_seconds(),
    }
    if arguments.json:
        print(json.dumps(report, indent=2))
        return
    for row in report["decision"]:
        print(
            f"decision n = {row['links']}: {row['compiled_ms']:.1f} ms compiled, "
            f"{row['numpy_ms']:.0f} ms numpy ({row['speedup']:.1f}x), "
            f"agreement {row['agreement']}"
        )
    for row in report["control_step_us"]:
        print(
            f"control step n = {row['links']}: {row['compiled_us']:.1f} us compiled, "
            f"{row['us']:.0f} us numpy"
        )
    print(f"paper-original, 40 s: {report['paper_original_40s_run_s']:.2f} s")


if __name__ == "__main__":
    main()
