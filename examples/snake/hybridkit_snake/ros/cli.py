"""The ``ros`` and ``ros-emulate`` commands of ``hybridkit-snake``.

Both import ROS 2 (``hybridkit-snake[ros]``) only when they run, so the other commands
need none of it."""

from __future__ import annotations

import argparse
import math
import signal
import sys
import threading
import time
from pathlib import Path
from typing import Any

from hybridkit import (
    RealTimeRun,
    StopSignals,
    add_command,
    output_folder,
    positive_seconds,
    prepare_output,
)
from hybridkit.errors import HardwareError, MissingDependencyError, StopRequestedError
from hybridkit_snake.arguments import scenario_path
from hybridkit_snake.experiment import Experiment, build_experiment
from hybridkit_snake.hardware.cli import SCENARIO_HELP, _stopped
from hybridkit_snake.hardware.run import (
    HARDWARE_SUMMARY_KEYS,
    hardware_summary,
    write_hardware_outputs,
)
from hybridkit_snake.scenario import load_scenario

ROS_SUMMARY_KEYS = tuple(
    "stop_problems" if key == "torque_off_problems" else key
    for key in HARDWARE_SUMMARY_KEYS
    if key != "protocol"
)
"""The keys of a ROS run's ``summary.json``, in order: a hardware run's, without the
servo protocol, with ``stop_problems`` for what the zero command could not confirm."""


def ros_summary(run: RealTimeRun, experiment: Experiment) -> dict[str, Any]:
    """``summary.json`` of a ROS run (keys
    [`ROS_SUMMARY_KEYS`][hybridkit_snake.ros.cli.ROS_SUMMARY_KEYS])."""
    summary = hardware_summary(run, experiment)
    summary["stop_problems"] = summary.pop("torque_off_problems")
    return {key: summary[key] for key in ROS_SUMMARY_KEYS}


def _ros_packages() -> Any:
    """``hybridkit.ros``, or the error naming this package's extra."""
    try:
        import hybridkit.ros
    except MissingDependencyError as error:
        raise MissingDependencyError(
            f"{error}; for this command: pip install 'hybridkit-snake[ros]'"
        ) from error
    return hybridkit.ros


def ros_command(arguments: argparse.Namespace) -> int:
    """``hybridkit-snake ros``: 0 after the whole duration, 1 when the robot was stopped
    (a stale input, a stop guard, a fault), ``128 + n`` after signal ``n`` (130 for
    Ctrl-C, 143 for SIGTERM); zero velocities were published and the files written in
    every case."""
    scenario = load_scenario(scenario_path(arguments.scenario))
    ros = _ros_packages()
    out = prepare_output(arguments.out)  # before anything moves
    with StopSignals() as signals:  # from here on a signal ends in zero commands and files
        status = _ros(arguments, scenario, out, ros)
    if signals.received is not None:
        return 128 + signals.received
    return status


def _ros(arguments: argparse.Namespace, scenario: Any, out: Path, ros: Any) -> int:
    from hybridkit_snake.ros.node import ros_experiment, run_ros_experiment

    experiment: Experiment | None = None
    node = None
    try:
        node = ros.RosNode(arguments.node_name, arguments.namespace)
        print(
            f"ROS 2 node {node.node.get_fully_qualified_name()} "
            + ", ".join(f"{k}={v}" for k, v in ros.discovery_settings().items()),
            file=sys.stderr,
            flush=True,
        )
        experiment = ros_experiment(scenario, node)
        duration = (
            scenario.simulation.duration if arguments.duration is None else arguments.duration
        )
        run = run_ros_experiment(experiment, node, duration, out / "run.mcap")
    except StopRequestedError as error:
        return _stopped(error, experiment, out, ros_summary, ROS_SUMMARY_KEYS)
    except HardwareError as error:
        if not isinstance(error.run, RealTimeRun):
            raise
        return _stopped(error, experiment, out, ros_summary, ROS_SUMMARY_KEYS)
    finally:
        if node is not None:
            node.close()
    summary = write_hardware_outputs(run, experiment, out, ros_summary)
    print(
        f"ros: {summary['cycles']} cycles at {summary['achieved_rate_hz']:.1f} Hz (target "
        f"{summary['target_rate_hz']:.0f}), final tracking error "
        f"{summary['final_tracking_error']:.2g}, {summary['switches']} switches; zero "
        "velocities sent"
    )
    return 0


def ros_emulate_command(arguments: argparse.Namespace) -> int:
    """``hybridkit-snake ros-emulate``: the body behind the ``[ros]`` topics until Ctrl-C
    or SIGTERM (0)."""
    scenario = load_scenario(scenario_path(arguments.scenario))
    ros = _ros_packages()
    from hybridkit_snake.ros.emulator import emulated_snake

    experiment = build_experiment(scenario)
    stop = threading.Event()
    signal.signal(signal.SIGTERM, lambda *_: stop.set())
    until = math.inf if arguments.obstacle_until is None else arguments.obstacle_until
    with ros.RosNode(arguments.node_name, arguments.namespace) as node:
        body = emulated_snake(experiment, node, until)
        topics = body.topics
        print(
            f"emulating the {scenario.robot.links}-link snake on ROS 2 ("
            + ", ".join(f"{k}={v}" for k, v in ros.discovery_settings().items())
            + f"): commands on {topics.joint_commands} and {topics.contact_commands}, "
            f"publishing {topics.joint_states}, {topics.head_pose} and "
            f"{topics.obstacle_pose}; Ctrl-C to stop",
            file=sys.stderr,
            flush=True,
        )
        report = arguments.report or math.inf
        next_report = time.monotonic() + report
        reported = 0
        try:
            while not stop.wait(0.1):
                for problem in body.refused[reported:]:
                    print(f"hybridkit-snake: refused a command on {problem}", file=sys.stderr)
                reported = len(body.refused)
                if time.monotonic() >= next_report:
                    next_report += report
                    w, _ = body.state()
                    print(f"head {w.round(4).tolist()}, grounded rows {body.rows}", file=sys.stderr)
        except KeyboardInterrupt:
            pass
    return 0


def add_commands(commands: Any) -> None:
    """Register ``ros`` and ``ros-emulate`` on the ``hybridkit-snake`` parser."""
    node = add_command(
        commands,
        "ros",
        "run the controller as a ROS 2 node on ros2_control's topics (extra [ros])",
    )
    node.add_argument("scenario", help=SCENARIO_HELP)
    node.add_argument(
        "--duration", type=positive_seconds, help="seconds (the scenario's if omitted)"
    )
    node.add_argument("--node-name", default="hybridkit_snake", help="the node's name")
    node.add_argument("--namespace", default="", help="the node's namespace")
    node.add_argument("--out", type=output_folder, required=True, help="output directory")
    node.set_defaults(handler=ros_command)

    emulate = add_command(
        commands,
        "ros-emulate",
        "emulate the snake's body as a ROS 2 node behind the [ros] topics (extra [ros])",
    )
    emulate.add_argument("scenario", help=SCENARIO_HELP)
    emulate.add_argument("--node-name", default="hybridkit_snake_emulator", help="the node's name")
    emulate.add_argument("--namespace", default="", help="the node's namespace")
    emulate.add_argument(
        "--obstacle-until",
        type=positive_seconds,
        metavar="S",
        help="stop publishing the obstacle S seconds after the run began (a tracker losing it)",
    )
    emulate.add_argument(
        "--report", type=positive_seconds, metavar="S", help="print the body's pose every S seconds"
    )
    emulate.set_defaults(handler=ros_emulate_command)
