"""Random switching (the paper's fig. 10 run): a seeded uniform draw among successors.

Candidates are the successors of the current mode in the mode graph whose switch
guards (eq. (10)) hold at :math:`t_k` and whose flow guards (eqs. (11), (12)) hold at
:math:`t_k` itself: the robot is statically supported and not singular at the switch,
but nothing is predicted. If no switch is allowed the current mode is kept (a
fallback).
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from hybridkit.closed_loop import ClosedLoop
from hybridkit.errors import ParameterError
from hybridkit.guards import FlowGuard, GuardViolation
from hybridkit.mode_graph import SwitchGraph
from hybridkit.modes import Mode
from hybridkit.scheduling.decision import (
    Decision,
    DecisionContext,
    first_flow_violation,
    first_switch_violation,
    switch_margins,
)


@dataclass(frozen=True)
class RandomScheduler:
    """Uniform choice among the allowed successors, drawn from the run's generator.

    Args:
        graph: The allowed switches and their switch guards.
        loop: Evaluates the candidates' kinematics for the flow guards (optional when
            there are none).
        flow_guards: Checked at the switching instant only.
    """

    graph: SwitchGraph
    loop: ClosedLoop | None = None
    flow_guards: Sequence[FlowGuard] = ()

    def decide(self, context: DecisionContext, rng: np.random.Generator) -> Decision:
        """A seeded random allowed successor of ``context.current``."""
        started = time.perf_counter()
        candidates = self.graph.successors(context.current)
        rejections: dict[Mode, GuardViolation] = {}
        allowed: list[Mode] = []
        for candidate in candidates:
            violation = first_switch_violation(self.graph, context, candidate)
            if violation is None and self.flow_guards:
                violation = first_flow_violation(self._loop(), self.flow_guards, context, candidate)
            if violation is None:
                allowed.append(candidate)
            else:
                rejections[candidate] = violation
        fallback = not allowed
        chosen = context.current if fallback else allowed[int(rng.integers(len(allowed)))]
        return Decision(
            context.t,
            context.current,
            chosen,
            candidates,
            rejections=rejections,
            elapsed_s=time.perf_counter() - started,
            fallback=fallback,
            switch_margins=switch_margins(self.graph, context, chosen),
        )

    def _loop(self) -> ClosedLoop:
        if self.loop is None:
            raise ParameterError("RandomScheduler needs a loop to check flow guards")
        return self.loop
