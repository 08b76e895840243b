"""The ``hybridkit-snake`` command: simulate, compare strategies, list modes, drive servos."""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Callable, Sequence
from importlib import resources
from pathlib import Path

from tqdm import tqdm

from hybridkit import write_csv
from hybridkit.errors import HybridkitError
from hybridkit_snake.experiment import SnakeRun, build_experiment, run_experiment
from hybridkit_snake.robot import SnakeRobot
from hybridkit_snake.scenario import STRATEGIES, Scenario, load_scenario
from hybridkit_snake.summary import summarize, write_summary, write_trajectory


def bundled_scenario(name: str) -> Path:
    """The path of a scenario shipped with the package (``paper``, ``paper-as-printed``,
    ``long-10``, ``long-20``, ``long-30``)."""
    return Path(str(resources.files("hybridkit_snake") / "scenarios" / f"{name}.toml"))


def _scenario(path: str) -> Path:
    candidate = Path(path)
    if not candidate.exists() and not candidate.suffix and bundled_scenario(path).exists():
        return bundled_scenario(path)
    return candidate


def _progress_bar(duration: float, label: str) -> tuple[tqdm, Callable[[float, float], None]]:
    bar = tqdm(total=round(duration, 3), unit="s", desc=label, file=sys.stderr, leave=False)

    def update(t: float, total: float) -> None:
        bar.update(round(t, 3) - bar.n)

    return bar, update


def _run(scenario: Scenario, strategy: str | None, label: str) -> SnakeRun:
    experiment = build_experiment(scenario)
    bar, update = _progress_bar(scenario.simulation.duration, label)
    try:
        return run_experiment(experiment, strategy, update)  # type: ignore[arg-type]
    finally:
        bar.close()


def simulate_command(arguments: argparse.Namespace) -> int:
    scenario = load_scenario(_scenario(arguments.scenario)).with_overrides(
        arguments.strategy, arguments.fixed_mode, arguments.seed, arguments.duration
    )
    out = Path(arguments.out)
    out.mkdir(parents=True, exist_ok=True)
    run = _run(scenario, None, scenario.simulation.strategy)
    from hybridkit_snake.plots import write_animation, write_figures

    summary = write_summary(run, out / "summary.json")
    write_trajectory(run, out / "trajectory.csv")
    write_figures(run, out)
    if arguments.animate:
        write_animation(run, out / "motion.gif")
    print(_one_line(summary, run))
    return 0


def compare_command(arguments: argparse.Namespace) -> int:
    scenario = load_scenario(_scenario(arguments.scenario))
    if arguments.duration is not None:
        scenario = scenario.with_overrides(duration=arguments.duration)
    out = Path(arguments.out)
    out.mkdir(parents=True, exist_ok=True)
    runs = [_run(scenario, strategy, strategy) for strategy in STRATEGIES]
    summaries = [summarize(run) for run in runs]
    from hybridkit_snake.plots import comparison_figure

    figure = comparison_figure(runs)
    figure.savefig(out / "comparison.png", dpi=110)
    columns = {
        key: [
            s[key] if not isinstance(s[key], list) else " ".join(map(str, s[key]))
            for s in summaries
        ]
        for key in summaries[0]
    }
    write_csv(out / "comparison.csv", columns)
    (out / "comparison.json").write_text(json.dumps(summaries, indent=2) + "\n")
    for summary, run in zip(summaries, runs, strict=True):
        print(_one_line(summary, run))
    return 0


def modes_command(arguments: argparse.Namespace) -> int:
    robot = SnakeRobot(arguments.links)
    print(f"{robot.modes.count} modes of a {arguments.links}-link snake (eq. (4)):")
    for mode in robot.modes:
        print(f"{mode.number:>6}  grounded links {' '.join(map(str, robot.grounded_links(mode)))}")
    return 0


def _one_line(summary: dict[str, object], run: SnakeRun) -> str:
    ending = f"; stopped: {run.result.stopped_by}" if run.result.stopped_by else ""
    collided = (
        f"collided at {summary['first_collision_time']:.1f} s"
        if summary["collided"]
        else "no collision"
    )
    return (
        f"{summary['strategy']}: {collided}, min det {summary['min_det']:.3g}, "
        f"final tracking error {summary['final_tracking_error']:.2g}, "
        f"{summary['switches']} switches, "
        f"{summary['duration']:.1f} s simulated in {summary['wall_time_s']:.1f} s{ending}"
    )


def parser() -> argparse.ArgumentParser:
    """The argument parser of ``hybridkit-snake``."""
    main = argparse.ArgumentParser(prog="hybridkit-snake", description=__doc__)
    commands = main.add_subparsers(dest="command", required=True)

    simulate = commands.add_parser(
        "simulate", help="simulate one scenario and write results and figures"
    )
    simulate.add_argument(
        "scenario", help="a scenario TOML file, or the name of a bundled one (paper)"
    )
    simulate.add_argument("--strategy", choices=STRATEGIES)
    simulate.add_argument("--fixed-mode", type=int)
    simulate.add_argument("--seed", type=int)
    simulate.add_argument("--duration", type=float)
    simulate.add_argument("--animate", action="store_true", help="also write motion.gif")
    simulate.add_argument("--out", required=True, help="output directory")
    simulate.set_defaults(handler=simulate_command)

    compare = commands.add_parser(
        "compare", help="fixed, random and optimal switching on one scenario"
    )
    compare.add_argument("scenario")
    compare.add_argument("--duration", type=float)
    compare.add_argument("--out", required=True)
    compare.set_defaults(handler=compare_command)

    modes = commands.add_parser("modes", help="list the numbered modes of an n-link snake")
    modes.add_argument("--links", type=int, required=True)
    modes.set_defaults(handler=modes_command)

    from hybridkit_snake.hardware.cli import add_commands

    add_commands(commands, _scenario)
    return main


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point; returns the exit status."""
    arguments = parser().parse_args(argv)
    try:
        status: int = arguments.handler(arguments)
    except HybridkitError as error:
        print(f"hybridkit-snake: error: {error}", file=sys.stderr)
        return 2
    return status


if __name__ == "__main__":
    raise SystemExit(main())
