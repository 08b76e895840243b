r"""The finite-horizon mode search of eq. (13), by full enumeration.

.. math::

    \sigma_k = \arg\min_\sigma \int_{t_k}^{t_{k+1}} V(\hat q)\,dt
    \quad\text{subject to eqs. (10), (11), (12)}

Each successor of the current mode in the mode graph is checked against its switch
guards (eq. (10)) at :math:`t_k`, then predicted (:func:`hybridkit.prediction.predict`)
with the flow guards (eqs. (11), (12)) checked along the prediction. The feasible
candidate with the least integral wins; ties go to the lower mode number.

When no candidate is feasible the current mode is kept if its own guards hold at
:math:`t_k` (its switch guards for staying, and its flow guards at the current state),
and the decision is marked ``fallback``; otherwise
:class:`~hybridkit.errors.NoFeasibleModeError` lists each candidate's violated guard.
This one-candidate-at-a-time search is the reference implementation.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from hybridkit.closed_loop import ClosedLoop
from hybridkit.errors import NoFeasibleModeError
from hybridkit.guards import FlowGuard, GuardViolation
from hybridkit.mode_graph import SwitchGraph
from hybridkit.modes import Mode
from hybridkit.prediction import PredictionSettings, predict
from hybridkit.scheduling.decision import (
    Decision,
    DecisionContext,
    first_flow_violation,
    first_switch_violation,
    switch_margins,
)


@dataclass(frozen=True)
class ExhaustiveScheduler:
    """Eq. (13) solved by predicting every allowed successor.

    Args:
        loop: The closed loop whose cost is minimised.
        graph: The allowed switches and their switch guards.
        settings: Horizon, step and parameter-prediction policy.
        flow_guards: Guards checked along each prediction.
    """

    loop: ClosedLoop
    graph: SwitchGraph
    settings: PredictionSettings
    flow_guards: Sequence[FlowGuard] = ()

    def decide(self, context: DecisionContext, rng: np.random.Generator) -> Decision:
        """The feasible successor of least predicted cost (see the module docstring)."""
        started = time.perf_counter()
        candidates = self.graph.successors(context.current)
        costs: dict[Mode, float] = {}
        rejections: dict[Mode, GuardViolation] = {}
        for candidate in candidates:
            violation = first_switch_violation(self.graph, context, candidate)
            if violation is None:
                prediction = predict(
                    self.loop, context.q, context.t, candidate, self.settings, self.flow_guards
                )
                violation = prediction.violation
                if violation is None:
                    costs[candidate] = prediction.integral
            if violation is not None:
                rejections[candidate] = violation
        if costs:
            return cheapest_decision(self.graph, context, candidates, costs, rejections, started)
        return fallback_decision(
            self.loop, self.graph, self.flow_guards, context, candidates, rejections, started
        )


def cheapest_decision(
    graph: SwitchGraph,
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
        switch_margins(graph, context, chosen),
        bounded,
    )


def fallback_decision(
    loop: ClosedLoop,
    graph: SwitchGraph,
    flow_guards: Sequence[FlowGuard],
    context: DecisionContext,
    candidates: tuple[Mode, ...],
    rejections: dict[Mode, GuardViolation],
    started: float,
) -> Decision:
    """Keep the current mode if its own guards hold now, else raise NoFeasibleModeError."""
    current = context.current
    own = first_switch_violation(graph, context, current) or first_flow_violation(
        loop, flow_guards, context, current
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
        switch_margins(graph, context, current),
    )
