"""Eq. (5) and its closed system, eqs. (6)-(8)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from models import TRAIN_START, train_space, train_system

from hybridkit import DampedPseudoInverseController, Mode, PseudoInverseController, evaluate_mode
from hybridkit.errors import DimensionError, ParameterError, SingularConfigurationError
from hybridkit.system import plant_rate

vectors = st.lists(st.floats(-1, 1), min_size=3, max_size=3).map(np.array)
joint_offsets = st.lists(st.floats(-0.3, 0.3), min_size=4, max_size=4).map(np.array)


@settings(max_examples=40, deadline=None)
@given(
    joint_offsets,
    vectors,
    vectors,
    st.lists(st.floats(-5, 5), min_size=4, max_size=4).map(np.array),
)
def test_closed_loop_is_eq_7_in_every_full_rank_mode(train_model, offsets, error, w_d_rate, eta):
    q = np.array(TRAIN_START) + np.concatenate([[0, 0, 0], offsets])
    w = q[:3]
    w_d = w - error
    K = np.array([[1.5, 0.2, 0.0], [0.0, 0.8, 0.1], [0.0, 0.0, 2.0]])
    controller = PseudoInverseController(K, k_n=-0.3)
    for mode in train_space():
        kinematics = evaluate_mode(train_model, q, mode)
        if kinematics.sigma_min < 1e-3:
            continue
        step = controller.compute(kinematics, w, w_d, w_d_rate, eta)
        w_rate = plant_rate(kinematics, step.u)
        residual = (w_rate - w_d_rate) + K @ (w - w_d)
        assert np.max(np.abs(residual)) <= 1e-8


@settings(max_examples=40, deadline=None)
@given(joint_offsets)
def test_null_space_projector_annihilates_b(train_model, offsets):
    q = np.array(TRAIN_START) + np.concatenate([[0, 0, 0], offsets])
    controller = PseudoInverseController(1.0, -0.1)
    for mode in train_space():
        B = evaluate_mode(train_model, q, mode).B_tilde
        projector = controller.null_space_projector(B)
        assert np.max(np.abs(B @ projector)) <= 1e-12
        eigenvalues = np.linalg.eigvalsh((projector + projector.T) / 2)
        assert eigenvalues.min() >= -1e-12  # I - B^+ B >= 0 (eq. (8), [30])


def test_null_space_term_decreases_v(train_model):
    """Eq. (8): with the task term zero, V decreases along u for k_n < 0."""
    system = train_system(train_model, k_n=-0.05)
    mode = train_space().mode(2)  # three grounded axles: a one-dimensional null space
    q = np.array(TRAIN_START)
    t = 0.0
    # w = w_d and w_d' = 0 make the first term of eq. (5) vanish
    system = dataclasses.replace(system, reference=type(system.reference)(q[:3], [0, 0, 0]))
    evaluation = system.evaluate(q, t, mode)
    assert np.max(np.abs(evaluation.control.tracking)) <= 1e-15
    assert np.linalg.norm(evaluation.control.u) > 1e-6
    h = 1e-4
    before = system.evaluate(q - h * evaluation.q_rate, t, mode).cost
    after = system.evaluate(q + h * evaluation.q_rate, t, mode).cost
    v_dot = (after - before) / (2 * h)
    predicted = float(evaluation.eta @ evaluation.control.u)  # eta^T (I - B^+B) k_n eta
    assert v_dot < 0
    assert v_dot == pytest.approx(predicted, rel=1e-4)


def test_singular_configuration_is_refused_with_mode_and_determinant(train_model):
    q = np.zeros(7)  # every axle parallel: the singular configuration
    mode = train_space().mode(1)
    kinematics = evaluate_mode(train_model, q, mode)
    controller = PseudoInverseController(1.0, -0.1)
    with pytest.raises(SingularConfigurationError) as raised:
        controller.compute(kinematics, q[:3], q[:3], np.zeros(3), np.zeros(4))
    assert raised.value.mode == mode
    assert abs(raised.value.determinant) < 1e-20
    assert str(raised.value).startswith(
        "singular configuration in mode 1 (axles on ground 0,1,2,3): det(A~^T A~) = "
    )


def test_damped_controller_must_be_chosen_and_stays_bounded(train_model):
    q = np.zeros(7)
    kinematics = evaluate_mode(train_model, q, train_space().mode(1))
    damped = DampedPseudoInverseController(1.0, -0.1, damping=0.05)
    step = damped.compute(kinematics, q[:3], q[:3] - 0.1, np.array([0.01, 0, 0]), np.ones(4))
    assert np.all(np.isfinite(step.u))
    assert step.det == pytest.approx(0.0, abs=1e-20)
    # away from singularities the damped inverse tends to the pseudo-inverse
    q = np.array(TRAIN_START)
    kinematics = evaluate_mode(train_model, q, train_space().mode(1))
    plain = PseudoInverseController(1.0, -0.1).compute(
        kinematics, q[:3], q[:3], np.zeros(3), np.ones(4)
    )
    light = DampedPseudoInverseController(1.0, -0.1, damping=1e-7).compute(
        kinematics, q[:3], q[:3], np.zeros(3), np.ones(4)
    )
    np.testing.assert_allclose(light.u, plain.u, atol=1e-9)


def test_gain_validation():
    with pytest.raises(ParameterError, match=r"K must be > 0, got -1.0"):
        PseudoInverseController(-1.0, -0.1)
    with pytest.raises(ParameterError, match="eigenvalues with positive real parts"):
        PseudoInverseController(np.diag([1.0, -1.0, 1.0]), -0.1)
    with pytest.raises(
        DimensionError, match=r"K has shape \(2, 3\), expected a scalar or a square matrix"
    ):
        PseudoInverseController(np.ones((2, 3)), -0.1)
    with pytest.raises(ParameterError, match="damping must be > 0"):
        DampedPseudoInverseController(1.0, -0.1, damping=0.0)


def test_error_transition_is_matrix_exponential():
    K = np.array([[1.0, 0.5, 0.0], [0.0, 2.0, 0.0], [0.0, 0.0, 3.0]])
    transition = PseudoInverseController(K, -0.1).error_transition(0.7)
    # closed form for this upper-triangular K: e^{-0.7}, e^{-1.4}, off-diagonal by Sylvester
    expected_offdiagonal = 0.5 * (
        np.exp(-1.4) - np.exp(-0.7)
    )  # beta (e^alpha - e^delta) / (alpha - delta)
    assert transition[0, 0] == pytest.approx(np.exp(-0.7))
    assert transition[1, 1] == pytest.approx(np.exp(-1.4))
    assert transition[0, 1] == pytest.approx(expected_offdiagonal)
    assert float(PseudoInverseController(2.0, -0.1).error_transition(0.5)) == pytest.approx(
        np.exp(-1.0)
    )


def test_mode_with_too_few_rows_is_singular(train_model):
    q = np.array(TRAIN_START)
    kinematics = evaluate_mode(train_model, q, Mode(99, frozenset({0, 1}), "two"))
    with pytest.raises(SingularConfigurationError):
        PseudoInverseController(1.0, -0.1).compute(
            kinematics, q[:3], q[:3], np.zeros(3), np.zeros(4)
        )
