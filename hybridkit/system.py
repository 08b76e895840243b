r"""The switched system of eq. (3) as one validated value:
[`HybridSystem`][hybridkit.system.HybridSystem].

A [`HybridSystem`][hybridkit.system.HybridSystem] holds everything that defines the
problem, so that algorithms (the schedulers of eq. (13),
[`simulate`][hybridkit.running.simulation.simulate], the real-time loop) take one value
instead of the same lists threaded through several calls:

- the compiled model of eq. (1) and the [`ModeSpace`][hybridkit.modes.space.ModeSpace]
  of eq. (2);
- the mode graph (the allowed switches, with the switch guards of eq. (10) on them);
- the flow guards of eqs. (11), (12), checked along every prediction of eq. (13);
- the stop guards, which end a run where their margin crosses zero (a collision);
- the controller of eq. (5), the cost $V$ and the reference $w_d$;
- how the controller takes a switch: the mode transitions it assumes (instant, the
  paper's assumption, unless a
  [`TransitionModel`][hybridkit.control.transitions.TransitionModel] says how long rows
  take to come on and go off) and the time over which it blends ``u``
  ([`hybridkit.control.switching`][hybridkit.control.switching]).

It also evaluates the closed loop of one mode: for a configuration, a time and a mode,
the input ``u`` of eq. (5) and the plant's response ``w'`` from ``A~ w' = B~ u``
([`plant_rate`][hybridkit.system.plant_rate], compiled as
[`plant_rate_kernel`][hybridkit.system.plant_rate_kernel]), and says which backend runs
its predictions and why
([`HybridSystem.backend_report`][hybridkit.system.HybridSystem.backend_report]).

Every problem with the parts is reported at once, by
[`SystemDefinitionError`][hybridkit.errors.SystemDefinitionError]; guard names must be
unique, since results record margins by name.
"""

from __future__ import annotations

import copy
import importlib.util
import warnings
from collections.abc import Sequence
from dataclasses import dataclass, field
from functools import cached_property
from typing import Literal

import numpy as np

from hybridkit.compiled.forms import CompiledController, NoCompiledForm, own_form
from hybridkit.compiled.linear_algebra import cholesky_solve
from hybridkit.compiled.marker import kernel
from hybridkit.control.pseudo_inverse import (
    CONTROLLER_METHODS,
    ControlStep,
    PseudoInverseController,
)
from hybridkit.control.reference import Reference
from hybridkit.control.transitions import InstantTransition, TransitionModel
from hybridkit.costs.base import Cost, compiled_terms_of
from hybridkit.errors import SystemDefinitionError, TrackingResidualWarning
from hybridkit.guards.base import FlowGuard, SwitchGuard, compiled_form_of
from hybridkit.kinematics.mode import ModeKinematics, evaluate_mode
from hybridkit.modes.graph import SwitchGraph
from hybridkit.modes.space import Mode, ModeSpace
from hybridkit.parameters import PredictionPolicy
from hybridkit.symbolic.compiled_model import CompiledModel
from hybridkit.validation import FloatArray, user_stacklevel

Backend = Literal["auto", "numba", "numpy"]
"""Where a system's predictions of eq. (13) and its closed loop run
(``HybridSystem.backend``)."""

BACKENDS: tuple[Backend, ...] = ("auto", "numba", "numpy")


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

    @property
    def recorded(self) -> LoopSample:
        """What a run records of this evaluation."""
        return LoopSample(
            self.kinematics.q,
            self.kinematics.mode,
            self.kinematics.det,
            self.kinematics.sigma_min,
            self.control.u,
            self.control.residual,
            self.cost,
        )


@dataclass(frozen=True)
class LoopSample:
    """What a run records of one evaluation of the closed loop, without its matrices
    ([`LoopEvaluation.recorded`][hybridkit.system.LoopEvaluation.recorded], or the
    compiled loop's
    [`sample`][hybridkit.kernels.closed_loop.CompiledClosedLoop.sample] in one kernel
    call).

    Attributes:
        q: The configuration.
        mode: The mode evaluated.
        det: ``det(A~^T A~)``.
        sigma_min: The smallest singular value of ``A~``.
        u: Eq. (5)'s input.
        residual: ``|B~ u - A~ v|``
            ([`ControlStep.residual`][hybridkit.control.pseudo_inverse.ControlStep]).
        cost: ``V``.
    """

    q: FloatArray
    mode: Mode
    det: float
    sigma_min: float
    u: FloatArray
    residual: float
    cost: float


def plant_rate(kinematics: ModeKinematics, u: FloatArray) -> FloatArray:
    """``w'`` from ``A~ w' = B~ u`` (eq. (3)), in the least-squares sense."""
    A = kinematics.A_tilde
    right = kinematics.B_tilde @ u
    if kinematics.sigma_min > 0.0:
        result: FloatArray = np.linalg.solve(A.T @ A, A.T @ right)
        return result
    solution: FloatArray = np.linalg.lstsq(A, right, rcond=None)[0]
    return solution


@kernel(allocates=False)
def plant_rate_kernel(
    At: FloatArray,
    Bt: FloatArray,
    count: int,
    u: FloatArray,
    L: FloatArray,
    factored: bool,
    column: FloatArray,
    q_rate: FloatArray,
) -> None:
    """[`plant_rate`][hybridkit.system.plant_rate] compiled: ``q_rate = (w', u)`` with
    ``w' = (A~^T A~)^{-1} A~^T B~ u`` through the Cholesky factor ``L`` of ``A~^T A~``;
    ``w'`` is NaN where ``L`` is not ``factored`` (the caller takes the numpy path
    there)."""
    n_w, n_phi = At.shape[1], Bt.shape[1]
    if factored:
        for c in range(n_w):
            total = 0.0
            for r in range(count):
                moved = 0.0
                for k in range(n_phi):
                    moved += Bt[r, k] * u[k]
                total += At[r, c] * moved
            column[c] = total
        cholesky_solve(L, n_w, column)
    for c in range(n_w):
        q_rate[c] = column[c] if factored else np.nan
    for k in range(n_phi):
        q_rate[n_w + k] = u[k]


@dataclass(frozen=True)
class BackendReport:
    """Which backend runs a system's predictions of eq. (13) and its closed loop, and why.

    Attributes:
        requested: The system's ``HybridSystem.backend``.
        backend: ``"numba"`` (compiled) or ``"numpy"``.
        reason: Why numpy runs (the part with no compiled form, numba missing, the
            backend asked); empty when compiled.
    """

    requested: Backend
    backend: Literal["numba", "numpy"]
    reason: str = ""

    def __str__(self) -> str:
        if self.backend == "numba":
            return f"numba (compiled; backend = {self.requested!r})"
        return f"numpy (backend = {self.requested!r}): {self.reason}"


@dataclass(frozen=True)
class HybridSystem:
    """A switched kinematic constraint system under eq. (5) control (see the module doc).

    Args:
        model: The compiled model of eq. (1).
        modes: The mode space; its rows are the model's constraint rows.
        graph: The allowed switches and their switch guards (eq. (10)).
        controller: The law of eq. (5).
        cost: The sub-task cost ``V`` (eq. (9) for the snake).
        reference: The desired trajectory ``w_d``.
        flow_guards: Checked along every prediction of eq. (13), in order (eqs. (11),
            (12)); their margins are recorded by name in every run.
        stop_guards: End a run where a margin crosses zero (a collision, a near-singular
            configuration).
        transitions: The mode transitions the controller and the predictions of eq. (13)
            assume: instant (the paper) by default; with a model whose rows take time,
                the controller is transition-aware
                ([`hybridkit.control.switching`][hybridkit.control.switching]).
        smoothing: Seconds over which ``u`` is blended across each change of the
            controller's rows; 0 (the paper) switches at once.
        backend: Where the predictions of eq. (13) and the control step run: ``"auto"``
            (compiled where every part has a compiled form, else numpy), ``"numba"``
            (compiled, or an error naming the part that has none) or ``"numpy"`` (the
            reference implementation);
            [`backend_report`][hybridkit.system.HybridSystem.backend_report] says which
            runs and why.

    Raises:
        SystemDefinitionError: listing every problem found.
    """

    model: CompiledModel
    modes: ModeSpace
    graph: SwitchGraph
    controller: PseudoInverseController
    cost: Cost
    reference: Reference
    flow_guards: tuple[FlowGuard, ...] = ()
    stop_guards: tuple[FlowGuard, ...] = ()
    transitions: TransitionModel = field(default_factory=InstantTransition)
    smoothing: float = 0.0
    backend: Backend = "auto"
    switch_guards: tuple[SwitchGuard, ...] = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "flow_guards", tuple(self.flow_guards))
        object.__setattr__(self, "stop_guards", tuple(self.stop_guards))
        switch_guards = getattr(self.graph, "switch_guards", None)
        if not callable(switch_guards):
            raise SystemDefinitionError(
                [f"graph is a {type(self.graph).__name__}, which is not a SwitchGraph"]
            )
        object.__setattr__(self, "switch_guards", tuple(switch_guards()))
        problems = self._problems()
        if problems:
            raise SystemDefinitionError(problems)
        unactuated = self.unactuated_rows
        if unactuated:
            warnings.warn(
                f"constraint row(s) {list(unactuated)} of model {self.model.name!r} have no "
                "actuated coordinate (their B row is zero at every configuration tried): in a "
                "mode with them, eq. (5) tracks w_d exactly only where A~ w'_d obeys them; "
                "runs record the miss as channel 'tracking_residual'",
                TrackingResidualWarning,
                stacklevel=user_stacklevel(),
            )

    @property
    def unactuated_rows(self) -> tuple[str, ...]:
        """The constraint rows whose ``B`` row is zero: no actuated coordinate moves them,
        so they constrain ``w'`` alone (a tractor's own rear axle). Found numerically, at
        three seeded random configurations."""
        rng = np.random.default_rng(0)
        zero = np.ones(self.model.n_constraints, dtype=bool)
        for _ in range(3):
            _, B = self.model.unchecked.matrices(rng.uniform(-1.0, 1.0, self.model.n_q))
            zero &= np.all(np.asarray(B) == 0.0, axis=1)
        return tuple(name for name, z in zip(self.model.constraint_names, zero, strict=True) if z)

    def _problems(self) -> list[str]:
        problems: list[str] = []
        if not isinstance(self.model, CompiledModel):
            return [f"model is a {type(self.model).__name__}, expected a CompiledModel"]
        if not isinstance(self.modes, ModeSpace):
            problems.append(f"modes is a {type(self.modes).__name__}, expected a ModeSpace")
        elif self.modes.n_rows != self.model.n_constraints:
            problems.append(
                f"the mode space has {self.modes.n_rows} rows but model {self.model.name!r} "
                f"has {self.model.n_constraints} constraint rows"
            )
        if not isinstance(self.controller, PseudoInverseController):
            problems.append(
                f"controller is a {type(self.controller).__name__}, expected a "
                "PseudoInverseController"
            )
        problems.extend(_family_problems("cost", [self.cost], Cost))
        if not isinstance(self.reference, Reference):
            problems.append(
                f"reference is a {type(self.reference).__name__}, which lacks value(t) and rate(t)"
            )
        else:
            shape = np.shape(self.reference.value(0.0))
            if shape != (self.model.n_w,):
                problems.append(
                    f"reference.value(0) has shape {shape}, expected ({self.model.n_w},) "
                    f"(one entry per controlled coordinate {list(self.model.w_names)})"
                )
        if not isinstance(self.transitions, TransitionModel):
            problems.append(
                f"transitions is a {type(self.transitions).__name__}, expected a "
                "hybridkit.TransitionModel (InstantTransition, FixedTransition ...)"
            )
        if not (
            isinstance(self.smoothing, (int, float))
            and not isinstance(self.smoothing, bool)
            and 0.0 <= self.smoothing < float("inf")
        ):
            problems.append(f"smoothing = {self.smoothing!r}, expected seconds >= 0")
        if self.backend not in BACKENDS:
            problems.append(f"backend = {self.backend!r}, expected one of {BACKENDS}")
        problems.extend(_family_problems("flow guard", self.flow_guards, FlowGuard))
        problems.extend(_family_problems("stop guard", self.stop_guards, FlowGuard))
        problems.extend(_family_problems("switch guard", self.switch_guards, SwitchGuard))
        names: dict[str, list[str]] = {}
        for kind, guards in (
            ("flow", self.flow_guards),
            ("stop", self.stop_guards),
            ("switch", self.switch_guards),
        ):
            for guard in guards:
                names.setdefault(str(getattr(guard, "name", None)), []).append(kind)
        for name, kinds in names.items():
            if len(kinds) > 1:
                problems.append(
                    f"guard name {name!r} is used by {len(kinds)} guards ({', '.join(kinds)}); "
                    "each guard needs its own name (results record margins by name)"
                )
        return problems

    def with_reference(self, reference: Reference) -> HybridSystem:
        """This system following ``reference`` instead: the same parts (and resolved
        backend, whose kernels take the reference as input), another ``w_d``. What a
        planner's interval runs
        ([`RetimedReference`][hybridkit.control.reference.RetimedReference]).

        Raises:
            SystemDefinitionError: for a reference without ``value(t)`` and ``rate(t)``
                or of another length than ``w``.
        """
        if reference is self.reference:
            return self
        problems = []
        if not isinstance(reference, Reference):
            problems.append(
                f"reference is a {type(reference).__name__}, which lacks value(t) and rate(t)"
            )
        else:
            shape = np.shape(reference.value(0.0))
            if shape != (self.model.n_w,):
                problems.append(
                    f"reference.value(0) has shape {shape}, expected ({self.model.n_w},)"
                )
        if problems:
            raise SystemDefinitionError(problems)
        other = copy.copy(self)  # validated parts, resolved backend: only w_d changes
        object.__setattr__(other, "reference", reference)
        return other

    def predicted(self, t_now: float, policy: PredictionPolicy) -> HybridSystem:
        """This system with its cost's and flow guards' time-varying parameters as
        ``policy`` predicts them from ``t_now`` on (an obstacle moved on at its velocity
        then): what a prediction of a *later* interval uses, so that it knows no more of
        the parameters than the decision at ``t_now`` does. The same parts otherwise (and
        resolved backend: a predicted part has the same compiled form)."""
        other = copy.copy(self)
        object.__setattr__(other, "cost", self.cost.predicted(t_now, policy))
        guards = tuple(guard.predicted(t_now, policy) for guard in self.flow_guards)
        object.__setattr__(other, "flow_guards", guards)
        return other

    def with_flow_guards(self, guards: Sequence[FlowGuard]) -> HybridSystem:
        """This system with ``guards`` checked after its own flow guards (a planner's
        predicted obstacle clearance): the same parts otherwise, its backend resolved
        again (a guard without a compiled form makes it numpy).

        Raises:
            SystemDefinitionError: for a guard that is no
                [`FlowGuard`][hybridkit.guards.base.FlowGuard], or whose name another
                guard of the system has.
        """
        added = tuple(guards)
        if not added:
            return self
        problems = _family_problems("flow guard", added, FlowGuard)
        taken = {
            str(getattr(g, "name", None))
            for g in (*self.flow_guards, *self.stop_guards, *self.switch_guards)
        }
        problems.extend(
            f"guard name {g.name!r} is already a guard of the system; each guard needs its own name"
            for g in added
            if str(getattr(g, "name", None)) in taken
        )
        if problems:
            raise SystemDefinitionError(problems)
        other = copy.copy(self)
        object.__setattr__(other, "flow_guards", (*self.flow_guards, *added))
        other.__dict__.pop("_backend_report", None)  # resolved again, with the new guards
        other.backend_report()  # now, so that copies of it share the answer
        return other

    def backend_report(self) -> BackendReport:
        """Which backend runs this system's predictions and closed loop, and why (resolved
        once per system: every part is asked for its compiled form)."""
        return self._backend_report

    @cached_property
    def _backend_report(self) -> BackendReport:
        def numpy(reason: str) -> BackendReport:
            return BackendReport(self.backend, "numpy", reason)

        if self.backend == "numpy":
            return numpy("the system's backend is numpy")
        if importlib.util.find_spec("numba") is None:
            return numpy("numba is not installed")
        if not self.model.kernel_source:
            return numpy(f"the model {self.model.name!r} was compiled without kernels")
        try:
            self.compiled_controller()
            compiled_terms_of(self.cost)
            for guard in self.flow_guards:
                compiled_form_of(guard)
        except NoCompiledForm as missing:
            return numpy(missing.reason)
        return BackendReport(self.backend, "numba")

    def compiled_controller(self) -> CompiledController:
        """The controller's compiled form, or
        [`NoCompiledForm`][hybridkit.compiled.forms.NoCompiledForm]."""
        form: CompiledController = own_form(
            self.controller, "compiled_form", CONTROLLER_METHODS, "controller"
        )
        return form

    @property
    def instant_switching(self) -> bool:
        """Whether the controller switches as the paper does: instant rows, no blend."""
        return self.smoothing == 0.0 and self.transitions.is_instant(self.modes.n_rows)

    def require_mode(self, mode: Mode, what: str = "mode") -> Mode:
        """``mode`` if it belongs to ``modes`` (not another system's), else an error."""
        return self.modes.require(mode, what)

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
        return LoopEvaluation(kinematics, step, value, eta, plant_rate(kinematics, step.u))

    def evaluate(
        self, q: FloatArray, t: float, mode: Mode, cost: Cost | None = None
    ) -> LoopEvaluation:
        """[`kinematics`][hybridkit.system.HybridSystem.kinematics] then
        [`control`][hybridkit.system.HybridSystem.control]."""
        return self.control(self.kinematics(q, mode, cost), t, cost)

    def tracking_errors(self, times: FloatArray, w: FloatArray) -> FloatArray:
        """``|w - w_d|`` at each time: the Euclidean norm, mixing units as ``w`` does."""
        desired = np.array([self.reference.value(float(t)) for t in times]).reshape(w.shape)
        result: FloatArray = np.linalg.norm(w - desired, axis=1)
        return result


def _family_problems(kind: str, members: Sequence[object], base: type) -> list[str]:
    """Why each of ``members`` is not a usable ``base`` (a cost, a guard ...)."""
    problems = []
    for index, member in enumerate(members):
        label = f"{kind} {index + 1} ({type(member).__name__})"
        if not isinstance(member, base):
            required = sorted(getattr(base, "__abstractmethods__", ()))
            missing = [m for m in required if not callable(getattr(member, m, None))]
            detail = f"; it lacks {', '.join(missing)}" if missing else ""
            problems.append(
                f"{label} is not a hybridkit.{base.__name__}: subclass it and define "
                f"{', '.join(required)}{detail}"
            )
        elif kind != "cost" and not isinstance(getattr(member, "name", None), str):
            problems.append(f"{label} has no name: give it a name string")
    return problems
