"""The mode graph interface and its exports."""

from __future__ import annotations

import math

import pytest

from hybridkit import ModeGraph, ModeSpace, Transition
from hybridkit.errors import UnknownModeError


class Margin:
    name = "always"

    def margin(self, q, t, source, target):
        return 1.0


def test_complete_graph_successors_include_self():
    space = ModeSpace(5, min_active=3)
    graph = ModeGraph.complete(space)
    mode = space.mode(4)
    assert [m.number for m in graph.successors(mode)] == list(range(1, 17))
    assert len(graph.transitions()) == 16 * 16


def test_complete_graph_of_a_huge_space_is_refused():
    from hybridkit.errors import ParameterError

    count = sum(math.comb(19, j) for j in range(3, 20))  # 524097: a 20-link snake
    with pytest.raises(
        ParameterError, match=rf"a complete graph of {count} modes would hold {count**2} switches"
    ):
        ModeGraph.complete(ModeSpace(19, min_active=3))


def test_within_changes_graph():
    space = ModeSpace(5, min_active=3)
    graph = ModeGraph.within_changes(space, 1)
    assert [m.number for m in graph.successors(space.mode(1))] == [1, 2, 3, 4, 5, 6]
    # mode 7 (rows 0,1,2) can only ground one of rows 3, 4
    assert [m.number for m in graph.successors(space.mode(7))] == [2, 3, 7]


def test_guards_hang_on_transitions():
    space = ModeSpace(4, min_active=3)
    guard = Margin()
    graph = ModeGraph.complete(space, [guard])
    a, b = space.mode(1), space.mode(2)
    assert graph.guard(Transition(a, b)) == (guard,)
    assert graph.out_transitions(a)[0] == Transition(a, a)


def test_switches_with_the_same_guards_share_one_tuple_and_others_keep_theirs():
    """A decision groups its targets by their guard tuple (one object for a run of
    switches added with the same guards), so a graph must never hand one switch
    another's guards, also after a pickle round trip."""
    import pickle

    space = ModeSpace(4, min_active=3)
    first, second = Margin(), Margin()
    graph = ModeGraph.complete(space, [first])
    a, b, c = space.mode(1), space.mode(2), space.mode(3)
    shared = graph.guards_from(a, (a, b, c))
    assert all(guards is shared[0] for guards in shared)
    graph.add_transition(b, c, [second])
    graph.add_transition(c, b, [first, second])
    assert graph.guard(Transition(b, c)) == (second,)
    assert graph.guard(Transition(c, b)) == (first, second)
    assert graph.guard(Transition(a, b)) == (first,)
    copy = pickle.loads(pickle.dumps(graph))
    added = Margin()
    copy.add_transition(a, c, [added])
    assert copy.guard(Transition(a, c)) == (added,)
    assert len(copy.guard(Transition(c, b))) == 2
    assert copy.guard(Transition(a, b))[0] is copy.guard(Transition(b, a))[0]


def test_a_neighbourhood_is_cached_and_its_list_is_the_callers():
    from itertools import combinations

    from hybridkit import modes_within_changes

    space = ModeSpace(6, min_active=3)
    mode = space.mode(9)
    expected = [  # every admitted set within two toggled rows, ranked afresh
        space.from_active(mode.active.symmetric_difference(toggled))
        for k in range(3)
        for toggled in combinations(range(6), k)
        if space.contains(mode.active.symmetric_difference(toggled))
    ]
    first = modes_within_changes(space, mode, 2)
    assert first == expected
    first.clear()  # the caller's own list: the cached neighbourhood is untouched
    again = modes_within_changes(space, mode, 2)
    assert again == expected
    assert again[1] is modes_within_changes(space, mode, 2)[1]  # ranked once


def test_unknown_modes_and_switches():
    space = ModeSpace(5, min_active=3)
    graph = ModeGraph.within_changes(space, 1)
    with pytest.raises(
        UnknownModeError,
        match=r"unknown mode 99: expected one of the graph's modes 1\.\.16 \(16 modes\)",
    ):
        graph.mode(99)
    with pytest.raises(
        UnknownModeError,
        match=r"unknown mode '1 -> 16': expected a switch to one of \[1, 2, 3, 4, 5, 6\]",
    ):
        graph.guard(Transition(space.mode(1), space.mode(16)))
    foreign = ModeSpace(6, min_active=3).mode(40)
    with pytest.raises(UnknownModeError):
        graph.successors(foreign)


def test_dot_and_mermaid_exports():
    space = ModeSpace(3, min_active=2, label_prefix="on ")
    graph = ModeGraph.complete(space, name="tiny")
    dot = graph.to_dot()
    assert dot.startswith('digraph "tiny" {')
    assert '  1 [label="1: on 0,1,2"];' in dot
    assert dot.count("->") == 4 * 3
    mermaid = graph.to_mermaid()
    assert mermaid.splitlines()[0] == "flowchart LR"
    assert '  m2["2: on 0,1"]' in mermaid
    assert mermaid.count("-->") == 12
    assert graph.to_mermaid(include_self_loops=True).count("-->") == 16
