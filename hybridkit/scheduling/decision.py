"""What every mode scheduler is given and what it returns.

A scheduler picks :math:`\\sigma_k` at the switching instant :math:`t_k` of eq. (3) from
the state, the time and the current and previous modes, and reports a
:class:`Decision`: the candidates it looked at, which ones each guard rejected, the
cost it minimised and how long it took.
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Protocol, runtime_checkable

import numpy as np

from hybridkit.guards import FlowGuard, GuardViolation
from hybridkit.kinematics import evaluate_mode
from hybridkit.mode_graph import SwitchGraph, Transition
from hybridkit.modes import Mode
from hybridkit.validation import FloatArray

if TYPE_CHECKING:
    from hybridkit.closed_loop import ClosedLoop


@dataclass(frozen=True)
class DecisionContext:
    """The inputs of a decision at :math:`t_k`.

    Attributes:
        q: The configuration at :math:`t_k`.
        t: The switching instant :math:`t_k` [s].
        current: The mode in force just before :math:`t_k` (:math:`\\sigma_{k-1}`).
        previous: The mode before that (:math:`\\sigma_{k-2}`; the current one at start).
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
            exceeded a complete one): neither costed nor rejected.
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

    @property
    def rejected_by(self) -> dict[str, int]:
        """How many candidates each guard rejected."""
        return dict(Counter(v.guard for v in self.rejections.values()))


@runtime_checkable
class ModeScheduler(Protocol):
    """Chooses the mode for the next switching interval."""

    def decide(self, context: DecisionContext, rng: np.random.Generator) -> Decision:
        """The decision at ``context.t``; ``rng`` is the run's seeded generator."""
        ...


def first_switch_violation(
    graph: SwitchGraph, context: DecisionContext, target: Mode
) -> GuardViolation | None:
    """The first switch guard of ``current -> target`` that fails, or None."""
    for guard in graph.guard(Transition(context.current, target)):
        margin = guard.margin(context.q, context.t, context.current, target)
        if not margin >= 0.0:
            return GuardViolation(
                guard.name, margin, context.t, f"switch {context.current.number} -> {target.number}"
            )
    return None


def first_flow_violation(
    loop: ClosedLoop, flow_guards: Sequence[FlowGuard], context: DecisionContext, mode: Mode
) -> GuardViolation | None:
    """The first flow guard of ``mode`` that fails at the decision instant itself, or None."""
    if not flow_guards:
        return None
    kinematics = evaluate_mode(loop.model, context.q, mode)  # guards need no dA/dq
    for guard in flow_guards:
        margin = guard.margin(kinematics, context.t)
        if not margin >= 0.0:
            return GuardViolation(guard.name, margin, context.t, f"{mode} at t = {context.t:.6g} s")
    return None


def switch_margins(graph: SwitchGraph, context: DecisionContext, target: Mode) -> dict[str, float]:
    """Every switch guard's margin on ``current -> target``."""
    return {
        guard.name: guard.margin(context.q, context.t, context.current, target)
        for guard in graph.guard(Transition(context.current, target))
    }
