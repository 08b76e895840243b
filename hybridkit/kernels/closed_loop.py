r"""The closed loop of eqs. (5) and (3) in compiled code: ``q' = (w', u)`` in one mode.

[`CompiledClosedLoop`][hybridkit.kernels.closed_loop.CompiledClosedLoop] is what an ODE
plant calls at every right-hand-side
evaluation: eq. (5) with the cost's exact gradient, then the plant's ``w'`` from $\tilde
    A \dot w = \tilde B u$ (least squares, as
    [`hybridkit.system.plant_rate`][hybridkit.system.plant_rate]), in one call of the
    generated module; and what a run records of a sample
    ([`sample`][hybridkit.kernels.closed_loop.CompiledClosedLoop.sample]) in the same
    call. Where ``A~`` is singular or not positive definite it answers None and the
    caller takes the numpy path, which raises the library's error for it.
"""

from __future__ import annotations

import numpy as np

from hybridkit.kernels.plan import KernelPlan, kernel_plan
from hybridkit.kernels.prediction import kernel_module
from hybridkit.kinematics.batch import row_masks
from hybridkit.modes.space import Mode
from hybridkit.system import HybridSystem, LoopSample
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
        self._record = np.zeros(6)  # and sigma_min, eq. (5)'s residual, the slip
        self._last: tuple[float, Mode, bytes, float] | None = None  # (t, mode, q, det)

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
        return self._run(q, t, mode, self._info)

    def sample(self, q: FloatArray, t: float, mode: Mode) -> tuple[LoopSample, float] | None:
        """What a run records of the closed loop at ``(q, t)`` in ``mode`` (``det``,
        ``sigma_min``, ``u``, eq. (5)'s residual, ``V``) and the plant's slip, the
        largest ``|A~ w' - B~ u|`` of a row (NaN without rows), in one kernel call; None
        where ``A~`` is singular (the caller takes the numpy path)."""
        q_rate, value = self._run(q, t, mode, self._record)
        if q_rate is None:
            return None
        info, n_w = self._record, self.system.model.n_w
        recorded = LoopSample(
            q, mode, float(info[0]), float(info[3]), q_rate[n_w:], float(info[4]), value
        )
        return recorded, float(info[5])

    def det(self, q: FloatArray, t: float, mode: Mode) -> float:
        """$\\det(\\tilde A^T \\tilde A)$ at ``q`` in ``mode``: the last evaluation's
        where it was at this state (an ODE solver's events are evaluated at the state
        its step just evaluated the right-hand side at), else one evaluation's."""
        last, key = self._last, np.ascontiguousarray(q, dtype=float).tobytes()
        if last is not None and (last[0], last[1], last[2]) == (t, mode, key):
            return last[3]
        self._run(q, t, mode, self._info)
        return float(self._info[0])

    def _run(
        self, q: FloatArray, t: float, mode: Mode, info: FloatArray
    ) -> tuple[FloatArray | None, float]:
        """The kernel at ``(q, t)`` in ``mode``, writing ``info`` (3 entries, or 6 with a
        sample's record)."""
        q = np.ascontiguousarray(q, dtype=float)  # one layout: the one warm_up compiled
        mask = self._masks.get(mode)
        if mask is None:
            mask = self._masks[mode] = row_masks([mode], self.system.model.n_constraints)[0]
        reference, n_w = self.system.reference, self.system.model.n_w
        v = self.system.controller.tracking_velocity(q[:n_w], reference.value(t), reference.rate(t))
        self.plan.parameters_at(t, self._parameters)
        q_rate = np.empty(self.system.model.n_q)
        value = self._module.closed_loop_rate(
            q,
            mask,
            v,
            self._parameters,
            self.plan.constants,
            self.plan.k_n,
            self.plan.rcond,
            q_rate,
            self._gradient,
            info,
        )
        self._last = (t, mode, q.tobytes(), float(info[0]))
        if info[1] or not info[2]:
            return None, float(value)
        return q_rate, float(value)
