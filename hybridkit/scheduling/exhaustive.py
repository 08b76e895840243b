r"""The finite-horizon mode search of eq. (13), by full enumeration: the reference.

.. math::

    \sigma_k = \arg\min_\sigma \int_{t_k}^{t_{k+1}} V(\hat q)\,dt
    \quad\text{subject to eqs. (10), (11), (12)}

Each successor of the current mode in the system's mode graph is checked against its
switch guards (eq. (10)) at :math:`t_k`, then predicted alone
(:func:`hybridkit.prediction.predict`) with the flow guards (eqs. (11), (12)) checked
along the prediction. The feasible candidate with the least integral wins; ties go to the
lower mode number.

When no candidate is feasible the current mode is kept if its own guards hold at
:math:`t_k` (its switch guards for staying, and its flow guards at the current state),
and the decision is marked ``fallback``; otherwise
:class:`~hybridkit.errors.NoFeasibleModeError` lists each candidate's violated guard.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from hybridkit.guards.base import GuardViolation
from hybridkit.modes import Mode
from hybridkit.prediction import PredictionSettings, predict
from hybridkit.scheduling.decision import (
    Decision,
    DecisionContext,
    first_switch_violation,
    least_cost_decision,
)
from hybridkit.system import HybridSystem


@dataclass(frozen=True)
class ExhaustiveScheduler:
    """Eq. (13) solved by predicting every allowed successor, one at a time.

    Args:
        settings: Horizon, step and parameter-prediction policy.
    """

    settings: PredictionSettings

    def decide(
        self, system: HybridSystem, context: DecisionContext, rng: np.random.Generator
    ) -> Decision:
        """The feasible successor of least predicted cost (see the module docstring)."""
        started = time.perf_counter()
        candidates = system.graph.successors(context.current)
        costs: dict[Mode, float] = {}
        rejections: dict[Mode, GuardViolation] = {}
        for candidate in candidates:
            violation = first_switch_violation(system, context, candidate)
            if violation is None:
                prediction = predict(system, context.q, context.t, candidate, self.settings)
                violation = prediction.violation
                if violation is None:
                    costs[candidate] = prediction.integral
            if violation is not None:
                rejections[candidate] = violation
        return least_cost_decision(system, context, candidates, costs, rejections, started)
