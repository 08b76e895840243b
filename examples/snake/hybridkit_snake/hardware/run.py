r"""The section 5 experiment: the controller on Dynamixel servos.

Each control cycle (``[hardware] rate``, 100 Hz by default):

1. read every servo's present values in one bulk (P1) or sync (P2) read;
2. the joint angles :math:`\phi` (yaw servos) and :math:`\psi` (pitch servos), each
   ``sign * (servo angle - offset)``;
3. the head pose :math:`w` from the pose source (odometry by default);
4. at each switching instant :math:`t_k` (every ``switch_period``) the scenario's
   scheduler picks the mode (eq. (13));
5. :math:`u` of eq. (5) in that mode, limited to ``velocity_limit``, integrated into the
   yaw goal positions;
6. the pitch targets of Table 1 for that mode (:mod:`hybridkit_snake.pitch`) driven by the
   PI law of eq. (14), integrated into the pitch goal positions;
7. every goal in one sync write; goals beyond the joint limits are clamped, with one
   logged warning per joint and limit.

A decision takes longer than a cycle (about 0.1-0.2 s for six links); the servos hold
their last goals meanwhile and the overrun is counted in the telemetry.

Any :class:`~hybridkit.errors.HardwareError` (a lost servo, an error bit, a stale pose),
a near-singular configuration, Ctrl-C, and the normal end all lead to torque off on every
servo; the telemetry gathered so far is returned (and written by the command line)
before the error propagates with its one-line reason.
"""

from __future__ import annotations

import json
import logging
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from hybridkit import DecisionContext, Mode
from hybridkit.errors import HardwareError, HybridkitError, StopRequestedError
from hybridkit.pose_sources import PoseSource, checked_pose
from hybridkit.servo_bus import Bus, ServoState
from hybridkit.tables import write_table
from hybridkit.validation import FloatArray
from hybridkit_snake.experiment import Experiment
from hybridkit_snake.pitch import PitchController, pitch_targets
from hybridkit_snake.scenario import HardwareSection

LOG = logging.getLogger("hybridkit_snake.hardware")


@dataclass
class Telemetry:
    """What a hardware run recorded, one row per control cycle."""

    columns: dict[str, list[float]] = field(default_factory=dict)

    def append(self, row: dict[str, float]) -> None:
        for key, value in row.items():
            self.columns.setdefault(key, []).append(value)

    def __len__(self) -> int:
        return len(self.columns.get("t", []))

    def array(self, key: str) -> FloatArray:
        return np.asarray(self.columns.get(key, []), dtype=float)


@dataclass
class HardwareRun:
    """A finished (or stopped) hardware run.

    Attributes:
        telemetry: Per-cycle rows: time, pose, joints, pitch angles and targets, inputs,
            mode, ``det``, cycle time, and each servo's load, temperature and voltage.
        decisions: The switching decisions.
        stopped_by: Why the run ended early (empty if it ran its duration).
        torque_off_problems: Servos that could not be confirmed off.
        achieved_rate_hz: Cycles per second of wall time.
    """

    telemetry: Telemetry
    decisions: list[Any]
    stopped_by: str
    torque_off_problems: list[str]
    achieved_rate_hz: float
    overruns: int


def joint_angles(
    states: dict[int, ServoState],
    ids: tuple[int, ...],
    signs: tuple[float, ...],
    offsets: tuple[float, ...],
    bus: Bus,
) -> FloatArray:
    """``sign * (servo angle - offset)`` of each servo in ``ids`` [rad]."""
    model = bus.model
    return np.array(
        [
            sign * (model.steps_to_radians(states[i].position) - offset)
            for i, sign, offset in zip(ids, signs, offsets, strict=True)
        ]
    )


def goal_steps(
    angles: FloatArray,
    ids: tuple[int, ...],
    signs: tuple[float, ...],
    offsets: tuple[float, ...],
    bus: Bus,
) -> dict[int, int]:
    """The goal positions [steps] that put the joints at ``angles``."""
    return {
        i: bus.model.radians_to_steps(sign * a + offset)
        for i, a, sign, offset in zip(ids, angles, signs, offsets, strict=True)
    }


class _Clamp:
    """Clamp to ``[-limit, limit]``, warning once per joint and side."""

    def __init__(self, label: str, limit: float) -> None:
        self.label, self.limit = label, limit
        self.warned: set[tuple[int, int]] = set()

    def __call__(self, values: FloatArray) -> FloatArray:
        clamped = np.clip(values, -self.limit, self.limit)
        for found in np.flatnonzero(clamped != values):
            index, side = int(found), int(np.sign(values[found]))
            if (index, side) not in self.warned:
                self.warned.add((index, side))
                LOG.warning(
                    "%s %d: %.4f clamped to %.4f",
                    self.label,
                    index + 1,
                    values[index],
                    clamped[index],
                )
        return clamped


def prepare(bus: Bus, hardware: HardwareSection) -> None:
    """Check every servo answers as the expected model, set speed limits, torque on."""
    ids = hardware.servo_ids
    bus.ping(ids)
    model = bus.model
    if model.has("operating_mode"):
        bus.write_each("torque_enable", dict.fromkeys(ids, 0))
        bus.write_each("operating_mode", dict.fromkeys(ids, 3))  # position control
    # never 0: on Protocol 1.0 a moving speed of 0 means *maximum* speed
    limit = model.speed_limit_value(hardware.velocity_limit)
    bus.write_each("speed_limit", dict.fromkeys(ids, limit))
    bus.write_each("torque_enable", dict.fromkeys(ids, 1))


def run_hardware(
    experiment: Experiment,
    bus: Bus,
    pose_source: PoseSource,
    duration: float,
    clock: Callable[[], float] = time.monotonic,
    sleep: Callable[[float], None] = time.sleep,
) -> HardwareRun:
    """Run the closed loop on ``bus`` for ``duration`` seconds (see the module docstring).

    Returns the run when it ends normally; on a fault or Ctrl-C the servos are switched
    off and :class:`HardwareError` is raised with the run so far in ``error.run``.
    """
    scenario = experiment.scenario
    hardware = scenario.hardware_or_default
    loop = experiment.loop
    scheduler = experiment.scheduler()
    period = 1.0 / hardware.rate
    switch_period = scenario.controller.switch_period
    pitch = PitchController(hardware.K_P, hardware.K_I, len(hardware.pitch_ids))
    clamp_yaw = _Clamp("yaw joint", hardware.yaw_limit)
    clamp_pitch = _Clamp("pitch joint of link", hardware.pitch_limit)
    telemetry = Telemetry()
    decisions: list[Any] = []
    mode: Mode = experiment.initial_mode
    previous = mode
    rng = np.random.default_rng(scenario.simulation.seed)
    stopped_by = ""
    overruns = 0
    started = clock()
    cycles = 0
    try:
        prepare(bus, hardware)
        states = bus.read_state(hardware.servo_ids)
        phi_goal = joint_angles(
            states, hardware.yaw_ids, hardware.yaw_signs, hardware.yaw_offsets, bus
        )
        psi_goal = joint_angles(
            states, hardware.pitch_ids, hardware.pitch_signs, hardware.pitch_offsets, bus
        )
        started = clock()
        next_switch = 0.0
        while True:
            now = clock()
            t = now - started
            if t >= duration:
                break
            states = bus.read_state(hardware.servo_ids)
            phi = joint_angles(
                states, hardware.yaw_ids, hardware.yaw_signs, hardware.yaw_offsets, bus
            )
            psi = joint_angles(
                states, hardware.pitch_ids, hardware.pitch_signs, hardware.pitch_offsets, bus
            )
            w = checked_pose(pose_source, now, phi, mode, hardware.max_pose_age)
            q = np.concatenate([w, phi])
            if t >= next_switch:
                decision = scheduler.decide(
                    DecisionContext(q, t, mode, previous, len(decisions)), rng
                )
                decisions.append(decision)
                previous, mode = mode, decision.chosen
                next_switch += switch_period
            evaluation = loop.evaluate(q, t, mode)
            det = evaluation.kinematics.det
            if det <= scenario.simulation.singular_det:
                raise HardwareError(
                    f"near-singular configuration at t = {t:.2f} s: det(A~^T A~) = {det:.3g} "
                    f"<= {scenario.simulation.singular_det:g} in mode {mode.number}"
                )
            u = np.clip(evaluation.control.u, -hardware.velocity_limit, hardware.velocity_limit)
            phi_goal = clamp_yaw(phi_goal + u * period)
            grounded = [row in mode.active for row in range(len(hardware.pitch_ids))]
            targets = pitch_targets(grounded, hardware.alpha)
            psi_rate = pitch.rate(psi, targets, period)
            psi_goal = clamp_pitch(psi_goal + psi_rate * period)
            goals = goal_steps(
                phi_goal, hardware.yaw_ids, hardware.yaw_signs, hardware.yaw_offsets, bus
            )
            goals.update(
                goal_steps(
                    psi_goal, hardware.pitch_ids, hardware.pitch_signs, hardware.pitch_offsets, bus
                )
            )
            bus.write_all("goal_position", goals)
            row: dict[str, float] = {"t": t}
            row.update(zip(("x_h", "y_h", "theta_h"), (float(v) for v in w), strict=True))
            for i in range(len(phi)):
                row[f"phi_{i + 1}"] = float(phi[i])
            for i in range(len(phi)):
                row[f"u_{i + 1}"] = float(u[i])
            for i, link in enumerate(range(2, len(psi) + 2)):
                row[f"psi_{link}"] = float(psi[i])
                row[f"psi_target_{link}"] = float(targets[i])
            row.update(mode=mode.number, det=det)
            for servo_id, state in states.items():
                row[f"position_{servo_id}"] = state.position
                row[f"load_{servo_id}"] = state.load
                row[f"temperature_{servo_id}"] = state.temperature
                row[f"voltage_{servo_id}"] = state.voltage
            elapsed = clock() - now
            row["cycle_s"] = elapsed
            telemetry.append(row)
            cycles += 1
            if elapsed > period:
                overruns += 1
            else:
                sleep(period - elapsed)
    except KeyboardInterrupt:
        stopped_by = "stopped by Ctrl-C"
    except HybridkitError as error:
        stopped_by = error.reason if isinstance(error, HardwareError) else str(error)
    finally:
        problems = bus.torque_off(hardware.servo_ids)
        bus.close()
    wall = max(clock() - started, 1e-9)
    run = HardwareRun(telemetry, decisions, stopped_by, problems, cycles / wall, overruns)
    if stopped_by:
        error_class = StopRequestedError if stopped_by == "stopped by Ctrl-C" else HardwareError
        failure = error_class(stopped_by)
        failure.run = run  # type: ignore[attr-defined]
        raise failure
    return run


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
    "stopped_by",
    "torque_off_problems",
)


def tracking_errors(run: HardwareRun, experiment: Experiment) -> FloatArray:
    """``|w - w_d|`` at each cycle (metres and radians mixed, as for simulations)."""
    times = run.telemetry.array("t")
    w = np.stack([run.telemetry.array(k) for k in ("x_h", "y_h", "theta_h")], axis=1)
    reference = experiment.loop.reference
    desired = np.array([reference.value(t) for t in times]).reshape(w.shape)
    result: FloatArray = np.linalg.norm(w - desired, axis=1)
    return result


def hardware_summary(run: HardwareRun, experiment: Experiment) -> dict[str, Any]:
    """``summary.json`` of a hardware run (keys :data:`HARDWARE_SUMMARY_KEYS`)."""
    hardware = experiment.scenario.hardware_or_default
    times = run.telemetry.array("t")
    errors = tracking_errors(run, experiment) if times.size else np.array([])
    after = errors[times >= 10.0] if times.size else errors
    modes = run.telemetry.array("mode").astype(int)
    return {
        "links": experiment.robot.n_links,
        "protocol": float(hardware.protocol),
        "duration": float(times[-1]) if times.size else 0.0,
        "cycles": len(run.telemetry),
        "target_rate_hz": hardware.rate,
        "achieved_rate_hz": run.achieved_rate_hz,
        "overruns": run.overruns,
        "final_tracking_error": float(errors[-1]) if errors.size else None,
        "max_tracking_error_after_10s": float(after.max()) if after.size else None,
        "switches": sum(1 for d in run.decisions if d.chosen != d.current),
        "modes_used": sorted({int(m) for m in modes}),
        "decision_time_ms_median": (
            float(np.median([d.elapsed_s for d in run.decisions]) * 1e3) if run.decisions else None
        ),
        "stopped_by": run.stopped_by,
        "torque_off_problems": run.torque_off_problems,
    }


def write_hardware_outputs(run: HardwareRun, experiment: Experiment, out: Path) -> dict[str, Any]:
    """``trajectory.csv`` (as ``simulate`` writes, less the obstacle columns),
    ``telemetry.csv`` (everything per cycle) and ``summary.json``; return the summary."""
    out.mkdir(parents=True, exist_ok=True)
    columns = run.telemetry.columns
    n_phi = experiment.robot.n_links - 1
    names = ["t", "x_h", "y_h", "theta_h"]
    names += [f"phi_{i}" for i in range(1, n_phi + 1)] + [f"u_{i}" for i in range(1, n_phi + 1)]
    names += ["mode", "det"]
    write_table(out / "trajectory.csv", {k: columns.get(k, []) for k in names})
    write_table(out / "telemetry.csv", dict(columns) if columns else {"t": []})
    summary = hardware_summary(run, experiment)
    (out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    return summary
