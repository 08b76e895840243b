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

With ``descents`` > 1 the search then moves: the modes within ``changes`` rows of the
best candidate found (still switches from the current mode the graph allows) join the
candidates, and the search runs again over all of them, until the best stays where it
was or ``descents`` searches have run. Each search is over every candidate so far, so
the choice is never worse than the first search's; the candidates an earlier search
predicted are not predicted again, and the new ones are bounded by the least cost found
(with ``cost_is_nonnegative``).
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
        descents: Searches at most per decision, each from the best mode of the one
            before (see the module docstring); 1, one search around the current mode.
    """

    settings: PredictionSettings
    changes: int = 2
    random_candidates: int = 4
    cost_is_nonnegative: bool = False
    keep_current: bool = True
    descents: int = 1
    _search: PrunedExactScheduler = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        for name in ("changes", "random_candidates", "descents"):
            value = getattr(self, name)
            least = 1 if name == "descents" else 0
            if isinstance(value, bool) or not isinstance(value, int) or value < least:
                raise ParameterError(f"{name} must be an integer >= {least}, got {value!r}")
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
        """The feasible candidate of least predicted cost (after at most ``descents``
        searches)."""
        candidates = self.candidates(system.modes, system.graph, context.current, rng)
        decision = self._search.decide_among(system, context, candidates)
        seen = {mode.number: mode for mode in candidates}
        for _ in range(self.descents - 1):
            if decision.fallback:
                break
            best = decision.chosen
            near = [
                mode
                for mode in modes_within_changes(system.modes, best, self.changes)
                if mode.number not in seen and system.graph.allows(context.current, mode)
            ]
            if not near:
                break
            seen.update((mode.number, mode) for mode in near)
            every = tuple(seen[number] for number in sorted(seen))
            decision = self._search.decide_among(system, context, every, known=decision)
            if decision.chosen == best:
                break
        return decision
