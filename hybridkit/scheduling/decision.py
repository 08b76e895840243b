"""What every mode scheduler is given and what it returns, and the helpers they share.

A scheduler picks $\\sigma_k$ at the switching instant $t_k$ of eq. (3) for a
[`HybridSystem`][hybridkit.system.HybridSystem], from the state, the time and the
current and previous modes, and reports a
[`Decision`][hybridkit.scheduling.decision.Decision]: the candidates it looked at, the
predicted cost of each one it ranked, the guard that rejected each one it did not, and
how long it took.
"""

from __future__ import annotations

import time
from collections import Counter
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Protocol, runtime_checkable

import numpy as np

from hybridkit.backend import switch_margin_batch
from hybridkit.control.reference import Reference
from hybridkit.errors import NoFeasibleModeError
from hybridkit.guards.base import GuardViolation, SwitchGuard
from hybridkit.kinematics.mode import evaluate_mode
from hybridkit.modes.graph import Transition
from hybridkit.modes.space import Mode
from hybridkit.system import HybridSystem
from hybridkit.validation import FloatArray


@dataclass(frozen=True)
class DecisionContext:
    """The inputs of a decision at $t_k$.

    Attributes:
        q: The configuration at $t_k$.
        t: The switching instant $t_k$ [s].
        current: The mode in force just before $t_k$ ($\\sigma_{k-1}$).
        previous: The mode before that ($\\sigma_{k-2}$; the current one at start).
        step: The index ``k`` of the switching instant.
    """

    q: FloatArray
    t: float
    current: Mode
    previous: Mode
    step: int = 0


@dataclass(frozen=True)
class Decision:
    """The outcome of one decision.

    Attributes:
        time: The switching instant [s].
        current: The mode before the decision.
        chosen: The mode in force from now on.
        candidates: The modes considered.
        costs: The objective of each feasible candidate (eq. (13) for the optimal search).
        rejections: The guard that rejected each infeasible candidate.
        chosen_cost: The objective of ``chosen``; NaN where the scheduler minimises none.
        elapsed_s: Wall time the decision took [s] (the one non-deterministic field).
        fallback: True when no candidate was feasible and the current mode was kept.
        switch_margins: Margin of each switch guard on the chosen switch.
        bounded: Candidates dropped by branch and bound (their partial cost already
            exceeded a complete one), or not needed by a planner (ranked after the pair
            it chose, or outside its lookahead's beam): neither costed nor rejected.
        late: True when a decision computed ahead of time was not ready at its instant
            and the current mode was kept
            ([`hybridkit.scheduling.ahead`][hybridkit.scheduling.ahead]).
        reference: The desired trajectory of the next interval where the scheduler plans
            the head's motion with the mode
            ([`hybridkit.scheduling.planned`][hybridkit.scheduling.planned]); None keeps
            the one in force.
        path_speed: The path's clock rate ``reference`` follows: 1, the path as given,
            where the scheduler plans no motion.
        lateral_rate: How fast ``reference`` moves off the path over the interval (0,
            where the scheduler plans no motion).
        complete: True when the path's end is reached: the loop ends the run here, as a
            complete run.
    """

    time: float
    current: Mode
    chosen: Mode
    candidates: tuple[Mode, ...]
    costs: Mapping[Mode, float] = field(default_factory=dict)
    rejections: Mapping[Mode, GuardViolation] = field(default_factory=dict)
    chosen_cost: float = float("nan")
    elapsed_s: float = 0.0
    fallback: bool = False
    switch_margins: Mapping[str, float] = field(default_factory=dict)
    bounded: tuple[Mode, ...] = ()
    late: bool = False
    reference: Reference | None = None
    path_speed: float = 1.0
    lateral_rate: float = 0.0
    complete: bool = False

    @property
    def rejected_by(self) -> dict[str, int]:
        """How many candidates each guard rejected."""
        return dict(Counter(v.guard for v in self.rejections.values()))


@runtime_checkable
class ModeScheduler(Protocol):
    """Chooses the mode for the next switching interval of a system."""

    def decide(
        self, system: HybridSystem, context: DecisionContext, rng: np.random.Generator
    ) -> Decision:
        """The decision at ``context.t``; ``rng`` is the run's seeded generator."""
        ...


def predicting_systems(system: HybridSystem, scheduler: object) -> tuple[HybridSystem, ...]:
    """``system`` and, for a scheduler that predicts with a system of its own (a
    planner's ``planning_system``: the system with the planner's guards), that one too:
    the systems whose kernels a run of ``scheduler`` needs."""
    planning = getattr(scheduler, "planning_system", None)
    return (system, planning(system)) if callable(planning) else (system,)


def first_switch_violation(
    system: HybridSystem, context: DecisionContext, target: Mode
) -> GuardViolation | None:
    """The first switch guard of ``current -> target`` that fails, or None."""
    for guard in system.graph.guard(Transition(context.current, target)):
        margin = guard.margin(context.q, context.t, context.current, target)
        if not margin >= 0.0:
            return GuardViolation(
                guard.name, margin, context.t, f"switch {context.current.number} -> {target.number}"
            )
    return None


def switch_violations(
    system: HybridSystem, context: DecisionContext, targets: tuple[Mode, ...]
) -> dict[Mode, GuardViolation]:
    """[`first_switch_violation`][hybridkit.scheduling.decision.first_switch_violation]
    of every target, each guard evaluated once for all the targets it guards
    ([`switch_margin_batch`][hybridkit.backend.switch_margin_batch]: compiled where the system
    runs compiled and the guard has a compiled form, else its
    [`margin_batch`][hybridkit.guards.base.SwitchGuard.margin_batch])."""
    current = context.current
    guards_of = system.graph.guards_from(current, targets)
    keys: dict[int, tuple[int, ...]] = {}  # by tuple object: graphs share one per guards
    groups: dict[tuple[int, ...], list[int]] = {}  # the targets of each tuple of guards
    for index, guards in enumerate(guards_of):  # most graphs put one tuple on every switch
        key = keys.get(id(guards))
        if key is None:
            key = keys[id(guards)] = tuple(id(g) for g in guards)
        groups.setdefault(key, []).append(index)
    guarded: dict[int, tuple[SwitchGuard, list[int]]] = {}  # each guard and its targets
    for indices in groups.values():
        for guard in {id(g): g for g in guards_of[indices[0]]}.values():
            guarded.setdefault(id(guard), (guard, []))[1].extend(indices)
    margins: dict[int, FloatArray] = {}  # by guard: a margin for each target it guards
    for guard_key, (guard, indices) in guarded.items():
        margins[guard_key] = np.full(len(targets), np.nan)
        margins[guard_key][indices] = switch_margin_batch(
            system, guard, context.q, context.t, current, tuple(targets[i] for i in indices)
        )
    found: list[tuple[int, GuardViolation]] = []
    for indices in groups.values():
        guards = guards_of[indices[0]]
        if not guards:
            continue
        values = np.stack([margins[id(g)][indices] for g in guards])  # (guards, targets)
        failed = ~(values >= 0.0)
        columns = np.flatnonzero(failed.any(axis=0))
        firsts = failed[:, columns].argmax(axis=0)  # the first failing guard of each
        failing = values[firsts, columns].tolist()
        for column, first, margin in zip(columns.tolist(), firsts.tolist(), failing, strict=True):
            index = indices[column]
            where = f"switch {current.number} -> {targets[index].number}"
            found.append((index, GuardViolation(guards[first].name, margin, context.t, where)))
    found.sort(key=lambda pair: pair[0])
    return {targets[index]: violation for index, violation in found}


def first_flow_violation(
    system: HybridSystem, context: DecisionContext, mode: Mode
) -> GuardViolation | None:
    """The first flow guard of ``mode`` that fails at the decision instant itself, or None."""
    if not system.flow_guards:
        return None
    kinematics = evaluate_mode(system.model, context.q, mode)  # guards need no dA/dq
    for guard in system.flow_guards:
        margin = guard.margin(kinematics, context.t)
        if not margin >= 0.0:
            return GuardViolation(guard.name, margin, context.t, f"{mode} at t = {context.t:.6g} s")
    return None


def switch_margins(
    system: HybridSystem, context: DecisionContext, target: Mode
) -> dict[str, float]:
    """Every switch guard's margin on ``current -> target``, as a decision screens it
    ([`switch_margin_batch`][hybridkit.backend.switch_margin_batch]: compiled where the
    system runs compiled, 0.4 ms -> 20 us for eq. (10) at n = 20)."""
    q, t, current = context.q, context.t, context.current
    return {
        guard.name: float(switch_margin_batch(system, guard, q, t, current, (target,))[0])
        for guard in system.graph.guard(Transition(current, target))
    }


def cheapest_decision(
    system: HybridSystem,
    context: DecisionContext,
    candidates: tuple[Mode, ...],
    costs: dict[Mode, float],
    rejections: dict[Mode, GuardViolation],
    started: float,
    bounded: tuple[Mode, ...] = (),
) -> Decision:
    """The decision for the least-cost candidate (ties to the lower mode number)."""
    chosen = min(costs, key=lambda m: (costs[m], m.number))
    return Decision(
        context.t,
        context.current,
        chosen,
        candidates,
        costs,
        rejections,
        costs[chosen],
        time.perf_counter() - started,
        False,
        switch_margins(system, context, chosen),
        bounded,
    )


def fallback_decision(
    system: HybridSystem,
    context: DecisionContext,
    candidates: tuple[Mode, ...],
    rejections: dict[Mode, GuardViolation],
    started: float,
) -> Decision:
    """Keep the current mode if its own guards hold now, else raise NoFeasibleModeError."""
    current = context.current
    own = first_switch_violation(system, context, current) or first_flow_violation(
        system, context, current
    )
    if own is not None:
        raise NoFeasibleModeError(context.t, current, rejections)
    return Decision(
        context.t,
        current,
        current,
        candidates,
        {},
        rejections,
        float("nan"),
        time.perf_counter() - started,
        True,
        switch_margins(system, context, current),
    )


def least_cost_decision(
    system: HybridSystem,
    context: DecisionContext,
    candidates: tuple[Mode, ...],
    costs: dict[Mode, float],
    rejections: dict[Mode, GuardViolation],
    started: float,
    bounded: tuple[Mode, ...] = (),
    keep_current: bool = True,
) -> Decision:
    """[`cheapest_decision`][hybridkit.scheduling.decision.cheapest_decision] when some
    candidate is feasible, else
    [`fallback_decision`][hybridkit.scheduling.decision.fallback_decision]
    (``keep_current``) or [`NoFeasibleModeError`][hybridkit.errors.NoFeasibleModeError]
    at once."""
    if costs:
        return cheapest_decision(system, context, candidates, costs, rejections, started, bounded)
    if not keep_current:
        raise NoFeasibleModeError(
            context.t, context.current, rejections, "is not kept: the scheduler stops instead"
        )
    return fallback_decision(system, context, candidates, rejections, started)
