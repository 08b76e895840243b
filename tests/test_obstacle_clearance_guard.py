"""The predicted obstacle clearance as a flow guard: numpy against a dense sampling of the
bodies, compiled against numpy, predicted as the policy says."""

from __future__ import annotations

import numpy as np
import pytest
from models import TRAIN_START, train_space, train_system

from hybridkit import (
    CompiledGuardMargin,
    LinearMotion,
    ObstacleClearanceGuard,
    PredictionSettings,
    ZeroCost,
    evaluate_mode,
    predict_batch,
    runs_compiled,
)
from hybridkit.backend import flow_margins, guard_margin
from hybridkit.errors import DimensionError, ModelDefinitionError, ParameterError

OBSTACLE = LinearMotion([-0.3, 0.05], [0.02, -0.01])


def _sampled_clearance(model, q, centre, obstacle_radius):
    """The least distance from ``centre`` to 20001 points along each capsule's segment,
    less the capsule's and the obstacle's radii."""
    ends = model.unchecked.collision_ends(q)
    count = len(model.collision_body_names)
    s = np.linspace(0.0, 1.0, 20001)[:, None]
    least = np.inf
    for b in range(count):
        points = ends[b] + s * (ends[count + b] - ends[b])
        gap = np.hypot(*(points - centre).T).min() - model.collision_radii[b]
        least = min(least, gap)
    return least - obstacle_radius


def test_the_margin_is_the_bodies_clearance_from_the_obstacle(capsule_model):
    guard = ObstacleClearanceGuard(capsule_model, OBSTACLE, 0.02, safety=0.01)
    mode = train_space().mode(1)
    rng = np.random.default_rng(3)
    for _ in range(20):
        q = np.array(TRAIN_START) + rng.normal(0.0, 0.3, 7)
        t = float(rng.uniform(0.0, 10.0))
        kinematics = evaluate_mode(capsule_model, q, mode)
        expected = _sampled_clearance(capsule_model, q, OBSTACLE.at(t), 0.02) - 0.01
        assert guard.margin(kinematics, t) == pytest.approx(expected, abs=1e-5)
    assert "clearance" in guard.explain(kinematics, t)


def test_its_compiled_form_records_the_same_margins(capsule_model):
    guard = ObstacleClearanceGuard(capsule_model, OBSTACLE, 0.02)
    system = train_system(capsule_model, flow_guards=(guard,), cost=ZeroCost())
    assert runs_compiled(system), system.backend_report().reason
    compiled = flow_margins(system)
    numpy = flow_margins(_numpy(system))
    rng = np.random.default_rng(5)
    for _ in range(10):
        q = np.array(TRAIN_START) + rng.normal(0.0, 0.3, 7)
        t = float(rng.uniform(0.0, 10.0))
        kinematics = evaluate_mode(capsule_model, q, train_space().mode(2))
        np.testing.assert_allclose(compiled(kinematics, t), numpy(kinematics, t), atol=1e-12)
        assert compiled(kinematics, t)[0] == pytest.approx(guard.margin(kinematics, t), abs=1e-12)


def _numpy(system):
    from dataclasses import replace

    return replace(system, backend="numpy")


def test_a_prediction_meets_the_obstacle_where_the_policy_puts_it(capsule_model):
    # an obstacle heading for the train at 5 cm/s: frozen, it is never met over 2 s;
    # moved on at its velocity it is, at the same sample compiled and in numpy
    start = np.array(TRAIN_START)
    ends = capsule_model.unchecked.collision_ends(start)
    tractor = ends[0]
    motion = LinearMotion(tractor + np.array([0.0, 0.12]), [0.0, -0.05])
    guard = ObstacleClearanceGuard(capsule_model, motion, 0.01)
    system = train_system(capsule_model, flow_guards=(guard,), cost=ZeroCost())
    modes = list(train_space())
    for policy, met in (("frozen", False), ("constant_velocity", True)):
        settings = PredictionSettings(2.0, 0.1, policy)
        compiled = predict_batch(system, start, 0.0, modes, settings)
        reference = predict_batch(_numpy(system), start, 0.0, modes, settings)
        for a, b in zip(compiled, reference, strict=True):
            assert (a.violation is not None) == (b.violation is not None) == met
            if met:
                assert a.violation.guard == b.violation.guard == guard.name
                assert a.violation.time == b.violation.time
                assert a.violation.margin == pytest.approx(b.violation.margin, abs=1e-12)
                # it is met once the gap of 12 cm less the radii has closed at 5 cm/s
                assert 0.5 < a.violation.time < 2.0


def test_a_guard_that_cannot_measure_is_refused(capsule_model, train_model):
    with pytest.raises(ModelDefinitionError, match="declares no collision bodies"):
        ObstacleClearanceGuard(train_model, OBSTACLE, 0.02)
    with pytest.raises(DimensionError):
        ObstacleClearanceGuard(capsule_model, LinearMotion([0.0, 0.0, 0.0], [0, 0, 0]), 0.02)
    with pytest.raises(ParameterError, match=r"obstacle_radius = -0.1 m"):
        ObstacleClearanceGuard(capsule_model, OBSTACLE, -0.1)
    with pytest.raises(ParameterError, match=r"safety = nan m"):
        ObstacleClearanceGuard(capsule_model, OBSTACLE, 0.02, safety=float("nan"))


class _Unmeasured:
    """A live source that has lost its measurement once ``lost`` is set: reads fail."""

    lost = False

    def at(self, t):
        if self.lost:
            raise RuntimeError(f"read at t = {t}")
        return OBSTACLE.at(t)


class _Lost:
    """A live source whose measurement is lost (NaN) after t = 1 s."""

    def at(self, t):
        return OBSTACLE.at(t) if t <= 1.0 else np.array([np.nan, 0.0])


def test_its_kernel_alone_reads_the_obstacle_at_the_instant_asked(capsule_model):
    # what a run's stop guard and clearance channel evaluate at every sample and step
    guard = ObstacleClearanceGuard(capsule_model, OBSTACLE, 0.02, safety=0.004)
    system = train_system(capsule_model, stop_guards=(guard,), cost=ZeroCost())
    compiled = guard_margin(system, guard)
    assert compiled != guard.margin  # the kernel, not the numpy form
    rng = np.random.default_rng(8)
    negative = 0
    for _ in range(200):
        q = np.array(TRAIN_START) + rng.normal(0.0, 0.3, 7)
        t = float(rng.uniform(0.0, 20.0))
        kinematics = evaluate_mode(capsule_model, q, train_space().mode(1))
        expected = guard.margin(kinematics, t)
        assert compiled(kinematics, t) == pytest.approx(expected, abs=1e-12)
        negative += int(expected < 0.0)
    assert negative > 10  # contacts were among the margins compared


def test_its_kernel_alone_compiles_without_reading_a_live_source(capsule_model):
    lost = ObstacleClearanceGuard(capsule_model, _Lost(), 0.02)
    margin = CompiledGuardMargin(capsule_model, lost)
    source = _Unmeasured()
    unmeasured = CompiledGuardMargin(
        capsule_model, ObstacleClearanceGuard(capsule_model, source, 0.02)
    )
    source.lost = True
    unmeasured.warm_up()  # compiles, reads nothing
    with pytest.raises(RuntimeError, match=r"read at t = 0\.5"):
        unmeasured(np.array(TRAIN_START), t=0.5)
    q = np.array(TRAIN_START)
    assert np.isfinite(margin(q, t=1.0))
    assert np.isnan(margin(q, t=1.5))  # a lost measurement is a violated guard, not inf


def test_a_source_giving_the_wrong_number_of_values_is_refused_by_name(capsule_model):
    class Short:
        def at(self, t):
            return np.zeros(3) if t > 1.0 else np.zeros(2)

    short = ObstacleClearanceGuard(capsule_model, Short(), 0.02)
    margin = CompiledGuardMargin(capsule_model, short)
    with pytest.raises(DimensionError, match=r"parameters of guard .* at t = 2 s has shape \(3,\)"):
        margin(np.array(TRAIN_START), t=2.0)
