r"""Predicting one candidate mode over the horizon of eq. (13).

Over :math:`[t_k, t_k + \Delta T]` the controlled coordinates follow the closed-form
solution of eq. (7), :math:`\hat w(t) = w_d(t) + e^{-K(t-t_k)}(w(t_k) - w_d(t_k))`, and
:math:`\hat\phi` is integrated from :math:`\dot{\hat\phi} = u_\sigma(\hat q, t)` of eq. (5)
with the classical fourth-order Runge-Kutta method on a fixed step (a fixed, predictable
cost per decision). The cost's time-varying parameters are predicted from :math:`t_k`
(frozen by default, as in the paper). At every sample the flow guards are checked
(eqs. (11), (12)); the integral of :math:`V` (trapezoidal rule) is the objective of
eq. (13).

A prediction stops early at the first violated flow guard, or as soon as its partial
integral exceeds ``cost_bound`` (valid as a bound for non-negative costs).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from hybridkit.closed_loop import ClosedLoop
from hybridkit.errors import SingularConfigurationError
from hybridkit.guards import FlowGuard, GuardViolation
from hybridkit.modes import Mode
from hybridkit.parameter_sources import PredictionPolicy, check_policy
from hybridkit.validation import FloatArray, positive_float


@dataclass(frozen=True)
class PredictionSettings:
    """How a candidate is predicted.

    Args:
        horizon: Length of the prediction, the paper's switching period ``Delta T`` [s].
        step: Integration step [s]; rounded down so that it divides the horizon.
        policy: How time-varying cost parameters are predicted (``"frozen"`` or
            ``"constant_velocity"``).
    """

    horizon: float
    step: float = 0.1
    policy: PredictionPolicy = "frozen"

    def __post_init__(self) -> None:
        positive_float("horizon", self.horizon)
        positive_float("step", self.step)
        check_policy(self.policy)

    @property
    def steps(self) -> int:
        """Number of integration steps over the horizon."""
        return max(1, math.ceil(self.horizon / self.step - 1e-9))


@dataclass(frozen=True)
class Prediction:
    """The predicted trajectory of one candidate mode.

    Attributes:
        mode: The candidate.
        times: Sample times reached, shape ``(J,)``.
        q: Predicted configurations, shape ``(J, n_q)``.
        costs: ``V`` at each sample.
        integral: The trapezoidal integral of ``V`` over the samples reached.
        violation: The first violated flow guard, or None.
        completed: Whether the whole horizon was predicted.
    """

    mode: Mode
    times: FloatArray
    q: FloatArray
    costs: FloatArray
    integral: float
    violation: GuardViolation | None
    completed: bool

    @property
    def feasible(self) -> bool:
        """Completed with no violated guard."""
        return self.completed and self.violation is None


def closed_form_w(loop: ClosedLoop, q0: FloatArray, t0: float) -> Callable[[float], FloatArray]:
    """Eq. (7) solved: ``w^(t) = w_d(t) + exp(-K (t - t0)) (w(t0) - w_d(t0))``."""
    n_w = loop.model.n_w
    error0 = q0[:n_w] - loop.reference.value(t0)

    def w_hat(t: float) -> FloatArray:
        decay = loop.controller.error_transition(t - t0)
        result: FloatArray = loop.reference.value(t) + (
            decay * error0 if decay.ndim == 0 else decay @ error0
        )
        return result

    return w_hat


def predict(
    loop: ClosedLoop,
    q0: FloatArray,
    t0: float,
    mode: Mode,
    settings: PredictionSettings,
    flow_guards: Sequence[FlowGuard] = (),
    cost_bound: float = math.inf,
) -> Prediction:
    """Predict ``mode`` from ``(q0, t0)`` over ``settings.horizon`` (see the module doc)."""
    cost = loop.cost.predicted(t0, settings.policy)
    steps = settings.steps
    h = settings.horizon / steps
    w_hat = closed_form_w(loop, q0, t0)

    def phi_rate(t: float, phi: FloatArray) -> FloatArray:
        q = np.concatenate([w_hat(t), phi])
        return loop.evaluate(q, t, mode, cost).control.u

    phi = q0[loop.model.n_w :].copy()
    times: list[float] = []
    states: list[FloatArray] = []
    costs: list[float] = []
    integral = 0.0
    for j in range(steps + 1):
        t = t0 + j * h
        q = np.concatenate([w_hat(t), phi])
        kinematics = loop.kinematics(q, mode, cost)
        times.append(t)
        states.append(q)
        for guard in flow_guards:
            margin = guard.margin(kinematics, t)
            if not margin >= 0.0:
                violation = GuardViolation(
                    guard.name, margin, t, f"prediction of {mode}, sample {j}"
                )
                return _result(mode, times, states, costs, integral, violation, False)
        try:
            evaluation = loop.control(kinematics, t, cost)
        except SingularConfigurationError as error:
            violation = GuardViolation(
                "singular configuration", error.determinant, t, f"prediction of {mode}, sample {j}"
            )
            return _result(mode, times, states, costs, integral, violation, False)
        costs.append(evaluation.cost)
        if j > 0:
            integral += 0.5 * h * (costs[-2] + costs[-1])
            if integral > cost_bound:
                return _result(mode, times, states, costs, integral, None, False)
        if j == steps:
            break
        try:
            k1 = evaluation.control.u
            k2 = phi_rate(t + h / 2, phi + h / 2 * k1)
            k3 = phi_rate(t + h / 2, phi + h / 2 * k2)
            k4 = phi_rate(t + h, phi + h * k3)
        except SingularConfigurationError as error:
            violation = GuardViolation(
                "singular configuration", error.determinant, t, f"prediction of {mode}, step {j}"
            )
            return _result(mode, times, states, costs, integral, violation, False)
        phi = phi + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return _result(mode, times, states, costs, integral, None, True)


def _result(
    mode: Mode,
    times: list[float],
    states: list[FloatArray],
    costs: list[float],
    integral: float,
    violation: GuardViolation | None,
    completed: bool,
) -> Prediction:
    return Prediction(
        mode,
        np.asarray(times),
        np.asarray(states),
        np.asarray(costs),
        integral,
        violation,
        completed,
    )
