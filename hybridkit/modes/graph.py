"""The mode graph: which switches are allowed, and the guards on each.

Behind a small interface of our own
([`ModeGraph.modes`][hybridkit.modes.graph.ModeGraph.modes],
[`ModeGraph.successors`][hybridkit.modes.graph.ModeGraph.successors],
[`ModeGraph.guard`][hybridkit.modes.graph.ModeGraph.guard],
[`ModeGraph.transitions`][hybridkit.modes.graph.ModeGraph.transitions]) sits a
``networkx.DiGraph`` whose nodes are [`Mode`][hybridkit.modes.space.Mode] values and
whose edges carry the switch guards. Staying in a mode is a self-loop, so the current
mode is always one of its own successors. Graphs export to Graphviz dot and Mermaid
text.

Schedulers only need the [`SwitchGraph`][hybridkit.modes.graph.SwitchGraph] protocol,
which [`LazyModeGraph`][hybridkit.modes.lazy_graph.LazyModeGraph] also implements
without storing any edge (for spaces too large to list, such as a 30-link snake's).
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from typing import Protocol

import networkx as nx

from hybridkit.errors import ParameterError, UnknownModeError
from hybridkit.guards.base import SwitchGuard
from hybridkit.modes.space import Mode, ModeSpace, modes_within_changes


@dataclass(frozen=True)
class Transition:
    """An allowed switch ``source -> target`` (a self-loop when they are equal)."""

    source: Mode
    target: Mode


class SwitchGraph(Protocol):
    """What a scheduler asks of a mode graph: the allowed switches and their guards."""

    def __contains__(self, mode: object) -> bool: ...

    def successors(self, mode: Mode) -> tuple[Mode, ...]:
        """Modes reachable from ``mode`` in one switch (``mode`` itself included)."""
        ...

    def allows(self, source: Mode, target: Mode) -> bool:
        """Whether ``source -> target`` is an allowed switch."""
        ...

    def guard(self, transition: Transition) -> tuple[SwitchGuard, ...]:
        """The switch guards of an allowed switch."""
        ...

    def guards_from(
        self, source: Mode, targets: Sequence[Mode]
    ) -> tuple[tuple[SwitchGuard, ...], ...]:
        """The switch guards of ``source -> target`` for every target, in order (what a
        decision asks of all its candidates at once)."""
        ...

    def switch_guards(self) -> tuple[SwitchGuard, ...]:
        """Every distinct switch guard on some switch, in first-seen order."""
        ...


class ModeGraph:
    """Modes and allowed switches, with the switch guards of each switch.

    Build one with [`complete`][hybridkit.modes.graph.ModeGraph.complete] or
    [`within_changes`][hybridkit.modes.graph.ModeGraph.within_changes], or from explicit
    transitions with
    [`from_transitions`][hybridkit.modes.graph.ModeGraph.from_transitions].
    """

    def __init__(self, name: str = "modes") -> None:
        self.name = name
        self._graph = nx.DiGraph()
        self._by_number: dict[int, Mode] = {}
        self._last_guards: tuple[SwitchGuard, ...] = ()

    def add_mode(self, mode: Mode) -> None:
        """Add a mode (with its self-loop, staying being always allowed)."""
        existing = self._by_number.get(mode.number)
        if existing is not None and existing != mode:
            raise ParameterError(f"mode number {mode.number} is already {existing}, not {mode}")
        self._by_number[mode.number] = mode
        self._graph.add_node(mode)

    def add_transition(
        self, source: Mode, target: Mode, guards: Sequence[SwitchGuard] = ()
    ) -> None:
        """Allow ``source -> target`` under ``guards``."""
        self.add_mode(source)
        self.add_mode(target)
        guards = tuple(guards)
        last = self._last_guards
        if len(guards) == len(last) and all(g is h for g, h in zip(guards, last, strict=True)):
            guards = last  # one tuple for a run of switches with the same guards
        self._last_guards = guards
        self._graph.add_edge(source, target, guards=guards)

    @classmethod
    def from_transitions(
        cls,
        modes: Iterable[Mode],
        transitions: Iterable[tuple[Mode, Mode]],
        guards: Sequence[SwitchGuard] = (),
        name: str = "modes",
    ) -> ModeGraph:
        """A graph of ``modes`` with the given switches (and every self-loop)."""
        graph = cls(name)
        for mode in modes:
            graph.add_transition(mode, mode, guards)
        for source, target in transitions:
            graph.add_transition(source, target, guards)
        return graph

    @classmethod
    def complete(
        cls,
        space: ModeSpace,
        guards: Sequence[SwitchGuard] = (),
        name: str = "modes",
        max_modes: int = 1000,
    ) -> ModeGraph:
        """Every mode of ``space`` may switch to every other (the paper's full search).

        Stores ``N^2`` edges, so spaces of more than ``max_modes`` modes are refused
        (a 12-link snake's 1981 modes would take about 4 million edges).

        Raises:
            ParameterError: if ``space`` has more than ``max_modes`` modes.
        """
        if space.count > max_modes:
            raise ParameterError(
                f"a complete graph of {space.count} modes would hold {space.count**2} "
                f"switches; expected at most max_modes = {max_modes} modes (use "
                f"within_changes for larger spaces)"
            )
        modes = list(space)
        return cls.from_transitions(
            modes, ((s, t) for s in modes for t in modes if s != t), guards, name
        )

    @classmethod
    def within_changes(
        cls,
        space: ModeSpace,
        changes: int,
        guards: Sequence[SwitchGuard] = (),
        name: str = "modes",
    ) -> ModeGraph:
        """Switches that lift or ground at most ``changes`` rows at once."""
        if changes < 1:
            raise ParameterError(f"changes must be >= 1, got {changes}")
        modes = list(space)
        pairs = ((m, t) for m in modes for t in modes_within_changes(space, m, changes) if t != m)
        return cls.from_transitions(modes, pairs, guards, name)

    def modes(self) -> tuple[Mode, ...]:
        """All modes, in number order."""
        return tuple(self._by_number[n] for n in sorted(self._by_number))

    def mode(self, number: int) -> Mode:
        """The mode with this number.

        Raises:
            UnknownModeError: if the graph has no such mode.
        """
        try:
            return self._by_number[number]
        except (KeyError, TypeError):
            raise UnknownModeError(number, self._numbers_text()) from None

    def __contains__(self, mode: object) -> bool:
        return mode in self._graph

    def successors(self, mode: Mode) -> tuple[Mode, ...]:
        """Modes reachable from ``mode`` in one switch (``mode`` itself included)."""
        self._check(mode)
        return tuple(sorted(self._graph.successors(mode), key=lambda m: m.number))

    def allows(self, source: Mode, target: Mode) -> bool:
        """Whether ``source -> target`` is an allowed switch."""
        return bool(self._graph.has_edge(source, target))

    def transitions(self) -> tuple[Transition, ...]:
        """Every allowed switch, self-loops included."""
        return tuple(Transition(s, t) for s, t in self._graph.edges)

    def out_transitions(self, mode: Mode) -> tuple[Transition, ...]:
        """The switches leaving ``mode``."""
        return tuple(Transition(mode, t) for t in self.successors(mode))

    def guard(self, transition: Transition) -> tuple[SwitchGuard, ...]:
        """The switch guards of ``transition``.

        Raises:
            UnknownModeError: if the switch is not in the graph.
        """
        self._check(transition.source)
        data = self._graph.get_edge_data(transition.source, transition.target)
        if data is None:
            raise UnknownModeError(
                f"{transition.source.number} -> {transition.target.number}",
                f"a switch to one of {[m.number for m in self.successors(transition.source)]}",
            )
        guards: tuple[SwitchGuard, ...] = data["guards"]
        return guards

    def guards_from(
        self, source: Mode, targets: Sequence[Mode]
    ) -> tuple[tuple[SwitchGuard, ...], ...]:
        """The switch guards of ``source -> target`` for every target, in order.

        Raises:
            UnknownModeError: if one of the switches is not in the graph.
        """
        self._check(source)
        edges = self._graph.succ[source]
        try:
            return tuple(edges[target]["guards"] for target in targets)
        except KeyError:
            missing = next(t for t in targets if t not in edges)
            return (self.guard(Transition(source, missing)),)  # raises, naming the switch

    def switch_guards(self) -> tuple[SwitchGuard, ...]:
        """Every distinct switch guard on some switch, in first-seen order."""
        seen: dict[int, SwitchGuard] = {}
        for _, _, guards in self._graph.edges(data="guards"):
            for guard in guards:
                seen.setdefault(id(guard), guard)
        return tuple(seen.values())

    def to_dot(self, include_self_loops: bool = False) -> str:
        """The graph in Graphviz dot."""
        lines = [f'digraph "{self.name}" {{']
        for mode in self.modes():
            lines.append(f'  {mode.number} [label="{mode.number}: {mode.label}"];')
        for transition in self._sorted_transitions(include_self_loops):
            lines.append(f"  {transition.source.number} -> {transition.target.number};")
        lines.append("}")
        return "\n".join(lines) + "\n"

    def to_mermaid(self, include_self_loops: bool = False) -> str:
        """The graph as a Mermaid flowchart."""
        lines = ["flowchart LR"]
        for mode in self.modes():
            lines.append(f'  m{mode.number}["{mode.number}: {mode.label}"]')
        for transition in self._sorted_transitions(include_self_loops):
            lines.append(f"  m{transition.source.number} --> m{transition.target.number}")
        return "\n".join(lines) + "\n"

    def _sorted_transitions(self, include_self_loops: bool) -> list[Transition]:
        return sorted(
            (t for t in self.transitions() if include_self_loops or t.source != t.target),
            key=lambda t: (t.source.number, t.target.number),
        )

    def _check(self, mode: Mode) -> None:
        if mode not in self._graph:
            raise UnknownModeError(mode, self._numbers_text())

    def _numbers_text(self) -> str:
        numbers = sorted(self._by_number)
        if not numbers:
            return "a mode of an empty graph"
        return f"one of the graph's modes {numbers[0]}..{numbers[-1]} ({len(numbers)} modes)"
