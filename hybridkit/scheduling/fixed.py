"""A scheduler that never switches: one mode throughout (the paper's fig. 9 run)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hybridkit.modes import Mode
from hybridkit.scheduling.decision import Decision, DecisionContext


@dataclass(frozen=True)
class FixedScheduler:
    """Always ``mode``, whatever the state; checks no guard."""

    mode: Mode

    def decide(self, context: DecisionContext, rng: np.random.Generator) -> Decision:
        """``self.mode``."""
        return Decision(context.t, context.current, self.mode, (self.mode,))
