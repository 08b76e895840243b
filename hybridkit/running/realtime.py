r"""Running the hybrid loop on a robot: the loop of
[`hybridkit.running.hybrid_loop`][hybridkit.running.hybrid_loop] with a measured plant.

Each control cycle (``RealTimeSettings.rate``) of
[`RealTimePlant`][hybridkit.running.realtime.RealTimePlant]:

1. read the actuated coordinates $\phi$
   ([`Actuators.read`][hybridkit.running.realtime.Actuators.read]);
2. the controlled coordinates $w$ from a pose source
   ([`checked_pose`][hybridkit.running.pose_sources.checked_pose]: stale or non-finite
   stops the robot);
3. at each switching instant the scheduler picks the mode (eq. (13)); the first is
   taken before the clock starts (the robot holds still meanwhile), so the first cycle
   does not wait for it, and eq. (5) and the stop guards are called once there, so the
   first cycle does not pay their first call's one-off costs either;
4. $u$ of eq. (5) in that mode, limited to ``velocity_limit``, integrated into the joint
   goals, which [`Actuators.command`][hybridkit.running.realtime.Actuators.command]
   sends (the robot package also realises the mode there, for instance by lifting a
   wheel);
5. the system's stop guards end the run where a margin crosses zero.

[`run_realtime`][hybridkit.running.realtime.run_realtime] ends every run, whatever ends
it (the duration, a stop guard, a [`HardwareError`][hybridkit.errors.HardwareError], any
other exception, Ctrl-C, SIGTERM or SIGHUP), with
[`Actuators.stop`][hybridkit.running.realtime.Actuators.stop] (torque off); the samples
gathered up to then are kept in the
[`RealTimeRun`][hybridkit.running.realtime.RealTimeRun], returned or carried by the
error raised. A run ended by a stale pose or measurement reads the joints once more, and
its reason leads with the robot's own fault if they have gone quiet too (a driver that
stops silences every stream it publishes).
"""

from __future__ import annotations

import time
import traceback
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Protocol

import numpy as np

from hybridkit import stop_signals
from hybridkit.backend import guard_margin, warm_up
from hybridkit.control.switching import SwitchingController
from hybridkit.errors import (
    HardwareError,
    HybridkitError,
    MeasurementError,
    ParameterError,
    PoseError,
    StopRequestedError,
)
from hybridkit.guards.base import FlowGuard
from hybridkit.kinematics.mode import ModeKinematics
from hybridkit.modes.space import Mode
from hybridkit.records.result import SimulationResult
from hybridkit.running.hybrid_loop import (
    Channel,
    Recorder,
    RecordSink,
    run_hybrid_loop,
    stop_guard_reason,
)
from hybridkit.running.pose_sources import PoseSource, checked_pose
from hybridkit.scheduling.decision import ModeScheduler, predicting_systems
from hybridkit.stop_signals import StopSignals
from hybridkit.system import HybridSystem
from hybridkit.validation import FloatArray, positive_float


class Actuators(Protocol):
    """A robot's actuated joints, as the real-time loop drives them.

    A robot package implements it over its own bus; the loop
    never names a vendor.
    """

    def start(self) -> FloatArray:
        """Check the hardware, enable it, and return the measured ``phi`` [rad]."""
        ...

    def read(self) -> FloatArray:
        """The measured actuated coordinates ``phi`` [rad]."""
        ...

    def command(self, goals: FloatArray, mode: Mode, period: float) -> FloatArray:
        """Send joint goals [rad] for the next ``period`` [s] in ``mode``; return the
        goals as sent (after the hardware's limits)."""
        ...

    def telemetry(self) -> Mapping[str, float]:
        """This cycle's extra readings (loads, temperatures ...), recorded per sample."""
        ...

    def stop(self) -> list[str]:
        """Make the robot safe (torque off); never raise; return what could not be confirmed."""
        ...


@dataclass(frozen=True)
class RealTimeSettings:
    """Timing of a real-time run.

    Args:
        duration: How long to run [s]; finite and > 0.
        switch_period: The paper's ``Delta T`` [s].
        rate: Control cycles per second [Hz].
        velocity_limit: ``|u|`` is clipped to this [rad/s].
        max_pose_age: A pose older than this stops the robot [s].
        angles: Which entries of ``w`` are angles [rad]. A pose source measures them
            in some range of length ``2 pi`` (a tracker's ``atan2`` in ``(-pi, pi]``);
            the loop unwraps each measurement to the value nearest the previous one,
            and the first to the value nearest the reference ``w_d(0)``, so that eq. (5)
            sees the error the robot has, not a multiple of ``2 pi``.
    """

    duration: float
    switch_period: float
    rate: float = 100.0
    velocity_limit: float = 2.0
    max_pose_age: float = 0.1
    angles: tuple[int, ...] = ()

    def __post_init__(self) -> None:
        for name in ("duration", "switch_period", "rate", "velocity_limit", "max_pose_age"):
            positive_float(name, getattr(self, name))
        object.__setattr__(self, "angles", tuple(self.angles))
        for index in self.angles:
            if isinstance(index, bool) or not isinstance(index, (int, np.integer)) or index < 0:
                raise ParameterError(
                    f"angles = {self.angles!r}: expected indices of w (integers >= 0)"
                )

    @property
    def period(self) -> float:
        """One control cycle [s]."""
        return 1.0 / self.rate


@dataclass(frozen=True)
class RealTimeRun:
    """A finished (or stopped) real-time run.

    Attributes:
        result: One sample per control cycle (``q`` measured, ``u`` as sent), with the
            actuators' telemetry and ``cycle_s`` among the channels, and every decision;
            ``stopped_by`` says why it ended early (empty if it ran its duration).
        achieved_rate_hz: Cycles per second of wall time.
        overruns: Cycles whose work (measurement, control, command and recording) took
            longer than the period.
        stop_problems: What
            [`Actuators.stop`][hybridkit.running.realtime.Actuators.stop] could not
            confirm.
    """

    result: SimulationResult
    achieved_rate_hz: float
    overruns: int
    stop_problems: tuple[str, ...]

    @property
    def cycles(self) -> int:
        """Control cycles recorded."""
        return int(self.result.times.size)

    @property
    def stopped_by(self) -> str:
        """Why the run ended early ("" if it ran its duration)."""
        return self.result.stopped_by


class RealTimePlant:
    """The robot as the plant of the hybrid loop (see the module docstring)."""

    def __init__(
        self,
        actuators: Actuators,
        pose_source: PoseSource,
        settings: RealTimeSettings,
        clock: Callable[[], float] = time.monotonic,
        sleep: Callable[[float], None] = time.sleep,
    ) -> None:
        self.actuators, self.pose_source, self.settings = actuators, pose_source, settings
        self.clock, self.sleep = clock, sleep
        self.goals: FloatArray = np.zeros(0)
        self.started = clock()
        self.overruns = 0
        self._measured: tuple[float, FloatArray] | None = None
        self._mode: Mode | None = None
        self._controller: SwitchingController | None = None
        self._stop_margins: list[tuple[FlowGuard, Callable[[ModeKinematics, float], float]]] = []
        self._previous_w: FloatArray | None = None
        self._cycling = False

    def start(self, mode: Mode, w_start: FloatArray | None = None) -> None:
        """Enable the actuators, in ``mode``; the robot holds still until the first
        decision is taken, and time starts at the first control cycle after it.
        ``w_start`` (the reference ``w_d(0)``) is what the first measurement's angles
        are unwrapped against (``RealTimeSettings.angles``)."""
        self.goals = np.asarray(self.actuators.start(), dtype=float)
        self._mode = mode
        self._previous_w = None if w_start is None else np.asarray(w_start, dtype=float)
        self.started = self.clock()
        self._cycling = False

    def _measure(self, mode: Mode) -> tuple[float, FloatArray]:
        now = self.clock()
        phi = np.asarray(self.actuators.read(), dtype=float)
        run_time = now - self.started if self._cycling else 0.0  # held at 0 before
        w = checked_pose(self.pose_source, now, phi, mode, self.settings.max_pose_age, run_time)
        if self.settings.angles:
            w = unwrap_angles(w, self._previous_w, self.settings.angles)
            self._previous_w = w
        return now, np.concatenate([w, phi])

    def state(self, t: float) -> tuple[float, FloatArray]:
        """Measure now (the pose in the mode in force); the next cycle reuses it. Before
        the first cycle the clock is held at 0."""
        mode = self._mode
        if mode is None:
            raise ParameterError("RealTimePlant.start must be called before the loop runs")
        self._measured = self._measure(mode)
        t = self._measured[0] - self.started if self._cycling else 0.0
        return t, self._measured[1]

    def flow(
        self, system: HybridSystem, mode: Mode, t_start: float, t_end: float, recorder: Recorder
    ) -> str:
        """Control cycles in ``mode`` until ``t_end``; "" or the stop guard that fired.

        Eq. (5) follows the system's transition model and smoothing
        ([`SwitchingController`][hybridkit.control.switching.SwitchingController]); the
        robot's own rows follow the actuators.
        """
        if self._controller is None:
            self._controller = SwitchingController(system, self._mode or mode)
            self._stop_margins = [(g, guard_margin(system, g)) for g in system.stop_guards]
        self._controller.system = system  # this interval's reference (a planner retimes it)
        self._controller.command(mode, t_start)
        self._mode = mode
        period, limit = self.settings.period, self.settings.velocity_limit
        if not self._cycling:  # the first decision was taken with the clock held at 0:
            self._first_call_off_the_clock()
            self._cycling = True  # it starts now, from a new measurement, so neither the
            self.started = self.clock()  # first cycle nor the next decision waits for it
            self._measured = None
        while True:
            if self._measured is not None:
                (now, q), self._measured = self._measured, None
            else:
                if self.clock() - self.started >= t_end:
                    return ""
                now, q = self._measure(mode)
            t = now - self.started
            evaluation = self._controller.evaluate(q, t)
            for guard, margin in self._stop_margins:
                if not margin(evaluation.kinematics, t) >= 0.0:
                    recorder.sample(t, evaluation, np.zeros(system.model.n_phi))
                    return stop_guard_reason(guard.name, t, guard.explain(evaluation.kinematics, t))
            u = np.clip(evaluation.control.u, -limit, limit)
            self.goals = self.actuators.command(self.goals + u * period, mode, period)
            elapsed = self.clock() - now
            recorder.sample(t, evaluation, u, {**self.actuators.telemetry(), "cycle_s": elapsed})
            # the next cycle starts one period after this one did: the recording's time
            # (its channels, the log, a node's topics) is inside the period, not after it
            remaining = now + period - self.clock()
            if remaining < 0.0:
                self.overruns += 1
            else:
                self.sleep(remaining)

    def _first_call_off_the_clock(self) -> None:
        """Eq. (5) and the stop guards once at the state the first decision was taken
        at, results unused, before the clock starts: their first call's one-off costs
        (BLAS starting its threads, numpy's first dispatch: the snake's first eq. (5)
        took 2.4 ms, later ones 0.46 ms) are then not the first cycle's."""
        if self._measured is None or self._controller is None:
            return
        evaluation = self._controller.evaluate(self._measured[1], 0.0)
        for _, margin in self._stop_margins:
            margin(evaluation.kinematics, 0.0)

    def achieved_rate(self, cycles: int) -> float:
        """Cycles per second of wall time since
        [`start`][hybridkit.running.realtime.Actuators.start]."""
        return cycles / max(self.clock() - self.started, 1e-9)


def run_realtime(
    system: HybridSystem,
    scheduler: ModeScheduler,
    actuators: Actuators,
    pose_source: PoseSource,
    initial_mode: Mode,
    settings: RealTimeSettings,
    channels: Mapping[str, Channel] | None = None,
    seed: int = 0,
    clock: Callable[[], float] = time.monotonic,
    sleep: Callable[[float], None] = time.sleep,
    sink: RecordSink | None = None,
) -> RealTimeRun:
    """Run ``system`` on the robot behind ``actuators`` (see the module docstring).

    ``sink`` receives every sample and decision as it is recorded (an
    [`McapRunWriter`][hybridkit.records.mcap_log.McapRunWriter], so a crash keeps the
    log to the last cycle).

    Returns the run when it lasts its duration.

    Raises:
        StopRequestedError: on Ctrl-C, SIGTERM or SIGHUP, with the run so far in ``.run``.
        HardwareError: on anything else that ends the run early (a stop guard, a bus
            fault, a stale pose, any exception), with the run so far in ``.run``; the
            actuators were stopped first.
    """
    recorder = Recorder(system, channels, sink)
    plant = RealTimePlant(actuators, pose_source, settings, clock, sleep)
    with stop_signals.in_force() as signals:
        stopped_by, stop_requested = _run_until_stopped(
            system, scheduler, plant, initial_mode, settings, recorder, seed, signals
        )
        problems = tuple(actuators.stop())  # stopping: no signal interrupts it
    run = RealTimeRun(
        recorder.result(seed, stopped_by),
        plant.achieved_rate(len(recorder)),
        plant.overruns,
        problems,
    )
    if stop_requested:
        raise StopRequestedError(stopped_by, run)
    if stopped_by:
        raise HardwareError(stopped_by, run)
    return run


def unwrap_angles(
    w: FloatArray, previous: FloatArray | None, angles: tuple[int, ...]
) -> FloatArray:
    """``w`` with each entry of ``angles`` moved by a multiple of ``2 pi`` to the value
    nearest ``previous`` (unchanged without one).

    Raises:
        ParameterError: if an index of ``angles`` is not an entry of ``w``.
    """
    if previous is None:
        return w
    if max(angles) >= w.size:
        raise ParameterError(
            f"angles = {angles!r} names entry {max(angles)} of w, which has {w.size} entries"
        )
    result = w.copy()
    index = list(angles)
    turns = np.round((previous[index] - w[index]) / (2 * np.pi))
    result[index] = w[index] + 2 * np.pi * turns
    return result


def _run_until_stopped(
    system: HybridSystem,
    scheduler: ModeScheduler,
    plant: RealTimePlant,
    initial_mode: Mode,
    settings: RealTimeSettings,
    recorder: Recorder,
    seed: int,
    signals: StopSignals,
) -> tuple[str, bool]:
    """Run the loop until it ends; return why ("" for its whole duration) and whether a
    stop was requested. Never raises: whatever ends the run, the first reason is kept, and
    the loop repeats until ``signals`` is stopping, so a signal landing while the first
    ending is handled cannot escape before the robot is stopped."""
    outcome: tuple[str, bool] | None = None
    ask_the_robot = False
    while True:
        try:
            if ask_the_robot and outcome is not None:  # in the try: a signal keeps it
                ask_the_robot = False
                outcome = (_with_robot_fault(plant.actuators, outcome[0]), False)
            elif outcome is None:
                for predicting in predicting_systems(system, scheduler):
                    warm_up(predicting, flow=False)  # the kernels, before anything moves
                plant.start(initial_mode, system.reference.value(0.0))
                ended = run_hybrid_loop(
                    system,
                    scheduler,
                    plant,
                    initial_mode,
                    settings.duration,
                    settings.switch_period,
                    recorder,
                    np.random.default_rng(seed),
                )
                outcome = (ended, False)
            signals.stopping()
            return outcome
        except BaseException as error:  # a bus library's own exception: stop all the same
            completed = outcome == ("", False)
            if outcome is None or (completed and isinstance(error, StopRequestedError)):
                outcome = _ending(error)
                ask_the_robot = isinstance(error, (PoseError, MeasurementError))


def _with_robot_fault(actuators: Actuators, reason: str) -> str:
    """``reason`` (a stale or missing pose or measurement) led by the robot's own fault
    if its joints have gone quiet too: a driver that stops silences every stream it
    publishes, and which of them the loop reads first is a matter of scheduling."""
    try:
        actuators.read()
    except HardwareError as fault:
        return f"{fault.reason}; and {reason}"
    return reason


def _ending(error: BaseException) -> tuple[str, bool]:
    """Why ``error`` ended a run, and whether it was a stop request."""
    if isinstance(error, KeyboardInterrupt):
        return "stopped by Ctrl-C", True
    if isinstance(error, StopRequestedError):
        return error.reason, True
    if isinstance(error, HardwareError):
        return error.reason, False
    if isinstance(error, HybridkitError):
        return str(error), False
    where = ""
    frames = traceback.extract_tb(error.__traceback__)
    if frames and not isinstance(error, OSError):  # more likely a bug than a fault: where
        last = frames[-1]
        where = f" (raised at {Path(last.filename).name}:{last.lineno}, in {last.name})"
    return f"{type(error).__name__}: {error}{where}", False
