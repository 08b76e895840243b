"""Mode-selection benchmark (issue 5): prints medians measured in one process.

Sections:

- ``decision``: exhaustive (reference) against pruned exact search on the decisions of a
  scenario run, each compiled (the default backend) and on the numpy path (``*_numpy_ms``),
  with ``compiled_ms`` / ``numpy_ms`` the faster exact search of each path and their
  agreement (all four choose the same mode);
- ``local_search``: the local graph search (the scenario's ``local_changes`` and
  ``local_random``) on the decisions of its own run, with its cost gap against the
  pruned exact search on the same states where that is measured (n <= 12);
- ``planned``: the planned strategy's decision (``planned_ms``, issue 23) on the states
  of a run, with and without its guards and with a two-interval lookahead, against the
  exhaustive search;
- ``bound_reach``: how much of an exact decision branch and bound can save (counted:
  evaluations a bound would skip, for the pruned search's incumbent and for an oracle);
- ``control_step_us``: one evaluation of eq. (5) with the eq. (9) gradient (``us``,
  numpy) and the compiled closed loop (``compiled_us``);
- ``scenario_realtime_factor``: simulated seconds per wall second of the default paper
  scenario with optimal switching (``_numpy``: on the numpy path; ``same_run``: both
  took the same decisions);
- ``jit_compile_s``, ``cached_start_s``: numba compiling the kernels in a new process on
  an empty cache, and a new process on the warm cache from launch to its first decision;
- ``derivation_s``: symbolic derivation and compilation of A, B and the cost gradient,
  cold (empty cache) and warm (from the disk cache);
- ``peak_rss_mb``: the largest resident set of the benchmark's processes. Each section
  runs each size in a process of its own (each row carries that process's
  ``peak_rss_mb``), so that what numba and LLVM keep for one size is gone before the
  next; the end-to-end and start-up rows run in the first process.

``--processes N`` runs each size in ``N`` processes of its own, one after another, and
its row holds the median of each number over them (``processes`` N), with the least
and greatest of each time (``<key>_range``). On the 2-core development machine the
same kernels on the same inputs run at one of two speeds 1.4-1.5x apart, and the
machine moves between them over minutes, from one process to the next and at times
within one (docs/performance.md): one process's time is a sample of that drift.
``--section NAME --size N`` runs that one row (``--processes`` applies).

Usage: ``python benchmarks/mode_selection.py [--json] [--decisions 3] [--processes 1]``.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
import tomllib

import numpy as np
from hybridkit_snake import build_experiment, parse_scenario, run_experiment
from hybridkit_snake.cli import bundled_scenario
from hybridkit_snake.cost import inverse_distance_function
from hybridkit_snake.robot import SnakeRobot
from report import row_text

from hybridkit import CompilationCache, DecisionContext, PrunedExactScheduler
from hybridkit.backend import closed_loop, predict_batch

SCENARIO = "paper-original"
"""The bundled scenario measured: the paper's controller (``--scenario paper`` measures
the constrained defaults, with the joint-limit and self-collision guards)."""


def scenario(
    links: int, duration: float, search: str = "pruned", changes: int = 1, descents: int = 1
):
    """The paper scene with ``links`` links: the scenario's start for 6, else
    long-N.toml's wavy start."""
    data = tomllib.loads(bundled_scenario(SCENARIO).read_text())
    data["simulation"]["duration"] = duration
    if links != 6:  # the start of scenarios/long-{10,20,30}.toml, for any n
        data["robot"]["links"] = links
        data["initial"]["joints"] = [float(-0.5 * np.sin(0.9 * k + 0.3)) for k in range(links - 1)]
    data["controller"].update(
        search=search, local_changes=changes, local_random=4, local_descents=descents
    )
    return parse_scenario(data)


def median_time(call, repeats: int) -> float:
    times = []
    for _ in range(repeats):
        started = time.perf_counter()
        call()
        times.append(time.perf_counter() - started)
    return statistics.median(times)


def decision(links: int, decisions: int) -> dict[str, object]:
    """Exhaustive and pruned exact search, compiled (the default backend) and numpy (the
    reference), on the same decision states of one run."""
    experiment = build_experiment(scenario(links, 2.0 * decisions, "exhaustive"))
    exhaustive = experiment.scheduler("optimal")
    pruned = PrunedExactScheduler(exhaustive.settings, cost_is_nonnegative=True)
    if links > 10:  # the exhaustive reference is too slow to drive a run: pruned does
        experiment = build_experiment(scenario(links, 2.0 * decisions, "pruned"))
    run = run_experiment(experiment, "optimal")
    compiled_system = experiment.system
    numpy_system = dataclasses.replace(compiled_system, backend="numpy")
    indices = np.searchsorted(run.result.times, [d.time for d in run.result.decisions])
    seconds: dict[str, list[float]] = {
        "exhaustive": [],
        "pruned": [],
        "exhaustive_numpy": [],
        "pruned_numpy": [],
    }
    same = 0
    for record, index in zip(run.result.decisions, indices, strict=True):
        mode = experiment.robot.modes.mode(record.from_mode)
        context = DecisionContext(run.result.q[index], record.time, mode, mode)
        chosen = set()
        for name, scheduler, system in (
            ("exhaustive", exhaustive, compiled_system),
            ("pruned", pruned, compiled_system),
            ("exhaustive_numpy", exhaustive, numpy_system),
            ("pruned_numpy", pruned, numpy_system),
        ):
            scheduler.decide(system, context, np.random.default_rng(0))  # warm, then time
            started = time.perf_counter()
            found = scheduler.decide(system, context, np.random.default_rng(0))
            seconds[name].append(time.perf_counter() - started)
            chosen.add(found.chosen)
        same += len(chosen) == 1
    ms = {name: 1e3 * statistics.median(values) for name, values in seconds.items()}
    compiled_ms = min(ms["exhaustive"], ms["pruned"])
    numpy_ms = min(ms["exhaustive_numpy"], ms["pruned_numpy"])
    return {
        "links": links,
        "candidates": experiment.robot.modes.count,
        "exhaustive_ms": ms["exhaustive"],
        "pruned_ms": ms["pruned"],
        "exhaustive_numpy_ms": ms["exhaustive_numpy"],
        "pruned_numpy_ms": ms["pruned_numpy"],
        "compiled_ms": compiled_ms,
        "numpy_ms": numpy_ms,
        "speedup": numpy_ms / compiled_ms,
        "agreement": same / len(indices),
    }


def bound_reach(links: int, decisions: int) -> dict[str, object]:
    """How much of a decision's work branch and bound can save, counted, not timed: on
    the decision states of a run, every feasible candidate's trapezoidal integral of
    ``V`` sample by sample (the numpy path with trajectories), and the first sample at
    which it passes a bound, for two bounds: the incumbent the pruned search predicts
    first (the current mode's integral where it is feasible; no bound otherwise, where the
    search would take its first survivor's, so this undercounts those decisions) and an
    oracle (the decision's own least cost, the tightest bound any incumbent can give).
    ``saved_*``: the share of the feasible candidates' evaluations of eqs. (2) and (5)
    that stopping there saves (a candidate cut at sample ``j`` of ``J`` ran ``4 j + 1``
    of ``4 J + 1``); ``cut_at_*``: the median over the cut candidates of ``j / J``."""
    experiment = build_experiment(scenario(links, 2.0 * decisions, "pruned"))
    exact = PrunedExactScheduler(experiment.scheduler("optimal").settings)
    run = run_experiment(experiment, "optimal")
    numpy_system = dataclasses.replace(experiment.system, backend="numpy")
    indices = np.searchsorted(run.result.times, [d.time for d in run.result.decisions])
    counts = {"incumbent": [0, 0], "oracle": [0, 0]}  # evaluations run, of all
    cuts: dict[str, list[float]] = {"incumbent": [], "oracle": []}
    largest_error = 0.0
    for record, index in zip(run.result.decisions, indices, strict=True):
        mode = experiment.robot.modes.mode(record.from_mode)
        context = DecisionContext(run.result.q[index], record.time, mode, mode)
        found = exact.decide(experiment.system, context, np.random.default_rng(0))
        feasible = sorted(found.costs, key=lambda m: m.number)
        predictions = predict_batch(
            numpy_system, context.q, context.t, feasible, exact.settings,
            keep_trajectories=True, source=mode,
        )  # fmt: skip
        bounds = {"incumbent": found.costs.get(mode, np.inf), "oracle": min(found.costs.values())}
        for prediction in predictions:
            steps = np.diff(prediction.times)
            partial = np.concatenate(
                [[0.0], np.cumsum(0.5 * steps * (prediction.costs[1:] + prediction.costs[:-1]))]
            )
            largest_error = max(largest_error, abs(partial[-1] - found.costs[prediction.mode]))
            samples = steps.size
            for name, bound in bounds.items():
                passed = np.flatnonzero(partial > bound)
                cut = int(passed[0]) if passed.size else samples
                counts[name][0] += 4 * cut + 1
                counts[name][1] += 4 * samples + 1
                if passed.size:
                    cuts[name].append(cut / samples)
    return {
        "links": links,
        **{f"saved_{name}": 1.0 - ran / every for name, (ran, every) in counts.items()},
        **{
            f"cut_at_{name}": statistics.median(found) if found else None
            for name, found in cuts.items()
        },
        "cut_candidates_oracle": len(cuts["oracle"]),
        "integral_error": largest_error,  # against the decision's own costs
    }


def planned(links: int, decisions: int) -> dict[str, object]:
    """The planned strategy's decision (issue 23) on the states of an optimal run with
    constant-velocity prediction: ``planned_ms`` over one interval with its guards (the
    predicted obstacle clearance, the criterion's joint limit and self-collision),
    ``planned_unguarded_ms`` with none of them, ``planned_lookahead_ms`` each first pair
    judged over two intervals (beam 3), all three with the six speeds along the path
    alone; ``planned_default_ms`` the snake's default ``[planner]`` (two intervals, each
    speed also paired with a step off the path: ``default_motions`` per mode), against
    the exhaustive search of the same states (``optimal_ms``), all compiled; ``speeds``
    pairs per mode. At n <= 6 also ``lookahead_beam_agreement``: how often the
    two-interval beam along the path chooses the pair a beam as wide as every pair
    chooses (the exact two-interval answer)."""
    data = scenario(links, 2.0 * decisions, "exhaustive")
    data = dataclasses.replace(
        data, controller=dataclasses.replace(data.controller, prediction="constant_velocity")
    )
    experiment = build_experiment(data)
    default, exhaustive = experiment.planner(), experiment.scheduler("optimal")
    along = dataclasses.replace(  # the six speeds along the path alone
        default, speeds=dataclasses.replace(default.speeds, lateral_rates=(0.0,))
    )
    lookahead = along
    planner = dataclasses.replace(along, lookahead=1)  # one interval per pair
    unguarded = dataclasses.replace(planner, guards=())
    exact_lookahead = dataclasses.replace(lookahead, beam=10**6)
    agreements: list[bool] = []
    run = run_experiment(experiment, "optimal")
    indices = np.searchsorted(run.result.times, [d.time for d in run.result.decisions])
    seconds: dict[str, list[float]] = {
        "planned": [],
        "planned_unguarded": [],
        "planned_lookahead": [],
        "planned_default": [],
        "optimal": [],
    }
    for record, index in zip(run.result.decisions, indices, strict=True):
        mode = experiment.robot.modes.mode(record.from_mode)
        context = DecisionContext(run.result.q[index], record.time, mode, mode)
        for name, scheduler in (
            ("planned", planner),
            ("planned_unguarded", unguarded),
            ("planned_lookahead", lookahead),
            ("planned_default", default),
            ("optimal", exhaustive),
        ):
            scheduler.decide(experiment.system, context, np.random.default_rng(0))  # warm
            started = time.perf_counter()
            found = scheduler.decide(experiment.system, context, np.random.default_rng(0))
            seconds[name].append(time.perf_counter() - started)
            if name == "planned_lookahead" and links <= 6:
                exact = exact_lookahead.decide(experiment.system, context, np.random.default_rng(0))
                agreements.append(
                    (found.chosen, found.path_speed) == (exact.chosen, exact.path_speed)
                )
    ms = {f"{name}_ms": 1e3 * statistics.median(values) for name, values in seconds.items()}
    return {
        "links": links,
        "speeds": len(planner.speeds.speeds),
        "default_motions": len(default.speeds.motions),
        **ms,
        "planned_over_optimal": ms["planned_ms"] / ms["optimal_ms"],
        "lookahead_beam_agreement": sum(agreements) / len(agreements) if agreements else None,
    }


def local_search(links: int, decisions: int, changes: int, descents: int = 1) -> dict[str, object]:
    experiment = build_experiment(scenario(links, 2.0 * decisions, "local", changes, descents))
    local = experiment.scheduler("optimal")
    run = run_experiment(experiment, "optimal")
    exact = PrunedExactScheduler(local.settings, cost_is_nonnegative=True) if links <= 12 else None
    system = experiment.system
    numpy_system = dataclasses.replace(system, backend="numpy")
    indices = np.searchsorted(run.result.times, [d.time for d in run.result.decisions])
    seconds, numpy_seconds, gaps, candidates = [], [], [], []
    gaps_by: dict[int, list[float]] = {2: [], 3: []}
    for step, (record, index) in enumerate(zip(run.result.decisions, indices, strict=True)):
        mode = experiment.robot.modes.mode(record.from_mode)
        context = DecisionContext(run.result.q[index], record.time, mode, mode, step)
        local.decide(system, context, np.random.default_rng(step))  # warm, then time
        started = time.perf_counter()
        found = local.decide(system, context, np.random.default_rng(step))
        seconds.append(time.perf_counter() - started)
        started = time.perf_counter()
        local.decide(numpy_system, context, np.random.default_rng(step))
        numpy_seconds.append(time.perf_counter() - started)
        candidates.append(len(found.candidates))
        if exact is not None and not found.fallback:
            best = exact.decide(system, context, np.random.default_rng(step))
            gaps.append((found.chosen_cost - best.chosen_cost) / best.chosen_cost)
            for more in (2, 3):  # the same state, searched again around the best found
                again = dataclasses.replace(local, descents=more)
                other = again.decide(system, context, np.random.default_rng(step))
                if not other.fallback:
                    relative = (other.chosen_cost - best.chosen_cost) / best.chosen_cost
                    gaps_by[more].append(relative)
    return {
        "links": links,
        "changes": changes,
        "descents": descents,
        "candidates": statistics.median(candidates),
        "ms": 1e3 * statistics.median(seconds),
        "numpy_ms": 1e3 * statistics.median(numpy_seconds),
        "cost_gap_mean": statistics.mean(gaps) if gaps else None,
        # on the same states (the run's, with ``descents``), 2 and 3 searches
        **{
            f"cost_gap_mean_descents_{more}": statistics.mean(found) if found else None
            for more, found in gaps_by.items()
        },
    }


def control_step(links: int) -> dict[str, object]:
    """Eq. (5) and the plant's w': the numpy evaluation (``us``, the full
    LoopEvaluation) and the compiled closed loop an ODE plant calls (``compiled_us``)."""
    experiment = build_experiment(scenario(links, 2.0, "local"))  # no listing of 5e8 modes
    system, q, mode = experiment.system, experiment.q0, experiment.robot.modes.mode(1)
    system.evaluate(q, 0.0, mode)
    repeats = 2000 if links <= 10 else 500
    seconds = median_time(lambda: system.evaluate(q, 0.0, mode), repeats)
    loop = closed_loop(system)
    if loop is None:
        raise SystemExit(f"no compiled closed loop at n = {links}: {system.backend_report()}")
    reference = system.evaluate(q, 0.0, mode).q_rate
    fast = loop.q_rate(q, 0.0, mode)
    if fast is None:
        raise SystemExit(f"the compiled closed loop refused the start at n = {links}")
    compiled = median_time(lambda: loop.q_rate(q, 0.0, mode), 20 * repeats)
    return {
        "links": links,
        "us": 1e6 * seconds,
        "compiled_us": 1e6 * compiled,
        "max_difference": float(np.abs(fast - reference).max()),
    }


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


FIRST_DECISION = r"""
import json, sys, time
started = time.perf_counter()
import tomllib
import numpy as np
from hybridkit_snake import build_experiment, parse_scenario
from hybridkit_snake.cli import bundled_scenario
from hybridkit import DecisionContext
from hybridkit.backend import warm_up
built = time.perf_counter()
experiment = build_experiment(
    parse_scenario(tomllib.loads(bundled_scenario(sys.argv[1]).read_text()))
)
derived = time.perf_counter()
warm_up(experiment.system)
compiled = time.perf_counter()
mode = experiment.initial_mode
context = DecisionContext(experiment.q0, 0.0, mode, mode)
experiment.scheduler("optimal").decide(experiment.system, context, np.random.default_rng(0))
decided = time.perf_counter()
print(json.dumps({"imports_s": built - started, "model_s": derived - built,
                  "jit_s": compiled - derived, "decision_s": decided - compiled}))
"""


def process_start(name: str) -> dict[str, float]:
    """A new process on an empty cache (``jit_compile_s``: numba compiling the kernels),
    then another on the warm cache (``cached_start_s``: from launch to the first
    decision, interpreter start-up and imports included)."""
    with tempfile.TemporaryDirectory() as directory:
        environment = {**os.environ, "HYBRIDKIT_CACHE_DIR": directory}
        reports = []
        for _ in range(2):
            started = time.perf_counter()
            output = subprocess.run(
                [sys.executable, "-c", FIRST_DECISION, name],
                env=environment,
                capture_output=True,
                text=True,
                check=True,
            ).stdout
            reports.append((time.perf_counter() - started, json.loads(output.splitlines()[-1])))
    (_, cold), (warm_wall, warm) = reports
    return {
        "jit_compile_s": cold["jit_s"],
        "cached_start_s": warm_wall,
        "cached_jit_load_s": warm["jit_s"],
        "cached_first_decision_s": warm["decision_s"],
    }


SECTIONS = {
    "derivation": lambda n, arguments: derivation(n),
    "decision": lambda n, arguments: decision(n, arguments.decisions),
    "planned": lambda n, arguments: planned(n, arguments.decisions),
    "local_search": lambda n, arguments: local_search(
        n, arguments.decisions, arguments.changes, arguments.descents
    ),
    "control_step_us": lambda n, arguments: control_step(n),
    "bound_reach": lambda n, arguments: bound_reach(n, arguments.decisions),
}
"""Each row of the report by section: what one size measures."""


def in_own_process(section: str, links: int, arguments: argparse.Namespace) -> dict[str, object]:
    """One section at one size in a new process (``--section``), so that what numba and
    LLVM keep for one size is gone before the next; the row with that process's peak
    RSS (``peak_rss_mb``). With ``--processes N``, ``N`` such processes in turn and
    their ``median_row``."""
    command = [
        sys.executable, __file__, "--section", section, "--size", str(links),
        "--decisions", str(arguments.decisions), "--changes", str(arguments.changes),
        "--descents", str(arguments.descents),
        "--scenario", arguments.scenario, "--json",
    ]  # fmt: skip
    rows = []
    for _ in range(arguments.processes):
        output = subprocess.run(command, capture_output=True, text=True, check=True).stdout
        rows.append(json.loads(output.splitlines()[-1]))
    return rows[0] if len(rows) == 1 else median_row(rows)


def median_row(rows: list[dict[str, object]]) -> dict[str, object]:
    """One row for the same measurement in several processes: each number's median (a
    flag, a text, a list or a number all of them agree on as it is), ``processes``, and
    for each time (``ms``, ``*_ms``, ``*_us``, ``*_s``) its least and greatest to four
    digits, ``<key>_range``."""
    merged: dict[str, object] = {}
    for key, first in rows[0].items():
        values = [row[key] for row in rows]
        agreed = all(value == first for value in values)
        if isinstance(first, bool) or not isinstance(first, int | float) or agreed:
            merged[key] = first
            continue
        numbers = [float(v) for v in values if isinstance(v, int | float)]
        merged[key] = statistics.median(numbers)
        if key in ("ms", "us", "s") or key.endswith(("_ms", "_us", "_s")):
            merged[f"{key}_range"] = [float(f"{min(numbers):.4g}"), float(f"{max(numbers):.4g}")]
    merged["processes"] = len(rows)
    return merged


def peak_rss_mb(who: int = resource.RUSAGE_SELF) -> float:
    return resource.getrusage(who).ru_maxrss / 1024


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--json", action="store_true")
    parser.add_argument("--links", type=int, nargs="+", default=[6, 8, 10, 12])
    parser.add_argument("--local-links", type=int, nargs="+", default=[8, 10, 12, 16, 20, 30])
    parser.add_argument("--planned-links", type=int, nargs="+", default=[6, 10])
    parser.add_argument("--changes", type=int, default=1, help="local search radius k")
    parser.add_argument(
        "--descents",
        type=int,
        default=1,
        help="local searches per decision ([controller] local_descents)",
    )
    parser.add_argument("--decisions", type=int, default=3)
    parser.add_argument("--scenario", default=SCENARIO, help="a bundled scenario name")
    parser.add_argument(
        "--processes",
        type=int,
        default=1,
        help="run each size in this many processes and print the medians",
    )
    parser.add_argument("--section", choices=sorted(SECTIONS), help="only this section")
    parser.add_argument("--size", type=int, help="with --section: only this size")
    arguments = parser.parse_args()
    if arguments.processes < 1:
        parser.error(f"--processes must be at least 1, not {arguments.processes}")
    if (arguments.section is None) != (arguments.size is None):
        parser.error("--section and --size go together")
    globals()["SCENARIO"] = arguments.scenario
    if arguments.section is not None:  # one row: in this process, or in --processes
        if arguments.processes > 1:
            row = in_own_process(arguments.section, arguments.size, arguments)
        else:
            row = {**SECTIONS[arguments.section](arguments.size, arguments)}
            row["peak_rss_mb"] = peak_rss_mb()
        print(json.dumps(row) if arguments.json else row_text(row))
        return
    sizes = {
        "derivation": (6, 10, 20),
        "decision": arguments.links,
        "planned": arguments.planned_links,
        "local_search": arguments.local_links,
        "control_step_us": (6, 10, 20, 30),
        "bound_reach": (6, 10),
    }
    report: dict[str, object] = {
        section: [in_own_process(section, n, arguments) for n in sizes[section]]
        for section in SECTIONS
    }
    experiment = build_experiment(scenario(6, 120.0))
    run_experiment(experiment, "optimal")  # compile or load the kernels first
    run = run_experiment(experiment, "optimal")
    report["scenario_realtime_factor"] = run.result.times[-1] / run.wall_time_s
    numpy_experiment = dataclasses.replace(
        experiment, system=dataclasses.replace(experiment.system, backend="numpy")
    )
    numpy_run = run_experiment(numpy_experiment, "optimal")
    report["scenario_realtime_factor_numpy"] = numpy_run.result.times[-1] / numpy_run.wall_time_s
    report["same_run"] = bool(
        [d.to_mode for d in run.result.decisions] == [d.to_mode for d in numpy_run.result.decisions]
    )
    report.update(process_start(SCENARIO))
    # the largest of this process and every size's own (each row has its process's)
    report["peak_rss_mb"] = max(peak_rss_mb(), peak_rss_mb(resource.RUSAGE_CHILDREN))
    if arguments.json:
        print(json.dumps(report, indent=2))
        return
    for key, value in report.items():
        if isinstance(value, list):
            print(key)
            for row in value:
                print("  " + row_text(row))
        else:
            print(row_text({key: value}))


if __name__ == "__main__":
    main()
