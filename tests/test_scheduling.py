"""Schedulers: fixed, seeded random, and the exhaustive search of eq. (13)."""

from __future__ import annotations

import numpy as np
import pytest
from models import TRAIN_START, train_space, train_system

from hybridkit import (
    CommonSupportGuard,
    DecisionContext,
    DeterminantGuard,
    ExhaustiveScheduler,
    FixedScheduler,
    FlowGuard,
    PredictionSettings,
    RandomScheduler,
    SupportPolygonGuard,
    predict,
)
from hybridkit.errors import NoFeasibleModeError


def setup(train_model, c_s=0.03, flow_guards=None):
    if flow_guards is None:
        flow_guards = (SupportPolygonGuard(train_model), DeterminantGuard(c_s))
    system = train_system(train_model, flow_guards=flow_guards)
    return system, train_space()


def test_exhaustive_search_minimises_the_predicted_integral(train_model):
    system, space = setup(train_model)
    settings = PredictionSettings(1.0, 0.1)
    scheduler = ExhaustiveScheduler(settings)
    q = np.array(TRAIN_START)
    context = DecisionContext(q, 0.0, space.mode(1), space.mode(1))
    decision = scheduler.decide(system, context, np.random.default_rng(0))
    # independent check: predict every candidate by hand and apply the guards
    manual = {}
    for mode in space:
        switch = CommonSupportGuard(train_model).margin(q, 0.0, space.mode(1), mode)
        prediction = predict(system, q, 0.0, mode, settings)
        if switch >= 0 and prediction.feasible:
            manual[mode] = prediction.integral
    assert decision.costs == pytest.approx(manual)
    assert decision.chosen == min(manual, key=manual.get)
    assert decision.chosen_cost == min(manual.values())
    assert set(decision.costs) | set(decision.rejections) == set(space)
    assert not decision.fallback
    assert decision.elapsed_s > 0


def test_no_feasible_mode_keeps_the_current_one_if_its_guards_hold(train_model):
    # a guard that only the horizon's end violates: the current mode is fine at t_k
    from dataclasses import dataclass

    @dataclass(frozen=True)
    class Deadline(FlowGuard):
        name: str = "deadline"

        def margin(self, kinematics, t):
            return 0.5 - t

    system, space = setup(train_model, flow_guards=[Deadline()])
    scheduler = ExhaustiveScheduler(PredictionSettings(1.0, 0.1))
    context = DecisionContext(np.array(TRAIN_START), 0.0, space.mode(2), space.mode(2))
    decision = scheduler.decide(system, context, np.random.default_rng(0))
    assert decision.fallback
    assert decision.chosen == space.mode(2)
    q = context.q
    unsupported = [
        m for m in space if CommonSupportGuard(train_model).margin(q, 0.0, space.mode(2), m) < 0
    ]
    assert len(unsupported) == 1  # measured: one switch would leave the CoG unsupported
    assert decision.rejected_by == {"deadline": 4, "eq. (10) CoG in common support polygon": 1}
    assert decision.rejections[unsupported[0]].guard.startswith("eq. (10)")
    assert np.isnan(decision.chosen_cost)


def test_no_feasible_mode_raises_with_every_violation(train_model):
    system, space = setup(train_model, flow_guards=[DeterminantGuard(10.0)])
    scheduler = ExhaustiveScheduler(PredictionSettings(1.0, 0.1))
    context = DecisionContext(np.array(TRAIN_START), 3.0, space.mode(1), space.mode(1))
    with pytest.raises(NoFeasibleModeError) as raised:
        scheduler.decide(system, context, np.random.default_rng(0))
    text = str(raised.value)
    assert text.startswith(
        f"no feasible mode at t = 3 s (current {space.mode(1)} violates its own guards too)"
    )
    violations = raised.value.violations
    assert set(violations) == set(space)
    for mode, violation in violations.items():
        assert f"mode {mode.number} ({mode.label}): {violation.guard} violated, margin" in text
    assert sum(v.guard.startswith("eq. (12)") for v in violations.values()) == 4


def test_random_scheduler_is_seeded_and_respects_guards(train_model):
    system, space = setup(train_model, c_s=0.05)
    scheduler = RandomScheduler()
    context = DecisionContext(np.array(TRAIN_START), 0.0, space.mode(1), space.mode(1))
    draws = [scheduler.decide(system, context, np.random.default_rng(7)).chosen for _ in range(3)]
    assert draws[0] == draws[1] == draws[2]
    many = {
        scheduler.decide(system, context, np.random.default_rng(seed)).chosen.number
        for seed in range(60)
    }
    # mode 4 has det 0.041 < c_s at t_k: it is never drawn
    assert 4 not in many
    assert many <= {1, 2, 3, 5}
    assert len(many) >= 3


def test_fixed_scheduler(train_model):
    system, space = setup(train_model)
    decision = FixedScheduler(space.mode(3)).decide(
        system,
        DecisionContext(np.zeros(7), 0.0, space.mode(1), space.mode(1)),
        np.random.default_rng(),
    )
    assert decision.chosen == space.mode(3)
    assert decision.candidates == (space.mode(3),)
