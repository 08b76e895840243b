"""The emulated robot's control cycle, with decisions in the loop and ahead of time.

``python benchmarks/hardware_loop.py [--links 6 10] [--duration 10.5] [--strategy
optimal|planned] [--lookahead H] [--changes K] [--backends numpy auto] [--bus
process|thread] [--decide loop ahead] [--json]`` runs the snake's hardware loop on the
servo-bus emulator (100 Hz, optimal switching or the planner, the paper
scene for 6 links and ``long-10``'s start for 10). With ``--bus process`` (the default)
the emulator is ``hybridkit-snake emulate`` in a process of its own, as a real bus is,
and the head's pose is the loop's odometry; with ``--bus thread`` it runs on threads of
the loop's process and the pose is the emulated body's. Each case runs once deciding
at each switching instant inside the loop (``ahead=False``) and once one period ahead
in a worker process (the default), each with decisions on the numpy path and compiled
(``backend`` "numpy" and "auto", the default). It prints, per case, the cycle time's
median, 99th percentile and maximum [ms], the first cycle (the first decision is taken
before the clock starts), the longest cycle at a switching instant (the first cycle of
each interval after the first), the cycles over 10 ms, the late decisions, and the loop
process's CPU time per cycle (``loop_cpu_ms_per_cycle``: user and system, its threads
included, set-up and first decision too). No test asserts a time.
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import resource
import subprocess
import sys
import tomllib
from collections.abc import Iterator

import numpy as np
from hybridkit_snake import build_experiment, parse_scenario
from hybridkit_snake.cli import bundled_scenario
from hybridkit_snake.hardware import ServoBus, ServoBusEmulator
from hybridkit_snake.hardware.emulated_body import EmulatedBody
from hybridkit_snake.hardware.mx64 import MX64_PROTOCOL_1
from hybridkit_snake.hardware.run import run_hardware
from report import print_rows

from hybridkit import CompilationCache, OdometryPoseSource, SimulatedPoseSource


def scenario_name(links: int) -> str:
    return "paper" if links == 6 else f"long-{links}"


@contextlib.contextmanager
def emulator_process(links: int) -> Iterator[str]:
    """``hybridkit-snake emulate`` of the scene in its own process; its port."""
    command = [sys.executable, "-m", "hybridkit_snake.cli", "emulate", scenario_name(links)]
    process = subprocess.Popen(command, stdout=subprocess.PIPE, text=True)
    try:
        assert process.stdout is not None
        port = process.stdout.readline().strip()
        if not port:
            raise SystemExit(f"{' '.join(command)} printed no port")
        yield port
    finally:
        process.terminate()
        process.wait(30)


def experiment(
    links: int, strategy: str = "optimal", lookahead: int | None = None, changes: int | None = None
):
    """The paper scene (6 links) or ``long-<links>``'s, with ``strategy`` and, given,
    ``[planner] lookahead`` and ``[planner] changes`` (a local planner)."""
    data = tomllib.loads(bundled_scenario(scenario_name(links)).read_text())
    if lookahead is not None:
        data.setdefault("planner", {})["lookahead"] = lookahead
    if changes is not None:
        data.setdefault("planner", {})["changes"] = changes
    return build_experiment(parse_scenario(data).with_overrides(strategy=strategy))


def measure(
    links: int,
    duration: float,
    ahead: bool,
    backend: str,
    strategy: str = "optimal",
    lookahead: int | None = None,
    bus_in: str = "process",
    changes: int | None = None,
) -> dict[str, object]:
    chosen = experiment(links, strategy, lookahead, changes)
    cpu_before = resource.getrusage(resource.RUSAGE_SELF)
    chosen = dataclasses.replace(chosen, system=dataclasses.replace(chosen.system, backend=backend))
    hardware = chosen.scenario.hardware_or_default
    if bus_in == "process":
        with emulator_process(links) as port:
            bus = ServoBus(port, MX64_PROTOCOL_1, retries=hardware.retries)
            pose = OdometryPoseSource(chosen.robot.model, chosen.q0[:3])
            run = run_hardware(chosen, bus, pose, duration, ahead=ahead)
    else:
        body = EmulatedBody(chosen.robot, hardware, chosen.q0[:3])
        with ServoBusEmulator(MX64_PROTOCOL_1, hardware.servo_ids, observer=body) as emulator:
            bus = ServoBus(emulator.port, MX64_PROTOCOL_1)
            run = run_hardware(chosen, bus, SimulatedPoseSource(body.pose), duration, ahead=ahead)
    cpu_after = resource.getrusage(resource.RUSAGE_SELF)
    cpu_s = sum(getattr(cpu_after, f) - getattr(cpu_before, f) for f in ("ru_utime", "ru_stime"))
    result = run.result
    cycles = result.channels["cycle_s"] * 1e3
    starts = [int(np.searchsorted(result.times, d.time)) for d in result.decisions[1:]]
    at_switches = cycles[[i for i in starts if i < cycles.size]]
    return {
        "links": links,
        "strategy": strategy,
        "lookahead": chosen.planner().lookahead if strategy == "planned" else None,
        "changes": chosen.planner().changes if strategy == "planned" else None,
        "ahead": ahead,
        "backend": backend,
        "bus": bus_in,
        "cycles": int(cycles.size),
        "cycle_ms_p50": float(np.percentile(cycles, 50)),
        "cycle_ms_p99": float(np.percentile(cycles, 99)),
        "cycle_ms_max": float(cycles.max()),
        "first_cycle_ms": float(cycles[0]),
        "max_ms_at_switches": float(at_switches.max()) if at_switches.size else None,
        "cycles_over_10_ms": int((cycles > 10.0).sum()),
        "late_decisions": sum(d.late for d in result.decisions),
        "achieved_rate_hz": run.achieved_rate_hz,
        "loop_cpu_ms_per_cycle": 1e3 * cpu_s / max(int(cycles.size), 1),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--links", type=int, nargs="+", default=[6, 10])
    parser.add_argument("--duration", type=float, default=10.5)
    parser.add_argument("--strategy", choices=("optimal", "planned"), default="optimal")
    parser.add_argument(
        "--backends", nargs="+", choices=("numpy", "auto"), default=["numpy", "auto"]
    )
    parser.add_argument(
        "--lookahead", type=int, default=None, help="[planner] lookahead (the scenario's)"
    )
    parser.add_argument(
        "--changes", type=int, default=None, help="[planner] changes (the scenario's)"
    )
    parser.add_argument("--bus", choices=("process", "thread"), default="process")
    parser.add_argument(
        "--decide",
        nargs="+",
        choices=("loop", "ahead"),
        default=["loop", "ahead"],
        help="decisions in the loop, one period ahead in a worker, or both",
    )
    parser.add_argument("--json", action="store_true")
    arguments = parser.parse_args()
    CompilationCache.default()  # models come from the cache, as on a robot
    rows = [
        measure(
            n,
            arguments.duration,
            ahead,
            backend,
            arguments.strategy,
            arguments.lookahead,
            arguments.bus,
            arguments.changes,
        )
        for n in arguments.links
        for backend in arguments.backends
        for ahead in [where == "ahead" for where in arguments.decide]
    ]
    print_rows(rows, arguments.json)


if __name__ == "__main__":
    main()
