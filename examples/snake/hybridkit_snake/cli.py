"""The ``hybridkit-snake`` command: simulate, compare strategies, list modes, drive servos."""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from tqdm import tqdm

from hybridkit import (
    EXPORT_FORMATS,
    CommandLineKernels,
    ExportedFunction,
    SimulationResult,
    add_backend_option,
    add_command,
    command_parser,
    output_folder,
    positive_seconds,
    prepare_output,
    run_command,
    verbosity,
    write_csv,
)
from hybridkit.errors import ConfigurationError, RunInterrupted
from hybridkit_snake.arguments import bundled_scenario, scenario_path
from hybridkit_snake.controllers import controller_variants
from hybridkit_snake.cost import inverse_distance
from hybridkit_snake.experiment import Experiment, SnakeRun, build_experiment, run_experiment
from hybridkit_snake.robot import SnakeGeometry, build_model, snake_mode_space
from hybridkit_snake.scenario import STRATEGIES, Scenario, Strategy, load_scenario
from hybridkit_snake.summary import (
    summarize,
    switch_tracking_statistics,
    write_summary,
    write_trajectory,
)

__all__ = ["bundled_scenario", "main", "parser"]

INTERRUPTED = 130
"""Exit status after Ctrl-C (128 + SIGINT), partial outputs written."""


def _progress_bar(
    duration: float, label: str, loudness: int = 0
) -> tuple[tqdm, Callable[[float, float], None]]:
    bar = tqdm(
        total=round(duration, 3),
        unit="s",
        desc=label,
        file=sys.stderr,
        leave=False,
        disable=loudness < 0,
    )

    def update(t: float, total: float) -> None:
        bar.update(round(t, 3) - bar.n)

    return bar, update


def _run(
    scenario: Scenario,
    strategy: Strategy | None,
    label: str,
    kernels: CommandLineKernels,
) -> tuple[SnakeRun, bool]:
    """The run, and whether Ctrl-C cut it short (then it holds what was recorded)."""
    experiment = build_experiment(scenario)
    if kernels.loudness > 0:
        print(f"{label}: backend {experiment.system.backend_report()}", file=sys.stderr)
    chosen: Strategy = strategy or scenario.simulation.strategy
    duration = scenario.simulation.duration
    if chosen == "planned":  # time to reach the path's end
        duration *= scenario.planner.time_allowance
    # a planner's predictions check more guards: a module of their own, prepared too
    kernels.prepare([experiment.system], [experiment.scheduler(chosen)])
    bar, update = _progress_bar(duration, label, kernels.loudness)
    try:
        return run_experiment(experiment, chosen, update), False
    except RunInterrupted as interrupted:
        if not isinstance(interrupted.result, SimulationResult):
            raise
        return _partial(experiment, chosen, interrupted.result), True
    finally:
        bar.close()
        kernels.after_run()


def _partial(experiment: Experiment, strategy: Strategy, result: SimulationResult) -> SnakeRun:
    return SnakeRun(experiment, strategy, result, float("nan"))


def _write_run(run: SnakeRun, out: Path, animate: bool = False) -> dict[str, object]:
    """summary.json, trajectory.csv and (when there are samples) the figures."""
    from hybridkit_snake.plots import write_animation, write_figures

    summary = write_summary(run, out / "summary.json")
    write_trajectory(run, out / "trajectory.csv")
    run.result.to_mcap(out / "run.mcap", run.experiment.scene())
    if run.result.times.size:
        write_figures(run, out)
        if animate:
            write_animation(run, out / "motion.gif")
    return summary


def _check_overrides(scenario: Scenario, arguments: argparse.Namespace) -> None:
    strategy = arguments.strategy or scenario.simulation.strategy
    if arguments.fixed_mode is not None and strategy != "fixed":
        raise ConfigurationError(
            "--fixed-mode",
            f"is used only by the fixed strategy, and this run's strategy is {strategy!r}: "
            "add --strategy fixed",
        )


def simulate_command(arguments: argparse.Namespace) -> int:
    out = prepare_output(arguments.out)
    scenario = load_scenario(scenario_path(arguments.scenario))
    _check_overrides(scenario, arguments)
    scenario = scenario.with_overrides(
        arguments.strategy,
        arguments.fixed_mode,
        arguments.seed,
        arguments.duration,
        arguments.backend,
    )
    with CommandLineKernels("hybridkit-snake", verbosity(arguments)) as kernels:
        run, interrupted = _run(scenario, None, scenario.simulation.strategy, kernels)
        summary = _write_run(run, out, arguments.animate and not interrupted)
        if verbosity(arguments) >= 0 or interrupted:
            print(_one_line(summary, run), file=sys.stderr if interrupted else sys.stdout)
        if not interrupted:
            kernels.finish()
    return INTERRUPTED if interrupted else 0


def compare_command(arguments: argparse.Namespace) -> int:
    out = prepare_output(arguments.out)
    scenario = load_scenario(scenario_path(arguments.scenario))
    if arguments.duration is not None or arguments.backend is not None:
        scenario = scenario.with_overrides(duration=arguments.duration, backend=arguments.backend)
    runs: list[SnakeRun] = []
    rows: list[dict[str, Any]] = []
    variants: list[tuple[str, str, Scenario, Strategy | None]]
    if arguments.controllers:
        variants = [(c, p, s, None) for c, p, s in controller_variants(scenario)]
    else:
        variants = [("", "", scenario, strategy) for strategy in STRATEGIES]
    interrupted = False
    with CommandLineKernels("hybridkit-snake", verbosity(arguments)) as kernels:
        for controller, plant, chosen, strategy in variants:
            label = f"{controller} / {plant}" if controller else str(strategy)
            run, interrupted = _run(chosen, strategy, label, kernels)
            runs.append(run)
            summary = summarize(run)
            if controller:
                switches = switch_tracking_statistics(run.experiment, run.result)
                summary = {"controller": controller, "plant": plant, **summary, **switches}
            rows.append(summary)
            if interrupted:
                break
        from hybridkit_snake.plots import comparison_figure, controllers_figure

        if arguments.controllers:
            labels = [f"{row['controller']} / {row['plant']}" for row in rows]
            controllers_figure(runs, labels).savefig(out / "controllers.png", dpi=110)
        comparison_figure(runs).savefig(out / "comparison.png", dpi=110)
        columns = {
            key: [
                row[key] if not isinstance(row[key], list) else " ".join(map(str, row[key]))
                for row in rows
            ]
            for key in rows[0]
        }
        write_csv(out / "comparison.csv", columns)
        (out / "comparison.json").write_text(json.dumps(rows, indent=2) + "\n")
        for row, run in zip(rows, runs, strict=True):
            prefix = f"{row['controller']} / {row['plant']} " if arguments.controllers else ""
            if verbosity(arguments) >= 0:
                print(prefix + _one_line(row, run))
        if not interrupted:
            kernels.finish()
    return INTERRUPTED if interrupted else 0


def modes_command(arguments: argparse.Namespace) -> int:
    if arguments.links < 4:
        raise ConfigurationError("--links", f"must be >= 4, got {arguments.links}")
    if arguments.limit < 0:
        raise ConfigurationError("--limit", f"must be >= 0, got {arguments.limit}")
    space = snake_mode_space(arguments.links)  # numbering needs no compiled model
    print(f"{space.count} modes of a {arguments.links}-link snake (eq. (4)):")
    for mode in space:
        if mode.number > arguments.limit:
            print(f"... {space.count - arguments.limit} more (--limit {space.count} lists all)")
            break
        links = " ".join(str(row + 2) for row in mode.rows)
        print(f"{mode.number:>6}  grounded links {links}")
    return 0


MAX_MODEL_LINKS = 30
"""The longest snake ``model`` derives: the derivation grows about as n^3 (10 s at n = 20,
docs/performance.md), and the largest bundled scenario has 30 links."""


def model_command(arguments: argparse.Namespace) -> int:
    if not 3 <= arguments.links <= MAX_MODEL_LINKS:
        raise ConfigurationError(
            "--links", f"must be from 3 to {MAX_MODEL_LINKS}, got {arguments.links}"
        )
    out = prepare_output(arguments.out)
    geometry = SnakeGeometry()
    model = build_model(arguments.links, geometry)
    expression, _, parameters = inverse_distance(arguments.links, geometry, model)
    obstacle = ExportedFunction("inverse_distance", expression, parameters)
    for path in model.export(arguments.format, out, [obstacle]):
        print(path)
    return 0


def _one_line(summary: dict[str, object], run: SnakeRun) -> str:
    ending = f"; stopped: {run.result.stopped_by}" if run.result.stopped_by else ""
    if not run.result.times.size:
        return f"{summary['strategy']}: no sample{ending}"
    collided = (
        f"collided at {summary['first_collision_time']:.1f} s"
        if summary["collided"]
        else "no collision"
    )
    return (
        f"{summary['strategy']}: {collided}, min det {summary['min_det']:.3g}, "
        f"final tracking error {summary['final_tracking_error']:.2g}, "
        f"{summary['switches']} switches, {summary['duration']:.1f} s simulated"
        + (f" in {summary['wall_time_s']:.1f} s" if summary["wall_time_s"] is not None else "")
        + ending
    )


SCENARIO_HELP = "a scenario TOML file, or the name of a bundled one (paper, paper-original ...)"


def parser() -> argparse.ArgumentParser:
    """The argument parser of ``hybridkit-snake``."""
    main = command_parser("hybridkit-snake", __doc__, "hybridkit-snake")
    commands = main.add_subparsers(dest="command", required=True)

    simulate = add_command(
        commands, "simulate", "simulate one scenario and write results and figures"
    )
    simulate.add_argument("scenario", help=SCENARIO_HELP)
    simulate.add_argument(
        "--strategy", choices=STRATEGIES, help="override the scenario's [simulation] strategy"
    )
    simulate.add_argument(
        "--fixed-mode", type=int, help="override [simulation] fixed_mode (the fixed strategy's)"
    )
    simulate.add_argument("--seed", type=int, help="override [simulation] seed")
    simulate.add_argument(
        "--duration", type=positive_seconds, help="override [simulation] duration [s]"
    )
    add_backend_option(simulate)
    simulate.add_argument("--animate", action="store_true", help="also write motion.gif")
    simulate.add_argument("--out", type=output_folder, required=True, help="output directory")
    simulate.set_defaults(handler=simulate_command)

    compare = add_command(
        commands, "compare", "fixed, random and optimal switching on one scenario"
    )
    compare.add_argument("scenario", help=SCENARIO_HELP)
    compare.add_argument(
        "--duration", type=positive_seconds, help="override [simulation] duration [s]"
    )
    add_backend_option(compare)
    compare.add_argument(
        "--controllers",
        action="store_true",
        help="the paper's controller against the scenario's, optimal switching, on the "
        "instant plant and on the lagging pitch-servo plant",
    )
    compare.add_argument("--out", type=output_folder, required=True, help="output directory")
    compare.set_defaults(handler=compare_command)

    modes = add_command(commands, "modes", "list the numbered modes of an n-link snake")
    modes.add_argument("--links", type=int, required=True, help="number of links, >= 4")
    modes.add_argument("--limit", type=int, default=1000, help="list at most this many modes")
    modes.set_defaults(handler=modes_command)

    model = add_command(
        commands,
        "model",
        "export A(q), B(q), dA/dq and eq. (9)'s obstacle term: LaTeX, Markdown, C, Python",
    )
    model.add_argument(
        "--links", type=int, required=True, help=f"number of links, 3 to {MAX_MODEL_LINKS}"
    )
    model.add_argument(
        "--format", choices=EXPORT_FORMATS, required=True, help="what to write (one file each)"
    )
    model.add_argument("--out", type=output_folder, required=True, help="output directory")
    model.set_defaults(handler=model_command)

    from hybridkit_snake.hardware.cli import add_commands
    from hybridkit_snake.ros.cli import add_commands as add_ros_commands
    from hybridkit_snake.sweep import add_commands as add_sweep_commands

    add_commands(commands)
    add_ros_commands(commands)
    add_sweep_commands(commands)
    return main


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point; returns the exit status."""
    return run_command(parser(), argv)


if __name__ == "__main__":
    raise SystemExit(main())
