"""Scenario sweeps of the snake on Dask: ``hybridkit-snake sweep`` and ``sweep-report``.

``sweep SPEC.toml --out DIR`` runs every run of a
[`sweep_spec`][hybridkit_snake.sweep_spec] through
[`hybridkit.run_sweep`][hybridkit.records.sweep.run_sweep]: on a local cluster of
``--workers`` processes (the core count by default), or on an existing cluster
(``--scheduler tcp://HOST:PORT``). Finished runs land in ``DIR/runs.parquet`` (a dataset
folder, one file per run) as they finish, so the same command after an interruption does
only what is left; then it writes ``DIR/report.md`` and its figures
([`sweep_report`][hybridkit_snake.sweep_report]), which ``sweep-report DIR`` rebuilds
from the Parquet data alone.
"""

from __future__ import annotations

import argparse
import os
import sys
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from tqdm import tqdm

from hybridkit import (
    SweepProgress,
    add_command,
    local_client,
    output_folder,
    prepare_output,
    run_sweep,
    verbosity,
)
from hybridkit.errors import ConfigurationError
from hybridkit_snake.experiment import build_experiment, run_experiment
from hybridkit_snake.scenario import Scenario, parse_scenario
from hybridkit_snake.summary import summarize
from hybridkit_snake.sweep_spec import SweepSpec, apply, load_sweep_spec

INTERRUPTED = 130


@dataclass(frozen=True)
class SnakeSweepRun:
    """One run of a sweep: the base scenario with a run's parameters, simulated."""

    base: Mapping[str, Any]
    scenario_name: str

    def __call__(self, parameters: Mapping[str, Any], seed: int) -> dict[str, Any]:
        scenario = parse_scenario(apply(self.base, parameters, seed), self.scenario_name)
        return summarize(run_experiment(build_experiment(scenario)))


def warm_cache(spec: SweepSpec) -> None:
    """Compile every model size the sweep uses once, before fanning out."""
    sizes: dict[int, Scenario] = {}
    for run in spec.sweep_runs():
        scenario = spec.scenario_of(run.parameters, run.seed)
        sizes.setdefault(scenario.robot.links, scenario)
    for scenario in sizes.values():
        build_experiment(scenario)


def sweep_command(arguments: argparse.Namespace) -> int:
    if arguments.workers is not None and arguments.scheduler:
        raise ConfigurationError(
            "--workers", "is for a local cluster; an existing cluster (--scheduler) has its own"
        )
    if arguments.workers is not None and arguments.workers < 1:
        raise ConfigurationError("--workers", f"must be >= 1, got {arguments.workers}")
    out = prepare_output(arguments.out)
    spec = load_sweep_spec(arguments.spec)
    runs = spec.sweep_runs()
    if arguments.scheduler:
        client = scheduler_client(arguments.scheduler)
    else:
        warm_cache(spec)
        client = local_client(arguments.workers or os.cpu_count() or 1)
    loudness = verbosity(arguments)
    dashboard = getattr(client, "dashboard_link", None)
    if loudness >= 0 and dashboard:
        print(f"sweep: Dask dashboard at {dashboard}", file=sys.stderr)
    bar = tqdm(total=len(runs), unit="run", desc="sweep", file=sys.stderr, disable=loudness < 0)

    def update(state: SweepProgress) -> None:
        bar.n = state.skipped + state.done
        bar.set_postfix(failed=state.failed, refresh=False)
        bar.refresh()

    try:
        state = run_sweep(
            SnakeSweepRun(spec.base, spec.scenario_name),
            runs,
            out / "runs.parquet",
            client,
            update,
            identity=spec.identity,
            restart=arguments.restart,
        )
    except KeyboardInterrupt:
        print(
            f"hybridkit-snake: sweep interrupted; the finished runs are in {out / 'runs.parquet'}: "
            "run the same command again to do the rest",
            file=sys.stderr,
        )
        return INTERRUPTED
    finally:
        bar.close()
        client.close()
    from hybridkit_snake.sweep_report import write_report

    report = write_report(out)
    if loudness >= 0:
        print(
            f"sweep: {state.done} runs done ({state.failed} failed), {state.skipped} already "
            f"there; report in {report}"
        )
    return 0


SCHEDULER_TIMEOUT = 10.0
"""Seconds to reach an existing Dask scheduler before giving up."""


def scheduler_client(address: str) -> Any:
    """A ``distributed.Client`` of the scheduler at ``address`` (``tcp://HOST:PORT``).

    Raises:
        ConfigurationError: naming ``--scheduler``, for an address that is not one or a
            scheduler that does not answer within
            [`SCHEDULER_TIMEOUT`][hybridkit_snake.sweep.SCHEDULER_TIMEOUT] seconds.
    """
    from distributed import Client
    from distributed.comm.addressing import parse_address

    try:
        _, location = parse_address(address, strict=True)
        host, _, port = location.rpartition(":")
        if not host or not port.isdigit() or not 0 < int(port) < 65536:
            raise ValueError("expected HOST:PORT after the protocol")
    except ValueError as error:
        raise ConfigurationError(
            "--scheduler",
            f"{address!r} is not a scheduler address such as tcp://HOST:8786 ({error})",
        ) from None
    try:
        return Client(address, timeout=SCHEDULER_TIMEOUT)  # type: ignore[no-untyped-call]
    except (OSError, TimeoutError) as error:
        raise ConfigurationError(
            "--scheduler",
            f"no Dask scheduler answered at {address!r} within {SCHEDULER_TIMEOUT:.0f} s "
            f"({type(error).__name__}): is `dask scheduler` running there?",
        ) from None


def sweep_report_command(arguments: argparse.Namespace) -> int:
    from hybridkit_snake.sweep_report import write_report

    folder = arguments.folder
    if not (folder / "runs.parquet").is_dir():
        raise ConfigurationError(str(folder), "has no runs.parquet dataset (run `sweep` first)")
    print(write_report(folder))
    return 0


def motion_report_command(arguments: argparse.Namespace) -> int:
    from hybridkit_snake.motion_report import write_motion_report

    sweeps: dict[str, Path] = {}
    for item in arguments.sweeps:
        label, _, folder = item.partition("=")
        if not label or not folder:
            raise ConfigurationError(item, "expected LABEL=DIR, such as paper=out/motion-paper")
        if not (Path(folder) / "runs.parquet").is_dir():
            raise ConfigurationError(folder, "has no runs.parquet dataset (run `sweep` first)")
        sweeps[label] = Path(folder)
    print(write_motion_report(sweeps, arguments.out))
    return 0


def add_commands(commands: Any) -> None:
    """Register ``sweep``, ``sweep-report`` and ``motion-report`` on the parser."""
    sweep = add_command(commands, "sweep", "run a scenario sweep on Dask (resumable)")
    sweep.add_argument("spec", help="a sweep TOML file")
    sweep.add_argument("--out", type=output_folder, required=True, help="output directory")
    sweep.add_argument("--workers", type=int, help="local worker processes (the core count)")
    sweep.add_argument("--scheduler", help="an existing Dask scheduler, tcp://HOST:PORT")
    sweep.add_argument(
        "--restart",
        action="store_true",
        help="start over in --out: delete the runs a sweep left there (another spec's too)",
    )
    sweep.set_defaults(handler=sweep_command)
    report = add_command(commands, "sweep-report", "rebuild a sweep's report.md and figures")
    report.add_argument("folder", type=output_folder, help="the sweep's --out directory")
    report.set_defaults(handler=sweep_report_command)
    motion = add_command(
        commands, "motion-report", "success tables of motion sweeps, by controller, speed, radius"
    )
    motion.add_argument("sweeps", nargs="+", help="LABEL=DIR, one per sweep")
    motion.add_argument("--out", type=Path, required=True, help="the Markdown file to write")
    motion.set_defaults(handler=motion_report_command)
