"""Joint limits, self-collision and the motion cost terms, against independent references."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from models import TRAIN_START, trailer_train, train_space, train_system

from hybridkit import (
    FixedScheduler,
    JointLimitBarrierCost,
    JointLimitGuard,
    LinearMotion,
    ObstacleClearanceCost,
    SelfCollisionGuard,
    SimulationSettings,
    evaluate_mode,
    segment_pair_distances,
    simulate,
)
from hybridkit.errors import DimensionError, ModelDefinitionError, ParameterError
from hybridkit.kinematics.batch import evaluate_batch, row_masks


def point_segment(p, a, b):
    """Distance from ``p`` to segment ``a b`` by projection (reference)."""
    edge = b - a
    length = edge @ edge
    s = 0.0 if length == 0 else min(max((p - a) @ edge / length, 0.0), 1.0)
    return float(np.linalg.norm(p - (a + s * edge)))


def reference_segment_distance(a0, a1, b0, b1):
    """The least of the four end-to-segment distances and, when the lines' closest
    points lie inside both segments, their distance: the minimum of a convex quadratic
    over the unit square is at an interior critical point or on an edge."""
    candidates = [
        point_segment(a0, b0, b1),
        point_segment(a1, b0, b1),
        point_segment(b0, a0, a1),
        point_segment(b1, a0, a1),
    ]
    d1, d2, r = a1 - a0, b1 - b0, a0 - b0
    matrix = np.array([[d1 @ d1, -(d1 @ d2)], [-(d1 @ d2), d2 @ d2]])
    if abs(np.linalg.det(matrix)) > 1e-12 * max(d1 @ d1 * (d2 @ d2), 1e-300):
        s, t = np.linalg.solve(matrix, [-(d1 @ r), d2 @ r])
        if 0 <= s <= 1 and 0 <= t <= 1:
            candidates.append(float(np.linalg.norm(a0 + s * d1 - b0 - t * d2)))
    return min(candidates)


coordinate = st.floats(-2.0, 2.0, allow_nan=False)


@settings(max_examples=300, deadline=None)
@given(st.integers(2, 3), st.lists(coordinate, min_size=12, max_size=12))
def test_segment_distance_matches_the_reference(dimension, values):
    points = np.array(values).reshape(4, 3)[:, :dimension]
    a0, a1, b0, b1 = points
    got = segment_pair_distances(a0[None], a1[None], b0[None], b1[None])[0]
    assert got == pytest.approx(reference_segment_distance(a0, a1, b0, b1), abs=1e-9)


@pytest.mark.parametrize(
    ("ends", "expected"),
    [
        ([[-1.0, 0.0], [1.0, 0.0], [0.0, -1.0], [0.0, 1.0]], 0.0),  # crossing
        ([[0.0, 0.0], [2.0, 0.0], [1.0, 0.5], [3.0, 0.5]], 0.5),  # parallel, overlapping
        ([[0.0, 0.0], [0.0, 0.0], [3.0, 4.0], [3.0, 4.0]], 5.0),  # two points
    ],
)
def test_segment_distance_special_cases(ends, expected):
    a0, a1, b0, b1 = (np.array([point]) for point in ends)
    assert segment_pair_distances(a0, a1, b0, b1)[0] == pytest.approx(expected, abs=1e-15)


def shapes(count):
    return st.lists(st.floats(-2.6, 2.6), min_size=count, max_size=count)


@settings(max_examples=60, deadline=None)
@given(shapes(4))
def test_self_clearance_matches_dense_sampling(capsule_model, phi):
    """Least clearance over the non-adjacent pairs, against 201 x 201 samples per pair."""
    q = np.concatenate([[0.1, -0.2, 0.3], phi])
    guard = SelfCollisionGuard(capsule_model)
    starts, ends = capsule_model.collision_segments(q)
    s = np.linspace(0.0, 1.0, 201)
    reference = math.inf
    for i, j in capsule_model.collision_pairs:
        a = starts[i] + s[:, None] * (ends[i] - starts[i])
        b = starts[j] + s[:, None] * (ends[j] - starts[j])
        gap = np.linalg.norm(a[:, None, :] - b[None, :, :], axis=2).min() - 0.06
        reference = min(reference, gap)
    kinematics = evaluate_mode(capsule_model, q, frozen_mode())
    # the grid's spacing is <= 1.25 mm on the longest body: its error is below that
    assert guard.margin(kinematics, 0.0) == pytest.approx(reference, abs=1.3e-3)
    assert guard.margin(kinematics, 0.0) <= reference + 1e-12


def frozen_mode():
    return train_space().mode(1)


def test_batched_margins_equal_the_scalar_ones(capsule_model):
    rng = np.random.default_rng(3)
    q = np.hstack([np.zeros((5, 3)), rng.uniform(-2.5, 2.5, (5, 4))])
    modes = tuple(train_space())
    batch = evaluate_batch(capsule_model, q, modes, row_masks(modes, 4), False)
    guards = [SelfCollisionGuard(capsule_model), JointLimitGuard(capsule_model, 1.2)]
    for guard in guards:
        scalar = [guard.margin(batch.candidate(i), 0.0) for i in range(5)]
        np.testing.assert_allclose(guard.margin_batch(batch, 0.0), scalar, rtol=0, atol=1e-15)


def test_collision_end_jacobian_matches_finite_differences(capsule_model):
    q = np.array([0.2, -0.1, 0.4, 0.3, -0.6, 0.9, -0.2])
    ends, jacobian = capsule_model.unchecked.collision_ends_with_jacobian(q)
    step = 1e-6
    for k in range(q.size):
        dq = np.zeros(q.size)
        dq[k] = step
        numeric = (
            capsule_model.unchecked.collision_ends(q + dq)
            - capsule_model.unchecked.collision_ends(q - dq)
        ) / (2 * step)
        np.testing.assert_allclose(jacobian[:, :, k], numeric, atol=1e-8)
    np.testing.assert_allclose(ends, capsule_model.unchecked.collision_ends(q), atol=1e-15)


@settings(max_examples=100, deadline=None)
@given(shapes(4), st.floats(0.1, 2.0), st.floats(0.1, 2.0))
def test_joint_limit_margin_is_the_least_distance_to_a_bound(train_model, phi, low, high):
    guard = JointLimitGuard(
        train_model, upper=[high, 1.5, 2.0, 0.8], lower=[-low, -1.0, -2.5, -0.3]
    )
    kinematics = evaluate_mode(train_model, np.concatenate([[0, 0, 0], phi]), frozen_mode())
    bounds = list(zip([-low, -1.0, -2.5, -0.3], [high, 1.5, 2.0, 0.8], strict=True))
    reference = min(min(p - lo, hi - p) for p, (lo, hi) in zip(phi, bounds, strict=True))
    assert guard.margin(kinematics, 0.0) == pytest.approx(reference, abs=1e-15)


def test_joint_limit_explains_the_joint(train_model):
    guard = JointLimitGuard(train_model, 2.618)
    kinematics = evaluate_mode(train_model, np.array([0, 0, 0, 0.1, -2.7, 0.3, 0.0]), frozen_mode())
    assert guard.margin(kinematics, 0.0) == pytest.approx(-0.082)
    text = guard.explain(kinematics, 0.0)
    assert "beta_2" in text
    assert "lower limit" in text
    assert "-150.0 deg" in text


def test_joint_limit_refuses_bad_bounds(train_model):
    with pytest.raises(ParameterError, match="lower < upper"):
        JointLimitGuard(train_model, upper=1.0, lower=[0.0, 0.0, 2.0, 0.0])
    with pytest.raises(DimensionError, match="upper"):
        JointLimitGuard(train_model, upper=[1.0, 2.0])
    with pytest.raises(ParameterError, match="NaN"):
        JointLimitGuard(train_model, upper=math.nan)


def test_self_collision_needs_declared_pairs(train_model):
    with pytest.raises(ModelDefinitionError, match="no pair of collision bodies"):
        SelfCollisionGuard(train_model)


def test_collision_declarations_are_validated():
    declaration = trailer_train(collision_radius=0.03)
    declaration.add_collision_body("bad", [0.0, 0.0], [1.0, 0.0, 0.0], -1.0)
    declaration.allow_contact("tractor", "nobody")
    with pytest.raises(ModelDefinitionError) as caught:
        declaration.validate()
    text = str(caught.value)
    assert "start has 2 coordinates but end has 3" in text
    assert "radius -1.0" in text
    assert "'nobody'" in text


def test_a_stop_guard_names_the_joint_that_reached_its_limit(train_model):
    guard = JointLimitGuard(train_model, [1.0, 1.0, 1.0, 0.1], -1.0, name="hitch limits")
    system = train_system(train_model, k_n=-0.5, stop_guards=(guard,))
    mode = system.modes.mode(1)
    result = simulate(
        system, FixedScheduler(mode), TRAIN_START, mode, SimulationSettings(30.0, 0.5, 2.0)
    )
    assert result.stopped_by.startswith("stop guard 'hitch limits' reached zero at t = ")
    assert result.stopped_by.endswith("beta_4 = 0.1 (5.7 deg) at its upper limit 0.1 (5.7 deg)")
    assert result.phi[-1, 3] == pytest.approx(0.1, abs=1e-9)  # the event, located by solve_ivp
    assert np.all(result.phi[:-1, 3] < 0.1)


def test_joint_barrier_gradient_matches_finite_differences(train_model):
    cost = JointLimitBarrierCost(
        JointLimitGuard(train_model, [1.0, 1.2, 2.0, 0.9], [-1.1, -0.5, -2.0, -0.9]), 0.3
    )
    q = np.array([0.0, 0.0, 0.0, 0.4, 0.9, -1.5, 0.1])
    kinematics = evaluate_mode(train_model, q, frozen_mode())
    value, gradient = cost.value_and_gradient(kinematics, 0.0)
    centre = (np.array([1.0, 1.2, 2.0, 0.9]) + np.array([-1.1, -0.5, -2.0, -0.9])) / 2
    half = (np.array([1.0, 1.2, 2.0, 0.9]) - np.array([-1.1, -0.5, -2.0, -0.9])) / 2
    phi = q[3:]
    assert value == pytest.approx(0.3 * np.sum(half**2 / (half**2 - (phi - centre) ** 2) - 1))
    for k in range(q.size):
        dq = np.zeros(q.size)
        dq[k] = 1e-6
        up = cost.value(evaluate_mode(train_model, q + dq, frozen_mode()), 0.0)
        down = cost.value(evaluate_mode(train_model, q - dq, frozen_mode()), 0.0)
        assert gradient[k] == pytest.approx((up - down) / 2e-6, rel=1e-6, abs=1e-9)
    outside = evaluate_mode(train_model, np.array([0, 0, 0, 1.5, 0, 0, 0.0]), frozen_mode())
    assert cost.value(outside, 0.0) == math.inf
    zero = evaluate_mode(train_model, np.concatenate([[0, 0, 0], centre]), frozen_mode())
    assert cost.value(zero, 0.0) == pytest.approx(0.0, abs=1e-15)


def test_clearance_cost_against_its_definition_and_finite_differences(capsule_model):
    obstacle = LinearMotion(np.array([0.05, 0.25]), np.array([0.01, 0.0]))
    cost = ObstacleClearanceCost(capsule_model, obstacle, 0.04, 0.02)
    q = np.array([0.0, 0.0, 0.2, 0.3, -0.6, 0.5, -0.2])
    kinematics = evaluate_mode(capsule_model, q, frozen_mode())
    starts, ends = capsule_model.collision_segments(q)
    centre = obstacle.at(2.0)
    clearances = [
        point_segment(centre, a, b) - 0.03 - 0.04 for a, b in zip(starts, ends, strict=True)
    ]
    value, gradient = cost.value_and_gradient(kinematics, 2.0)
    assert value == pytest.approx(0.02 * sum(1 / c for c in clearances), rel=1e-12)
    for k in range(q.size):
        dq = np.zeros(q.size)
        dq[k] = 1e-6
        up = cost.value(evaluate_mode(capsule_model, q + dq, frozen_mode()), 2.0)
        down = cost.value(evaluate_mode(capsule_model, q - dq, frozen_mode()), 2.0)
        assert gradient[k] == pytest.approx((up - down) / 2e-6, rel=1e-5, abs=1e-8)
    modes = tuple(train_space())[:3]
    qs = np.vstack([q, q + 0.05, q - 0.05])
    batch = evaluate_batch(capsule_model, qs, modes, row_masks(modes, 4), False)
    values, gradients = cost.value_and_gradient_batch(batch, 2.0)
    for i in range(3):
        v, g = cost.value_and_gradient(batch.candidate(i), 2.0)
        assert values[i] == pytest.approx(v, rel=1e-13)
        np.testing.assert_allclose(gradients[i], g, rtol=1e-12, atol=1e-14)
    touching = ObstacleClearanceCost(capsule_model, LinearMotion(starts[2], np.zeros(2)), 0.01)
    assert touching.value(kinematics, 0.0) == math.inf


def test_constrained_train_stays_within_limits_and_apart(capsule_model):
    """With both guards as flow and stop guards, an optimal run keeps every margin."""
    from hybridkit import ExhaustiveScheduler, PredictionSettings

    limits = JointLimitGuard(capsule_model, 0.9)
    collision = SelfCollisionGuard(capsule_model)
    system = train_system(capsule_model, flow_guards=(limits, collision))
    system = replace(system, stop_guards=(JointLimitGuard(capsule_model, 0.9, name="joint stop"),))
    result = simulate(
        system,
        ExhaustiveScheduler(PredictionSettings(2.0, 0.1)),
        TRAIN_START,
        system.modes.mode(1),
        SimulationSettings(20.0, 0.1, 2.0),
        on_error="stop",
    )
    assert np.abs(result.phi).max() <= 0.9 + 1e-9
    assert result.guard_margins["self-collision (two bodies touch)"].min() > 0.0
