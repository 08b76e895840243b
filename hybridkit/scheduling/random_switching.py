"""Random switching (the paper's fig. 10 run): a seeded uniform draw among successors.

Candidates are the successors of the current mode in the system's mode graph whose
switch guards (eq. (10)) hold at $t_k$ and whose flow guards (eqs. (11), (12)) hold at
$t_k$ itself: the robot is statically supported and not singular at the switch, but
nothing is predicted. If no switch is allowed the current mode is kept (a fallback).
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from hybridkit.guards.base import GuardViolation
from hybridkit.modes.space import Mode
from hybridkit.scheduling.decision import (
    Decision,
    DecisionContext,
    first_flow_violation,
    first_switch_violation,
    switch_margins,
)
from hybridkit.system import HybridSystem


@dataclass(frozen=True)
class RandomScheduler:
    """Uniform choice among the allowed successors, drawn from the run's generator."""

    def decide(
        self, system: HybridSystem, context: DecisionContext, rng: np.random.Generator
    ) -> Decision:
        """A seeded random allowed successor of ``context.current``."""
        started = time.perf_counter()
        candidates = system.graph.successors(context.current)
        rejections: dict[Mode, GuardViolation] = {}
        allowed: list[Mode] = []
        for candidate in candidates:
            violation = first_switch_violation(system, context, candidate)
            if violation is None:
                violation = first_flow_violation(system, context, candidate)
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
            switch_margins=switch_margins(system, context, chosen),
        )
