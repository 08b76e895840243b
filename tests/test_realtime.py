"""The real-time loop on ideal actuators and a fake clock: the same hybrid loop as
``simulate``, and a safe stop, with the data kept, whatever ends it."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from models import TRAIN_START, train_space, train_system

from hybridkit import (
    DeterminantGuard,
    FixedScheduler,
    LinearReference,
    OdometryPoseSource,
    PoseSample,
    RandomScheduler,
    RealTimeSettings,
    SimulationSettings,
    run_realtime,
    simulate,
)
from hybridkit.errors import (
    HardwareError,
    NonFiniteValueError,
    ParameterError,
    StopRequestedError,
)
from hybridkit.running.realtime import unwrap_angles


class Clock:
    """A clock that only sleeping moves: runs are instant and deterministic."""

    def __init__(self) -> None:
        self.now = 100.0

    def __call__(self) -> float:
        return self.now

    def sleep(self, seconds: float) -> None:
        self.now += seconds


class IdealActuators:
    """Joints that reach their goals within one cycle; counts how often it was stopped."""

    def __init__(self, phi0, fail_at=None, failure=None) -> None:
        self.phi = np.array(phi0, dtype=float)
        self.reads = 0
        self.stops = 0
        self.fail_at, self.failure = fail_at, failure or OSError("port vanished")

    def start(self):
        return self.phi.copy()

    def read(self):
        self.reads += 1
        if self.reads == self.fail_at:
            raise self.failure
        return self.phi.copy()

    def command(self, goals, mode, period):
        self.phi = np.array(goals, dtype=float)
        return self.phi

    def telemetry(self):
        return {"reads": float(self.reads)}

    def stop(self):
        self.stops += 1
        return []


def realtime_run(train_model, duration=2.0, rate=256.0, **actuator):
    # 1/256 s is exact in binary: the fake clock lands on every instant exactly
    system = train_system(train_model, flow_guards=[DeterminantGuard(0.01)])
    q0 = np.array(TRAIN_START) + np.array([0.03, -0.02, 0.04, 0, 0, 0, 0])
    actuators = IdealActuators(q0[3:], **actuator)
    clock = Clock()
    pose = OdometryPoseSource(system.model, q0[:3])
    settings = RealTimeSettings(duration, 1.0, rate=rate, velocity_limit=10.0)
    mode = train_space().mode(2)
    run = lambda: run_realtime(  # noqa: E731
        system,
        FixedScheduler(mode),
        actuators,
        pose,
        mode,
        settings,
        clock=clock,
        sleep=clock.sleep,
    )
    return system, q0, actuators, run


def test_ideal_actuators_reproduce_the_simulation(train_model):
    system, q0, actuators, run = realtime_run(train_model)
    robot = run()
    mode = train_space().mode(2)
    simulated = simulate(
        system, FixedScheduler(mode), q0, mode, SimulationSettings(2.0, 1 / 256, 1.0)
    )
    assert robot.cycles == 512
    assert robot.overruns == 0
    assert actuators.stops == 1
    assert robot.achieved_rate_hz == pytest.approx(256.0)
    np.testing.assert_array_equal(robot.result.times, simulated.times[:512])
    # explicit Euler at 1/256 s against an adaptive integration: first order in the period
    np.testing.assert_allclose(robot.result.q, simulated.q[:512], atol=3e-4)  # measured 1.9e-4
    errors = system.tracking_errors(robot.result.times, robot.result.w)
    assert errors[-1] == pytest.approx(np.exp(-robot.result.times[-1]) * errors[0], rel=0.01)
    # one read for the first decision (before the clock starts), one for each cycle
    assert robot.result.channels["reads"][-1] == 513.0
    assert [d.to_mode for d in robot.result.decisions] == [2, 2]


def two_seconds_on(clock, system, scheduler, actuators, q0, mode):
    """A 2 s run at 256 Hz on ``clock``, the pose by odometry from ``q0``."""
    return run_realtime(
        system,
        scheduler,
        actuators,
        OdometryPoseSource(system.model, q0[:3]),
        mode,
        RealTimeSettings(2.0, 1.0, rate=256.0, velocity_limit=10.0),
        clock=clock,
        sleep=clock.sleep,
    )


class SlowFirstDecision:
    """A fixed mode, whose first decision takes ``seconds`` of the (fake) clock."""

    def __init__(self, mode, clock, seconds):
        self.scheduler, self.clock, self.seconds = FixedScheduler(mode), clock, seconds
        self.times = []

    def decide(self, system, context, rng):
        if not self.times:
            self.clock.now += self.seconds
        self.times.append(context.t)
        return self.scheduler.decide(system, context, rng)


def test_the_first_decision_is_taken_before_the_clock_starts(train_model):
    """A first decision that takes 0.7 s (a planner at n = 10) neither lengthens the
    first cycle nor shortens the first interval: the clock starts after it."""
    system, q0, actuators, _ = realtime_run(train_model)
    clock = Clock()
    mode = train_space().mode(2)
    scheduler = SlowFirstDecision(mode, clock, 0.7)
    robot = two_seconds_on(clock, system, scheduler, actuators, q0, mode)
    assert scheduler.times == [0.0, 1.0]
    assert robot.cycles == 512  # 256 in each interval, as with an instant decision
    assert robot.overruns == 0
    assert robot.result.times[0] == 0.0
    assert robot.result.channels["cycle_s"].max() == 0.0  # the fake clock: no cycle waited
    assert robot.achieved_rate_hz == pytest.approx(256.0)


def test_eq_5s_first_call_is_made_before_the_clock_starts(train_model, monkeypatch):
    """Eq. (5)'s first call pays one-off costs (BLAS starting its threads: 2.4 ms on the
    snake against 0.46 ms later, most of a cycle). Here it takes 0.3 s of the fake
    clock: made once at the first decision's state before the clock starts, it neither
    lengthens the first cycle nor costs a cycle."""
    system, q0, actuators, _ = realtime_run(train_model)
    clock = Clock()
    calls = []
    evaluate = type(system).evaluate

    def slow_first_evaluate(self, q, t, mode, cost=None):
        if not calls:
            clock.now += 0.3
        calls.append(clock.now)
        return evaluate(self, q, t, mode, cost)

    monkeypatch.setattr(type(system), "evaluate", slow_first_evaluate)
    mode = train_space().mode(2)
    robot = two_seconds_on(clock, system, FixedScheduler(mode), actuators, q0, mode)
    assert robot.cycles == 512
    assert robot.overruns == 0
    assert robot.result.channels["cycle_s"].max() == 0.0
    assert len(calls) == 513  # the call off the clock, then one a cycle


@pytest.mark.parametrize(
    ("failure", "error", "reason"),
    [
        (OSError("port vanished"), HardwareError, "OSError: port vanished"),
        (KeyboardInterrupt(), StopRequestedError, "stopped by Ctrl-C"),
        (StopRequestedError("stopped by SIGTERM"), StopRequestedError, "stopped by SIGTERM"),
    ],
)
def test_every_ending_stops_the_actuators_and_keeps_the_samples(
    train_model, failure, error, reason
):
    _, _, actuators, run = realtime_run(train_model, fail_at=51, failure=failure)
    with pytest.raises(error) as raised:
        run()
    assert raised.value.reason == reason
    assert actuators.stops == 1
    kept = raised.value.run
    assert kept.stopped_by == reason
    assert kept.cycles == 49  # read 1 served the decision, 2-50 the cycles; 51 failed


def test_an_unexpected_exception_says_where_it_was_raised(train_model):
    """A bug's exception (not a bus fault's OSError) names the file, line and function
    it came from in the reason, so a robot's one-line report can be traced."""
    _, _, actuators, run = realtime_run(train_model, fail_at=51, failure=IndexError("late"))
    with pytest.raises(HardwareError) as raised:
        run()
    assert raised.value.reason.startswith("IndexError: late (raised at test_realtime.py:")
    assert actuators.stops == 1


def test_a_stop_guard_stops_the_robot(train_model):
    system, q0, actuators, _ = realtime_run(train_model)
    stopping = train_system(train_model, stop_guards=[DeterminantGuard(10.0, name="too close")])
    clock = Clock()
    mode = train_space().mode(1)
    with pytest.raises(HardwareError, match="stop guard 'too close' reached zero at t = 0 s"):
        run_realtime(
            stopping,
            RandomScheduler(),
            actuators,
            OdometryPoseSource(system.model, q0[:3]),
            mode,
            RealTimeSettings(1.0, 0.5),
            clock=clock,
            sleep=clock.sleep,
        )
    assert actuators.stops == 1


class PoseStaleFrom:
    """Odometry whose samples are 10 s old from its ``stale_from``-th read on."""

    def __init__(self, inner, stale_from: int) -> None:
        self.inner, self.stale_from, self.reads = inner, stale_from, 0

    def read(self, t, phi, mode):
        self.reads += 1
        sample = self.inner.read(t, phi, mode)
        return PoseSample(sample.w, sample.time - (10.0 if self.reads >= self.stale_from else 0))


@pytest.mark.parametrize("driver_stopped", [True, False])
def test_a_stale_pose_names_the_robots_own_fault_first_when_its_joints_are_silent_too(
    train_model, driver_stopped
):
    """A driver that stops silences every stream it publishes; the loop reads the joints
    before the pose, so which it finds stale first is a matter of scheduling. The
    reason leads with the robot's own fault when the joints are silent too."""
    system, q0, _, _ = realtime_run(train_model)
    fault = HardwareError("the joint state is 3.0 s old: the robot's driver stopped")
    # pose read 50 is stale; joint read 51 (the loop's check after it) fails or not
    actuators = IdealActuators(q0[3:], fail_at=51 if driver_stopped else None, failure=fault)
    clock = Clock()
    mode = train_space().mode(2)
    with pytest.raises(HardwareError) as raised:
        run_realtime(
            system,
            FixedScheduler(mode),
            actuators,
            PoseStaleFrom(OdometryPoseSource(system.model, q0[:3]), 50),
            mode,
            RealTimeSettings(2.0, 1.0, rate=256.0, velocity_limit=10.0),
            clock=clock,
            sleep=clock.sleep,
        )
    # at the run's time (48 cycles at 256 Hz), not the fake monotonic clock's (100.188 s)
    stale = "PoseStaleFrom's pose is 10.000 s old at t = 0.188 s (at most 0.100 s allowed)"
    expected = f"{fault.reason}; and {stale}" if driver_stopped else stale
    assert raised.value.reason == expected
    assert actuators.stops == 1
    assert raised.value.run.cycles == 48  # read 1 served the decision, 2-49 the cycles


@pytest.mark.parametrize("duration", [0.0, -1.0, float("nan"), float("inf")])
def test_durations_that_cannot_finish_are_refused(duration):
    with pytest.raises((ParameterError, NonFiniteValueError), match="duration"):
        RealTimeSettings(duration, 1.0)


class WrappingPoseSource:
    """Odometry whose heading comes back as a tracker's ``atan2`` would, plus a whole
    number of turns that changes every cycle: the same pose, another representative."""

    def __init__(self, inner) -> None:
        self.inner = inner
        self.reads = 0

    def read(self, t, phi, mode):
        sample = self.inner.read(t, phi, mode)
        w = sample.w.copy()
        self.reads += 1
        w[2] = math.atan2(math.sin(w[2]), math.cos(w[2])) + 2 * math.pi * (self.reads % 3 - 1)
        return PoseSample(w, sample.time)


@pytest.mark.parametrize("heading", [0.0, math.pi - 0.02])
def test_measured_angles_are_unwrapped_against_the_previous_pose(train_model, heading):
    """The train heading near pi, as the snake's paper start (3.24 rad against pi): with
    ``angles`` the loop sees the continuous heading, and runs as on clean odometry."""
    clean, wrapped = [], []
    for pose_kind, runs in (("clean", clean), ("wrapped", wrapped)):
        system = train_system(train_model)
        start = np.array([0.0, 0.0, heading])
        system = dataclasses.replace(system, reference=LinearReference(start, [0.01, 0.0, 0.0]))
        q0 = np.concatenate([start + np.array([0.03, -0.02, 0.04]), TRAIN_START[3:]])
        actuators = IdealActuators(q0[3:])
        clock = Clock()
        pose = OdometryPoseSource(system.model, q0[:3])
        source = pose if pose_kind == "clean" else WrappingPoseSource(pose)
        mode = train_space().mode(2)
        settings = RealTimeSettings(1.0, 1.0, rate=256.0, velocity_limit=10.0, angles=(2,))
        runs.append(
            run_realtime(
                system,
                FixedScheduler(mode),
                actuators,
                source,
                mode,
                settings,
                clock=clock,
                sleep=clock.sleep,
            )
        )
    np.testing.assert_allclose(wrapped[0].result.q, clean[0].result.q, atol=1e-9)
    headings = wrapped[0].result.w[:, 2]
    assert np.abs(np.diff(headings)).max() < 1e-3  # continuous, no jump of 2 pi
    assert headings[0] == pytest.approx(heading + 0.04)  # the start nearest w_d(0)


def test_unwrapping_picks_the_nearest_turn_and_refuses_a_missing_entry():
    w = np.array([1.0, 2.0, -3.04])
    np.testing.assert_allclose(
        unwrap_angles(w, np.array([0.0, 0.0, np.pi]), (2,)), [1.0, 2.0, -3.04 + 2 * np.pi]
    )
    np.testing.assert_allclose(
        unwrap_angles(w, np.array([0.0, 0.0, -7.0]), (2,)), [1.0, 2.0, -3.04 - 2 * np.pi]
    )
    with pytest.raises(ParameterError, match="names entry 3 of w, which has 3 entries"):
        unwrap_angles(w, w, (3,))
    with pytest.raises(ParameterError, match="expected indices of w"):
        RealTimeSettings(1.0, 1.0, angles=(-1,))
