"""Mode-selection benchmark (issue 5): prints medians measured in one process.

Sections:

- ``decision``: exhaustive (reference) against pruned exact search on the decisions of a
  scenario run, with their agreement;
- ``local_search``: the local graph search (the scenario's ``local_changes`` and
  ``local_random``) on the decisions of its own run, with its cost gap against the
  pruned exact search on the same states where that is measured (n <= 12);
- ``control_step_us``: one evaluation of eq. (5) with the eq. (9) gradient;
- ``scenario_realtime_factor``: simulated seconds per wall second of the default paper
  scenario with optimal switching;
- ``derivation_s``: symbolic derivation and compilation of A, B and the cost gradient,
  cold (empty cache) and warm (from the disk cache);
- ``peak_rss_mb``.

Usage: ``python benchmarks/mode_selection.py [--json] [--decisions 3]``.
"""

from __future__ import annotations

import argparse
import json
import resource
import statistics
import tempfile
import time
import tomllib

import numpy as np
from hybridkit_snake import build_experiment, parse_scenario, run_experiment
from hybridkit_snake.cli import bundled_scenario
from hybridkit_snake.cost import inverse_distance_function
from hybridkit_snake.robot import SnakeRobot

from hybridkit import CompilationCache, DecisionContext, PrunedExactScheduler

SCENARIO = "paper-original"
"""The bundled scenario measured: the paper's controller (``--scenario paper`` measures
the constrained defaults, with the joint-limit and self-collision guards)."""


def scenario(links: int, duration: float, search: str = "pruned", changes: int = 1):
    """The paper scene with ``links`` links: the scenario's start for 6, else
    long-N.toml's wavy start."""
    data = tomllib.loads(bundled_scenario(SCENARIO).read_text())
    data["simulation"]["duration"] = duration
    if links != 6:  # the start of scenarios/long-{10,20,30}.toml, for any n
        data["robot"]["links"] = links
        data["initial"]["joints"] = [float(-0.5 * np.sin(0.9 * k + 0.3)) for k in range(links - 1)]
    data["controller"].update(search=search, local_changes=changes, local_random=4)
    return parse_scenario(data)


def median_time(call, repeats: int) -> float:
    times = []
    for _ in range(repeats):
        started = time.perf_counter()
        call()
        times.append(time.perf_counter() - started)
    return statistics.median(times)


def decision(links: int, decisions: int) -> dict[str, object]:
    experiment = build_experiment(scenario(links, 2.0 * decisions, "exhaustive"))
    exhaustive = experiment.scheduler("optimal")
    pruned = PrunedExactScheduler(exhaustive.settings, cost_is_nonnegative=True)
    if links > 10:  # the exhaustive reference is too slow to drive a run: pruned does
        experiment = build_experiment(scenario(links, 2.0 * decisions, "pruned"))
    run = run_experiment(experiment, "optimal")
    indices = np.searchsorted(run.result.times, [d.time for d in run.result.decisions])
    exhaustive_s, pruned_s, same = [], [], 0
    for record, index in zip(run.result.decisions, indices, strict=True):
        mode = experiment.robot.modes.mode(record.from_mode)
        context = DecisionContext(run.result.q[index], record.time, mode, mode)
        started = time.perf_counter()
        reference = exhaustive.decide(experiment.system, context, np.random.default_rng(0))
        exhaustive_s.append(time.perf_counter() - started)
        started = time.perf_counter()
        found = pruned.decide(experiment.system, context, np.random.default_rng(0))
        pruned_s.append(time.perf_counter() - started)
        same += found.chosen == reference.chosen
    exhaustive_ms = 1e3 * statistics.median(exhaustive_s)
    pruned_ms = 1e3 * statistics.median(pruned_s)
    return {
        "links": links,
        "candidates": experiment.robot.modes.count,
        "exhaustive_ms": exhaustive_ms,
        "pruned_ms": pruned_ms,
        "speedup": exhaustive_ms / pruned_ms,
        "agreement": same / len(indices),
    }


def local_search(links: int, decisions: int, changes: int) -> dict[str, object]:
    experiment = build_experiment(scenario(links, 2.0 * decisions, "local", changes))
    local = experiment.scheduler("optimal")
    run = run_experiment(experiment, "optimal")
    exact = PrunedExactScheduler(local.settings, cost_is_nonnegative=True) if links <= 12 else None
    system = experiment.system
    indices = np.searchsorted(run.result.times, [d.time for d in run.result.decisions])
    seconds, gaps, candidates = [], [], []
    for step, (record, index) in enumerate(zip(run.result.decisions, indices, strict=True)):
        mode = experiment.robot.modes.mode(record.from_mode)
        context = DecisionContext(run.result.q[index], record.time, mode, mode, step)
        started = time.perf_counter()
        found = local.decide(system, context, np.random.default_rng(step))
        seconds.append(time.perf_counter() - started)
        candidates.append(len(found.candidates))
        if exact is not None and not found.fallback:
            best = exact.decide(system, context, np.random.default_rng(step))
            gaps.append((found.chosen_cost - best.chosen_cost) / best.chosen_cost)
    return {
        "links": links,
        "changes": changes,
        "candidates": statistics.median(candidates),
        "ms": 1e3 * statistics.median(seconds),
        "cost_gap_mean": statistics.mean(gaps) if gaps else None,
    }


def control_step(links: int) -> dict[str, object]:
    experiment = build_experiment(scenario(links, 2.0, "local"))  # no listing of 5e8 modes
    system, q, mode = experiment.system, experiment.q0, experiment.robot.modes.mode(1)
    system.evaluate(q, 0.0, mode)
    seconds = median_time(lambda: system.evaluate(q, 0.0, mode), 2000 if links <= 10 else 500)
    return {"links": links, "us": 1e6 * seconds}


def derivation(links: int) -> dict[str, object]:
    with tempfile.TemporaryDirectory() as directory:
        started = time.perf_counter()
        robot = SnakeRobot(links, cache=CompilationCache(directory))
        inverse_distance_function(robot, CompilationCache(directory))
        cold = time.perf_counter() - started
        started = time.perf_counter()
        robot = SnakeRobot(links, cache=CompilationCache(directory))
        inverse_distance_function(robot, CompilationCache(directory))
        warm = time.perf_counter() - started
    return {"links": links, "cold_s": cold, "warm_s": warm}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--json", action="store_true")
    parser.add_argument("--links", type=int, nargs="+", default=[6, 8, 10, 12])
    parser.add_argument("--local-links", type=int, nargs="+", default=[8, 10, 12, 16, 20, 30])
    parser.add_argument("--changes", type=int, default=1, help="local search radius k")
    parser.add_argument("--decisions", type=int, default=3)
    parser.add_argument("--scenario", default=SCENARIO, help="a bundled scenario name")
    arguments = parser.parse_args()
    globals()["SCENARIO"] = arguments.scenario
    report: dict[str, object] = {
        "derivation_s": [derivation(n) for n in (6, 10, 20)],
        "decision": [decision(n, arguments.decisions) for n in arguments.links],
        "local_search": [
            local_search(n, arguments.decisions, arguments.changes) for n in arguments.local_links
        ],
        "control_step_us": [control_step(n) for n in (6, 10, 20, 30)],
    }
    experiment = build_experiment(scenario(6, 120.0))
    run = run_experiment(experiment, "optimal")
    report["scenario_realtime_factor"] = run.result.times[-1] / run.wall_time_s
    report["peak_rss_mb"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    if arguments.json:
        print(json.dumps(report, indent=2))
        return
    for key, value in report.items():
        if isinstance(value, list):
            print(key)
            for row in value:
                print(
                    "  "
                    + ", ".join(
                        f"{k} {v:.4g}" if isinstance(v, float) else f"{k} {v}"
                        for k, v in row.items()
                    )
                )
        else:
            print(f"{key} {value:.4g}")


if __name__ == "__main__":
    main()
