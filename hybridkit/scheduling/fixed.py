"""A scheduler that never switches: one mode throughout (the paper's fig. 9 run)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hybridkit.modes.space import Mode
from hybridkit.scheduling.decision import Decision, DecisionContext
from hybridkit.system import HybridSystem


@dataclass(frozen=True)
class FixedScheduler:
    """Always ``mode``, whatever the state; checks no guard.

    Args:
        mode: A mode of the system, or its number in the system's mode space (``1`` is
            ``system.modes.mode(1)``).
    """

    mode: Mode | int

    def decide(
        self, system: HybridSystem, context: DecisionContext, rng: np.random.Generator
    ) -> Decision:
        """``self.mode``.

        Raises:
            UnknownModeError: if ``mode`` is not a mode (or mode number) of ``system``.
        """
        if isinstance(self.mode, Mode):
            chosen = system.require_mode(self.mode, "FixedScheduler.mode")
        else:
            chosen = system.modes.mode(self.mode)
        return Decision(context.t, context.current, chosen, (chosen,))
