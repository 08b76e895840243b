r"""The minimiser of eq. (13), found with far less work than the exhaustive search.

Same answer as :class:`~hybridkit.scheduling.exhaustive.ExhaustiveScheduler`, by two
means:

1. **Lattice pruning at** :math:`t_k`. Guards that declare ``shrinks_with_rows`` can only
   lose margin when rows are removed: the eq. (10) margin depends on
   :math:`c(t_k) \cap c(t_{k-1})` and the support polygon of a subset lies inside that of
   the set; :math:`\det(\tilde A^T\tilde A)` of a subset is at most that of the set (the
   Gram matrix loses positive semi-definite terms). Candidates are visited largest first;
   once a set fails such a guard, every candidate whose rows (for eq. (10), whose common
   rows) are a subset of it is rejected without being evaluated.
2. **Batched prediction.** The survivors are predicted together
   (:mod:`hybridkit.batch_kinematics`): one numpy evaluation of ``A``, ``B``, ``dA/dq``,
   the cost gradient and eq. (5) per RK4 stage for all of them; a candidate leaves the
   batch at its first violated flow guard.

The chosen mode and the feasible candidates' costs are those of the exhaustive search.
A rejected candidate may cite another failed guard than the exhaustive search would
(an inherited one is checked first), and an inherited margin is an upper bound on the
candidate's own.

Costs and flow guards must offer the batched methods (``value_and_gradient_batch``,
``margin_batch``); every cost and guard in hybridkit does.
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from hybridkit.batch_kinematics import evaluate_batch, row_masks, select
from hybridkit.closed_loop import ClosedLoop
from hybridkit.errors import ParameterError
from hybridkit.guards import FlowGuard, GuardViolation
from hybridkit.mode_graph import ModeGraph, Transition
from hybridkit.modes import Mode
from hybridkit.prediction import PredictionSettings
from hybridkit.scheduling.decision import (
    Decision,
    DecisionContext,
    first_switch_violation,
    switch_margins,
)
from hybridkit.scheduling.exhaustive import fallback_decision
from hybridkit.validation import FloatArray


def _bits(mode: Mode) -> int:
    return sum(1 << row for row in mode.active)


def _subset(small: int, large: int) -> bool:
    return small & ~large == 0


@dataclass(frozen=True)
class PrunedExactScheduler:
    """Eq. (13) by lattice pruning and batched prediction (see the module docstring).

    Args:
        loop: The closed loop whose cost is minimised.
        graph: The allowed switches and their switch guards.
        settings: Horizon, step and parameter-prediction policy.
        flow_guards: Guards checked along each prediction; each needs ``margin_batch``.
    """

    loop: ClosedLoop
    graph: ModeGraph
    settings: PredictionSettings
    flow_guards: Sequence[FlowGuard] = ()

    def __post_init__(self) -> None:
        missing = [g.name for g in self.flow_guards if not hasattr(g, "margin_batch")]
        if missing:
            raise ParameterError(f"flow guards {missing} have no margin_batch method")
        if not hasattr(self.loop.cost, "value_and_gradient_batch"):
            raise ParameterError(
                f"cost {type(self.loop.cost).__name__} has no value_and_gradient_batch method"
            )

    def decide(self, context: DecisionContext, rng: np.random.Generator) -> Decision:
        """The feasible successor of least predicted cost."""
        started = time.perf_counter()
        candidates = self.graph.successors(context.current)
        rejections: dict[Mode, GuardViolation] = {}
        survivors = self._screen(context, candidates, rejections)
        costs = self._predict(context, survivors, rejections) if survivors else {}
        if not costs:
            return fallback_decision(
                self.loop, self.graph, self.flow_guards, context, candidates, rejections, started
            )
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
            switch_margins(self.graph, context, chosen),
        )

    def _screen(
        self,
        context: DecisionContext,
        candidates: tuple[Mode, ...],
        rejections: dict[Mode, GuardViolation],
    ) -> list[Mode]:
        """Switch guards and flow guards at t_k, with lattice pruning."""
        current = _bits(context.current)
        failed_common: list[tuple[int, object, GuardViolation]] = []
        failed_rows: list[tuple[int, GuardViolation]] = []
        cost = self.loop.cost.predicted(context.t, self.settings.policy)
        survivors: list[Mode] = []
        for candidate in sorted(candidates, key=lambda m: (-len(m.active), m.number)):
            rows = _bits(candidate)
            guards = self.graph.guard(Transition(context.current, candidate))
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
            violation = first_switch_violation(self.graph, context, candidate)
            if violation is not None:
                rejections[candidate] = violation
                guard = next(g for g in guards if g.name == violation.guard)
                if getattr(guard, "shrinks_with_rows", False):
                    failed_common.append((rows & current, guard, violation))
                continue
            kinematics = self.loop.kinematics(context.q, candidate, cost)
            for flow_guard in self.flow_guards:
                margin = flow_guard.margin(kinematics, context.t)
                if not margin >= 0.0:
                    violation = GuardViolation(
                        flow_guard.name, margin, context.t, f"prediction of {candidate}, sample 0"
                    )
                    if getattr(flow_guard, "shrinks_with_rows", False):
                        failed_rows.append((rows, violation))
                    break
            if violation is not None:
                rejections[candidate] = violation
                continue
            survivors.append(candidate)
        return survivors

    def _predict(
        self,
        context: DecisionContext,
        survivors: list[Mode],
        rejections: dict[Mode, GuardViolation],
    ) -> dict[Mode, float]:
        """Predict every survivor together; return the integrals of the feasible ones."""
        loop, settings = self.loop, self.settings
        model, controller, reference = loop.model, loop.controller, loop.reference
        n_w = model.n_w
        cost = loop.cost.predicted(context.t, settings.policy)
        needs = cost.needs_derivative
        steps = settings.steps
        h = settings.horizon / steps
        t0 = context.t
        error0 = context.q[:n_w] - reference.value(t0)

        def w_hat(t: float) -> FloatArray:
            decay = controller.error_transition(t - t0)
            result: FloatArray = reference.value(t) + (
                decay * error0 if decay.ndim == 0 else decay @ error0
            )
            return result

        def rate(t: float, phi: FloatArray, masks: FloatArray) -> FloatArray:
            w = w_hat(t)
            q = np.hstack([np.broadcast_to(w, (phi.shape[0], n_w)), phi])
            batch = evaluate_batch(model, q, masks, needs)
            _, gradients = cost.value_and_gradient_batch(batch, t)
            return controller.compute_batch(
                batch.A_tilde,
                batch.B_tilde,
                w,
                reference.value(t),
                reference.rate(t),
                gradients[:, n_w:],
            )

        modes = list(survivors)
        masks = row_masks(modes, model.n_constraints)
        phi = np.tile(context.q[n_w:], (len(modes), 1))
        integral = np.zeros(len(modes))
        previous = np.zeros(len(modes))
        alive = np.arange(len(modes))
        for j in range(steps + 1):
            t = t0 + j * h
            w = w_hat(t)
            q = np.hstack([np.broadcast_to(w, (alive.size, n_w)), phi[alive]])
            batch = evaluate_batch(model, q, masks[alive], needs)
            keep = np.ones(alive.size, dtype=bool)
            for guard in self.flow_guards:
                margins = guard.margin_batch(batch, t)  # type: ignore[attr-defined]
                for index in np.flatnonzero(keep & ~(margins >= 0.0)):
                    mode = modes[alive[index]]
                    rejections[mode] = GuardViolation(
                        guard.name, float(margins[index]), t, f"prediction of {mode}, sample {j}"
                    )
                    keep[index] = False
            for index in np.flatnonzero(keep & ~(batch.det > 0.0)):
                mode = modes[alive[index]]
                rejections[mode] = GuardViolation(
                    "singular configuration",
                    float(batch.det[index]),
                    t,
                    f"prediction of {mode}, sample {j}",
                )
                keep[index] = False
            if not keep.all():
                batch = select(batch, keep)
                alive = alive[keep]
            if alive.size == 0:
                return {}
            values, gradients = cost.value_and_gradient_batch(batch, t)
            if j > 0:
                integral[alive] += 0.5 * h * (previous[alive] + values)
            previous[alive] = values
            if j == steps:
                break
            current_phi, current_masks = phi[alive], masks[alive]
            k1 = controller.compute_batch(
                batch.A_tilde,
                batch.B_tilde,
                w,
                reference.value(t),
                reference.rate(t),
                gradients[:, n_w:],
            )
            k2 = rate(t + h / 2, current_phi + h / 2 * k1, current_masks)
            k3 = rate(t + h / 2, current_phi + h / 2 * k2, current_masks)
            k4 = rate(t + h, current_phi + h * k3, current_masks)
            phi[alive] = current_phi + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        return {modes[i]: float(integral[i]) for i in alive if math.isfinite(integral[i])}
