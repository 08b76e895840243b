r"""The section 5 experiment: the scenario's controller on the snake's Dynamixel servos.

[`run_hardware`][hybridkit_snake.hardware.run.run_hardware] runs the scenario's
[`hybridkit.HybridSystem`][hybridkit.system.HybridSystem] through
[`hybridkit.run_realtime`][hybridkit.running.realtime.run_realtime] (the same hybrid
loop as a simulation, with the robot as the plant), with
[`SnakeServoActuators`][hybridkit_snake.hardware.actuators.SnakeServoActuators] for the
servos. A decision takes longer than a cycle (about 0.1-0.2 s for six links); the servos
hold their last goals meanwhile and the overrun is counted.

Whatever ends the run (its duration, a stop guard, a bus fault, a stale pose, any
exception, Ctrl-C, SIGTERM, SIGHUP) ends in torque off on every servo; the samples
gathered so far are kept in the run, which the command line writes.
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from hybridkit import (
    AheadOfTimeScheduler,
    LiveParameters,
    McapRunWriter,
    ModeScheduler,
    PoseSource,
    RealTimeRun,
    RealTimeSettings,
    Recorder,
    run_realtime,
    stop_signals_in_force,
    write_csv,
)
from hybridkit.errors import HardwareError
from hybridkit_snake.experiment import Experiment
from hybridkit_snake.hardware.actuators import SnakeServoActuators
from hybridkit_snake.hardware.homing import HomingSettings
from hybridkit_snake.hardware.servo_bus import Bus
from hybridkit_snake.summary import decision_statistics, tracking_statistics, trajectory_columns

DEFAULT_HOMING = HomingSettings()
"""0.3 rad/s, within 1 deg."""


def run_hardware(
    experiment: Experiment,
    bus: Bus,
    pose_source: PoseSource,
    duration: float,
    clock: Callable[[], float] = time.monotonic,
    sleep: Callable[[float], None] = time.sleep,
    log: Path | None = None,
    homing: HomingSettings | None = DEFAULT_HOMING,
    ahead: bool = True,
    scheduler: ModeScheduler | None = None,
) -> RealTimeRun:
    """Run ``experiment`` on ``bus`` for ``duration`` seconds (see the module docstring).

    First the joints are driven to the scenario's initial shape
    ([`homing`][hybridkit_snake.hardware.homing]); ``homing=None`` starts from wherever
    they are. With ``ahead`` (and the optimal or planned strategy) each decision is computed one
    switching period ahead in a worker process
    ([`hybridkit.AheadOfTimeScheduler`][hybridkit.scheduling.ahead.AheadOfTimeScheduler]),
    so the servo cycle never waits for one. With ``log``, every cycle is written to that
    MCAP file as it happens
    ([`hybridkit.McapRunWriter`][hybridkit.records.mcap_log.McapRunWriter]), so a crash
    keeps the log to the last cycle. ``scheduler`` is one made (and started) by
    [`hardware_scheduler`][hybridkit_snake.hardware.run.hardware_scheduler] before the
    bus was opened; without it, that scheduler is made here. It is closed at the end
    either way.

    Raises:
        HardwareError: (or ``StopRequestedError``) when the run ends early, with the run
            so far in ``error.run``; torque is off by then.
    """
    scenario = experiment.scenario
    hardware = scenario.hardware_or_default
    settings = RealTimeSettings(
        duration,
        scenario.controller.switch_period,
        hardware.rate,
        hardware.velocity_limit,
        hardware.max_pose_age,
        angles=(2,),  # theta_h: a tracker measures it in (-pi, pi]
    )
    system = experiment.system
    actuators = SnakeServoActuators(
        bus,
        hardware,
        home_to=None if homing is None else experiment.q0[3:],
        home_mode=experiment.initial_mode,
        homing=homing,
        clock=clock,
        sleep=sleep,
    )
    sink = robot_log(experiment, log)
    if scheduler is None:
        scheduler = hardware_scheduler(experiment, ahead)
    with stop_signals_in_force():  # the log's end is written whatever arrives meanwhile
        try:
            run = run_realtime(
                system,
                scheduler,
                actuators,
                pose_source,
                experiment.initial_mode,
                settings,
                channels=experiment.channels(),
                seed=scenario.simulation.seed,
                clock=clock,
                sleep=sleep,
                sink=sink,
            )
        except HardwareError as error:  # StopRequestedError too: the log says why
            if sink is not None:
                sink.finish(error.reason)
            raise
        finally:
            if isinstance(scheduler, AheadOfTimeScheduler):
                scheduler.close()
        if sink is not None:
            sink.finish(run.stopped_by)
    return run


def robot_log(experiment: Experiment, log: Path | None) -> McapRunWriter | None:
    """The MCAP log a robot's run streams to ``log`` (wall-clock stamps, Foxglove's
    scene), or None without a path."""
    if log is None:
        return None
    system = experiment.system
    return McapRunWriter(
        log,
        system.model.w_names,
        system.model.phi_names,
        [guard.name for guard in system.flow_guards],
        [],
        experiment.scenario.simulation.seed,
        scene=experiment.scene(),
        clock="wall",
    )


def hardware_scheduler(experiment: Experiment, ahead: bool = True) -> ModeScheduler:
    """The scheduler of a hardware run: the experiment's, and with ``ahead`` and the
    optimal or planned strategy its decisions computed one switching period ahead
    ([`hybridkit.AheadOfTimeScheduler`][hybridkit.scheduling.ahead.AheadOfTimeScheduler])
    in a worker process, or in a thread when the obstacle is measured live in this
    process."""
    scheduler: ModeScheduler = experiment.scheduler()
    if ahead and experiment.scenario.simulation.strategy in ("optimal", "planned"):
        controller = experiment.scenario.controller
        live = isinstance(experiment.obstacle.motion, LiveParameters)
        scheduler = AheadOfTimeScheduler(
            scheduler,
            controller.switch_period,
            controller.prediction_step,
            "thread" if live else "process",
        )
    return scheduler


HARDWARE_SUMMARY_KEYS = (
    "links",
    "protocol",
    "duration",
    "cycles",
    "target_rate_hz",
    "achieved_rate_hz",
    "overruns",
    "final_tracking_error",
    "max_tracking_error_after_10s",
    "switches",
    "modes_used",
    "decision_time_ms_median",
    "late_decisions",
    "cycle_ms_p50",
    "cycle_ms_p99",
    "cycle_ms_max",
    "stopped_by",
    "torque_off_problems",
)
"""The keys of a hardware run's ``summary.json``, in order."""


def hardware_summary(run: RealTimeRun, experiment: Experiment) -> dict[str, Any]:
    """``summary.json`` of a hardware run (keys
    [`HARDWARE_SUMMARY_KEYS`][hybridkit_snake.hardware.run.HARDWARE_SUMMARY_KEYS])."""
    hardware = experiment.scenario.hardware_or_default
    result = run.result
    cycles = result.channels.get("cycle_s", np.zeros(0))
    cycles = cycles[np.isfinite(cycles)] * 1e3
    return {
        "links": experiment.robot.n_links,
        "protocol": float(hardware.protocol),
        "duration": float(result.times[-1]) if result.times.size else 0.0,
        "cycles": run.cycles,
        "target_rate_hz": hardware.rate,
        "achieved_rate_hz": run.achieved_rate_hz,
        "overruns": run.overruns,
        **tracking_statistics(experiment, result),
        **decision_statistics(result),
        "late_decisions": sum(1 for d in result.decisions if d.late),
        "cycle_ms_p50": float(np.percentile(cycles, 50)) if cycles.size else None,
        "cycle_ms_p99": float(np.percentile(cycles, 99)) if cycles.size else None,
        "cycle_ms_max": float(cycles.max()) if cycles.size else None,
        "stopped_by": run.stopped_by,
        "torque_off_problems": list(run.stop_problems),
    }


def not_started(experiment: Experiment, reason: str) -> RealTimeRun:
    """The run of a robot stopped before its loop began: no cycle, ``reason`` recorded."""
    seed = experiment.scenario.simulation.seed
    return RealTimeRun(Recorder(experiment.system).result(seed, reason), 0.0, 0, ())


def write_not_started_summary(path: Path, reason: str, keys: Sequence[str] | None = None) -> None:
    """``summary.json`` (of ``keys``, a hardware run's by default) of a run stopped before
    its scenario was even built."""
    summary: dict[str, Any] = dict.fromkeys(HARDWARE_SUMMARY_KEYS if keys is None else keys)
    summary.update(cycles=0, stopped_by=reason)
    for problems in ("torque_off_problems", "stop_problems"):
        if problems in summary:
            summary[problems] = []
    path.write_text(json.dumps(summary, indent=2) + "\n")


def write_hardware_outputs(
    run: RealTimeRun,
    experiment: Experiment,
    out: Path,
    summary_of: Callable[[RealTimeRun, Experiment], dict[str, Any]] | None = None,
) -> dict[str, Any]:
    """``trajectory.csv`` (the result, as ``simulate`` writes it:
    [`hybridkit.SimulationResult.save_csv`][hybridkit.records.result.SimulationResult.save_csv]),
    ``telemetry.csv`` (the first columns of the trajectory, every telemetry channel and
    ``decision_late``, one row per cycle) and ``summary.json`` (``summary_of``'s, the
    [`hardware_summary`][hybridkit_snake.hardware.run.hardware_summary] by default);
    return the summary."""
    out.mkdir(parents=True, exist_ok=True)
    result = run.result
    result.save_csv(out / "trajectory.csv")
    columns = trajectory_columns(result)
    late = np.zeros(result.times.size, dtype=int)
    for decision in result.decisions:  # the intervals a late decision left in the old mode
        if decision.late:
            late[result.times >= decision.time] = 1
        else:
            late[result.times >= decision.time] = 0
    write_csv(
        out / "telemetry.csv",
        {**columns, **result.channels, "decision_late": late},
        "hybridkit-snake telemetry: one row per control cycle",
        integrity=True,
    )
    if summary_of is None:
        summary = {key: hardware_summary(run, experiment)[key] for key in HARDWARE_SUMMARY_KEYS}
    else:
        summary = summary_of(run, experiment)
    (out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    return summary
