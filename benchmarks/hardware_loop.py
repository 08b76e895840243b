"""The emulated robot's control cycle, with decisions in the loop and ahead of time.

``python benchmarks/hardware_loop.py [--links 6 10] [--duration 10.5] [--strategy
optimal|planned] [--lookahead H] [--backends numpy auto] [--json]`` runs the snake's
hardware loop on
the servo-bus emulator (100 Hz, optimal switching or the planner, the paper
scene for 6 links and ``long-10``'s start for 10), once deciding at each switching
instant inside the loop (``ahead=False``) and once one period ahead in a worker process
(the default), each with decisions on the numpy path and compiled (``backend`` "numpy"
and "auto", the default). It prints, per case, the cycle time's median, 99th percentile and
maximum [ms], the longest cycle at a switching instant (the first cycle of each
interval after the first), the longest after the first cycle (which waits for the first
decision, taken before the robot moves), and the late decisions. Measured in one
process; no test asserts a time.
"""

from __future__ import annotations

import argparse
import dataclasses
import tomllib

import numpy as np
from hybridkit_snake import build_experiment, parse_scenario
from hybridkit_snake.cli import bundled_scenario
from hybridkit_snake.hardware import ServoBus, ServoBusEmulator
from hybridkit_snake.hardware.emulated_body import EmulatedBody
from hybridkit_snake.hardware.mx64 import MX64_PROTOCOL_1
from hybridkit_snake.hardware.run import run_hardware
from report import print_rows

from hybridkit import CompilationCache, SimulatedPoseSource


def experiment(links: int, strategy: str = "optimal", lookahead: int | None = None):
    """The paper scene (6 links) or ``long-<links>``'s, with ``strategy`` and, given,
    ``[planner] lookahead``."""
    name = "paper" if links == 6 else f"long-{links}"
    data = tomllib.loads(bundled_scenario(name).read_text())
    if lookahead is not None:
        data.setdefault("planner", {})["lookahead"] = lookahead
    return build_experiment(parse_scenario(data).with_overrides(strategy=strategy))


def measure(
    links: int,
    duration: float,
    ahead: bool,
    backend: str,
    strategy: str = "optimal",
    lookahead: int | None = None,
) -> dict[str, object]:
    chosen = experiment(links, strategy, lookahead)
    chosen = dataclasses.replace(chosen, system=dataclasses.replace(chosen.system, backend=backend))
    hardware = chosen.scenario.hardware_or_default
    body = EmulatedBody(chosen.robot, hardware, chosen.q0[:3])
    with ServoBusEmulator(MX64_PROTOCOL_1, hardware.servo_ids, observer=body) as emulator:
        bus = ServoBus(emulator.port, MX64_PROTOCOL_1)
        run = run_hardware(chosen, bus, SimulatedPoseSource(body.pose), duration, ahead=ahead)
    result = run.result
    cycles = result.channels["cycle_s"] * 1e3
    starts = [int(np.searchsorted(result.times, d.time)) for d in result.decisions[1:]]
    at_switches = cycles[[i for i in starts if i < cycles.size]]
    return {
        "links": links,
        "strategy": strategy,
        "lookahead": chosen.planner().lookahead if strategy == "planned" else None,
        "ahead": ahead,
        "backend": backend,
        "cycles": int(cycles.size),
        "cycle_ms_p50": float(np.percentile(cycles, 50)),
        "cycle_ms_p99": float(np.percentile(cycles, 99)),
        "cycle_ms_max": float(cycles.max()),
        "max_ms_at_switches": float(at_switches.max()) if at_switches.size else None,
        # the first cycle waits for the first decision, made before the robot moves
        "cycle_ms_max_after_first": float(cycles[1:].max()) if cycles.size > 1 else None,
        "late_decisions": sum(d.late for d in result.decisions),
        "achieved_rate_hz": run.achieved_rate_hz,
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
    parser.add_argument("--json", action="store_true")
    arguments = parser.parse_args()
    CompilationCache.default()  # models come from the cache, as on a robot
    rows = [
        measure(n, arguments.duration, ahead, backend, arguments.strategy, arguments.lookahead)
        for n in arguments.links
        for backend in arguments.backends
        for ahead in (False, True)
    ]
    print_rows(rows, arguments.json)


if __name__ == "__main__":
    main()
