"""The paper run with its flow integrated in compiled code (hybridkit.kernels.flow)
against the same run integrated by ``solve_ivp`` (issue 25's check): every sample within
1e-8, the same decisions, the same collision at the same instant."""

from __future__ import annotations

import numpy as np
import pytest
from hybridkit_snake import build_experiment, load_scenario
from hybridkit_snake.cli import bundled_scenario
from hybridkit_snake.experiment import run_experiment
from hybridkit_snake.obstacle import COLLISION

import hybridkit.running.simulation as simulation
from hybridkit.kernels.flow import CompiledFlow


def test_the_paper_run_integrated_in_compiled_code_is_solve_ivps(monkeypatch):
    experiment = build_experiment(load_scenario(bundled_scenario("paper")))
    pieces = []
    integrate = CompiledFlow.integrate

    def counted(self, *arguments, **keywords):
        piece = integrate(self, *arguments, **keywords)
        pieces.append(piece is not None)
        return piece

    monkeypatch.setattr(CompiledFlow, "integrate", counted)
    compiled = run_experiment(experiment, "optimal").result
    assert len(pieces) == len(compiled.decisions)
    assert all(pieces)  # every piece went through the kernel
    monkeypatch.setattr(simulation, "compiled_flow", lambda system: None)
    reference = run_experiment(experiment, "optimal").result
    assert len(pieces) == len(compiled.decisions)  # none of the reference run's
    assert reference.stopped_by.startswith(f"stop guard {COLLISION!r} reached zero at t = 108.9")
    # the same guard, instant and body; the clearance said at the instant is rounding
    assert compiled.stopped_by.rsplit(" ", 2)[0] == reference.stopped_by.rsplit(" ", 2)[0]
    assert compiled.times[-1] == pytest.approx(reference.times[-1], abs=1e-9)
    np.testing.assert_array_equal(compiled.times[:-1], reference.times[:-1])
    np.testing.assert_array_equal(compiled.modes, reference.modes)
    assert [d.to_mode for d in compiled.decisions] == [d.to_mode for d in reference.decisions]
    np.testing.assert_allclose(
        [d.cost for d in compiled.decisions], [d.cost for d in reference.decisions], rtol=1e-9
    )
    np.testing.assert_allclose(np.asarray(compiled.q), np.asarray(reference.q), atol=1e-8, rtol=0)
