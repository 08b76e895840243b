"""Stop signals at any instant: armed, deferred (a sample, a worker's fork), stopping."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest
from models import TRAIN_START, train_space, train_system
from test_realtime import Clock, IdealActuators

from hybridkit import (
    AheadOfTimeScheduler,
    ExhaustiveScheduler,
    OdometryPoseSource,
    PredictionSettings,
    RealTimeSettings,
    StopSignals,
    run_realtime,
    stop_signals_in_force,
)
from hybridkit.errors import StopRequestedError
from hybridkit.running.hybrid_loop import Recorder
from hybridkit.stop_signals import deferred


def signal_self(name: str) -> None:
    os.kill(os.getpid(), getattr(signal, name))
    time.sleep(0.05)  # the handler runs at the main thread's next check, within this


@pytest.mark.parametrize(
    ("name", "reason", "status"),
    [("SIGINT", "stopped by Ctrl-C", 130), ("SIGTERM", "stopped by SIGTERM", 143)],
)
def test_an_armed_signal_raises_a_stop_request_and_sets_the_exit_status(name, reason, status):
    with StopSignals() as signals, pytest.raises(StopRequestedError, match=reason):
        signal_self(name)
    assert signals.exit_status == status
    assert signals.reason == reason


def test_a_second_signal_during_the_stop_is_noted_not_raised():
    with StopSignals() as signals:
        with pytest.raises(StopRequestedError):
            signal_self("SIGTERM")
        signal_self("SIGINT")  # the first stop is being handled: noted only
        signal_self("SIGHUP")
    assert signals.received == signal.SIGTERM
    assert signals.ignored == 2


def test_a_signal_inside_a_deferred_section_is_raised_when_it_ends():
    reached = []

    def section() -> None:
        with deferred():
            signal_self("SIGTERM")
            reached.append("end of the section")

    with StopSignals() as signals, pytest.raises(StopRequestedError, match="SIGTERM"):
        section()
    assert reached == ["end of the section"]
    assert signals.exit_status == 143


def test_handlers_are_restored_and_a_run_shares_the_program_s_stop_handling():
    before = signal.getsignal(signal.SIGTERM)
    with StopSignals() as outer:
        with stop_signals_in_force() as inner:
            assert inner is outer
        assert signal.getsignal(signal.SIGTERM) == outer._handle
    assert signal.getsignal(signal.SIGTERM) == before


class InterruptingSink:
    """A log whose third sample is interrupted by SIGTERM half-way through its write."""

    def __init__(self) -> None:
        self.written: list[float] = []

    def sample(self, t, q, u, mode, det, sigma_min, cost, margins, channels) -> None:
        if len(self.written) == 2:
            signal_self("SIGTERM")
        self.written.append(t)

    def decision(self, record) -> None:
        pass


@pytest.mark.parametrize("where", ["channel", "sink"])
def test_a_sample_is_recorded_whole_or_not_at_all(train_model, where):
    """SIGTERM in the third sample: in a channel (before anything is stored) it is left
    out; in the log's write it is finished, log included, and then the stop is raised."""
    system = train_system(train_model)
    evaluation = system.evaluate(np.array(TRAIN_START), 0.0, train_space().mode(2))
    calls = []

    def channel(q, t):
        calls.append(t)
        if where == "channel" and len(calls) == 3:
            signal_self("SIGTERM")
        return float(t)

    sink = InterruptingSink() if where == "sink" else None
    recorder = Recorder(system, {"interrupting": channel}, sink)

    def record() -> None:
        for k in range(5):
            recorder.sample(0.1 * k, evaluation, extra={"cycle_s": 0.01})

    with StopSignals(), pytest.raises(StopRequestedError):
        record()
    result = recorder.result(0, "stopped by SIGTERM")
    expected = [0.0, 0.1] if where == "channel" else [0.0, 0.1, 0.2]
    assert result.times.tolist() == pytest.approx(expected)
    assert {v.size for v in (*result.channels.values(), *result.guard_margins.values())} <= {
        len(expected)
    }
    assert result.q.shape == (len(expected), system.model.n_q)
    if sink is not None:
        assert sink.written == pytest.approx(expected)


class ForkSignal:
    """Sends ``name`` to this process from inside the at-fork callbacks, once: the instant
    at which Python drops what a handler raises."""

    armed = False
    registered = False

    @classmethod
    def arm(cls, name: str) -> None:
        cls.name = name
        cls.armed = True
        if not cls.registered:
            os.register_at_fork(before=cls._before)
            cls.registered = True

    @classmethod
    def _before(cls) -> None:
        if cls.armed:
            cls.armed = False
            os.kill(os.getpid(), getattr(signal, cls.name))
            time.sleep(0.05)


@pytest.mark.parametrize("name", ["SIGTERM", "SIGINT"])
def test_a_signal_during_the_worker_s_fork_stops_the_run(train_model, name):
    system = train_system(train_model)
    q0 = np.array(TRAIN_START) + np.array([0.03, -0.02, 0.04, 0, 0, 0, 0])
    actuators = IdealActuators(q0[3:])
    clock = Clock()
    settings = RealTimeSettings(30.0, 1.0, rate=256.0, velocity_limit=10.0)
    scheduler = AheadOfTimeScheduler(ExhaustiveScheduler(PredictionSettings(1.0, 0.1)), 1.0)
    ForkSignal.arm(name)
    try:
        with pytest.raises(StopRequestedError) as raised:
            run_realtime(
                system,
                scheduler,
                actuators,
                OdometryPoseSource(system.model, q0[:3]),
                train_space().mode(2),
                settings,
                clock=clock,
                sleep=clock.sleep,
            )
    finally:
        ForkSignal.armed = False
        scheduler.close()
    assert not ForkSignal.armed  # the fork happened, and the signal landed in it
    assert actuators.stops == 1
    run = raised.value.run
    assert run.stopped_by == ("stopped by Ctrl-C" if name == "SIGINT" else f"stopped by {name}")
    assert run.cycles < 30 * 256  # it did not run its duration


WORKER_PARENT = """
import os, sys, time
sys.path.insert(0, {tests!r})
from models import memory_cache, trailer_train, train_system
from hybridkit import AheadOfTimeScheduler, ExhaustiveScheduler, PredictionSettings
system = train_system(trailer_train().compile(memory_cache()))
scheduler = AheadOfTimeScheduler(ExhaustiveScheduler(PredictionSettings(1.0, 0.1)), 1.0)
scheduler.start(system)
import psutil
print(psutil.Process().children()[0].pid, flush=True)
time.sleep(600)
"""


def test_the_worker_dies_with_its_parent_even_when_the_parent_is_killed(tmp_path):
    psutil = pytest.importorskip("psutil")
    tests = os.path.dirname(__file__)
    parent = subprocess.Popen(
        [sys.executable, "-c", WORKER_PARENT.format(tests=tests)],
        stdout=subprocess.PIPE,
        text=True,
    )
    try:
        worker = psutil.Process(int(parent.stdout.readline()))
        assert worker.ppid() == parent.pid
        parent.kill()  # SIGKILL: no handler, no atexit
        parent.wait(timeout=30)
        worker.wait(timeout=30)  # psutil.TimeoutExpired if it outlived its parent
    finally:
        parent.kill()
    assert not worker.is_running()
