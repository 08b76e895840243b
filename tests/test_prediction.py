"""Predictions of eq. (13): eq. (7) in closed form for w, RK4 for phi."""

from __future__ import annotations

import numpy as np
import pytest
from models import TRAIN_START, train_space, train_system
from scipy.integrate import solve_ivp

from hybridkit import DeterminantGuard, PredictionSettings, predict
from hybridkit.errors import ParameterError


def test_prediction_matches_an_accurate_integration_of_the_closed_loop(train_model):
    system = train_system(train_model)
    mode = train_space().mode(1)
    q0 = np.array(TRAIN_START) + np.array([0.02, -0.03, 0.05, 0, 0, 0, 0])
    settings = PredictionSettings(horizon=2.0, step=0.05)
    prediction = predict(system, q0, 0.0, mode, settings)
    assert prediction.feasible
    # independent reference: the full closed system q' = (w', u) by an adaptive integrator
    reference = solve_ivp(
        lambda t, q: system.evaluate(q, t, mode).q_rate,
        (0.0, 2.0),
        q0,
        rtol=1e-11,
        atol=1e-12,
        t_eval=prediction.times,
    )
    np.testing.assert_allclose(prediction.q, reference.y.T, atol=1e-7)
    # w follows eq. (7) exactly: e(t) = exp(-K t) e(0)
    error = prediction.q[:, :3] - np.array([system.reference.value(t) for t in prediction.times])
    np.testing.assert_allclose(error, np.exp(-prediction.times)[:, None] * error[0], atol=1e-14)
    # the objective is the trapezoidal integral of V over the samples
    values = [system.cost.value(system.kinematics(q, mode), 0.0) for q in prediction.q]
    assert prediction.integral == pytest.approx(np.trapezoid(values, prediction.times), rel=1e-12)


def test_prediction_freezes_the_obstacle_by_default(train_model):
    system = train_system(train_model, obstacle_velocity=(0.1, 0.0))
    mode = train_space().mode(1)
    q0 = np.array(TRAIN_START)
    frozen = predict(system, q0, 1.0, mode, PredictionSettings(1.0, 0.1))
    moving = predict(system, q0, 1.0, mode, PredictionSettings(1.0, 0.1, "constant_velocity"))
    frozen_cost = system.cost.predicted(1.0, "frozen")
    last = frozen.q[-1]
    assert frozen.costs[-1] == pytest.approx(
        frozen_cost.value(system.kinematics(last, mode), 2.0), rel=1e-12
    )
    assert moving.costs[-1] == pytest.approx(
        system.cost.value(system.kinematics(moving.q[-1], mode), 2.0), rel=1e-12
    )
    assert frozen.costs[-1] != pytest.approx(moving.costs[-1], rel=1e-6)


def test_prediction_stops_at_the_first_violated_flow_guard(train_model):
    system = train_system(train_model, flow_guards=[DeterminantGuard(0.05)])
    mode = train_space().mode(4)  # det about 0.041 at the start
    prediction = predict(system, np.array(TRAIN_START), 0.0, mode, PredictionSettings(2.0, 0.1))
    assert not prediction.feasible
    assert prediction.violation is not None
    assert prediction.violation.guard == "eq. (12) det(A~^T A~) > c_s"
    assert prediction.violation.time == 0.0
    assert prediction.violation.margin == pytest.approx(0.040777426 - 0.05, abs=1e-8)
    assert prediction.times.size == 1


def test_prediction_stops_once_the_bound_is_exceeded(train_model):
    system = train_system(train_model)
    mode = train_space().mode(1)
    full = predict(system, np.array(TRAIN_START), 0.0, mode, PredictionSettings(2.0, 0.1))
    cut = predict(
        system,
        np.array(TRAIN_START),
        0.0,
        mode,
        PredictionSettings(2.0, 0.1),
        bound=full.integral / 2,
    )
    assert not cut.completed
    assert cut.violation is None
    assert full.integral / 2 < cut.integral < full.integral


def test_settings_validation():
    with pytest.raises(ParameterError, match="horizon must be > 0, got 0"):
        PredictionSettings(0)
    with pytest.raises(ParameterError, match="prediction policy 'psychic' is unknown"):
        PredictionSettings(1.0, 0.1, "psychic")  # type: ignore[arg-type]
