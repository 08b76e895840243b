"""Decisions computed ahead of time: the same decisions from the predicted state, and
late ones counted with the current mode kept."""

from __future__ import annotations

import threading
from dataclasses import dataclass

import numpy as np
import pytest
from models import TRAIN_START, train_system

from hybridkit import (
    AheadOfTimeScheduler,
    Decision,
    DecisionContext,
    ExhaustiveScheduler,
    PredictionSettings,
    SimulationSettings,
    simulate,
)
from hybridkit.errors import ParameterError
from hybridkit.scheduling.ahead import predicted_context, what_the_worker_reads

SETTINGS = PredictionSettings(2.0, 0.1)


def start_context(system):
    mode = system.modes.mode(1)
    return DecisionContext(np.array(TRAIN_START), 0.0, mode, mode, 0)


@pytest.mark.parametrize("worker", ["thread", "process"])
def test_the_next_decision_is_the_inner_one_from_the_predicted_state(train_model, worker):
    system = train_system(train_model)
    inner = ExhaustiveScheduler(SETTINGS)
    context = start_context(system)
    with AheadOfTimeScheduler(inner, 2.0, 0.1, worker=worker) as ahead:
        first = ahead.decide(system, context, np.random.default_rng(0))
        assert first.chosen == inner.decide(system, context, np.random.default_rng(0)).chosen
        ahead._pending.result(timeout=60)  # let the worker finish, as a 2 s interval would
        later = DecisionContext(
            np.array(TRAIN_START) + 0.001, 2.0, first.chosen, context.current, 1
        )
        second = ahead.decide(system, later, np.random.default_rng(0))
    reference = inner.decide(
        system, predicted_context(system, context, first, ahead.settings), np.random.default_rng(1)
    )
    assert second.chosen == reference.chosen
    assert second.costs == pytest.approx(reference.costs, rel=1e-12)
    assert second.time == 2.0
    assert not second.late
    assert ahead.late == 0
    # the worker was sent the first decision without its candidates (what it reads:
    # the chosen mode and reference), and decided as from the whole decision above
    sent = what_the_worker_reads(first)
    assert (sent.chosen, sent.reference, sent.path_speed) == (
        first.chosen,
        first.reference,
        first.path_speed,
    )
    assert (sent.candidates, sent.costs, sent.rejections) == ((first.chosen,), {}, {})
    assert len(first.costs) > 1


@dataclass
class Stuck:
    """Decides at once in the caller's thread, never in a worker's."""

    inner: ExhaustiveScheduler
    release: threading.Event

    def decide(self, system, context, rng) -> Decision:
        if threading.current_thread() is not threading.main_thread():
            self.release.wait(30)
            # released at the test's end: decide nothing (a thread cannot be stopped, and
            # a decision it took then would run, and compile, during the next test)
            raise RuntimeError("released")
        return self.inner.decide(system, context, rng)


def simulate_stuck(system, inner, q0, duration):
    """``system`` simulated with ``inner``'s decisions ahead of time in a thread worker
    that finishes none after the first (``Stuck``), every 2 s; the result and the
    scheduler."""
    release = threading.Event()
    ahead = AheadOfTimeScheduler(Stuck(inner, release), 2.0, worker="thread")
    try:
        settings = SimulationSettings(duration, 0.1, 2.0)
        return simulate(system, ahead, q0, system.modes.mode(1), settings), ahead
    finally:
        release.set()
        ahead.close()


def test_a_late_decision_keeps_the_current_mode_and_is_counted(train_model):
    system = train_system(train_model)
    result, ahead = simulate_stuck(system, ExhaustiveScheduler(SETTINGS), TRAIN_START, 8.0)
    late = [d for d in result.decisions if d.late]
    assert ahead.late == 3 == len(late)  # t = 2, 4, 6: the worker never finished
    first = result.decisions[0]
    assert all(d.from_mode == d.to_mode == first.to_mode for d in late)
    assert set(result.modes.tolist()) == {first.to_mode}
    assert "late: the current mode was kept" in late[0].explain(first.to_mode)


def test_the_worker_kind_is_checked():
    with pytest.raises(ParameterError, match="worker must be 'process' or 'thread'"):
        AheadOfTimeScheduler(ExhaustiveScheduler(SETTINGS), 2.0, worker="gpu")


def test_a_planned_decision_ahead_follows_the_reference_it_planned(train_model):
    """Ahead of a planner's decision the state is predicted along the reference that
    decision chose (speed 2 here), and the next decision reads the path's clock there."""
    from hybridkit import PathSpeeds, PlannedScheduler, RetimedReference, ZeroCost

    system = train_system(train_model, cost=ZeroCost())
    planner = PlannedScheduler(SETTINGS, PathSpeeds((1.0, 2.0), path_end=100.0), 1.0)
    context = start_context(system)
    with AheadOfTimeScheduler(planner, 2.0, 0.1, worker="thread") as ahead:
        first = ahead.decide(system, context, np.random.default_rng(0))
        assert first.path_speed == 2.0
        assert ahead.planning_system(system).flow_guards == system.flow_guards
        ahead._pending.result(timeout=120)
        later = DecisionContext(np.array(TRAIN_START), 2.0, first.chosen, context.current, 1)
        second = ahead.decide(
            system.with_reference(first.reference), later, np.random.default_rng(0)
        )
    # the worker decided from the state predicted along w_d(2 t): the path's clock at 4 s
    assert isinstance(second.reference, RetimedReference)
    assert second.reference.start_progress == pytest.approx(4.0, abs=1e-12)
    assert second.reference.start_time == 2.0
    predicted = predicted_context(system, context, first, ahead.settings)
    expected = system.reference.value(4.0) + np.exp(-2.0) * (
        np.array(TRAIN_START)[:3] - system.reference.value(0.0)
    )
    np.testing.assert_allclose(predicted.q[:3], expected, atol=1e-9)


def test_a_late_decision_after_a_planned_one_records_the_speed_that_goes_on(train_model):
    """The worker never finishes: each late decision keeps the mode and the planned
    reference in force (speed 2 from t = 0), and records that speed; the head follows
    w_d(2 t) by eq. (7) throughout."""
    from hybridkit import PathSpeeds, PlannedScheduler, ZeroCost

    system = train_system(train_model, cost=ZeroCost())
    planner = PlannedScheduler(SETTINGS, PathSpeeds((2.0,), path_end=100.0), 1.0)
    q0 = np.array(TRAIN_START)
    result, _ = simulate_stuck(system, planner, q0, 6.0)
    assert [d.late for d in result.decisions] == [False, True, True]
    assert [d.path_speed for d in result.decisions] == [2.0, 2.0, 2.0]
    t = result.times[-1]
    expected = system.reference.value(2.0 * t) + np.exp(-t) * (q0[:3] - system.reference.value(0.0))
    np.testing.assert_allclose(result.w[-1], expected, atol=1e-5)
