"""Cost terms of eq. (9) and their exact gradients, against finite differences."""

from __future__ import annotations

import numpy as np
import pytest
from models import TRAIN_START, train_space, train_system

from hybridkit import InverseDeterminantCost, LinearMotion, evaluate_mode
from hybridkit.errors import DimensionError, ParameterError, SingularConfigurationError
from hybridkit.parameters import predicted_source


def test_inverse_determinant_gradient_matches_finite_differences(train_model):
    cost = InverseDeterminantCost(0.7)
    rng = np.random.default_rng(4)
    h = 1e-6
    for _ in range(5):
        q = np.array(TRAIN_START) + np.concatenate([[0, 0, 0], rng.uniform(-0.2, 0.2, 4)])
        for mode in train_space():
            value, gradient = cost.value_and_gradient(
                evaluate_mode(train_model, q, mode, True), 0.0
            )
            det = np.linalg.det(
                train_model.constraint_matrices(q)[0][list(mode.rows)].T
                @ train_model.constraint_matrices(q)[0][list(mode.rows)]
            )
            assert value == pytest.approx(0.7 / det, rel=1e-12)
            for k in range(7):
                step = np.eye(7)[k] * h
                plus = cost.value(evaluate_mode(train_model, q + step, mode), 0.0)
                minus = cost.value(evaluate_mode(train_model, q - step, mode), 0.0)
                assert gradient[k] == pytest.approx((plus - minus) / (2 * h), rel=1e-5, abs=1e-6)


def test_summed_cost_gradient_matches_finite_differences(train_model):
    system = train_system(train_model, obstacle_velocity=(0.02, -0.01))
    mode = train_space().mode(3)
    q = np.array(TRAIN_START)
    t = 1.5
    value, gradient = system.cost.value_and_gradient(system.kinematics(q, mode), t)
    h = 1e-6
    for k in range(7):
        step = np.eye(7)[k] * h
        numeric = (
            system.cost.value(system.kinematics(q + step, mode), t)
            - system.cost.value(system.kinematics(q - step, mode), t)
        ) / (2 * h)
        assert gradient[k] == pytest.approx(numeric, rel=1e-6, abs=1e-8)
    assert value == pytest.approx(system.cost.value(system.kinematics(q, mode), t), rel=1e-14)


def test_prediction_policies():
    source = LinearMotion([1.0, 2.0], [0.5, -1.0])
    frozen = predicted_source(source, 2.0, "frozen")
    moving = predicted_source(source, 2.0, "constant_velocity")
    np.testing.assert_allclose(frozen.at(5.0), [2.0, 0.0])
    np.testing.assert_allclose(moving.at(5.0), source.at(5.0))


def test_singular_configuration_has_infinite_cost_and_no_gradient(train_model):
    from dataclasses import replace

    kinematics = replace(
        evaluate_mode(train_model, np.array(TRAIN_START), train_space().mode(1), True), det=0.0
    )
    cost = InverseDeterminantCost(1.0)
    assert cost.value(kinematics, 0.0) == np.inf
    with pytest.raises(
        SingularConfigurationError,
        match=r"singular configuration in mode 1 .*det\(A~\^T A~\) = 0.000e\+00",
    ):
        cost.value_and_gradient(kinematics, 0.0)


def test_cost_parameter_validation(train_model):
    from hybridkit import ExpressionCost

    system = train_system(train_model)
    function = system.cost.terms[0].function
    with pytest.raises(
        DimensionError, match=r"parameters of 'train-obstacle' has shape \(3,\), expected \(2,\)"
    ):
        ExpressionCost(function, LinearMotion([0, 0, 0], [0, 0, 0]))
    with pytest.raises(ParameterError, match="weight must be >= 0, got -1"):
        InverseDeterminantCost(-1)
    with pytest.raises(ParameterError, match="needs dA~/dq"):
        InverseDeterminantCost(1.0).value_and_gradient(
            evaluate_mode(train_model, np.array(TRAIN_START), train_space().mode(1)), 0.0
        )
