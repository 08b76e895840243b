"""A scheduler that never switches: one mode throughout (the paper's fig. 9 run)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hybridkit.modes import Mode
from hybridkit.scheduling.decision import Decision, DecisionContext
from hybridkit.system import HybridSystem


@dataclass(frozen=True)
class FixedScheduler:
    """Always ``mode``, whatever the state; checks no guard."""

    mode: Mode

    def decide(
        self, system: HybridSystem, context: DecisionContext, rng: np.random.Generator
    ) -> Decision:
        """``self.mode``.

        Raises:
            UnknownModeError: if ``mode`` is not a mode of ``system``.
        """
        system.require_mode(self.mode, "FixedScheduler.mode")
        return Decision(context.t, context.current, self.mode, (self.mode,))
