"""Mode spaces: eq. (4) counts, numbering order, closed-form rank and unrank."""

from __future__ import annotations

from itertools import combinations
from math import comb

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from hybridkit import Mode, ModeSpace, modes_within_changes
from hybridkit.errors import ParameterError, UnknownModeError


@pytest.mark.parametrize("links", range(4, 13))
def test_snake_rule_count_is_eq_4(links):
    space = ModeSpace(links - 1, min_active=3)
    assert space.count == sum(comb(links - 1, j) for j in range(3, links))
    assert len(list(space)) == space.count


def test_paper_counts():
    assert [ModeSpace(n - 1, min_active=3).count for n in (6, 8, 10)] == [16, 99, 466]


def test_numbering_is_more_active_first_then_lexicographic():
    space = ModeSpace(5, min_active=3)
    expected = [frozenset(c) for size in (5, 4, 3) for c in combinations(range(5), size)]
    assert [m.active for m in space] == expected
    assert [m.number for m in space] == list(range(1, 17))


def test_rules_always_and_never_active():
    space = ModeSpace(6, min_active=2, max_active=4, always_active={0}, never_active={5})
    brute = [
        frozenset(c)
        for size in (4, 3, 2)
        for c in combinations(range(6), size)
        if 0 in c and 5 not in c
    ]
    assert [m.active for m in space] == brute
    assert space.count == len(brute)


@settings(max_examples=200, deadline=None)
@given(
    st.integers(3, 29).flatmap(
        lambda n: st.tuples(st.just(n), st.sets(st.integers(0, n - 1), min_size=3))
    )
)
def test_rank_and_unrank_are_inverse_without_enumerating(case):
    n_rows, active = case
    space = ModeSpace(n_rows, min_active=3)
    number = space.number_of(active)
    assert 1 <= number <= space.count
    assert space.mode(number).active == frozenset(active)


def test_rank_agrees_with_enumeration():
    space = ModeSpace(7, min_active=2, always_active={3})
    for mode in space:
        assert space.number_of(mode.active) == mode.number
        assert space.mode(mode.number) == mode


def test_labels():
    space = ModeSpace(
        5, min_active=3, row_labels=("2", "3", "4", "5", "6"), label_prefix="grounded "
    )
    assert space.mode(1).label == "grounded 2,3,4,5,6"
    assert str(space.mode(16)) == "mode 16 (grounded 4,5,6)"


def test_modes_within_changes():
    space = ModeSpace(5, min_active=3)
    start = space.mode(1)
    one = modes_within_changes(space, start, 1)
    assert sorted(m.number for m in one) == [1, 2, 3, 4, 5, 6]
    everything = modes_within_changes(space, start, 5)
    assert len(everything) == space.count


def test_mode_is_hashable_value():
    assert Mode(1, frozenset({0, 1}), "a") == Mode(1, frozenset({1, 0}), "b")
    assert len({Mode(1, frozenset({0}), "x"), Mode(1, frozenset({0}), "y")}) == 1


def test_unknown_mode_number_and_set():
    space = ModeSpace(5, min_active=3)
    with pytest.raises(
        UnknownModeError, match=r"unknown mode 17: expected a mode number in 1\.\.16"
    ):
        space.mode(17)
    with pytest.raises(
        UnknownModeError,
        match=r"unknown mode \[0, 1\]: expected an active set of rows 0\.\.4 with 3\.\.5 rows",
    ):
        space.number_of({0, 1})


def test_bad_rules_are_refused():
    with pytest.raises(ParameterError, match=r"rows \[7\] are outside 0\.\.4"):
        ModeSpace(5, never_active={7})
    with pytest.raises(ParameterError, match="the rules admit no mode"):
        ModeSpace(3, min_active=4)
    with pytest.raises(ParameterError, match="both always and never active"):
        ModeSpace(3, always_active={1}, never_active={1})
