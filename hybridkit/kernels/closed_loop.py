r"""The closed loop of eqs. (5) and (3) in compiled code: ``q' = (w', u)`` in one mode.

[`CompiledClosedLoop`][hybridkit.kernels.closed_loop.CompiledClosedLoop] is what an ODE
plant calls at every right-hand-side
evaluation: eq. (5) with the cost's exact gradient, then the plant's ``w'`` from $\tilde
    A \dot w = \tilde B u$ (least squares, as
    [`hybridkit.system.plant_rate`][hybridkit.system.plant_rate]), in one call of the
    generated module. Where ``A~`` is singular or not positive definite it answers None
    and the caller takes the numpy path, which raises the library's error for it.
"""

from __future__ import annotations

import numpy as np

from hybridkit.kernels.plan import KernelPlan, kernel_plan
from hybridkit.kernels.prediction import kernel_module
from hybridkit.kinematics.batch import row_masks
from hybridkit.modes.space import Mode
from hybridkit.system import HybridSystem
from hybridkit.validation import FloatArray


class CompiledClosedLoop:
    """``q'`` of ``system`` in compiled code; build it with
    [`of`][hybridkit.kernels.closed_loop.CompiledClosedLoop.of]."""

    def __init__(self, system: HybridSystem, plan: KernelPlan) -> None:
        self.system = system
        self.plan = plan
        self._module = kernel_module(system, plan)
        self._masks: dict[Mode, FloatArray] = {}
        self._parameters = np.zeros(plan.parameter_count)
        self._gradient = np.zeros(system.model.n_q)
        self._info = np.zeros(3)

    @classmethod
    def of(cls, system: HybridSystem) -> CompiledClosedLoop:
        """The compiled closed loop of ``system`` (whose backend report says numba)."""
        return cls(system, kernel_plan(system, system.cost))

    def q_rate(self, q: FloatArray, t: float, mode: Mode) -> FloatArray | None:
        """``(w', u)`` at ``(q, t)`` in ``mode``, or None where ``A~`` is singular."""
        result, _ = self.evaluate(q, t, mode)
        return result

    def evaluate(self, q: FloatArray, t: float, mode: Mode) -> tuple[FloatArray | None, float]:
        """``((w', u), V)``; ``(None, V)`` where ``A~`` is singular."""
        mask = self._masks.get(mode)
        if mask is None:
            mask = self._masks[mode] = row_masks([mode], self.system.model.n_constraints)[0]
        reference, n_w = self.system.reference, self.system.model.n_w
        v = self.system.controller.tracking_velocity(q[:n_w], reference.value(t), reference.rate(t))
        self.plan.parameters_at(t, self._parameters)
        q_rate = np.empty(self.system.model.n_q)
        value = self._module.closed_loop_rate(
            np.ascontiguousarray(q, dtype=float),  # one layout: the one warm_up compiled
            mask,
            v,
            self._parameters,
            self.plan.constants,
            self.plan.k_n,
            self.plan.rcond,
            q_rate,
            self._gradient,
            self._info,
        )
        if self._info[1] or not self._info[2]:
            return None, float(value)
        return q_rate, float(value)
