"""The closed loop of one mode: eq. (5) applied to the plant of eq. (3).

:class:`ClosedLoop` binds a compiled model, a controller, a cost and a reference. For a
configuration, time and mode it gives the input ``u`` of eq. (5) and the plant's
response ``w'`` from ``A~ w' = B~ u`` (eq. (3)), which the simulator integrates and the
mode search predicts.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hybridkit.costs import Cost
from hybridkit.kinematics import ModeKinematics, evaluate_mode
from hybridkit.modes import Mode
from hybridkit.pseudo_inverse import ControlStep, PseudoInverseController
from hybridkit.reference import Reference
from hybridkit.symbolic.compiled_model import CompiledModel
from hybridkit.validation import FloatArray


@dataclass(frozen=True)
class LoopEvaluation:
    """Everything one evaluation of the closed loop computes.

    Attributes:
        kinematics: ``A~``, ``B~`` and the singularity measures.
        control: The terms of eq. (5).
        cost: ``V`` at this configuration and time.
        eta: ``(dV/dphi)^T``.
        w_rate: ``w'`` of the plant, the least-squares solution of ``A~ w' = B~ u``.
    """

    kinematics: ModeKinematics
    control: ControlStep
    cost: float
    eta: FloatArray
    w_rate: FloatArray

    @property
    def q_rate(self) -> FloatArray:
        """``q' = (w', u)``."""
        return np.concatenate([self.w_rate, self.control.u])


@dataclass(frozen=True)
class ClosedLoop:
    """A model under eq. (5) control, tracking ``reference`` while decreasing ``cost``."""

    model: CompiledModel
    controller: PseudoInverseController
    cost: Cost
    reference: Reference

    def kinematics(self, q: FloatArray, mode: Mode, cost: Cost | None = None) -> ModeKinematics:
        """Eq. (2) at ``q``, with ``dA~/dq`` when the cost needs it."""
        needs = (cost or self.cost).needs_derivative
        return evaluate_mode(self.model, q, mode, with_derivative=needs)

    def control(
        self, kinematics: ModeKinematics, t: float, cost: Cost | None = None
    ) -> LoopEvaluation:
        """Eq. (5) and the plant's ``w'`` for already evaluated kinematics."""
        value, gradient = (cost or self.cost).value_and_gradient(kinematics, t)
        n_w = self.model.n_w
        eta = gradient[n_w:]
        q = kinematics.q
        step = self.controller.compute(
            kinematics, q[:n_w], self.reference.value(t), self.reference.rate(t), eta
        )
        w_rate = plant_rate(kinematics, step.u)
        return LoopEvaluation(kinematics, step, value, eta, w_rate)

    def evaluate(
        self, q: FloatArray, t: float, mode: Mode, cost: Cost | None = None
    ) -> LoopEvaluation:
        """:meth:`kinematics` then :meth:`control`."""
        return self.control(self.kinematics(q, mode, cost), t, cost)


def plant_rate(kinematics: ModeKinematics, u: FloatArray) -> FloatArray:
    """``w'`` from ``A~ w' = B~ u`` (eq. (3)), in the least-squares sense."""
    A = kinematics.A_tilde
    right = kinematics.B_tilde @ u
    if kinematics.sigma_min > 0.0:
        result: FloatArray = np.linalg.solve(A.T @ A, A.T @ right)
        return result
    solution: FloatArray = np.linalg.lstsq(A, right, rcond=None)[0]
    return solution
