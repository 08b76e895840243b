"""Eq. (5)'s residual: a constraint row with no actuated coordinate (a tractor's own rear
axle) makes exact tracking impossible where the reference turns; the run records
``|B~ u - A~ v|`` and says so once, and the system names the row."""

from __future__ import annotations

import dataclasses
import math
import warnings

import numpy as np
import pytest
import sympy as sp
from models import memory_cache

import hybridkit as hk
from hybridkit.backend import closed_loop
from hybridkit.errors import TrackingResidualWarning

AXLE = 0.1  # the tractor's rear axle behind its reference point [m]


@pytest.fixture(scope="module")
def tractor_model():
    """A tractor whose own rear axle may not slip, pulling three trailers on hitches."""
    x, y, theta = sp.symbols("x y theta")
    beta = sp.symbols("beta_1:4")
    model = hk.KinematicModel("tractor-with-axle", w=(x, y, theta), phi=beta)
    heading = theta
    model.add_no_slip_constraint(
        "tractor axle",
        (x - AXLE * sp.cos(theta), y - AXLE * sp.sin(theta)),
        (-sp.sin(theta), sp.cos(theta)),
    )
    hitch = sp.Matrix([x, y])
    for i, angle in enumerate(beta):
        heading = heading + angle
        back = sp.Matrix([sp.cos(heading), sp.sin(heading)])
        axle = hitch - 0.2 * back
        model.add_no_slip_constraint(
            f"trailer {i + 1}", tuple(axle), (-sp.sin(heading), sp.cos(heading))
        )
        hitch = axle - 0.05 * back
    return model.compile(memory_cache())


def tractor_system(model, turn_rate):
    space = hk.ModeSpace(4, min_active=4)
    reference = hk.LinearReference([0.0, 0.0, 0.0], [-0.01, 0.0, turn_rate])
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        system = hk.HybridSystem(
            model,
            space,
            hk.ModeGraph.complete(space, []),
            hk.PseudoInverseController(1.0, 0.0),
            hk.ZeroCost(),
            reference,
        )
    return system, caught


def run(system):
    q0 = np.array([0.002, 0.0, 0.0, 0.4, -0.5, 0.6])  # an error along the axle only
    mode = system.modes.mode(1)
    settings = hk.SimulationSettings(2.0, 0.1, 1.0)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        result = hk.simulate(system, hk.FixedScheduler(mode), q0, mode, settings)
    return result, [w for w in caught if w.category is TrackingResidualWarning]


def least_squares_miss(system, q, t):
    """``min_u |B~ u - A~ v|``, from numpy's least squares (independent of eq. (5))."""
    A, B = system.model.constraint_matrices(system.model.check_q(q))
    v = system.controller.tracking_velocity(
        q[:3], system.reference.value(t), system.reference.rate(t)
    )
    u = np.linalg.lstsq(B, A @ v, rcond=None)[0]
    return float(np.linalg.norm(B @ u - A @ v)), abs(float(A[0] @ v))


def test_the_system_names_the_row_no_joint_moves(tractor_model):
    system, caught = tractor_system(tractor_model, 0.0)
    assert system.unactuated_rows == ("tractor axle",)
    assert len(caught) == 1
    assert caught[0].category is TrackingResidualWarning
    assert "['tractor axle']" in str(caught[0].message)


def test_straight_reversing_is_exact_and_silent(tractor_model):
    system, _ = tractor_system(tractor_model, 0.0)
    result, reported = run(system)
    assert reported == []
    assert result.channels["tracking_residual"].max() < 1e-9
    errors = system.tracking_errors(result.times, result.w)
    assert errors[-1] == pytest.approx(math.exp(-2.0) * errors[0], rel=1e-3)  # eq. (7)


def test_turning_while_reversing_misses_by_the_least_squares_residual(tractor_model):
    system, _ = tractor_system(tractor_model, 0.05)
    result, reported = run(system)
    residuals = result.channels["tracking_residual"]
    for j, t in enumerate(result.times):
        miss, axle_row = least_squares_miss(system, result.q[j], float(t))
        assert residuals[j] == pytest.approx(miss, rel=1e-6, abs=1e-12)
        assert residuals[j] <= axle_row + 1e-12  # at most the unactuated row's own demand
    assert residuals.min() > 1e-4  # 0.1 m x 0.05 rad/s, give or take the feedback
    assert len(reported) == 1  # said once per run, naming the mode and the time
    message = str(reported[0].message)
    assert "cannot track w_d exactly in mode 1" in message
    assert "at t = 0 s" in message
    errors = system.tracking_errors(result.times, result.w)
    assert errors[-1] > 10 * math.exp(-2.0) * errors[0]  # eq. (7) no longer holds


def test_a_compiled_sample_records_the_residual_and_slip_numpy_does(tractor_model):
    # with a row no joint moves, |B~ u - A~ v| and the plant's slip max |A~ w' - B~ u|
    # are not zero: the compiled sample against the numpy evaluation
    system, _ = tractor_system(tractor_model, 0.05)
    assert hk.runs_compiled(system), system.backend_report().reason
    loop = closed_loop(system)
    reference = dataclasses.replace(system, backend="numpy")
    mode = system.modes.mode(1)
    rng = np.random.default_rng(4)
    for _ in range(50):
        q = np.concatenate([rng.normal(0.0, 0.05, 3), rng.uniform(-0.8, 0.8, 3)])
        t = float(rng.uniform(0.0, 10.0))
        expected = reference.evaluate(q, t, mode)
        recorded, slip = loop.sample(q, t, mode)
        A, B = expected.kinematics.A_tilde, expected.kinematics.B_tilde
        rows = A @ expected.w_rate - B @ expected.control.u
        assert expected.control.residual > 1e-5
        assert np.abs(rows).max() > 1e-7
        assert recorded.residual == pytest.approx(expected.control.residual, rel=1e-9)
        assert slip == pytest.approx(np.abs(rows).max(), rel=1e-7)
        np.testing.assert_allclose(recorded.u, expected.control.u, rtol=1e-9, atol=1e-12)
        assert recorded.sigma_min == pytest.approx(expected.kinematics.sigma_min, rel=1e-9)
        assert recorded.det == pytest.approx(expected.kinematics.det, rel=1e-9)
