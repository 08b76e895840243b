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

With ``cost_is_nonnegative=True`` (valid when :math:`V \ge 0`, as eq. (9) is) and more
than ``bound_after`` survivors, the search also bounds: it predicts an incumbent first
(the current mode if it survived), then drops a candidate as soon as its partial
integral exceeds the incumbent's. Dropped
candidates are listed in ``Decision.bounded``; they have no cost.

Costs and flow guards must offer the batched methods (``value_and_gradient_batch``,
``margin_batch``); every cost and guard in hybridkit does.
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from hybridkit.batch_kinematics import BatchKinematics, evaluate_batch, row_masks, select
from hybridkit.closed_loop import ClosedLoop
from hybridkit.errors import ParameterError
from hybridkit.guards import FlowGuard, GuardViolation
from hybridkit.kinematics import evaluate_mode
from hybridkit.mode_graph import SwitchGraph, Transition
from hybridkit.modes import Mode
from hybridkit.prediction import PredictionSettings, closed_form_w
from hybridkit.scheduling.decision import Decision, DecisionContext, first_switch_violation
from hybridkit.scheduling.exhaustive import cheapest_decision, fallback_decision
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
        cost_is_nonnegative: Allow branch and bound (only valid for ``V >= 0``).
        bound_after: Bound only above this many survivors: predicting the incumbent
            alone first costs as many sequential RK4 stages as the whole batch.
    """

    loop: ClosedLoop
    graph: SwitchGraph
    settings: PredictionSettings
    flow_guards: Sequence[FlowGuard] = ()
    cost_is_nonnegative: bool = False
    bound_after: int = 24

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
        return self.decide_among(context, self.graph.successors(context.current))

    def decide_among(self, context: DecisionContext, candidates: tuple[Mode, ...]) -> Decision:
        """The feasible mode of least predicted cost among ``candidates``.

        Each candidate must be an allowed switch from ``context.current`` in the graph.
        """
        started = time.perf_counter()
        rejections: dict[Mode, GuardViolation] = {}
        survivors = self._screen(context, candidates, rejections)
        bounded: list[Mode] = []
        if self.cost_is_nonnegative and len(survivors) > self.bound_after:
            incumbent = context.current if context.current in survivors else survivors[0]
            costs = self._predict(context, [incumbent], rejections, math.inf, bounded)
            bound = costs.get(incumbent, math.inf)
            others = [m for m in survivors if m != incumbent]
            costs.update(self._predict(context, others, rejections, bound, bounded))
        else:
            costs = self._predict(context, survivors, rejections, math.inf, bounded)
        if not costs:
            return fallback_decision(
                self.loop, self.graph, self.flow_guards, context, candidates, rejections, started
            )
        return cheapest_decision(
            self.graph, context, candidates, costs, rejections, started, tuple(bounded)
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
            kinematics = evaluate_mode(self.loop.model, context.q, candidate)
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

    @staticmethod
    def _drop(
        batch: BatchKinematics,
        alive: np.ndarray,
        keep: np.ndarray,
        modes: list[Mode],
        rejections: dict[Mode, GuardViolation],
        guard: str,
        margins: FloatArray,
        t: float,
        sample: int,
    ) -> tuple[BatchKinematics, np.ndarray]:
        """Reject the candidates where ``keep`` is false; return the rest."""
        if keep.all():
            return batch, alive
        for index in np.flatnonzero(~keep):
            mode = modes[alive[index]]
            where = f"prediction of {mode}, sample {sample}"
            rejections[mode] = GuardViolation(guard, float(margins[index]), t, where)
        return select(batch, keep), alive[keep]

    def _predict(
        self,
        context: DecisionContext,
        survivors: list[Mode],
        rejections: dict[Mode, GuardViolation],
        bound: float,
        bounded: list[Mode],
    ) -> dict[Mode, float]:
        """Predict survivors together; return the integrals of the feasible ones.

        A candidate whose partial integral exceeds ``bound`` is appended to ``bounded``.
        """
        if not survivors:
            return {}
        loop, settings = self.loop, self.settings
        model, controller, reference = loop.model, loop.controller, loop.reference
        n_w = model.n_w
        cost = loop.cost.predicted(context.t, settings.policy)
        needs = cost.needs_derivative
        steps = settings.steps
        h = settings.horizon / steps
        t0 = context.t
        w_hat = closed_form_w(loop, context.q, t0)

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
            for guard in self.flow_guards:  # in order, so the first failing guard is cited
                margins = guard.margin_batch(batch, t)  # type: ignore[attr-defined]
                batch, alive = self._drop(
                    batch, alive, margins >= 0.0, modes, rejections, guard.name, margins, t, j
                )
            batch, alive = self._drop(
                batch,
                alive,
                batch.det > 0.0,
                modes,
                rejections,
                "singular configuration",
                batch.det,
                t,
                j,
            )
            if alive.size == 0:
                return {}
            values, gradients = cost.value_and_gradient_batch(batch, t)
            if j > 0:
                integral[alive] += 0.5 * h * (previous[alive] + values)
            previous[alive] = values
            over = integral[alive] > bound
            if over.any():
                bounded.extend(modes[i] for i in alive[over])
                batch, alive = select(batch, ~over), alive[~over]
                gradients = gradients[~over]
                if alive.size == 0:
                    return {}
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
