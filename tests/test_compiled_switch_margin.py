"""Eq. (10)'s compiled form (``common_support_kernel``, run by ``CompiledSwitchMargins``
for all the candidates of a decision in one call) against Qhull's polygons and the numpy
``margin_batch``; a decision's switch checks on both paths; the graphs' ``guards_from``."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from models import TRAIN_START, train_space, train_system

from hybridkit import (
    CommonSupportGuard,
    DecisionContext,
    LazyModeGraph,
    Mode,
    ModeGraph,
    ModeSpace,
)
from hybridkit.backend import runs_compiled, switch_margin_batch
from hybridkit.errors import UnknownModeError
from hybridkit.guards.static_stability import common_support_kernel
from hybridkit.kernels.compile import compiled
from hybridkit.kernels.switch_margin import CompiledSwitchMargins, compiled_switch_margins
from hybridkit.kinematics.batch import row_masks
from hybridkit.kinematics.support_polygon import support_margin
from hybridkit.modes import lazy_graph
from hybridkit.modes.graph import Transition
from hybridkit.scheduling.decision import first_switch_violation, switch_violations


def shapes(count, seed):
    rng = np.random.default_rng(seed)
    return np.hstack([rng.uniform(-0.5, 0.5, (count, 3)), rng.uniform(-1.2, 1.2, (count, 4))])


def test_the_kernel_is_qhulls_signed_distance_for_every_row_set():
    # eight points on four rows (two per row), every source and target row set,
    # degenerate sets included: one row (a segment), points on a line, none (-inf)
    rng = np.random.default_rng(3)
    kernel = compiled(common_support_kernel)
    rows = np.repeat(np.arange(4), 2).astype(float)
    sets = np.array([[(k >> r) & 1 for r in range(4)] for k in range(16)], dtype=float)
    work, indices, flags = np.zeros(32), np.zeros(40, dtype=np.int64), np.zeros(8, dtype=bool)
    line = np.column_stack([np.linspace(-1, 1, 8), 0.5 * np.linspace(-1, 1, 8)])
    cases = [rng.uniform(-1, 1, (8, 2)) for _ in range(20)] + [line]
    checked = 0
    for support in cases:
        centre = rng.uniform(-0.6, 0.6, 2)
        for source in sets:
            out = np.zeros(len(sets))
            kernel(np.zeros(1), support, centre, source, sets, rows, out, work, indices, flags)
            for target, margin in zip(sets, out, strict=True):
                on = (source > 0.5) & (target > 0.5)
                expected = support_margin(centre, support[on[rows.astype(int)]])
                if np.isinf(expected):
                    assert margin == expected
                else:
                    assert margin == pytest.approx(expected, abs=1e-12)
                    checked += 1
    assert checked > 3500


def test_the_runner_equals_numpy_margins_on_every_switch(train_model):
    guard = CommonSupportGuard(train_model)
    runner = CompiledSwitchMargins(train_model, guard)
    modes = tuple(train_space())
    negative = 0
    for q in shapes(40, 4):
        for source in modes:
            numpy_margins = guard.margin_batch(q, 0.0, source, modes)
            scalar = [guard.margin(q, 0.0, source, target) for target in modes]
            np.testing.assert_allclose(runner(q, source, modes), numpy_margins, atol=1e-12)
            np.testing.assert_allclose(numpy_margins, scalar, atol=1e-12)
            negative += int(np.sum(numpy_margins < 0.0))
    assert negative > 50  # both signs are exercised
    assert runner(shapes(1, 5)[0], modes[0], ()).shape == (0,)


def test_a_decision_rejects_the_same_switches_on_both_paths(train_model):
    system = train_system(train_model)
    numpy_system = dataclasses.replace(system, backend="numpy")
    assert runs_compiled(system)
    assert not runs_compiled(numpy_system)
    modes = tuple(train_space())
    rejected = 0
    for q in shapes(30, 6):
        for source in modes:
            context = DecisionContext(q, 0.0, source, source)
            compiled_found = switch_violations(system, context, modes)
            numpy_found = switch_violations(numpy_system, context, modes)
            one_by_one = {
                t: v for t in modes if (v := first_switch_violation(system, context, t)) is not None
            }
            assert list(compiled_found) == list(numpy_found) == list(one_by_one)
            for target, violation in compiled_found.items():
                assert violation.guard == one_by_one[target].guard
                assert violation.margin == pytest.approx(one_by_one[target].margin, abs=1e-12)
                assert violation.where == f"switch {source.number} -> {target.number}"
            rejected += len(compiled_found)
    assert rejected > 50


def test_a_guard_that_changes_its_numpy_maths_is_checked_in_numpy(train_model):
    @dataclasses.dataclass(frozen=True)
    class Stricter(CommonSupportGuard):
        def margin_batch(self, q, t, source, targets):
            return super().margin_batch(q, t, source, targets) - 0.01

    guard = Stricter(train_model)
    assert compiled_switch_margins(train_model, guard) is None
    system = train_system(train_model)
    q, modes = np.array(TRAIN_START), tuple(train_space())
    np.testing.assert_allclose(
        switch_margin_batch(system, guard, q, 0.0, modes[0], modes),
        CommonSupportGuard(train_model).margin_batch(q, 0.0, modes[0], modes) - 0.01,
        atol=1e-15,
    )


def test_guards_from_is_each_switchs_guards_and_names_an_unknown_switch(train_model):
    guard = CommonSupportGuard(train_model)
    space = train_space()
    modes = tuple(space)
    stored = ModeGraph.complete(space, [guard])
    lazy = LazyModeGraph(space, [guard], changes=1)
    for graph in (stored, lazy):
        for source in modes:
            targets = graph.successors(source)
            assert graph.guards_from(source, targets) == tuple(
                graph.guard(Transition(source, t)) for t in targets
            )
    source = modes[1]
    far = next(t for t in modes if len(t.active ^ source.active) > 1)
    with pytest.raises(UnknownModeError, match=f"{source.number} -> {far.number}"):
        lazy.guards_from(source, (source, far))
    chain = ModeGraph.from_transitions(space, [(modes[0], modes[1])])
    with pytest.raises(UnknownModeError, match=f"{modes[0].number} -> {modes[2].number}"):
        chain.guards_from(modes[0], (modes[1], modes[2]))


def test_row_masks_mark_each_modes_active_rows():
    modes = tuple(train_space())
    masks = row_masks(modes, 4)
    expected = np.array([[1.0 if r in m.active else 0.0 for r in range(4)] for m in modes])
    np.testing.assert_array_equal(masks, expected)
    assert row_masks((), 4).shape == (0, 4)


def test_a_guards_runner_is_built_once_and_forgotten_with_the_guard(train_model):
    """A sweep builds a system, so guards, per scenario: their runners must not pile up."""
    import gc

    from hybridkit.kernels import switch_margin

    guard = CommonSupportGuard(train_model)
    runner = compiled_switch_margins(train_model, guard)
    assert runner is not None
    assert runner.name == guard.name
    assert compiled_switch_margins(train_model, guard) is runner  # built once
    key = (train_model.key, id(guard))
    assert key in switch_margin._RUNNERS
    del guard, runner
    gc.collect()
    assert key not in switch_margin._RUNNERS


def test_a_decisions_recorded_switch_margins_are_those_it_screened(train_model):
    """The chosen switch's margins a decision records come from the same compiled call
    as its screen, and agree with each guard's own numpy margin."""
    from hybridkit.scheduling.decision import switch_margins

    system = train_system(train_model)
    modes = tuple(train_space())
    checked = 0
    for q in shapes(10, 7):
        for source in modes[:4]:
            context = DecisionContext(q, 0.0, source, source)
            for target in modes:
                recorded = switch_margins(system, context, target)
                guards = system.graph.guard(Transition(source, target))
                assert list(recorded) == [guard.name for guard in guards]
                for guard in guards:
                    screened = switch_margin_batch(system, guard, q, 0.0, source, (target,))
                    assert recorded[guard.name] == float(screened[0])
                    own = guard.margin(q, 0.0, source, target)
                    assert recorded[guard.name] == pytest.approx(own, abs=1e-12)
                    checked += 1
    assert checked > 100


def test_a_complete_lazy_graph_lists_its_modes_once_and_still_names_a_stranger(
    train_model, monkeypatch
):
    """Every mode may switch to every other: the listing is built once (an exhaustive
    decision asks it each time) and its modes are known members; a mode whose number
    the space gives other rows is still refused, by name. Checking switches builds no
    listing (a local search checks a few of a 20-link snake's 524 097 modes). The
    listings of the last four spaces are kept, the oldest dropped first."""
    monkeypatch.setattr(lazy_graph, "_LISTINGS", {})
    space = train_space()
    lazy = LazyModeGraph(space, [CommonSupportGuard(train_model)])
    modes = (space.mode(1), space.mode(3))
    assert lazy.guards_from(modes[0], modes) == (lazy.switch_guards(),) * 2
    assert lazy_graph._LISTINGS == {}
    first = lazy.successors(space.mode(1))
    assert first == tuple(space)
    assert lazy.successors(space.mode(2)) is first
    assert lazy.guards_from(first[0], first) == (lazy.switch_guards(),) * len(first)
    stranger = Mode(1, first[1].active)  # mode 1's number, mode 2's rows
    with pytest.raises(UnknownModeError, match=r"'1 -> 1'.*two modes of modes \(1\.\.5\)"):
        lazy.guards_from(first[0], (first[1], stranger))
    others = [ModeSpace(rows, min_active=1) for rows in (2, 3, 5, 6)]
    for other in others:  # four more spaces listed: the oldest, the train's, goes
        assert LazyModeGraph(other, []).successors(other.mode(1)) == tuple(other)
    assert list(lazy_graph._LISTINGS) == others
    relisted = lazy.successors(space.mode(1))  # listed afresh, the same modes
    assert relisted == first
    assert relisted is not first
