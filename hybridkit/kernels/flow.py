r"""The flow between switching instants integrated in compiled code, checked against
``solve_ivp``.

A run integrates the closed loop of eqs. (5) and (3) in one mode from one switching
instant to the next, with the system's stop guards as terminal events
([`hybridkit.running.simulation`][hybridkit.running.simulation]). ``solve_ivp`` does it
in Python: one call of the compiled right-hand side per stage, one call of each stop
guard's kernel per step, about 40 us of interpreter a stage. A
[`CompiledFlow`][hybridkit.kernels.flow.CompiledFlow] runs the same method (``RK45``,
scipy's Dormand-Prince tableau, first step, step-size control, dense output and event
location: [`hybridkit.kernels.flow_source`][hybridkit.kernels.flow_source]) in one call
of the glue per piece; ``solve_ivp`` stays the reference plant, and integrates every
piece this cannot.

It serves a system whose backend is numba, whose controller is a
[`PseudoInverseController`][hybridkit.control.pseudo_inverse.PseudoInverseController],
whose reference is a [`LinearReference`][hybridkit.control.reference.LinearReference],
whose every stop guard has a compiled form, and whose cost terms and stop guards read
parameters only from [`LinearMotion`][hybridkit.parameters.LinearMotion]s (a scripted
obstacle): what the kernel can evaluate at any instant. A measured obstacle, a planner's
retimed reference or a user's guard without a compiled form keep ``solve_ivp``
([`compiled_flow`][hybridkit.kernels.flow.compiled_flow] answers None).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from types import ModuleType

import numpy as np
from scipy.integrate import RK45

from hybridkit.compiled.forms import ParameterValues
from hybridkit.control.pseudo_inverse import PseudoInverseController
from hybridkit.control.reference import LinearReference
from hybridkit.kernels import numba_cache
from hybridkit.kernels.flow_source import FLOW_NOT_INTEGRATED, FLOW_STOPPED
from hybridkit.kernels.plan import KernelPlan, kernel_plan
from hybridkit.kernels.prediction import kernel_module
from hybridkit.kinematics.batch import row_masks
from hybridkit.modes.space import Mode
from hybridkit.parameters import LinearMotion
from hybridkit.system import HybridSystem
from hybridkit.validation import FloatArray

_TABLEAU = tuple(
    np.ascontiguousarray(np.asarray(table, dtype=float))
    for table in (RK45.A, RK45.B, RK45.C, RK45.E, RK45.P)
)
"""scipy's own Dormand-Prince coefficients (``A, B, C, E, P``), so both integrators run
one method."""


@dataclass(frozen=True)
class FlowPiece:
    """One piece integrated by the kernel.

    Attributes:
        states: The states at the sample times reached, ``(k, n_q)``.
        final: The state at the piece's end, or at the stop event.
        stop: The index of the stop guard whose margin fell through zero, or None.
        t_stop: The instant it did (NaN without a stop).
    """

    states: FloatArray
    final: FloatArray
    stop: int | None
    t_stop: float


def _linear(sources: Sequence[ParameterValues | None], count: int) -> FloatArray | None:
    """The rows ``start, velocity, t0`` of ``sources``' values, concatenated; None where
    one is not a [`LinearMotion`][hybridkit.parameters.LinearMotion]."""
    table = np.zeros((3, count))
    offset = 0
    for source in sources:
        if source is None:
            continue
        if not isinstance(source, LinearMotion):
            return None
        size = source.start.size
        table[0, offset : offset + size] = source.start
        table[1, offset : offset + size] = source.velocity
        table[2, offset : offset + size] = source.t0
        offset += size
    return table if offset == count else None


class CompiledFlow:
    """``system``'s flow in one mode, integrated by the glue's ``flow_rk45``; build it
    with [`compiled_flow`][hybridkit.kernels.flow.compiled_flow]."""

    def __init__(
        self,
        plan: KernelPlan,
        module: ModuleType,
        reference: FloatArray,
        gain: FloatArray,
        parameters: FloatArray,
        stop_parameters: FloatArray,
        n_constraints: int,
        n_phi: int,
    ) -> None:
        self.plan, self._module = plan, module
        self._reference, self._gain = reference, gain
        self._parameters, self._stop_parameters = parameters, stop_parameters
        self._rows = n_constraints
        self._n_q = reference.shape[1] + n_phi
        self._masks: dict[Mode, FloatArray] = {}

    def warm_up(self) -> None:
        """Load (and, on a cold cache, compile) the kernel now, on a piece of no length
        (answered at once as not integrated)."""
        self._run(np.zeros(self._n_q), 0.0, 0.0, np.zeros(0), np.zeros(self._rows), 1e-8, 1e-10)

    def is_cached(self) -> bool:
        """Whether numba's on-disk cache holds the kernel (loading it compiles nothing)."""
        return numba_cache.is_cached(self._module.flow_rk45)

    def integrate(
        self,
        q: FloatArray,
        t_start: float,
        t_end: float,
        sample_times: FloatArray,
        mode: Mode,
        rtol: float,
        atol: float,
    ) -> FlowPiece | None:
        """Integrate from ``(q, t_start)`` to ``t_end`` or the first stop event, with
        the states at ``sample_times`` (sorted, within the piece); None where the kernel
        cannot integrate this piece as ``solve_ivp`` would (the caller then uses it)."""
        mask = self._masks.get(mode)
        if mask is None:
            mask = self._masks[mode] = row_masks([mode], self._rows)[0]
        status, states, final, report = self._run(q, t_start, t_end, sample_times, mask, rtol, atol)
        if status == FLOW_NOT_INTEGRATED:
            return None
        reached = int(report[0])
        if status == FLOW_STOPPED:
            return FlowPiece(states[:reached], final, int(report[1]), float(report[2]))
        return FlowPiece(states[:reached], final, None, float("nan"))

    def _run(
        self,
        q: FloatArray,
        t_start: float,
        t_end: float,
        sample_times: FloatArray,
        mask: FloatArray,
        rtol: float,
        atol: float,
    ) -> tuple[int, FloatArray, FloatArray, FloatArray]:
        """The kernel's status, the states at the samples, the final state, its report."""
        y0 = np.ascontiguousarray(q, dtype=float)
        times = np.ascontiguousarray(sample_times, dtype=float)
        states = np.zeros((times.size, y0.size))
        final = np.zeros(y0.size)
        report = np.zeros(3)
        plan = self.plan
        status = self._module.flow_rk45(
            y0,
            float(t_start),
            float(t_end),
            times,
            mask,
            self._reference,
            self._gain,
            self._parameters,
            self._stop_parameters,
            plan.constants,
            plan.stop_constants,
            plan.k_n,
            plan.rcond,
            float(rtol),
            float(atol),
            *_TABLEAU,
            states,
            final,
            report,
        )
        return int(status), states, final, report


def compiled_flow(system: HybridSystem) -> CompiledFlow | None:
    """``system``'s [`CompiledFlow`][hybridkit.kernels.flow.CompiledFlow], or None where
    the kernel cannot evaluate its right-hand side or its stop guards at any instant
    (see the module doc); for a system whose backend report says numba."""
    controller, reference = system.controller, system.reference
    if not isinstance(controller, PseudoInverseController):
        return None
    if not isinstance(reference, LinearReference):
        return None
    # the closed loop's own plan, and so its module: the kernels the flow calls (eqs. (2),
    # (5), (9), the model's) are compiled once for both; the flow reads no flow guard
    plan = kernel_plan(system, system.cost)
    if plan.stops is None:
        return None
    parameters = _linear(*plan.cost_parameters())
    stop_parameters = _linear(plan.stop_sources, plan.stop_parameter_count)
    if parameters is None or stop_parameters is None:
        return None
    n_w = system.model.n_w
    gain = np.asarray(controller.K, dtype=float)
    gain = gain * np.eye(n_w) if gain.ndim == 0 else np.ascontiguousarray(gain)
    table = np.zeros((3, n_w))  # w_d(t) = start + velocity (t - 0)
    table[0], table[1] = reference.start, reference.velocity
    return CompiledFlow(
        plan,
        kernel_module(system, plan),
        table,
        gain,
        parameters,
        stop_parameters,
        system.model.n_constraints,
        system.model.n_phi,
    )
