"""A first run compiles its kernels in another process and goes on with numpy meanwhile
(issue 25): it switches to the kernels once they are ready, and decides as a compiled
run does."""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from compile_events import CompileEvents
from models import TRAIN_START, train_space, train_system

import hybridkit.backend as backend
from hybridkit import (
    BackgroundCompilation,
    DeterminantGuard,
    ExhaustiveScheduler,
    PredictionSettings,
    SimulationSettings,
    SupportPolygonGuard,
    compile_in_background,
    runs_compiled,
    simulate,
)
from hybridkit.errors import KernelCompileWarning
from hybridkit.kernels import loading, model_kernels
from hybridkit.kernels import prediction as compiled_prediction


@pytest.fixture
def empty_kernel_cache(tmp_path, monkeypatch):
    """A kernel cache with nothing in it, for this process and the ones it starts (the
    library's kernels stay where numba keeps them); no background compile left over."""
    monkeypatch.setenv("HYBRIDKIT_CACHE_DIR", str(tmp_path / "cache"))
    monkeypatch.setattr(loading, "_LOADED", {})
    monkeypatch.setattr(compiled_prediction, "_MODULES", {})
    monkeypatch.setattr(model_kernels, "_MODULES", {})
    monkeypatch.setattr(backend, "_BACKGROUND", [])
    monkeypatch.setattr(backend, "_FAILED", [])
    yield
    for compilation in backend._BACKGROUND:
        compilation.cancel()


class SwitchAfter:
    """A scheduler that waits for ``compilation`` before its decision number ``at``,
    and notes at every decision whether the run was compiled."""

    def __init__(self, scheduler, compilation, at):
        self.scheduler, self.compilation, self.at = scheduler, compilation, at
        self.compiled: list[bool] = []

    def decide(self, system, context, rng):
        if len(self.compiled) == self.at:
            assert self.compilation.wait(600.0)
        self.compiled.append(runs_compiled(system))
        return self.scheduler.decide(system, context, rng)


def train_run(model, scheduler):
    guards = (SupportPolygonGuard(model), DeterminantGuard(0.03))
    system = train_system(model, obstacle_velocity=(0.02, -0.01), flow_guards=guards)
    q0 = np.array(TRAIN_START) + np.array([0.03, -0.02, 0.04, 0, 0, 0, 0])
    settings = SimulationSettings(duration=6.0, dt=0.1, switch_period=1.0)
    return system, lambda: simulate(system, scheduler, q0, train_space().mode(1), settings)


def test_a_run_goes_on_numpy_while_its_kernels_compile_then_switches(
    train_model, empty_kernel_cache
):
    settings = PredictionSettings(1.0, 0.1)
    system, _ = train_run(train_model, None)
    compilation = compile_in_background([system])
    assert isinstance(compilation, BackgroundCompilation)
    assert not runs_compiled(system)  # numpy while the other process compiles
    scheduler = SwitchAfter(ExhaustiveScheduler(settings), compilation, at=3)
    system, run = train_run(train_model, scheduler)
    with CompileEvents() as compiles:
        result = run()
    assert compilation.error is None
    assert compiles.names == []  # this process loaded what the other one compiled
    # numpy first (the other process had not started compiling at t = 0), compiled from
    # the decision that waited for it on, never back
    assert scheduler.compiled[0] is False
    assert scheduler.compiled[3:] == [True] * (len(scheduler.compiled) - 3)
    assert scheduler.compiled == sorted(scheduler.compiled)
    # the kernels are in the cache now: the same run compiled from the start
    assert compile_in_background([system]) is None
    _, reference_run = train_run(train_model, ExhaustiveScheduler(settings))
    reference = reference_run()
    assert [d.to_mode for d in result.decisions] == [d.to_mode for d in reference.decisions]
    np.testing.assert_allclose(
        [d.cost for d in result.decisions], [d.cost for d in reference.decisions], rtol=1e-9
    )
    np.testing.assert_allclose(result.q, reference.q, rtol=0, atol=1e-9)
    assert len(result.decisions) == 6


def failing_warm_up(system):
    raise RuntimeError(f"no compiler for {system.model.name}")


def test_a_failed_background_compile_is_named_and_the_process_stays_on_numpy(
    train_model, empty_kernel_cache
):
    system, _ = train_run(train_model, None)
    compilation = BackgroundCompilation([system], failing_warm_up)
    backend._BACKGROUND.append(compilation)
    assert compilation.wait(120.0)
    assert compilation.error.startswith("RuntimeError: no compiler for trailer-train")
    assert "test_background_compile.py:" in compilation.error
    with pytest.warns(KernelCompileWarning, match="no compiler for trailer-train"):
        assert not runs_compiled(system)
    assert not runs_compiled(system)  # for the rest of the process, warned once


def test_a_compile_that_cannot_start_is_named_and_the_process_goes_on(train_model):
    """The process starts from a thread (spawn blocks until the new interpreter has
    imported the program): what keeps it from starting, such as a warm-up function spawn
    cannot pickle, is its error, and the caller does not wait on it."""
    system, _ = train_run(train_model, None)
    compilation = BackgroundCompilation([system], lambda system: None)
    assert compilation.wait(60.0)
    assert compilation.error.startswith("the compiling process did not start: ")
    assert "lambda" in compilation.error
    compilation.cancel()  # nothing to stop
    assert compilation.finished_after_s == 0.0


def test_a_cancelled_compile_stops_its_process(train_model, empty_kernel_cache):
    system, _ = train_run(train_model, None)
    compilation = compile_in_background([system])
    assert compilation is not None
    compilation.cancel()
    assert compilation.done()
    assert compilation.error == "cancelled"
    assert not compilation._process.is_alive()
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # cancelled is not failed: no warning
        assert runs_compiled(system)  # and not left on numpy


def test_kernels_already_compiling_are_not_compiled_twice(train_model, empty_kernel_cache):
    """A second call for another system with the same kernels (a command line building
    its experiment again for its next run) starts no second process."""
    system, _ = train_run(train_model, None)
    twin, _ = train_run(train_model, None)
    assert twin is not system
    first = compile_in_background([system, twin])
    assert first is not None
    assert len(first.systems) == 1  # one compile per kernel module
    assert compile_in_background([twin]) is None
    first.cancel()
