"""The ``hardware`` and ``emulate`` commands of ``hybridkit-snake``."""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import math
import signal
import sys
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from hybridkit import (
    AheadOfTimeScheduler,
    CompiledModel,
    FloatArray,
    LiveParameters,
    ModeScheduler,
    OdometryPoseSource,
    PoseSource,
    RealTimeRun,
    StopSignals,
    add_command,
    output_folder,
    positive_seconds,
    prepare_output,
    udp_port,
)
from hybridkit.errors import ConfigurationError, HardwareError, StopRequestedError
from hybridkit_snake.arguments import scenario_path
from hybridkit_snake.experiment import Experiment, build_experiment
from hybridkit_snake.hardware.dry_run import DryRunBus
from hybridkit_snake.hardware.emulated_body import EmulatedBody
from hybridkit_snake.hardware.emulator import FaultPlan, ServoBusEmulator
from hybridkit_snake.hardware.mocap_stream import MotionCaptureStreamServer
from hybridkit_snake.hardware.motion_capture import (
    MotionCaptureObstacle,
    MotionCapturePoseSource,
    natnet_client,
)
from hybridkit_snake.hardware.mx64 import mx64
from hybridkit_snake.hardware.run import (
    DEFAULT_HOMING,
    hardware_scheduler,
    not_started,
    run_hardware,
    write_hardware_outputs,
    write_not_started_summary,
)
from hybridkit_snake.hardware.servo_bus import Bus, ServoBus
from hybridkit_snake.scenario import HardwareSection, Scenario, load_scenario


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


def motion_capture_client(hardware: HardwareSection, stream: int | None) -> Any:
    """The NatNet client of ``hardware``'s Motive, or of the emulator's fake stream on
    ``127.0.0.1:stream``."""
    if stream is not None:
        return natnet_client("127.0.0.1", "127.0.0.1", stream)
    return natnet_client(hardware.mocap_server, hardware.mocap_local)


@dataclass
class Sensors:
    """What a hardware run measures besides the servos: the head pose, and the obstacle
    when it is live (``[hardware] obstacle = "mocap"``).

    Attributes:
        pose: The head's pose source.
        obstacle: The live obstacle the experiment reads, or None (scripted).
        client: The motion-capture client, when one is used (stopped by
            [`stop`][hybridkit_snake.hardware.cli.Sensors.stop]).
    """

    pose: PoseSource
    obstacle: LiveParameters | None = None
    client: Any = None

    def wait_for_obstacle(self, timeout: float = 2.0, poll: float = 0.01) -> None:
        """Return once the obstacle has been measured.

        Raises:
            HardwareError: if no measurement arrives within ``timeout`` seconds (before
                any servo moves).
        """
        if self.obstacle is None:
            return
        deadline = time.monotonic() + timeout
        while self.obstacle.received == 0:
            if time.monotonic() > deadline:
                raise HardwareError(
                    f"no measurement of the obstacle within {timeout:.1f} s: is its rigid "
                    "body streamed?"
                )
            time.sleep(poll)

    def stop(self) -> None:
        """Stop the motion-capture client."""
        if self.client is not None:
            self.client.shutdown()


def sensors(
    scenario: Scenario, head_start: FloatArray, model: CompiledModel, stream: int | None = None
) -> Sensors:
    """The scenario's pose source (odometry of ``model`` from ``head_start``, or motion
    capture) and, with ``obstacle = "mocap"``, the live obstacle, on one motion-capture
    client (``stream``: the emulator's UDP port instead of NatNet)."""
    hardware = scenario.hardware_or_default
    uses_mocap = hardware.pose == "mocap" or hardware.obstacle == "mocap"
    client = motion_capture_client(hardware, stream) if uses_mocap else None
    pose: PoseSource
    if hardware.pose == "mocap":
        pose = MotionCapturePoseSource(
            hardware.mocap_rigid_body, up_axis=hardware.mocap_up_axis, client=client
        )
    else:
        pose = OdometryPoseSource(model, head_start)
    obstacle = None
    if hardware.obstacle == "mocap":
        obstacle = LiveParameters("obstacle", 2, hardware.max_obstacle_age)
        MotionCaptureObstacle(
            obstacle, hardware.mocap_obstacle_body, client, hardware.mocap_up_axis
        )
    if client is not None:
        client.connect()
        client.run_async()
    return Sensors(pose, obstacle, client)


def hardware_command(arguments: argparse.Namespace) -> int:
    """``hybridkit-snake hardware``: 0 after the whole duration, 1 when the robot was
    stopped (a fault, a stop guard), ``128 + n`` after signal ``n`` (130 for Ctrl-C, 143
    for SIGTERM); torque is off and the files are written in every case."""
    scenario = load_scenario(scenario_path(arguments.scenario))
    protocol = None if arguments.protocol is None else int(float(arguments.protocol))
    scenario = _with_hardware(scenario, port=arguments.port, protocol=protocol)
    hardware = scenario.hardware_or_default
    if arguments.mocap_stream is not None and "mocap" not in (hardware.pose, hardware.obstacle):
        raise ConfigurationError(
            "hardware.obstacle",
            f"--mocap-stream {arguments.mocap_stream} was given but {arguments.scenario!r} "
            'measures nothing by motion capture: set [hardware] obstacle = "mocap" (and '
            'pose = "mocap" for the head), or run the bundled paper-live',
        )
    if not arguments.dry_run and hardware.port is None:
        raise HardwareError("no port: give --port (or hardware.port), or --dry-run")
    out = prepare_output(arguments.out)  # before the first servo moves
    with StopSignals() as signals:  # from here on a signal ends in torque off and files
        status = _hardware(arguments, scenario, out)
    if signals.received is not None:
        if signals.ignored:
            print(
                f"hybridkit-snake: {signals.ignored} more stop signal(s) arrived while the "
                "robot was stopping; the files were written all the same",
                file=sys.stderr,
            )
        return 128 + signals.received
    return status


def _hardware(arguments: argparse.Namespace, scenario: Scenario, out: Path) -> int:
    hardware = scenario.hardware_or_default
    experiment: Experiment | None = None
    scheduler: ModeScheduler | None = None
    measured: Sensors | None = None
    try:
        experiment = build_experiment(scenario)
        if hardware.obstacle != "mocap":  # a worker process, forked before any port opens
            scheduler = hardware_scheduler(experiment)
            if isinstance(scheduler, AheadOfTimeScheduler):
                scheduler.start(experiment.system)
        measured = sensors(
            scenario, experiment.q0[:3], experiment.robot.model, arguments.mocap_stream
        )
        measured.wait_for_obstacle()
        if measured.obstacle is not None:
            experiment = build_experiment(scenario, obstacle_source=measured.obstacle)
            scheduler = hardware_scheduler(experiment)  # a thread: it shares the obstacle
        model = mx64(hardware.protocol)
        bus: Bus
        if arguments.dry_run:
            bus = DryRunBus(model, print, _initial_positions(experiment))
        else:
            bus = ServoBus(str(hardware.port), model, hardware.baudrate, hardware.retries)
        duration = (
            scenario.simulation.duration if arguments.duration is None else arguments.duration
        )
        homing = None if arguments.no_home else DEFAULT_HOMING
        run = run_hardware(
            experiment,
            bus,
            measured.pose,
            duration,
            log=out / "run.mcap",
            homing=homing,
            scheduler=scheduler,
        )
    except StopRequestedError as error:
        return _stopped(error, experiment, out)
    except HardwareError as error:
        if not isinstance(error.run, RealTimeRun):
            raise
        return _stopped(error, experiment, out)
    finally:
        if isinstance(scheduler, AheadOfTimeScheduler):
            scheduler.close()
        if measured is not None:
            measured.stop()
    summary = write_hardware_outputs(run, experiment, out)
    print(
        f"hardware: {summary['cycles']} cycles at {summary['achieved_rate_hz']:.1f} Hz "
        f"(target {summary['target_rate_hz']:.0f}), final tracking error "
        f"{summary['final_tracking_error']:.2g}, {summary['switches']} switches; torque off"
    )
    return 0


def _stopped(
    error: HardwareError,
    experiment: Experiment | None,
    out: Path,
    summary_of: Callable[[RealTimeRun, Experiment], dict[str, Any]] | None = None,
    summary_keys: Sequence[str] | None = None,
) -> int:
    """Write what a stopped run gathered (an empty run if it had not started) and say why
    (``summary_of`` and ``summary_keys`` make another command's summary)."""
    run = error.run
    if isinstance(run, RealTimeRun) and experiment is not None:
        write_hardware_outputs(run, experiment, out, summary_of)
    elif experiment is not None:
        write_hardware_outputs(not_started(experiment, error.reason), experiment, out, summary_of)
    else:
        write_not_started_summary(out / "summary.json", error.reason, summary_keys)
    print(f"hybridkit-snake: robot stopped: {error.reason}", file=sys.stderr)
    return 1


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
    stream: contextlib.AbstractContextManager[object] = contextlib.nullcontext()
    if arguments.mocap_stream is not None:
        stream = MotionCaptureStreamServer(
            arguments.mocap_stream,
            {
                hardware.mocap_rigid_body: lambda: body.pose()[0],
                hardware.mocap_obstacle_body: scripted_obstacle(experiment, emulator),
            },
            up_axis=hardware.mocap_up_axis,
        )
    with emulator, stream:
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


def scripted_obstacle(experiment: Experiment, emulator: ServoBusEmulator) -> Any:
    """The scenario's obstacle path, held at its start until the servos' torque first
    comes on (the run's clock starts about then), for a fake motion-capture stream."""
    started: list[float] = []

    def position() -> Any:
        if not started:
            if not any(servo.get("torque_enable") for servo in emulator.servos.values()):
                return experiment.obstacle.center(0.0)
            started.append(time.monotonic())
        return experiment.obstacle.center(time.monotonic() - started[0])

    return position


SCENARIO_HELP = "a scenario TOML file, or the name of a bundled one (paper, paper-live ...)"


def add_commands(commands: Any) -> None:
    """Register ``hardware`` and ``emulate`` on the ``hybridkit-snake`` parser."""
    hardware = add_command(
        commands, "hardware", "run the controller on Dynamixel servos (section 5)"
    )
    hardware.add_argument("scenario", help=SCENARIO_HELP)
    hardware.add_argument("--port", help="serial device, e.g. /dev/ttyUSB0 ([hardware] port)")
    hardware.add_argument("--protocol", choices=["1.0", "2.0"], help="override [hardware] protocol")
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
    hardware.add_argument(
        "--mocap-stream",
        type=udp_port,
        metavar="PORT",
        help="read motion capture (pose and/or obstacle) over NatNet from "
        "`emulate --mocap-stream PORT` on 127.0.0.1",
    )
    hardware.add_argument("--out", type=output_folder, required=True, help="output directory")
    hardware.set_defaults(handler=hardware_command)

    emulate = add_command(
        commands, "emulate", "emulate the robot's servo bus on a pseudo-terminal; prints its path"
    )
    emulate.add_argument("scenario", help=SCENARIO_HELP)
    emulate.add_argument("--protocol", choices=["1.0", "2.0"], help="override [hardware] protocol")
    emulate.add_argument(
        "--faults", help="e.g. drop=0.05,corrupt=0.01,overload=3@2000,silent=4@5000"
    )
    emulate.add_argument("--report", type=float, help="print the body's pose every S seconds")
    emulate.add_argument(
        "--mocap-stream",
        type=udp_port,
        metavar="PORT",
        help="also serve the head and the scripted obstacle as a NatNet stream (a fake "
        "Motive) on UDP PORT of 127.0.0.1",
    )
    emulate.set_defaults(handler=emulate_command)
