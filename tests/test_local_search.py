"""Lazy mode graphs and the local graph search of eq. (13)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from models import TRAIN_START, train_space, train_system
from test_pruned import decide_both

from hybridkit import (
    CommonSupportGuard,
    DecisionContext,
    DeterminantGuard,
    ExhaustiveScheduler,
    LazyModeGraph,
    LocalSearchScheduler,
    ModeGraph,
    ModeSpace,
    PredictionSettings,
    SupportPolygonGuard,
    Transition,
)
from hybridkit.errors import NoFeasibleModeError, ParameterError, UnknownModeError

SPACE = ModeSpace(9, min_active=3)  # 466 modes: the 10-link snake's eq. (4) count


@pytest.mark.parametrize("changes", [None, 1, 2, 3])
def test_lazy_graph_answers_as_the_stored_graph(changes):
    stored = (
        ModeGraph.complete(SPACE) if changes is None else ModeGraph.within_changes(SPACE, changes)
    )
    lazy = LazyModeGraph(SPACE, changes=changes)
    for number in (1, 2, 37, 200, 466):
        mode = SPACE.mode(number)
        assert lazy.successors(mode) == stored.successors(mode)
        assert lazy.successor_count(mode) >= len(stored.successors(mode))
        for target in (SPACE.mode(1), SPACE.mode(120), SPACE.mode(466)):
            assert lazy.allows(mode, target) == stored.allows(mode, target)


def test_lazy_graph_guards_and_refusals():
    guard = DeterminantGuard(0.1)  # any object works as a switch guard here
    lazy = LazyModeGraph(SPACE, [guard], changes=1, max_successors=5)
    one, two = SPACE.mode(1), SPACE.mode(2)  # 9 grounded / 8 grounded: one toggle
    assert lazy.guard(Transition(one, two)) == (guard,)
    far = SPACE.from_active({0, 1, 2})
    assert not lazy.allows(one, far)
    with pytest.raises(UnknownModeError, match="toggling at most 1 rows"):
        lazy.guard(Transition(one, far))
    with pytest.raises(ParameterError, match="up to 10 successors; expected at most"):
        lazy.successors(one)
    foreign = ModeSpace(9, min_active=2).mode(500)  # two rows: not a mode of SPACE
    assert foreign not in lazy
    with pytest.raises(UnknownModeError):
        lazy.successors(foreign)
    with pytest.raises(ParameterError, match="changes must be None or an integer >= 1"):
        LazyModeGraph(SPACE, changes=0)


def test_thirty_row_space_needs_no_listing():
    space = ModeSpace(29, min_active=3)  # a 30-link snake: 536 870 476 modes
    lazy = LazyModeGraph(space)
    mode = space.mode(123_456_789)
    with pytest.raises(ParameterError, match="LocalSearchScheduler"):
        lazy.successors(mode)
    assert lazy.allows(mode, space.mode(1))
    assert lazy.successor_count(mode) == space.count == 536_870_476


def local_scheduler(changes, random_candidates):
    return LocalSearchScheduler(
        PredictionSettings(1.0), changes=changes, random_candidates=random_candidates
    )


def test_candidates_are_the_neighbourhood_and_distinct_seeded_draws():
    graph = LazyModeGraph(SPACE)
    current = SPACE.mode(100)
    scheduler = local_scheduler(changes=1, random_candidates=6)
    found = scheduler.candidates(SPACE, graph, current, np.random.default_rng(3))
    toggles = [len(m.active ^ current.active) for m in found]
    near = [m for m, k in zip(found, toggles, strict=True) if k <= 1]
    assert current in found
    assert len(near) == len(current.active) + (9 - len(current.active)) + 1  # every toggle
    assert len(found) == len(near) + 6 == len(set(found))
    assert [m.number for m in found] == sorted(m.number for m in found)
    again = scheduler.candidates(SPACE, graph, current, np.random.default_rng(3))
    assert again == found
    assert scheduler.candidates(SPACE, graph, current, np.random.default_rng(4)) != found


def test_candidates_keep_only_allowed_switches():
    graph = ModeGraph.within_changes(SPACE, 1)
    current = SPACE.mode(100)
    scheduler = local_scheduler(changes=2, random_candidates=5)
    found = scheduler.candidates(SPACE, graph, current, np.random.default_rng(0))
    assert set(found) == set(graph.successors(current))


@pytest.mark.parametrize("value", [-1, 1.5, True])
def test_bad_neighbourhood_sizes_are_refused(value):
    with pytest.raises(ParameterError, match="must be an integer >= 0"):
        local_scheduler(changes=value, random_candidates=0)


@settings(max_examples=12, deadline=None)
@given(
    st.lists(st.floats(-0.25, 0.25), min_size=7, max_size=7),
    st.sampled_from([0.02, 0.05]),
    st.integers(1, 5),
)
def test_local_search_over_every_row_is_the_exact_search(train_model, offsets, c_s, current):
    space = train_space()
    guards = (SupportPolygonGuard(train_model), DeterminantGuard(c_s))
    stored = train_system(train_model, obstacle_velocity=(0.02, -0.01), flow_guards=guards)
    lazy = train_system(
        train_model,
        obstacle_velocity=(0.02, -0.01),
        flow_guards=guards,
        graph=LazyModeGraph(space, [CommonSupportGuard(train_model)]),
    )
    prediction = PredictionSettings(1.0, 0.1)
    exhaustive = ExhaustiveScheduler(prediction)
    local = LocalSearchScheduler(prediction, changes=space.n_rows, random_candidates=0)
    mode = space.mode(current)
    context = DecisionContext(np.array(TRAIN_START) + np.array(offsets), 0.7, mode, mode)
    decisions = decide_both(stored, exhaustive, local, context, candidate_system=lazy)
    if decisions is None:
        return
    expected, found = decisions
    assert found.candidates == expected.candidates
    assert found.chosen == expected.chosen
    assert set(found.costs) == set(expected.costs)
    for candidate, cost in expected.costs.items():
        assert found.costs[candidate] == pytest.approx(cost, rel=1e-9)


def test_descents_search_again_around_the_best_mode_found(train_model):
    """changes = 1 from a mode with three axles down reaches only it and all four down;
    where all four down is the best, a second search adds its neighbours (the other
    three-axle modes, switches from the current mode) and is the exhaustive search over
    every mode; a search never chooses worse than the one before."""
    space = train_space()
    guards = (SupportPolygonGuard(train_model), DeterminantGuard(0.02))
    system = train_system(train_model, obstacle_velocity=(0.02, -0.01), flow_guards=guards)
    prediction = PredictionSettings(1.0, 0.1)
    once = LocalSearchScheduler(prediction, changes=1, random_candidates=0)
    again = LocalSearchScheduler(prediction, changes=1, random_candidates=0, descents=3)
    exhaustive = ExhaustiveScheduler(prediction)
    rng = np.random.default_rng(5)
    moved = 0
    for _ in range(24):
        current = space.mode(int(rng.integers(2, space.count + 1)))  # three axles down
        assert len(current.active) == 3
        q = np.array(TRAIN_START) + rng.uniform(-0.2, 0.2, 7)
        context = DecisionContext(q, 0.7, current, current)
        try:
            first = once.decide(system, context, np.random.default_rng(0))
        except NoFeasibleModeError:  # the current mode fails too: so does every search
            with pytest.raises(NoFeasibleModeError):
                again.decide(system, context, np.random.default_rng(0))
            continue
        found = again.decide(system, context, np.random.default_rng(0))
        assert {m.number for m in first.candidates} == {1, current.number}
        if first.fallback or first.chosen != space.mode(1):
            assert found.candidates == first.candidates  # the best stayed: no second search
            assert found.chosen == first.chosen
            continue
        moved += 1
        reference = exhaustive.decide(system, context, np.random.default_rng(0))
        assert set(found.candidates) == set(system.graph.successors(current)) | {current}
        assert found.chosen == reference.chosen
        assert found.chosen_cost == pytest.approx(reference.chosen_cost, rel=1e-12)
        assert found.chosen_cost <= first.chosen_cost
    assert moved >= 2


def test_descents_below_one_are_refused():
    with pytest.raises(ParameterError, match="descents must be an integer >= 1, got 0"):
        LocalSearchScheduler(PredictionSettings(1.0, 0.1), descents=0)


def test_a_later_descent_predicts_only_the_candidates_the_earlier_ones_did_not(
    train_model, monkeypatch
):
    """Each mode is predicted once per decision, and the decision is the one a search
    over every candidate from scratch takes (same choice, same costs)."""
    space = train_space()
    guards = (SupportPolygonGuard(train_model), DeterminantGuard(0.02))
    system = train_system(train_model, obstacle_velocity=(0.02, -0.01), flow_guards=guards)
    prediction = PredictionSettings(1.0, 0.1)
    again = LocalSearchScheduler(
        prediction, changes=1, random_candidates=0, descents=3, cost_is_nonnegative=True
    )
    predicted: list[int] = []
    original = type(again._search)._predict

    def counting(self, system, context, modes, bound):
        predicted.extend(mode.number for mode in modes)
        return original(self, system, context, modes, bound)

    rng = np.random.default_rng(5)
    moved = 0
    for _ in range(24):
        current = space.mode(int(rng.integers(2, space.count + 1)))
        context = DecisionContext(
            np.array(TRAIN_START) + rng.uniform(-0.2, 0.2, 7), 0.7, current, current
        )
        predicted.clear()
        with monkeypatch.context() as patched:
            patched.setattr(type(again._search), "_predict", counting)
            try:
                found = again.decide(system, context, np.random.default_rng(0))
            except NoFeasibleModeError:
                continue
        assert len(predicted) == len(set(predicted))  # none predicted twice
        if len(found.candidates) <= 2:
            continue  # one search: nothing to reuse
        moved += 1
        scratch = again._search.decide_among(system, context, found.candidates)
        assert found.chosen == scratch.chosen
        assert found.chosen_cost == pytest.approx(scratch.chosen_cost, rel=1e-12)
        for mode, cost in found.costs.items():  # a bounded one is worse than the chosen
            assert cost == pytest.approx(scratch.costs[mode], rel=1e-12)
        assert set(found.costs) | set(found.bounded) | set(found.rejections) == set(
            found.candidates
        )
    assert moved >= 2
