"""What a compiled prediction computes: the system's cost terms and flow guards, by kind.

:func:`kernel_plan` reads a :class:`~hybridkit.system.HybridSystem` (and the cost
predicted for one decision) into a :class:`KernelPlan`: its *structure* (the kinds of
terms and guards, in order, and the compiled expressions they call), which decides the
generated code, and its *constants* (weights, ``c_s``, joint limits), which are passed
at run time, so one compiled module serves every scene of the same structure.

The kinds compiled are exactly the library's own classes (a subclass may change what
they compute, so it is not taken for them): costs :class:`~hybridkit.InverseDeterminantCost`,
:class:`~hybridkit.ExpressionCost`, :class:`~hybridkit.JointLimitBarrierCost`,
:class:`~hybridkit.ZeroCost` and sums of them; flow guards
:class:`~hybridkit.DeterminantGuard`, :class:`~hybridkit.SupportPolygonGuard`,
:class:`~hybridkit.JointLimitGuard` and :class:`~hybridkit.SelfCollisionGuard`; the
controller :class:`~hybridkit.PseudoInverseController`. Anything else makes
:func:`kernel_plan` return the reason instead, and the numpy path runs.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hybridkit.control.pseudo_inverse import PseudoInverseController
from hybridkit.costs.base import Cost
from hybridkit.costs.expression import ExpressionCost
from hybridkit.costs.inverse_determinant import InverseDeterminantCost
from hybridkit.costs.joint_barrier import JointLimitBarrierCost
from hybridkit.costs.parameters import ParameterSource
from hybridkit.costs.sum import SumCost
from hybridkit.costs.zero import ZeroCost
from hybridkit.guards.determinant import DeterminantGuard
from hybridkit.guards.joint_limits import JointLimitGuard
from hybridkit.guards.self_collision import SelfCollisionGuard
from hybridkit.guards.static_stability import SupportPolygonGuard
from hybridkit.symbolic.compiled_function import CompiledScalarFunction
from hybridkit.system import HybridSystem
from hybridkit.validation import FloatArray


@dataclass(frozen=True)
class Term:
    """One cost term or flow guard of the plan.

    Attributes:
        kind: ``"expression"``, ``"inverse_determinant"``, ``"joint_barrier"`` (costs);
            ``"determinant"``, ``"support_polygon"``, ``"joint_limits"``,
            ``"self_collision"`` (guards).
        offset: Where its constants start in :attr:`KernelPlan.constants`.
        parameter_offset: Where an expression's parameters start in the parameter vector.
        function: An expression term's compiled function, else None.
    """

    kind: str
    offset: int
    parameter_offset: int = 0
    function: CompiledScalarFunction | None = None

    @property
    def signature(self) -> str:
        """What the generated code depends on (not the constants' values)."""
        key = "" if self.function is None else f":{self.function.key}"
        return f"{self.kind}@{self.offset}/{self.parameter_offset}{key}"


@dataclass(frozen=True)
class KernelPlan:
    """The structure and constants of one system's compiled prediction.

    Attributes:
        costs: The cost terms, in order of summation.
        guards: The flow guards, in the system's order (the first failing is cited).
        constants: Every term's constants, concatenated.
        parameter_sources: Each expression term's parameter source (None without), in
            order; their values are concatenated into the parameter vector.
        parameter_count: The length of the parameter vector.
        needs_derivative: Whether a cost term reads ``dA~/dq``.
        k_n: The null-space gain of eq. (5).
        rcond: The controller's singularity threshold.
    """

    costs: tuple[Term, ...]
    guards: tuple[Term, ...]
    constants: FloatArray
    parameter_sources: tuple[ParameterSource | None, ...]
    parameter_count: int
    needs_derivative: bool
    k_n: float
    rcond: float

    def parameters_at(self, t: float, out: FloatArray | None = None) -> FloatArray:
        """The expression terms' parameters at ``t``, concatenated (into ``out``)."""
        result = np.zeros(self.parameter_count) if out is None else out
        offset = 0
        for source in self.parameter_sources:
            if source is not None:
                values = np.asarray(source.at(t), dtype=float)
                result[offset : offset + values.size] = values
                offset += values.size
        return result

    @property
    def structure(self) -> str:
        """A text naming everything the generated code depends on."""
        costs = ",".join(term.signature for term in self.costs)
        guards = ",".join(term.signature for term in self.guards)
        return f"costs[{costs}] guards[{guards}] p{self.parameter_count} d{self.needs_derivative:d}"


class _Builder:
    def __init__(self) -> None:
        self.constants: list[float] = []
        self.sources: list[ParameterSource | None] = []
        self.parameter_count = 0

    def add(self, values: FloatArray | list[float]) -> int:
        offset = len(self.constants)
        self.constants.extend(float(v) for v in np.ravel(values))
        return offset


def _cost_terms(cost: Cost, builder: _Builder) -> list[Term] | str:
    kind = type(cost)
    if kind is SumCost:
        terms: list[Term] = []
        for term in cost.terms:  # type: ignore[attr-defined]
            found = _cost_terms(term, builder)
            if isinstance(found, str):
                return found
            terms.extend(found)
        return terms
    if kind is ZeroCost:
        return []
    if kind is InverseDeterminantCost:
        return [Term("inverse_determinant", builder.add([cost.weight]))]  # type: ignore[attr-defined]
    if kind is JointLimitBarrierCost:
        limits = cost.limits  # type: ignore[attr-defined]
        values = [cost.weight, *limits.lower, *limits.upper]  # type: ignore[attr-defined]
        return [Term("joint_barrier", builder.add(values))]
    if kind is ExpressionCost:
        function = cost.function  # type: ignore[attr-defined]
        if not function.kernel_source:
            return f"the expression {function.name!r} was compiled without a kernel"
        offset = builder.add([cost.weight])  # type: ignore[attr-defined]
        term = Term("expression", offset, builder.parameter_count, function)
        builder.sources.append(cost.parameters)  # type: ignore[attr-defined]
        builder.parameter_count += function.n_parameters
        return [term]
    return f"the cost term {kind.__name__} has no compiled form"


def _guard_terms(system: HybridSystem, builder: _Builder) -> list[Term] | str:
    terms = []
    for guard in system.flow_guards:
        kind = type(guard)
        if kind is DeterminantGuard:
            terms.append(Term("determinant", builder.add([guard.c_s])))  # type: ignore[attr-defined]
        elif kind is SupportPolygonGuard:
            terms.append(Term("support_polygon", builder.add([])))
        elif kind is JointLimitGuard:
            values = [*guard.lower, *guard.upper]  # type: ignore[attr-defined]
            terms.append(Term("joint_limits", builder.add(values)))
        elif kind is SelfCollisionGuard:
            terms.append(Term("self_collision", builder.add([])))
        else:
            return f"the flow guard {kind.__name__} ({guard.name!r}) has no compiled form"
    return terms


def compiled_plan(system: HybridSystem, cost: Cost) -> KernelPlan | str:
    """:func:`kernel_plan`, after the system's backend and numba allow one at all: the
    one check every compiled entry point makes."""
    from hybridkit.kernels import numba_available

    if system.backend == "numpy":
        return "the system's backend is numpy"
    if not numba_available():
        return "numba is not installed"
    return kernel_plan(system, cost)


def kernel_plan(system: HybridSystem, cost: Cost) -> KernelPlan | str:
    """The plan of ``system`` predicting ``cost`` (the system's cost as predicted for one
    decision), or the reason why it cannot be compiled."""
    controller = system.controller
    if type(controller) is not PseudoInverseController:
        return f"the controller {type(controller).__name__} has no compiled form"
    if not system.model.kernel_source:
        return f"the model {system.model.name!r} was compiled without kernels"
    builder = _Builder()
    costs = _cost_terms(cost, builder)
    if isinstance(costs, str):
        return costs
    guards = _guard_terms(system, builder)
    if isinstance(guards, str):
        return guards
    return KernelPlan(
        tuple(costs),
        tuple(guards),
        np.array(builder.constants, dtype=float),
        tuple(builder.sources),
        builder.parameter_count,
        cost.needs_derivative,
        float(controller.k_n),
        float(controller.rcond),
    )
