r"""The minimiser of eq. (13), found with far less work than the exhaustive search.

Same answer as
[`ExhaustiveScheduler`][hybridkit.scheduling.exhaustive.ExhaustiveScheduler], by two
means:

1. **Lattice pruning at** $t_k$. Guards that declare ``shrinks_with_rows`` can only lose
   margin when rows are removed: the eq. (10) margin depends on $c(t_k) \cap c(t_{k-1})$
   and the support polygon of a subset lies inside that of the set; $\det(\tilde
   A^T\tilde A)$ of a subset is at most that of the set (the Gram matrix loses positive
   semi-definite terms). Candidates are visited largest first; once a set fails such a
   guard, every candidate whose rows (for eq. (10), whose common rows) are a subset of
   it is rejected without being evaluated.
2. **Batched prediction.** The survivors are predicted together
   ([`hybridkit.backend.predict_batch`][hybridkit.backend.predict_batch]): one numpy
   evaluation of ``A``, ``B``, ``dA/dq``, the cost gradient and eq. (5) per RK4 stage
   for all of them; a candidate leaves the batch at its first violated flow guard.

When the predictions run compiled ([`hybridkit.kernels`][hybridkit.kernels]), step 1
keeps only the switch guards (evaluated for all candidates at once): a compiled
candidate that fails a flow guard at sample 0 costs a microsecond, less than screening
it in Python.

The chosen mode and the feasible candidates' costs are those of the exhaustive search.
A rejected candidate may cite another failed guard than the exhaustive search would
(an inherited one is checked first), and an inherited margin is an upper bound on the
candidate's own.

With ``cost_is_nonnegative=True`` (valid when $V \ge 0$, as eq. (9) is) and more than
``bound_after`` survivors, the search also bounds: it predicts an incumbent first (the
current mode if it survived), then drops a candidate as soon as its partial integral
exceeds the incumbent's. Dropped candidates are listed in ``Decision.bounded``; they
have no cost.

Every cost and flow guard has the batched methods (``value_and_gradient_batch``,
``margin_batch``): the base classes supply them as loops over the scalar ones, and
hybridkit's own override them with vectorised forms.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np

from hybridkit.backend import predict_batch, runs_compiled
from hybridkit.guards.base import GuardViolation, SwitchGuard
from hybridkit.kinematics.mode import evaluate_mode
from hybridkit.modes.graph import Transition
from hybridkit.modes.space import Mode
from hybridkit.prediction.outcome import Prediction
from hybridkit.prediction.settings import PredictionSettings
from hybridkit.scheduling.decision import (
    Decision,
    DecisionContext,
    first_switch_violation,
    least_cost_decision,
    switch_violations,
)
from hybridkit.system import HybridSystem


def _bits(mode: Mode) -> int:
    return sum(1 << row for row in mode.active)


def _subset(small: int, large: int) -> bool:
    return small & ~large == 0


@dataclass(frozen=True)
class PrunedExactScheduler:
    """Eq. (13) by lattice pruning and batched prediction (see the module docstring).

    Args:
        settings: Horizon, step and parameter-prediction policy.
        cost_is_nonnegative: Allow branch and bound (only valid for ``V >= 0``).
        bound_after: Bound only above this many survivors: predicting the incumbent
            alone first costs as many sequential RK4 stages as the whole batch.
        keep_current: As for
            [`ExhaustiveScheduler`][hybridkit.scheduling.exhaustive.ExhaustiveScheduler].
    """

    settings: PredictionSettings
    cost_is_nonnegative: bool = False
    bound_after: int = 24
    keep_current: bool = True

    def decide(
        self, system: HybridSystem, context: DecisionContext, rng: np.random.Generator
    ) -> Decision:
        """The feasible successor of least predicted cost."""
        return self.decide_among(system, context, system.graph.successors(context.current))

    def decide_among(
        self,
        system: HybridSystem,
        context: DecisionContext,
        candidates: tuple[Mode, ...],
        known: Decision | None = None,
    ) -> Decision:
        """The feasible mode of least predicted cost among ``candidates``.

        Each candidate must be an allowed switch from ``context.current`` in the graph.
        ``known`` is an earlier decision of this same instant and state over some of
        them (a local search's earlier descent): its costs, rejections and bounded
        candidates are kept, only the others are screened and predicted (bounded, with
        ``cost_is_nonnegative``, by the least cost known: a candidate whose partial
        integral passes a complete one cannot be the least), and the decision's
        ``elapsed_s`` counts both.
        """
        started = time.perf_counter() - (known.elapsed_s if known is not None else 0.0)
        seen = set(known.candidates) if known is not None else set()
        rejections: dict[Mode, GuardViolation] = dict(known.rejections) if known is not None else {}
        costs: dict[Mode, float] = dict(known.costs) if known is not None else {}
        bounded = known.bounded if known is not None else ()
        fresh = tuple(m for m in candidates if m not in seen)
        survivors = self._screen(system, context, fresh, rejections)
        if costs and self.cost_is_nonnegative:
            predictions = self._predict(system, context, survivors, min(costs.values()))
        elif self.cost_is_nonnegative and len(survivors) > self.bound_after:
            incumbent = context.current if context.current in survivors else survivors[0]
            first = self._predict(system, context, [incumbent], math.inf)
            bound = first[0].integral if first[0].feasible else math.inf
            others = [m for m in survivors if m != incumbent]
            predictions = first + self._predict(system, context, others, bound)
        else:
            predictions = self._predict(system, context, survivors, math.inf)
        costs.update({p.mode: p.integral for p in predictions if p.feasible})
        rejections.update({p.mode: p.violation for p in predictions if p.violation is not None})
        bounded += tuple(p.mode for p in predictions if p.bounded)
        return least_cost_decision(
            system, context, candidates, costs, rejections, started, bounded, self.keep_current
        )

    def _predict(
        self, system: HybridSystem, context: DecisionContext, modes: list[Mode], bound: float
    ) -> tuple[Prediction, ...]:
        if not modes:
            return ()
        return predict_batch(
            system, context.q, context.t, modes, self.settings, bound, source=context.current
        )

    def _screen(
        self,
        system: HybridSystem,
        context: DecisionContext,
        candidates: tuple[Mode, ...],
        rejections: dict[Mode, GuardViolation],
    ) -> list[Mode]:
        """Switch guards and flow guards at t_k, with lattice pruning.

        With transitions that take time, a candidate still runs in the source's rows at
        t_k, so only the switch guards are screened; its prediction checks the flow
        guards from sample 0.
        """
        if runs_compiled(system):
            # a compiled prediction that fails at sample 0 costs a microsecond: screening
            # the flow guards first, in Python, would cost more than it saves
            rejections.update(switch_violations(system, context, candidates))
            return [candidate for candidate in candidates if candidate not in rejections]
        instant = system.transitions.is_instant(system.modes.n_rows)
        current = _bits(context.current)
        failed_common: list[tuple[int, SwitchGuard, GuardViolation]] = []
        failed_rows: list[tuple[int, GuardViolation]] = []
        survivors: list[Mode] = []
        for candidate in sorted(candidates, key=lambda m: (-len(m.active), m.number)):
            rows = _bits(candidate)
            guards = system.graph.guard(Transition(context.current, candidate))
            inherited = next(
                (
                    v
                    for common, guard, v in failed_common
                    if guard in guards and _subset(rows & current, common)
                ),
                None,
            ) or next((v for failed, v in failed_rows if _subset(rows, failed)), None)
            if inherited is not None:
                rejections[candidate] = GuardViolation(
                    inherited.guard, inherited.margin, context.t, f"pruned: {inherited.where}"
                )
                continue
            violation = first_switch_violation(system, context, candidate)
            if violation is not None:
                rejections[candidate] = violation
                guard = next(g for g in guards if g.name == violation.guard)
                if guard.shrinks_with_rows:
                    failed_common.append((rows & current, guard, violation))
                continue
            if not instant:  # at t_k the candidate still runs in the source's rows
                survivors.append(candidate)
                continue
            kinematics = evaluate_mode(system.model, context.q, candidate)
            for flow_guard in system.flow_guards:
                margin = flow_guard.margin(kinematics, context.t)
                if not margin >= 0.0:
                    violation = GuardViolation(
                        flow_guard.name, margin, context.t, f"prediction of {candidate}, sample 0"
                    )
                    if flow_guard.shrinks_with_rows:
                        failed_rows.append((rows, violation))
                    break
            if violation is not None:
                rejections[candidate] = violation
                continue
            survivors.append(candidate)
        return survivors
