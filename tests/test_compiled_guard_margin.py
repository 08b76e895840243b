"""A guard's kernel run on its own (``CompiledGuardMargin``), and a self-collision guard
over some of the model's pairs: both against the numpy forms."""

from __future__ import annotations

import pickle

import numpy as np
import pytest
from models import train_space

from hybridkit import (
    CompiledGuardMargin,
    DeterminantGuard,
    JointLimitGuard,
    SelfCollisionGuard,
    SupportPolygonGuard,
    compiled_guard_margin,
    evaluate_mode,
    pair_clearances,
)
from hybridkit.errors import DimensionError, ParameterError


def shapes(count, seed):
    rng = np.random.default_rng(seed)
    return np.hstack([rng.uniform(-0.5, 0.5, (count, 3)), rng.uniform(-2.8, 2.8, (count, 4))])


def test_a_guard_over_some_pairs_is_the_least_clearance_of_those_pairs(capsule_model):
    pairs = len(capsule_model.collision_pairs)
    assert pairs >= 2
    chosen = (pairs - 1, 0)
    guard = SelfCollisionGuard(capsule_model, pairs=chosen)
    np.testing.assert_array_equal(guard.checked, capsule_model.collision_pairs[[pairs - 1, 0]])
    mode = train_space().mode(1)
    for q in shapes(50, 1):
        every = pair_clearances(capsule_model, capsule_model.unchecked.collision_ends(q))
        kinematics = evaluate_mode(capsule_model, q, mode)
        assert guard.margin(kinematics, 0.0) == min(every[pairs - 1], every[0])
        assert SelfCollisionGuard(capsule_model).margin(kinematics, 0.0) == every.min()


@pytest.mark.parametrize("pairs", [(), (0, 0), (-1,), (99,)])
def test_pairs_that_are_not_the_models_are_refused_by_name(capsule_model, pairs):
    with pytest.raises(ParameterError, match=r"pairs must be distinct indices into the model's"):
        SelfCollisionGuard(capsule_model, pairs=pairs)


def test_each_guards_kernel_alone_equals_its_numpy_margin(capsule_model):
    guards = [
        SelfCollisionGuard(capsule_model),
        SelfCollisionGuard(capsule_model, pairs=(0,)),
        JointLimitGuard(capsule_model, 1.2),
        DeterminantGuard(0.05),
    ]
    compiled = [CompiledGuardMargin(capsule_model, guard) for guard in guards]
    negative = 0
    for number, q in enumerate(shapes(200, 2)):
        mode = train_space().mode(1 + number % train_space().count)
        kinematics = evaluate_mode(capsule_model, q, mode)
        for guard, margin in zip(guards, compiled, strict=True):
            expected = guard.margin(kinematics, 0.0)
            got = margin(q, kinematics.det, mode.rows)
            assert got == pytest.approx(expected, rel=1e-12, abs=1e-14)
            negative += int(expected < 0)
    assert negative > 50  # violations were among the margins compared


def test_a_compiled_margin_survives_pickling(capsule_model):
    margin = CompiledGuardMargin(capsule_model, SelfCollisionGuard(capsule_model))
    q = shapes(1, 3)[0]
    expected = margin(q)
    copy = pickle.loads(pickle.dumps(margin))
    assert copy(q) == expected


def test_a_guard_reading_the_support_polygon_has_no_kernel_alone(capsule_model):
    guard = SupportPolygonGuard(capsule_model)
    assert compiled_guard_margin(capsule_model, guard) is None
    with pytest.raises(ParameterError, match=r"has no compiled form that runs on its own"):
        CompiledGuardMargin(capsule_model, guard)


def test_a_guard_that_changed_its_numpy_maths_is_refused_its_parents_kernel(capsule_model):
    class Stricter(SelfCollisionGuard):
        def margin(self, kinematics, t):
            return super().margin(kinematics, t) - 0.01

    guard = Stricter(capsule_model)
    assert compiled_guard_margin(capsule_model, guard) is None
    with pytest.raises(ParameterError, match=r"overrides margin but inherits"):
        CompiledGuardMargin(capsule_model, guard)


def test_a_q_of_the_wrong_length_is_refused_by_name(capsule_model):
    margin = CompiledGuardMargin(capsule_model, SelfCollisionGuard(capsule_model))
    with pytest.raises(DimensionError, match="q"):
        margin(np.zeros(5))
    assert margin(shapes(1, 3)[0]) == pytest.approx(
        SelfCollisionGuard(capsule_model).margin(
            evaluate_mode(capsule_model, shapes(1, 3)[0], train_space().mode(1)), 0.0
        ),
        abs=1e-12,
    )
