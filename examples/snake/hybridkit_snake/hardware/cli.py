"""The ``hardware`` and ``emulate`` commands of ``hybridkit-snake``."""

from __future__ import annotations

import argparse
import dataclasses
import math
import signal
import sys
import threading
import time
from typing import Any

from hybridkit import OdometryPoseSource, PoseSource, RealTimeRun
from hybridkit.errors import HardwareError
from hybridkit_snake.arguments import output_folder, positive_seconds, prepare_output, scenario_path
from hybridkit_snake.experiment import Experiment, build_experiment
from hybridkit_snake.hardware.dry_run import DryRunBus
from hybridkit_snake.hardware.emulated_body import EmulatedBody
from hybridkit_snake.hardware.emulator import FaultPlan, ServoBusEmulator
from hybridkit_snake.hardware.motion_capture import MotionCapturePoseSource
from hybridkit_snake.hardware.mx64 import mx64
from hybridkit_snake.hardware.run import run_hardware, write_hardware_outputs
from hybridkit_snake.hardware.servo_bus import Bus, ServoBus
from hybridkit_snake.scenario import Scenario, load_scenario


def _with_hardware(scenario: Scenario, **changes: Any) -> Scenario:
    hardware = dataclasses.replace(
        scenario.hardware_or_default, **{k: v for k, v in changes.items() if v is not None}
    )
    return dataclasses.replace(scenario, hardware=hardware)


def _initial_positions(experiment: Experiment) -> dict[int, int]:
    """Goal positions [steps] of the scenario's start (the dry run's servos begin there)."""
    hardware = experiment.scenario.hardware_or_default
    model = mx64(hardware.protocol)
    joints = experiment.q0[3:]
    positions = {
        i: model.radians_to_steps(sign * angle + offset)
        for i, angle, sign, offset in zip(
            hardware.yaw_ids, joints, hardware.yaw_signs, hardware.yaw_offsets, strict=True
        )
    }
    positions.update(
        {
            i: model.radians_to_steps(offset)
            for i, offset in zip(hardware.pitch_ids, hardware.pitch_offsets, strict=True)
        }
    )
    return positions


def pose_source(experiment: Experiment) -> PoseSource:
    """The scenario's pose source: odometry from the start pose, or motion capture."""
    hardware = experiment.scenario.hardware_or_default
    if hardware.pose == "mocap":
        source = MotionCapturePoseSource(
            hardware.mocap_rigid_body,
            hardware.mocap_server,
            hardware.mocap_local,
            hardware.mocap_up_axis,
        )
        source.start()
        return source
    return OdometryPoseSource(experiment.robot.model, experiment.q0[:3])


def hardware_command(arguments: argparse.Namespace) -> int:
    out = prepare_output(arguments.out)  # before the first servo moves
    scenario = load_scenario(scenario_path(arguments.scenario))
    protocol = None if arguments.protocol is None else int(float(arguments.protocol))
    scenario = _with_hardware(scenario, port=arguments.port, protocol=protocol)
    hardware = scenario.hardware_or_default
    if not arguments.dry_run and hardware.port is None:
        raise HardwareError("no port: give --port (or hardware.port), or --dry-run")
    experiment = build_experiment(scenario)
    model = mx64(hardware.protocol)
    bus: Bus
    if arguments.dry_run:
        bus = DryRunBus(model, print, _initial_positions(experiment))
    else:
        bus = ServoBus(str(hardware.port), model, hardware.baudrate, hardware.retries)
    duration = scenario.simulation.duration if arguments.duration is None else arguments.duration
    try:
        run = run_hardware(experiment, bus, pose_source(experiment), duration, log=out / "run.mcap")
    except HardwareError as error:
        if isinstance(error.run, RealTimeRun):
            write_hardware_outputs(error.run, experiment, out)
        print(f"hybridkit-snake: robot stopped: {error.reason}", file=sys.stderr)
        return 1
    summary = write_hardware_outputs(run, experiment, out)
    print(
        f"hardware: {summary['cycles']} cycles at {summary['achieved_rate_hz']:.1f} Hz "
        f"(target {summary['target_rate_hz']:.0f}), final tracking error "
        f"{summary['final_tracking_error']:.2g}, {summary['switches']} switches; torque off"
    )
    return 0


def emulate_command(arguments: argparse.Namespace) -> int:
    scenario = load_scenario(scenario_path(arguments.scenario))
    protocol = None if arguments.protocol is None else int(float(arguments.protocol))
    scenario = _with_hardware(scenario, protocol=protocol)
    hardware = scenario.hardware_or_default
    model = mx64(hardware.protocol)
    experiment = build_experiment(scenario)
    body = EmulatedBody(experiment.robot, hardware, experiment.q0[:3])
    faults = FaultPlan.parse(arguments.faults or "", seed=scenario.simulation.seed)
    emulator = ServoBusEmulator(model, hardware.servo_ids, faults, observer=body)
    for servo_id, steps in _initial_positions(experiment).items():
        emulator.servos[servo_id].position = float(steps)
        emulator.servos[servo_id].set("present_position", steps)
        emulator.servos[servo_id].set("goal_position", steps)
    stop = threading.Event()
    signal.signal(signal.SIGTERM, lambda *_: stop.set())
    with emulator:
        print(emulator.port, flush=True)
        print(
            f"emulating {len(hardware.servo_ids)} {model.name} servos (protocol "
            f"{model.protocol}.0, ids {list(hardware.servo_ids)}); Ctrl-C to stop",
            file=sys.stderr,
            flush=True,
        )
        report = arguments.report or math.inf
        next_report = time.monotonic() + report
        try:
            while not stop.wait(0.1):
                if emulator.failure is not None:
                    print(
                        f"hybridkit-snake: the emulated bus stopped: {emulator.failure!r}",
                        file=sys.stderr,
                    )
                    return 1
                if time.monotonic() >= next_report:
                    next_report += report
                    w, _ = body.pose()
                    print(f"head {w.round(4).tolist()}, grounded {body.grounded}", file=sys.stderr)
        except KeyboardInterrupt:
            pass
    return 0


def add_commands(commands: Any) -> None:
    """Register ``hardware`` and ``emulate`` on the ``hybridkit-snake`` parser."""
    hardware = commands.add_parser(
        "hardware", help="run the controller on Dynamixel servos (section 5)"
    )
    hardware.add_argument("scenario")
    hardware.add_argument("--port", help="serial device, e.g. /dev/ttyUSB0")
    hardware.add_argument("--protocol", choices=["1.0", "2.0"])
    hardware.add_argument(
        "--duration", type=positive_seconds, help="seconds (the scenario's if omitted)"
    )
    hardware.add_argument(
        "--no-home",
        action="store_true",
        help="start from wherever the joints are, not from the scenario's shape",
    )
    hardware.add_argument(
        "--dry-run", action="store_true", help="no port: print the packets it would send"
    )
    hardware.add_argument("--out", type=output_folder, required=True, help="output directory")
    hardware.set_defaults(handler=hardware_command)

    emulate = commands.add_parser(
        "emulate", help="emulate the robot's servo bus on a pseudo-terminal; prints its path"
    )
    emulate.add_argument("scenario")
    emulate.add_argument("--protocol", choices=["1.0", "2.0"])
    emulate.add_argument(
        "--faults", help="e.g. drop=0.05,corrupt=0.01,overload=3@2000,silent=4@5000"
    )
    emulate.add_argument("--report", type=float, help="print the body's pose every S seconds")
    emulate.set_defaults(handler=emulate_command)
