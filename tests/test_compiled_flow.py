"""The flow between switching instants in compiled code (hybridkit.kernels.flow) against
``solve_ivp``, the reference plant: the same states, the same stop at the same instant,
and ``solve_ivp`` wherever the kernel cannot evaluate the right-hand side."""

from __future__ import annotations

import gc
from dataclasses import dataclass

import numpy as np
import pytest
from models import TRAIN_START, train_space, train_system

import hybridkit.running.simulation as simulation
from hybridkit import (
    DeterminantGuard,
    ExpressionCost,
    FixedScheduler,
    FlowGuard,
    LinearMotion,
    ObstacleClearanceGuard,
    SimulationSettings,
    simulate,
)
from hybridkit.kernels.flow import CompiledFlow, compiled_flow
from hybridkit.kernels.plan import kernel_plan
from hybridkit.running.live_parameters import LiveParameters

SETTINGS = SimulationSettings(duration=12.0, dt=0.1, switch_period=1.0)


def stop_guards(model):
    """A falling det(A~^T A~) and an obstacle driven into the tractor: two stop guards
    with compiled forms, one reading a moving obstacle's centre."""
    obstacle = LinearMotion(np.array([0.6, 0.02]), np.array([-0.05, 0.0]))
    return [
        DeterminantGuard(0.1, name="det falls"),
        ObstacleClearanceGuard(model, obstacle, 0.05, name="obstacle reached"),
    ]


def run(system, settings=SETTINGS, mode_number=1):
    mode = train_space().mode(mode_number)
    return simulate(system, FixedScheduler(mode), np.array(TRAIN_START), mode, settings)


@pytest.fixture
def integrated_pieces(monkeypatch):
    """How many pieces the kernel integrated (the others went to ``solve_ivp``)."""
    counted = {"kernel": 0}
    original = CompiledFlow.integrate

    def counting(self, *arguments, **keywords):
        piece = original(self, *arguments, **keywords)
        counted["kernel"] += piece is not None
        return piece

    monkeypatch.setattr(CompiledFlow, "integrate", counting)
    return counted


def without_compiled_flow(monkeypatch):
    monkeypatch.setattr(simulation, "compiled_flow", lambda system: None)


@pytest.mark.parametrize("guards", ["det", "obstacle"])
def test_the_flow_matches_solve_ivp_and_stops_at_the_same_instant(
    capsule_model, monkeypatch, integrated_pieces, guards
):
    chosen = stop_guards(capsule_model)
    chosen = chosen[:1] if guards == "det" else chosen[1:]
    system = train_system(capsule_model, obstacle_velocity=(0.0, -0.01), stop_guards=chosen)
    assert compiled_flow(system) is not None
    compiled = run(system)
    pieces = integrated_pieces["kernel"]
    assert pieces >= 2  # the run's pieces went through the kernel
    without_compiled_flow(monkeypatch)
    reference = run(system)
    assert integrated_pieces["kernel"] == pieces  # and none of the reference run's
    assert compiled.stopped_by.split(" at t = ")[0] == reference.stopped_by.split(" at t = ")[0]
    assert compiled.stopped_by.startswith(f"stop guard {chosen[0].name!r} reached zero")
    assert 1.0 < reference.times[-1] < SETTINGS.duration - 1.0  # it stops mid-run
    assert compiled.times[-1] == pytest.approx(reference.times[-1], abs=1e-9)
    np.testing.assert_array_equal(compiled.times[:-1], reference.times[:-1])
    np.testing.assert_allclose(np.asarray(compiled.q), np.asarray(reference.q), atol=1e-8)
    np.testing.assert_array_equal(compiled.modes, reference.modes)


def test_a_run_to_its_end_matches_solve_ivp(capsule_model, monkeypatch, integrated_pieces):
    system = train_system(capsule_model, stop_guards=[DeterminantGuard(1e-4)])
    compiled = run(system, SimulationSettings(duration=6.0, dt=0.25, switch_period=1.5))
    assert integrated_pieces["kernel"] == 4
    without_compiled_flow(monkeypatch)
    reference = run(system, SimulationSettings(duration=6.0, dt=0.25, switch_period=1.5))
    assert compiled.stopped_by == reference.stopped_by == ""
    np.testing.assert_array_equal(compiled.times, reference.times)
    np.testing.assert_allclose(np.asarray(compiled.q), np.asarray(reference.q), atol=1e-8)


@dataclass(frozen=True)
class Timer(FlowGuard):
    """A stop guard of a user's, without a compiled form."""

    name: str = "timer"

    def margin(self, kinematics, t):
        return 1.234 - t


class Wavy:
    """A reference that is not linear in time."""

    def value(self, t):
        return np.array([0.01 * t, 0.01 * np.sin(t), 0.0])

    def rate(self, t):
        return np.array([0.01, 0.01 * np.cos(t), 0.0])


def test_solve_ivp_integrates_what_the_kernel_cannot_evaluate(capsule_model, integrated_pieces):
    linear = train_system(capsule_model, stop_guards=[DeterminantGuard(0.1)])
    assert compiled_flow(linear) is not None
    # a clock that stands still: the measurement stays fresh however long the kernels
    # above take to compile on a busy machine
    measured = LiveParameters("obstacle", 2, max_age=1.0, clock=lambda: 0.0)
    measured.push([0.6, 0.02], stamp=0.0)
    cases = {
        "a stop guard without a compiled form": train_system(capsule_model, stop_guards=[Timer()]),
        "a reference not linear in time": linear.with_reference(Wavy()),
        "a measured obstacle": train_system(
            capsule_model,
            stop_guards=[ObstacleClearanceGuard(capsule_model, measured, 0.05)],
        ),
    }
    for why, system in cases.items():
        assert compiled_flow(system) is None, why
    result = run(cases["a stop guard without a compiled form"])
    assert result.times[-1] == pytest.approx(1.234, abs=1e-9)
    assert integrated_pieces["kernel"] == 0
    run(linear, SimulationSettings(duration=2.0, dt=0.1, switch_period=1.0, method="DOP853"))
    assert integrated_pieces["kernel"] == 0  # another method: solve_ivp's own


def test_the_stop_guards_are_laid_out_once_per_system_and_forgotten_with_it(capsule_model):
    from hybridkit.kernels import plan as planning

    system = train_system(capsule_model, stop_guards=stop_guards(capsule_model))
    first = planning.kernel_plan(system, system.cost)
    assert [term.form.kernel.__name__ for term in first.stops] == [
        "determinant_kernel",
        "obstacle_clearance_kernel",
    ]
    assert first.stop_parameter_count == 2  # the obstacle's centre
    assert first.stop_sources == (system.stop_guards[1].obstacle,)
    assert planning.kernel_plan(system, system.cost).stops is first.stops  # laid out once
    other = train_system(capsule_model, stop_guards=[Timer()])
    assert planning.kernel_plan(other, other.cost).stops is None  # no compiled form
    planned = {id(system), id(other)}
    assert planned <= set(planning._STOP_LAYOUTS)
    del system, other, first
    gc.collect()
    assert not planned & set(planning._STOP_LAYOUTS)  # a sweep's systems do not pile up


def test_the_flow_reads_the_costs_parameters_and_no_flow_guards(capsule_model):
    """The flow shares the closed loop's plan, whose parameter vector holds the cost's
    parameters first and a flow guard's after them: a measured obstacle the flow guard
    reads leaves the flow compiled, which reads only the cost's scripted one."""
    measured = LiveParameters("obstacle", 2, max_age=1.0, clock=lambda: 0.0)
    measured.push([0.6, 0.02], stamp=0.0)
    guard = ObstacleClearanceGuard(capsule_model, measured, 0.05, name="measured obstacle")
    system = train_system(capsule_model, flow_guards=(guard,), stop_guards=[DeterminantGuard(0.1)])
    plan = kernel_plan(system, system.cost)
    (cost_obstacle,) = [t.parameters for t in system.cost.terms if isinstance(t, ExpressionCost)]
    assert plan.parameter_sources == (cost_obstacle, measured)
    assert plan.parameter_count == 4
    assert plan.cost_parameters() == ((cost_obstacle,), 2)
    assert compiled_flow(system) is not None
