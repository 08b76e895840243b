"""What a compiled prediction computes: the compiled forms of a system's parts, laid out.

[`kernel_plan`][hybridkit.kernels.plan.kernel_plan] asks every part of a
[`HybridSystem`][hybridkit.system.HybridSystem] (and of the cost predicted for one
decision) for its compiled form ([`hybridkit.compiled`][hybridkit.compiled]) and lays
them out as a [`KernelPlan`][hybridkit.kernels.plan.KernelPlan]: its *structure* (which
kernels, in which order, reading which slice of the constants and parameters), which
decides the generated glue, and its *constants* (weights, ``c_s``, limits, model data),
passed at run time, so one compiled module serves every scene of the same structure. A
user's own term with a compiled form is planned exactly like the library's.
"""

from __future__ import annotations

import weakref
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from hybridkit.compiled.forms import (
    CompiledController,
    CompiledTerm,
    NoCompiledForm,
    ParameterValues,
)
from hybridkit.costs.base import Cost, compiled_terms_of
from hybridkit.errors import ParameterError
from hybridkit.guards.base import FlowGuard, compiled_form_of
from hybridkit.system import HybridSystem
from hybridkit.validation import FloatArray


@dataclass(frozen=True)
class PlannedTerm:
    """One compiled term in the plan: its form and where its inputs start.

    Attributes:
        form: The term's compiled form.
        offset: Where its constants start in ``KernelPlan.constants``.
        parameter_offset: Where an expression's parameters start in the parameter vector.
    """

    form: CompiledTerm
    offset: int
    parameter_offset: int = 0

    @property
    def size(self) -> int:
        """How many constants it reads."""
        return int(self.form.constants.size)

    @property
    def parameter_count(self) -> int:
        """How many parameters it reads (an expression's, or a guard kernel's)."""
        if self.form.expression is None:
            return int(self.form.parameter_count)
        return int(self.form.expression.n_parameters)

    @property
    def signature(self) -> str:
        """What the generated glue depends on (not the constants' values)."""
        form = self.form
        what = form.name if form.expression is None else f"expression:{form.expression.key}"
        needs = ("s" if form.needs_support else "") + ("b" if form.needs_bodies else "")
        if form.expression is None and form.parameter_count:
            needs += f"p{form.parameter_count}"
        return f"{what}@{self.offset}+{self.size}/{self.parameter_offset}{needs}"


@dataclass(frozen=True)
class KernelPlan:
    """The compiled forms and constants of one system's prediction.

    Attributes:
        costs: The cost terms, in order of summation.
        guards: The flow guards, in the system's order (the first failing is cited).
        controller: The controller's compiled form (eq. (5) and the singularity test).
        constants: Every term's constants, concatenated.
        parameter_sources: Each expression term's (and parameter-reading guard's)
            parameter source (None without), in order; their values are concatenated into
            the parameter vector.
        parameter_count: The length of the parameter vector.
        needs_derivative: Whether a cost term reads ``dA~/dq``.
        stops: The system's stop guards, in order, laid out like ``guards`` over their
            own ``stop_constants`` and stop parameter vector (from ``stop_sources``,
            ``stop_parameter_count`` long); None where one of them has no compiled form
            (then no flow is integrated in compiled code:
            [`hybridkit.kernels.flow`][hybridkit.kernels.flow]).
    """

    costs: tuple[PlannedTerm, ...]
    guards: tuple[PlannedTerm, ...]
    controller: CompiledController
    constants: FloatArray
    parameter_sources: tuple[ParameterValues | None, ...]
    parameter_count: int
    needs_derivative: bool
    stops: tuple[PlannedTerm, ...] | None = None
    stop_constants: FloatArray = field(default_factory=lambda: np.zeros(0))
    stop_sources: tuple[ParameterValues | None, ...] = ()
    stop_parameter_count: int = 0

    @property
    def k_n(self) -> float:
        """The null-space gain of eq. (5)."""
        return self.controller.k_n

    @property
    def rcond(self) -> float:
        """The controller's singularity threshold."""
        return self.controller.rcond

    def parameters_at(self, t: float, out: FloatArray | None = None) -> FloatArray:
        """The terms' parameters at ``t``, concatenated (into ``out``)."""
        result = np.zeros(self.parameter_count) if out is None else out
        offset = 0
        for source in self.parameter_sources:
            if source is not None:
                values = np.asarray(source.at(t), dtype=float)
                result[offset : offset + values.size] = values
                offset += values.size
        return result

    def cost_parameters(self) -> tuple[tuple[ParameterValues | None, ...], int]:
        """The cost terms' parameter sources and how many parameters they read: the
        first of ``parameter_sources`` and of the parameter vector (laid out before the
        flow guards')."""
        reading = [term for term in self.costs if reads_parameters(term.form)]
        count = sum(term.parameter_count for term in reading)
        return self.parameter_sources[: len(reading)], count

    def kernels(self) -> list[Callable[..., Any]]:
        """Every kernel function the plan calls (terms' and the controller's)."""
        planned = (*self.costs, *self.guards, *(self.stops or ()))
        terms = [t.form.kernel for t in planned if t.form.kernel is not None]
        return [*terms, self.controller.control, self.controller.singular]

    @property
    def structure(self) -> str:
        """A text naming everything the generated glue depends on."""
        costs = ",".join(term.signature for term in self.costs)
        guards = ",".join(term.signature for term in self.guards)
        stops = "-" if self.stops is None else ",".join(term.signature for term in self.stops)
        controller = f"{_name(self.controller.control)},{_name(self.controller.singular)}"
        return (
            f"costs[{costs}] guards[{guards}] stops[{stops}] controller[{controller}] "
            f"p{self.parameter_count} s{self.stop_parameter_count} d{self.needs_derivative:d}"
        )


def _name(function: Callable[..., Any]) -> str:
    return f"{function.__module__}.{function.__qualname__}"


def kernel_plan(
    system: HybridSystem, cost: Cost, guards: Sequence[FlowGuard] | None = None
) -> KernelPlan:
    """The plan of ``system`` predicting ``cost`` (the system's cost as predicted for
    one decision) with ``guards`` (its flow guards as predicted; the system's own if
    None). Call it where
    [`backend_report`][hybridkit.system.HybridSystem.backend_report] says numba.

    Raises:
        ParameterError: when a part has no compiled form after all (a predicted cost
            whose terms differ from the system's).
    """
    try:
        controller = system.compiled_controller()
        cost_forms = compiled_terms_of(cost)
        flow_guards = system.flow_guards if guards is None else guards
        guard_forms = [compiled_form_of(guard) for guard in flow_guards]
    except NoCompiledForm as missing:
        raise ParameterError(f"the system has no compiled form: {missing.reason}") from None
    terms = _Layout()
    costs = tuple(terms.planned(form) for form in cost_forms)
    planned_guards = tuple(terms.planned(form) for form in guard_forms)
    return KernelPlan(
        costs,
        planned_guards,
        controller,
        terms.constants(),
        tuple(terms.sources),
        terms.parameter_offset,
        cost.needs_derivative,
        *_stop_layout(system),
    )


_StopLayout = tuple[
    tuple[PlannedTerm, ...] | None, FloatArray, tuple[ParameterValues | None, ...], int
]
_STOP_LAYOUTS: dict[int, tuple[Callable[[], object], _StopLayout]] = {}


def _stop_layout(system: HybridSystem) -> _StopLayout:
    """``system``'s stop guards laid out (``KernelPlan.stops`` and the fields after it),
    once per system: every decision plans its prediction again, the stop guards never
    change (about 45 us a plan for the snake's four)."""
    key = id(system)
    known = _STOP_LAYOUTS.get(key)
    if known is not None and known[0]() is system:
        return known[1]
    stops = _Layout()
    try:
        forms = [compiled_form_of(guard) for guard in system.stop_guards]
        planned = tuple(stops.planned(form) for form in forms)
        layout: _StopLayout = (
            planned,
            stops.constants(),
            tuple(stops.sources),
            stops.parameter_offset,
        )
    except NoCompiledForm:  # the flow is then integrated in Python, every guard in numpy
        layout = (None, np.zeros(0), (), 0)
    _STOP_LAYOUTS[key] = (weakref.ref(system), layout)
    weakref.finalize(system, _STOP_LAYOUTS.pop, key, None)  # forgotten with the system
    return layout


def reads_parameters(form: CompiledTerm) -> bool:
    """Whether a term takes a slice of the plan's parameter vector and a place in its
    ``parameter_sources`` (an expression always, a kernel when it declares parameters)."""
    return form.expression is not None or bool(form.parameter_count)


class _Layout:
    """Terms laid out one after another over one constants vector and one parameter
    vector."""

    def __init__(self) -> None:
        self.parts: list[FloatArray] = []
        self.sources: list[ParameterValues | None] = []
        self.offset = self.parameter_offset = 0

    def planned(self, form: CompiledTerm) -> PlannedTerm:
        term = PlannedTerm(form, self.offset, self.parameter_offset)
        self.parts.append(form.constants)
        self.offset += term.size
        if reads_parameters(form):
            self.sources.append(form.parameters)
            self.parameter_offset += term.parameter_count
        return term

    def constants(self) -> FloatArray:
        return np.concatenate([np.zeros(0), *self.parts])
