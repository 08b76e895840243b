r"""Eq. (13) over a neighbourhood of the current mode: a local graph search for large n.

The exact search predicts every allowed successor, which a 20-link snake's 524 097 modes
rule out. [`LocalSearchScheduler`][hybridkit.scheduling.local.LocalSearchScheduler]
minimises the same predicted integral over

- the modes within ``changes`` lifted or grounded rows of the current mode (the mode
  itself included), and
- ``random_candidates`` further modes drawn uniformly from the mode space with the
  run's seeded generator, so the search can leave a poor neighbourhood,

keeping only switches the graph allows, under the same switch and flow guards, and
evaluates them with
[`PrunedExactScheduler`][hybridkit.scheduling.pruned.PrunedExactScheduler]'s lattice
pruning and batched prediction. With ``changes`` at least the number of free rows, and a
graph that allows every switch, it is the exact search.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from hybridkit.errors import ParameterError
from hybridkit.modes.graph import SwitchGraph
from hybridkit.modes.space import Mode, ModeSpace, modes_within_changes
from hybridkit.prediction.settings import PredictionSettings
from hybridkit.scheduling.decision import Decision, DecisionContext
from hybridkit.scheduling.pruned import PrunedExactScheduler
from hybridkit.system import HybridSystem


@dataclass(frozen=True)
class LocalSearchScheduler:
    """Eq. (13) restricted to a neighbourhood plus seeded random candidates.

    Random candidates are drawn from the system's mode space.

    Args:
        settings: Horizon, step and parameter-prediction policy.
        changes: Neighbourhood radius: rows toggled at most (``k``).
        random_candidates: Modes drawn at random per decision, beyond the neighbourhood.
        cost_is_nonnegative: Allow branch and bound (only valid for ``V >= 0``).
        keep_current: As for
            [`ExhaustiveScheduler`][hybridkit.scheduling.exhaustive.ExhaustiveScheduler].
    """

    settings: PredictionSettings
    changes: int = 2
    random_candidates: int = 4
    cost_is_nonnegative: bool = False
    keep_current: bool = True
    _search: PrunedExactScheduler = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        for name in ("changes", "random_candidates"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < 0:
                raise ParameterError(f"{name} must be an integer >= 0, got {value!r}")
        search = PrunedExactScheduler(
            self.settings, self.cost_is_nonnegative, keep_current=self.keep_current
        )
        object.__setattr__(self, "_search", search)

    def candidates(
        self, space: ModeSpace, graph: SwitchGraph, current: Mode, rng: np.random.Generator
    ) -> tuple[Mode, ...]:
        """The neighbourhood of ``current`` in ``space`` and the random draws, allowed by
        ``graph``."""
        near = modes_within_changes(space, current, self.changes)
        chosen = {m.number: m for m in near if graph.allows(current, m)}
        chosen.setdefault(current.number, current)
        wanted = len(chosen) + min(self.random_candidates, space.count - len(chosen))
        for _ in range(4 * self.random_candidates):
            if len(chosen) >= wanted:
                break
            mode = space.mode(int(rng.integers(1, space.count + 1)))
            if mode.number not in chosen and graph.allows(current, mode):
                chosen[mode.number] = mode
        return tuple(chosen[number] for number in sorted(chosen))

    def decide(
        self, system: HybridSystem, context: DecisionContext, rng: np.random.Generator
    ) -> Decision:
        """The feasible candidate of least predicted cost."""
        candidates = self.candidates(system.modes, system.graph, context.current, rng)
        return self._search.decide_among(system, context, candidates)
