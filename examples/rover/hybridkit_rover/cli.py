"""The ``hybridkit-rover`` command: simulate the rover, or compare its strategies."""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Sequence
from dataclasses import replace
from pathlib import Path

from hybridkit import (
    CommandLineKernels,
    SimulationResult,
    add_backend_option,
    add_command,
    command_parser,
    named_file,
    output_folder,
    prepare_output,
    run_command,
    verbosity,
)
from hybridkit.errors import RunInterrupted
from hybridkit_rover.experiment import (
    RoverExperiment,
    RoverRun,
    build_experiment,
    run_scenario,
    summarize,
)
from hybridkit_rover.scenario import (
    STRATEGIES,
    RoverScenario,
    Strategy,
    bundled_scenario,
    load_scenario,
)


def _scenario_path(text: str) -> Path:
    """A scenario file, or a bundled scenario's name (refused listing the bundled ones)."""
    folder = bundled_scenario("walk").parent
    return named_file(text, bundled_scenario, [path.stem for path in folder.glob("*.toml")])


def write_run(run: RoverRun, out: Path) -> dict[str, object]:
    """``summary.json``, ``trajectory.csv``, ``run.mcap`` and the figures of a run."""
    from hybridkit_rover.plots import gait, top_view

    out.mkdir(parents=True, exist_ok=True)
    summary = summarize(run)
    (out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    run.result.save_csv(out / "trajectory.csv")
    run.result.to_mcap(out / "run.mcap", run.experiment.scene())
    if run.result.times.size:
        run.result.plot(run.experiment.system.reference, title=run.strategy).savefig(
            out / "time.png", dpi=100
        )
        top_view(run).savefig(out / "motion.png", dpi=110)
        gait(run).savefig(out / "gait.png", dpi=110)
    return summary


INTERRUPTED = 130
"""Exit status after Ctrl-C (128 + SIGINT), the partial outputs written."""


def _line(summary: dict[str, object]) -> str:
    ending = f"; stopped: {summary['stopped_by']}" if summary["stopped_by"] else ""
    if summary["duration"] is None:  # no sample: nothing to measure
        return f"{summary['strategy']}: no sample{ending}"
    return (
        f"{summary['strategy']}: {summary['duration']:.1f} s, {summary['distance']:.2f} m, "
        f"{summary['switches']} switches, |phi| up to {summary['max_abs_joint_angle_deg']:.1f} deg"
        + ending
    )


def _run(experiment: RoverExperiment, strategy: Strategy | None) -> tuple[RoverRun, bool]:
    """The run, and whether Ctrl-C cut it short (then it holds what was recorded)."""
    try:
        return run_scenario(experiment, strategy), False
    except RunInterrupted as interrupted:
        if not isinstance(interrupted.result, SimulationResult):
            raise
        chosen: Strategy = strategy or experiment.scenario.strategy
        return RoverRun(experiment, chosen, interrupted.result, float("nan")), True


def _scenario(arguments: argparse.Namespace) -> RoverScenario:
    """The scenario named, with ``--backend`` applied."""
    scenario = load_scenario(_scenario_path(arguments.scenario))
    if arguments.backend is None:
        return scenario
    return replace(scenario, simulation=replace(scenario.simulation, backend=arguments.backend))


def simulate_command(arguments: argparse.Namespace) -> int:
    scenario = _scenario(arguments)
    out = prepare_output(arguments.out)  # before the run: a bad --out costs nothing
    experiment = build_experiment(scenario)
    if verbosity(arguments) > 0:
        print(f"backend: {experiment.system.backend_report()}")
    with CommandLineKernels("hybridkit-rover", verbosity(arguments)) as kernels:
        kernels.prepare([experiment.system], [experiment.scheduler(arguments.strategy)])
        run, interrupted = _run(experiment, arguments.strategy)
        kernels.after_run()
        line = _line(write_run(run, out))
        if verbosity(arguments) >= 0:
            print(line)
        if not interrupted:
            kernels.finish()
    return INTERRUPTED if interrupted else 0


def compare_command(arguments: argparse.Namespace) -> int:
    scenario = _scenario(arguments)
    out = prepare_output(arguments.out)
    experiment = build_experiment(scenario)
    rows = []
    with CommandLineKernels("hybridkit-rover", verbosity(arguments)) as kernels:
        kernels.prepare([experiment.system], [experiment.scheduler(s) for s in STRATEGIES])
        for strategy in STRATEGIES:
            run, interrupted = _run(experiment, strategy)
            kernels.after_run()
            summary = write_run(run, out / strategy)
            rows.append(summary)
            if verbosity(arguments) >= 0:
                print(_line(summary))
            if interrupted:
                break
        (out / "comparison.json").write_text(json.dumps(rows, indent=2) + "\n")
        if not interrupted:
            kernels.finish()
    return INTERRUPTED if interrupted else 0


def parser() -> argparse.ArgumentParser:
    """The argument parser of ``hybridkit-rover``."""
    main = command_parser("hybridkit-rover", __doc__, "hybridkit-rover")
    commands = main.add_subparsers(dest="command", required=True)
    simulate = add_command(commands, "simulate", "simulate a scenario, write its outputs")
    simulate.add_argument(
        "scenario", nargs="?", default="walk", help="a scenario TOML file, or a bundled name"
    )
    simulate.add_argument(
        "--strategy", choices=STRATEGIES, help="override the scenario's [simulation] strategy"
    )
    add_backend_option(simulate)
    simulate.add_argument("--out", type=output_folder, required=True, help="output folder")
    simulate.set_defaults(handler=simulate_command)
    compare = add_command(commands, "compare", "fixed, random and optimal switching")
    compare.add_argument(
        "scenario", nargs="?", default="walk", help="a scenario TOML file, or a bundled name"
    )
    add_backend_option(compare)
    compare.add_argument("--out", type=output_folder, required=True, help="output folder")
    compare.set_defaults(handler=compare_command)
    return main


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line; a bad scenario exits with status 2 and one line."""
    return run_command(parser(), argv)


if __name__ == "__main__":
    sys.exit(main())
