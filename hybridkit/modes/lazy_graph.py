"""A mode graph that stores no edges: switches follow from a rule over a mode space.

[`ModeGraph`][hybridkit.modes.graph.ModeGraph] stores every switch in networkx, which a
12-link snake's 1981 modes (4 million switches) already make impractical. A
[`LazyModeGraph`][hybridkit.modes.lazy_graph.LazyModeGraph] answers the same questions
([`SwitchGraph`][hybridkit.modes.graph.SwitchGraph]) from the
[`ModeSpace`][hybridkit.modes.space.ModeSpace] and a rule: every mode may switch to
every other, or only to modes within ``changes`` lifted or grounded rows. Every switch
has the same guards. Listing successors is refused above ``max_successors`` modes; a
local search ([`LocalSearchScheduler`][hybridkit.scheduling.local.LocalSearchScheduler])
asks [`allows`][hybridkit.modes.lazy_graph.LazyModeGraph.allows] of the candidates it
draws instead.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from math import comb

from hybridkit.errors import ParameterError, UnknownModeError
from hybridkit.guards.base import SwitchGuard
from hybridkit.modes.graph import Transition
from hybridkit.modes.space import Mode, ModeSpace, modes_within_changes


@dataclass(frozen=True)
class LazyModeGraph:
    """Switches between the modes of ``space``, computed on demand.

    Args:
        space: The modes.
        guards: The switch guards of every switch (staying included).
        changes: At most this many rows toggle in one switch; None for any switch.
        name: Used in messages.
        max_successors:
            [`successors`][hybridkit.modes.lazy_graph.LazyModeGraph.successors] refuses
            to list more modes than this.
    """

    space: ModeSpace
    guards: Sequence[SwitchGuard] = ()
    changes: int | None = None
    name: str = "modes"
    max_successors: int = 100_000
    _guards: tuple[SwitchGuard, ...] = field(init=False, repr=False)

    def __post_init__(self) -> None:
        if self.changes is not None and (isinstance(self.changes, bool) or self.changes < 1):
            raise ParameterError(f"changes must be None or an integer >= 1, got {self.changes!r}")
        object.__setattr__(self, "_guards", tuple(self.guards))

    def __contains__(self, mode: object) -> bool:
        return self.space.includes(mode)

    def mode(self, number: int) -> Mode:
        """The mode with this number
        ([`ModeSpace.mode`][hybridkit.modes.space.ModeSpace.mode])."""
        return self.space.mode(number)

    def successor_count(self, mode: Mode) -> int:
        """How many modes
        [`successors`][hybridkit.modes.lazy_graph.LazyModeGraph.successors] would list
        (``mode`` included)."""
        self._check(mode)
        if self.changes is None:
            return self.space.count
        free = len(self.space.free_rows)
        if self.changes >= free:
            return self.space.count
        # an upper bound: the row-count rules may exclude some toggles
        return sum(comb(free, k) for k in range(self.changes + 1))

    def successors(self, mode: Mode) -> tuple[Mode, ...]:
        """Modes reachable from ``mode`` in one switch, in number order.

        Raises:
            ParameterError: if that would list more than ``max_successors`` modes.
        """
        count = self.successor_count(mode)
        if count > self.max_successors:
            raise ParameterError(
                f"mode {mode.number} of {self.name} has up to {count} successors; expected at "
                f"most max_successors = {self.max_successors} (search locally instead: "
                "LocalSearchScheduler)"
            )
        if self.changes is None or self.changes >= len(self.space.free_rows):
            return _listing(self.space)[0]
        found = modes_within_changes(self.space, mode, self.changes)
        return tuple(sorted(found, key=lambda m: m.number))

    def allows(self, source: Mode, target: Mode) -> bool:
        """Whether ``source -> target`` is an allowed switch."""
        if source not in self or target not in self:
            return False
        return self.changes is None or len(source.active ^ target.active) <= self.changes

    def guard(self, transition: Transition) -> tuple[SwitchGuard, ...]:
        """The switch guards of ``transition`` (the same for every switch).

        Raises:
            UnknownModeError: if the switch is not allowed.
        """
        self._check(transition.source)
        if not self.allows(transition.source, transition.target):
            allowed = (
                f"a switch between two modes of {self.name} (1..{self.space.count})"
                if self.changes is None
                else f"a switch of {self.name} toggling at most {self.changes} rows"
            )
            raise UnknownModeError(
                f"{transition.source.number} -> {transition.target.number}", allowed
            )
        return self._guards

    def guards_from(
        self, source: Mode, targets: Sequence[Mode]
    ) -> tuple[tuple[SwitchGuard, ...], ...]:
        """The switch guards of ``source -> target`` for every target (the same for
        each).

        Raises:
            UnknownModeError: if one of the switches is not allowed.
        """
        self._check(source)
        # a listed mode (the same object) is one of the space's; the listing is never
        # built here, where a local search asks of a few modes of 500 000
        listing = _LISTINGS.get(self.space) if self.changes is None else None
        listed = listing[1] if listing is not None else {}
        for target in targets:
            if listed.get(id(target)) is not target and not self.allows(source, target):
                self.guard(Transition(source, target))  # raises, naming the switch
        return (self._guards,) * len(targets)

    def switch_guards(self) -> tuple[SwitchGuard, ...]:
        """The guards every switch carries."""
        return self._guards

    def _check(self, mode: Mode) -> None:
        if mode not in self:
            raise UnknownModeError(mode, f"a mode of {self.name} (1..{self.space.count})")


_LISTINGS: dict[ModeSpace, tuple[tuple[Mode, ...], dict[int, Mode]]] = {}


def _listing(space: ModeSpace) -> tuple[tuple[Mode, ...], dict[int, Mode]]:
    """Every mode of ``space`` in number order, and each by its ``id`` (a listed mode,
    the same object, is one of the space's): built once, for the last four spaces
    listed, as an exhaustive decision lists them all (a 12-link snake's 1981, 20 ms a
    decision to build and check afresh)."""
    found = _LISTINGS.get(space)
    if found is None:
        oldest = next(iter(_LISTINGS), None) if len(_LISTINGS) >= 4 else None
        if oldest is not None:  # popped: another thread may have removed it already
            _LISTINGS.pop(oldest, None)
        modes = tuple(space)
        found = _LISTINGS[space] = (modes, {id(mode): mode for mode in modes})
    return found
