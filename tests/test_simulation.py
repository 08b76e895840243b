"""The hybrid system end to end on the trailer train: nothing in hybridkit is snake-shaped."""

from __future__ import annotations

import dataclasses
import pickle
from dataclasses import dataclass

import numpy as np
import pytest
from models import TRAIN_START, memory_cache, trailer_train, train_space, train_system

from hybridkit import (
    DeterminantGuard,
    ExhaustiveScheduler,
    FixedScheduler,
    FlowGuard,
    PredictionSettings,
    RandomScheduler,
    SimulationResult,
    SimulationSettings,
    SupportPolygonGuard,
    simulate,
)
from hybridkit.errors import (
    IntegrationError,
    NonFiniteStateError,
    ParameterError,
    ResultFormatError,
)
from hybridkit.running import simulation as simulation_module


@dataclass(frozen=True)
class HeadingChannel:
    def __call__(self, q, t):
        return float(q[2])


def optimal_run(train_model, duration=6.0, seed=0):
    guards = (SupportPolygonGuard(train_model), DeterminantGuard(0.03))
    system = train_system(train_model, obstacle_velocity=(0.02, -0.01), flow_guards=guards)
    space = train_space()
    scheduler = ExhaustiveScheduler(PredictionSettings(1.0, 0.1))
    q0 = np.array(TRAIN_START) + np.array([0.03, -0.02, 0.04, 0, 0, 0, 0])
    settings = SimulationSettings(duration=duration, dt=0.1, switch_period=1.0)
    return system, simulate(
        system, scheduler, q0, space.mode(1), settings, {"heading": HeadingChannel()}, seed
    )


def test_trailer_train_derives_schedules_and_simulates(train_model):
    system, result = optimal_run(train_model)
    assert result.times.size == 61
    assert result.times[-1] == pytest.approx(6.0)
    assert len(result.decisions) == 6
    assert result.stopped_by == ""
    # eq. (7) across switches: e(t) = exp(-t) e(0) whatever the modes
    desired = np.array([system.reference.value(t) for t in result.times])
    error = result.w - desired
    np.testing.assert_allclose(error, np.exp(-result.times)[:, None] * error[0], atol=1e-7)
    # every decision chose a feasible mode; det stays above c_s along the run
    assert all(not d.fallback for d in result.decisions)
    assert result.det.min() > 0.03
    # recorded by the compiled glue (its own det, by Cholesky): equal to rounding
    np.testing.assert_allclose(
        result.guard_margins["eq. (12) det(A~^T A~) > c_s"], result.det - 0.03, rtol=1e-12
    )
    np.testing.assert_array_equal(result.channels["heading"], result.q[:, 2])


def test_runs_are_deterministic_and_arguments_pickle(train_model):
    system = train_system(train_model, flow_guards=(DeterminantGuard(0.03),))
    space = train_space()
    scheduler = RandomScheduler()
    settings = SimulationSettings(duration=4.0, dt=0.1, switch_period=0.5)
    arguments = (system, scheduler, np.array(TRAIN_START), space.mode(1), settings)
    first = simulate(*arguments, seed=3)
    second = simulate(*pickle.loads(pickle.dumps(arguments)), seed=3)
    other = simulate(*arguments, seed=4)
    assert first.equals(second, include_timing=False)
    assert not np.array_equal(first.modes, other.modes)


def test_results_round_trip_without_loss(train_model, tmp_path):
    _, result = optimal_run(train_model, duration=3.0)
    result.save_csv(tmp_path / "run.csv")
    result.save_npz(tmp_path / "run.npz")
    assert (tmp_path / "run.decisions.csv").exists()
    from_csv = SimulationResult.load_csv(tmp_path / "run.csv")
    from_npz = SimulationResult.load_npz(tmp_path / "run.npz")
    assert from_csv.equals(result)
    assert from_npz.equals(result)
    assert from_csv.decisions[0].rejected_by == result.decisions[0].rejected_by


def test_unreadable_results_are_refused(tmp_path):
    (tmp_path / "bad.csv").write_text("# something else\nt\n1\n")
    with pytest.raises(ResultFormatError, match=r"bad\.csv has no integrity line"):
        SimulationResult.load_csv(tmp_path / "bad.csv")
    from hybridkit import write_csv

    write_csv(tmp_path / "other.csv", {"t": [1.0]}, "something else", integrity=True)
    with pytest.raises(ResultFormatError, match=r"does not start with 'hybridkit-result 1'"):
        SimulationResult.load_csv(tmp_path / "other.csv")
    with pytest.raises(ResultFormatError, match="cannot read result archive"):
        SimulationResult.load_npz(tmp_path / "missing.npz")


def test_stop_guard_ends_the_run_at_the_crossing(train_model):
    @dataclass(frozen=True)
    class Timer(FlowGuard):
        name: str = "timer"

        def margin(self, kinematics, t):
            return 1.234 - t

    system = train_system(train_model, stop_guards=[Timer()])
    space = train_space()
    settings = SimulationSettings(duration=3.0, dt=0.1, switch_period=1.0)
    result = simulate(
        system, FixedScheduler(space.mode(1)), np.array(TRAIN_START), space.mode(1), settings
    )
    assert result.times[-1] == pytest.approx(1.234, abs=1e-9)
    assert result.times[-2] == pytest.approx(1.2)
    assert result.stopped_by == "stop guard 'timer' reached zero at t = 1.234 s"


def test_errors_stop_the_run_when_asked(train_model):
    system = train_system(train_model)
    space = train_space()
    settings = SimulationSettings(duration=2.0, dt=0.1, switch_period=1.0)
    q0 = np.zeros(7)  # singular: every axle parallel
    with pytest.raises(Exception, match="singular configuration in mode 1"):
        simulate(system, FixedScheduler(space.mode(1)), q0, space.mode(1), settings)
    result = simulate(
        system, FixedScheduler(space.mode(1)), q0, space.mode(1), settings, on_error="stop"
    )
    assert result.times.size == 0
    assert result.stopped_by.startswith(
        "SingularConfigurationError: singular configuration in mode 1"
    )


def test_non_finite_state_names_the_step_and_quantity(train_model, monkeypatch):
    system = dataclasses.replace(train_system(train_model), backend="numpy")  # poisoned below
    space = train_space()
    settings = SimulationSettings(duration=3.0, dt=0.1, switch_period=1.0)
    original = type(system).evaluate

    def poisoned(self, q, t, mode, cost=None):
        evaluation = original(self, q, t, mode, cost)
        if t > 1.5:
            evaluation.control.u[0] = np.nan
        return evaluation

    monkeypatch.setattr(type(system), "evaluate", poisoned)
    with pytest.raises(
        NonFiniteStateError, match=r"non-finite input u / rate w' at step 1 \(t = 1\.[5-9]\d* s\)"
    ):
        simulate(
            system, FixedScheduler(space.mode(1)), np.array(TRAIN_START), space.mode(1), settings
        )


def test_integrator_failure_is_reported(train_model, monkeypatch):
    # solve_ivp's failure (a compiled flow declines such a piece, handing it to solve_ivp)
    system = dataclasses.replace(train_system(train_model), backend="numpy")
    space = train_space()

    class Failed:
        status = -1
        message = "Required step size is less than spacing between numbers."

    monkeypatch.setattr(simulation_module, "solve_ivp", lambda *a, **k: Failed())
    with pytest.raises(
        IntegrationError, match=r"integration failed in step 0 \(mode 1 .*Required step size"
    ):
        simulate(
            system,
            FixedScheduler(space.mode(1)),
            np.array(TRAIN_START),
            space.mode(1),
            SimulationSettings(1.0, 0.1, 1.0),
        )


def test_settings_and_initial_state_validation(train_model):
    system = train_system(train_model)
    space = train_space()
    with pytest.raises(ParameterError, match="dt = 2 s is longer than duration = 1 s"):
        SimulationSettings(1, 2, 1)
    with pytest.raises(ParameterError, match="method 'Euler' is unknown"):
        SimulationSettings(1, 0.1, 1, method="Euler")  # type: ignore[arg-type]
    from hybridkit.errors import DimensionError, NonFiniteValueError

    with pytest.raises(DimensionError, match=r"q has shape \(3,\), expected \(7,\)"):
        simulate(
            system,
            FixedScheduler(space.mode(1)),
            [0, 0, 0],
            space.mode(1),
            SimulationSettings(1, 0.1, 1),
        )
    with pytest.raises(NonFiniteValueError, match="q must be finite"):
        simulate(
            system,
            FixedScheduler(space.mode(1)),
            [0, 0, np.nan, 0, 0, 0, 0],
            space.mode(1),
            SimulationSettings(1, 0.1, 1),
        )


def test_compiled_model_is_shared_through_the_cache():
    cache = memory_cache()
    a = trailer_train().compile(cache)
    b = trailer_train().compile(cache)
    assert a.key == b.key
    assert len(cache.entries) == 1
