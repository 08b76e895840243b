"""The pruned, batched search finds the exhaustive search's minimiser of eq. (13)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from models import TRAIN_START, train_space, train_system

from hybridkit import (
    DecisionContext,
    DeterminantGuard,
    ExhaustiveScheduler,
    FlowGuard,
    PredictionSettings,
    PrunedExactScheduler,
    SupportPolygonGuard,
    evaluate_mode,
)
from hybridkit.errors import SystemDefinitionError
from hybridkit.kinematics.batch import evaluate_batch, row_masks


def schedulers(train_model, c_s, **system):
    guards = (SupportPolygonGuard(train_model), DeterminantGuard(c_s))
    system = train_system(
        train_model, obstacle_velocity=(0.02, -0.01), flow_guards=guards, **system
    )
    prediction = PredictionSettings(1.0, 0.1)
    return system, ExhaustiveScheduler(prediction), PrunedExactScheduler(prediction)


def decide_both(system, reference, candidate, context, candidate_system=None):
    """Both decisions, or None when the reference raises (the candidate must raise alike).

    ``candidate_system`` (``system`` if None) is the system the candidate decides for.
    """
    other = candidate_system or system
    try:
        expected = reference.decide(system, context, np.random.default_rng(0))
    except Exception as error:
        with pytest.raises(type(error)):
            candidate.decide(other, context, np.random.default_rng(0))
        return None
    return expected, candidate.decide(other, context, np.random.default_rng(0))


def test_masked_batch_equals_row_selection(train_model):
    q = np.array(TRAIN_START)
    modes = list(train_space())
    batch = evaluate_batch(
        train_model, np.tile(q, (len(modes), 1)), tuple(modes), row_masks(modes, 4), True
    )
    system = train_system(train_model)
    values, gradients = system.cost.value_and_gradient_batch(batch, 0.3)
    controller = system.controller
    sigma_min, sigma_max = batch.singular_values
    for i, mode in enumerate(modes):
        single = evaluate_mode(train_model, q, mode, True)
        assert batch.det[i] == pytest.approx(single.det, rel=1e-12)
        assert sigma_min[i] == pytest.approx(single.sigma_min, rel=1e-9)
        assert sigma_max[i] == pytest.approx(single.sigma_max, rel=1e-12)
        value, gradient = system.cost.value_and_gradient(single, 0.3)
        assert values[i] == pytest.approx(value, rel=1e-12)
        np.testing.assert_allclose(gradients[i], gradient, rtol=1e-10, atol=1e-12)
        eta = gradient[3:]
        w_d, w_d_rate = q[:3] - 0.01, np.array([0.01, 0.0, 0.0])
        u = controller.compute(single, q[:3], w_d, w_d_rate, eta).u
        u_batch = controller.compute_batch(
            batch.A_tilde[i : i + 1], batch.B_tilde[i : i + 1], q[:3], w_d, w_d_rate, eta[None]
        )[0]
        np.testing.assert_allclose(u_batch, u, atol=1e-12)


@settings(max_examples=15, deadline=None)
@given(
    st.lists(st.floats(-0.25, 0.25), min_size=7, max_size=7),
    st.sampled_from([0.02, 0.05, 0.08]),
    st.integers(1, 5),
)
def test_pruned_and_exhaustive_choose_the_same_mode(train_model, offsets, c_s, current):
    system, exhaustive, pruned = schedulers(train_model, c_s)
    q = np.array(TRAIN_START) + np.array(offsets)
    mode = train_space().mode(current)
    decisions = decide_both(system, exhaustive, pruned, DecisionContext(q, 0.7, mode, mode))
    if decisions is None:
        return
    expected, found = decisions
    assert found.chosen == expected.chosen
    assert found.fallback == expected.fallback
    assert set(found.costs) == set(expected.costs)
    for mode_, cost in expected.costs.items():
        assert found.costs[mode_] == pytest.approx(cost, rel=1e-9)
    assert set(found.rejections) == set(expected.rejections)


def test_a_failing_superset_rejects_its_subsets_unevaluated(train_model):
    from hybridkit.errors import NoFeasibleModeError

    system, exhaustive, pruned = schedulers(train_model, c_s=0.5)  # mode 1 (det 0.30) fails
    # the lattice screens in Python on the numpy path; compiled, every candidate is
    # predicted and fails at its own sample 0 (test_kernels holds the two to one answer)
    system = dataclasses.replace(system, backend="numpy")
    mode = train_space().mode(1)
    context = DecisionContext(np.array(TRAIN_START), 0.0, mode, mode)
    with pytest.raises(NoFeasibleModeError) as expected:
        exhaustive.decide(system, context, np.random.default_rng(0))
    with pytest.raises(NoFeasibleModeError) as found:
        pruned.decide(system, context, np.random.default_rng(0))
    assert set(found.value.violations) == set(expected.value.violations) == set(train_space())
    subsets = {m: v for m, v in found.value.violations.items() if m != mode}
    assert all(v.where.startswith("pruned: prediction of mode 1") for v in subsets.values())
    assert all(v.guard == "eq. (12) det(A~^T A~) > c_s" for v in subsets.values())
    # the inherited margin bounds the true one from above (det only shrinks with rows);
    # where several guards fail, the exhaustive search may cite another one first
    compared = 0
    for m, v in subsets.items():
        if expected.value.violations[m].guard == v.guard:
            assert expected.value.violations[m].margin <= v.margin
            compared += 1
    assert compared >= 3


def test_guards_and_costs_that_are_not_of_their_family_are_refused(train_model):
    from dataclasses import dataclass

    @dataclass(frozen=True)
    class Plain:  # a guard by duck typing only
        name: str = "plain"

        def margin(self, kinematics, t):
            return 1.0

    class NoGradient:
        def value(self, kinematics, t):
            return 0.0

    with pytest.raises(SystemDefinitionError) as raised:
        train_system(train_model, flow_guards=[Plain()], cost=NoGradient())
    assert raised.value.problems == (
        "cost 1 (NoGradient) is not a hybridkit.Cost: subclass it and define "
        "value_and_gradient; it lacks value_and_gradient",
        "flow guard 1 (Plain) is not a hybridkit.FlowGuard: subclass it and define margin",
    )


def test_a_flow_guard_with_only_margin_prunes_as_the_vectorised_one(train_model):
    from dataclasses import dataclass

    @dataclass(frozen=True)
    class ScalarDeterminant(FlowGuard):  # eq. (12) without margin_batch
        c_s: float
        name: str = "scalar det"
        shrinks_with_rows = True

        def margin(self, kinematics, t):
            return kinematics.det - self.c_s

    mode = train_space().mode(2)
    context = DecisionContext(np.array(TRAIN_START) + 0.05, 0.3, mode, mode)
    system, exhaustive, pruned = schedulers(train_model, 0.03)
    scalar = train_system(
        train_model,
        obstacle_velocity=(0.02, -0.01),
        flow_guards=(SupportPolygonGuard(train_model), ScalarDeterminant(0.03)),
    )
    expected, found = decide_both(system, exhaustive, pruned, context, candidate_system=scalar)
    assert found.chosen == expected.chosen
    assert found.costs == pytest.approx(expected.costs, rel=1e-12)
    assert set(found.rejections) == set(expected.rejections)


@settings(max_examples=10, deadline=None)
@given(st.lists(st.floats(-0.25, 0.25), min_size=7, max_size=7), st.integers(1, 5))
def test_branch_and_bound_keeps_the_minimiser(train_model, offsets, current):
    system, exhaustive, plain = schedulers(train_model, 0.02)
    bounding = PrunedExactScheduler(plain.settings, cost_is_nonnegative=True, bound_after=1)
    mode = train_space().mode(current)
    context = DecisionContext(np.array(TRAIN_START) + np.array(offsets), 0.7, mode, mode)
    decisions = decide_both(system, exhaustive, bounding, context)
    if decisions is None:
        return
    expected, found = decisions
    assert found.chosen == expected.chosen
    assert found.fallback == expected.fallback
    if not expected.fallback:  # a fallback minimises nothing: its cost is NaN
        assert found.chosen_cost == pytest.approx(expected.chosen_cost, rel=1e-9)
    assert set(found.costs) | set(found.bounded) | set(found.rejections) == set(train_space())
    for bounded in found.bounded:
        assert expected.rejections.get(bounded) or expected.costs[bounded] > expected.chosen_cost
