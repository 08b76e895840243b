r"""The finite-horizon mode search of eq. (13), by full enumeration: the reference.

$$
\sigma_k = \arg\min_\sigma \int_{t_k}^{t_{k+1}} V(\hat q)\,dt
\quad\text{subject to eqs. (10), (11), (12)}
$$

Each successor of the current mode in the system's mode graph is checked against its
switch guards (eq. (10)) at $t_k$; those that pass are all predicted, together
([`hybridkit.backend.predict_batch`][hybridkit.backend.predict_batch]: no pruning, no
bound), with the flow guards (eqs. (11), (12)) checked along each prediction. The
feasible candidate with the least integral wins; ties go to the lower mode number. It is
the reference of the pruned and local searches' logic; the batched prediction itself is
checked against single-mode evaluation and an adaptive integrator in the tests.

When no candidate is feasible the current mode is kept if its own guards hold at $t_k$
(its switch guards for staying, and its flow guards at the current state), and the
decision is marked ``fallback``; otherwise
[`NoFeasibleModeError`][hybridkit.errors.NoFeasibleModeError] lists each candidate's
violated guard.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from hybridkit.backend import predict_batch
from hybridkit.guards.base import GuardViolation
from hybridkit.modes.space import Mode
from hybridkit.prediction.settings import PredictionSettings
from hybridkit.scheduling.decision import (
    Decision,
    DecisionContext,
    least_cost_decision,
    switch_violations,
)
from hybridkit.system import HybridSystem


@dataclass(frozen=True)
class ExhaustiveScheduler:
    """Eq. (13) solved by predicting every allowed successor.

    Args:
        settings: Horizon, step and parameter-prediction policy.
        keep_current: When no candidate is feasible, keep the current mode while its own
            guards hold at ``t_k`` (True), or raise
            [`NoFeasibleModeError`][hybridkit.errors.NoFeasibleModeError] there (False:
            no mode admissible over the horizon ends the run).
    """

    settings: PredictionSettings
    keep_current: bool = True

    def decide(
        self, system: HybridSystem, context: DecisionContext, rng: np.random.Generator
    ) -> Decision:
        """The feasible successor of least predicted cost (see the module docstring)."""
        started = time.perf_counter()
        candidates = system.graph.successors(context.current)
        rejections: dict[Mode, GuardViolation] = switch_violations(system, context, candidates)
        allowed = [candidate for candidate in candidates if candidate not in rejections]
        predictions = (
            predict_batch(
                system, context.q, context.t, allowed, self.settings, source=context.current
            )
            if allowed
            else ()
        )
        costs = {p.mode: p.integral for p in predictions if p.feasible}
        rejections.update({p.mode: p.violation for p in predictions if p.violation is not None})
        return least_cost_decision(
            system, context, candidates, costs, rejections, started, (), self.keep_current
        )
