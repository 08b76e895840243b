"""Pruned exact and exhaustive searches agree on every decision of short snake runs."""

from __future__ import annotations

import tomllib

import numpy as np
import pytest
from hybridkit_snake import build_experiment, parse_scenario, run_experiment
from hybridkit_snake.cli import bundled_scenario

from hybridkit import CompilationCache, DecisionContext, PrunedExactScheduler


def experiment(links: int, duration: float):
    data = tomllib.loads(bundled_scenario("paper").read_text())
    data["simulation"]["duration"] = duration
    if links != 6:  # a non-singular wavy start for the longer snake
        data["robot"]["links"] = links
        data["initial"]["joints"] = [float(-0.5 * np.sin(0.9 * k + 0.3)) for k in range(links - 1)]
    return build_experiment(parse_scenario(data), CompilationCache(None))


@pytest.mark.parametrize(("links", "duration"), [(6, 10.0), (8, 4.0)])
def test_every_decision_agrees(links, duration):
    setup = experiment(links, duration)
    exhaustive = setup.scheduler("optimal")
    pruned = PrunedExactScheduler(setup.loop, setup.graph, exhaustive.settings, setup.flow_guards)
    run = run_experiment(setup, "optimal")
    indices = np.searchsorted(run.result.times, [d.time for d in run.result.decisions])
    assert len(indices) == round(duration / 2.0)
    previous = setup.initial_mode
    for record, index in zip(run.result.decisions, indices, strict=True):
        current = setup.robot.modes.mode(record.from_mode)
        context = DecisionContext(run.result.q[index], record.time, current, previous)
        found = pruned.decide(context, np.random.default_rng(0))
        assert found.chosen.number == record.to_mode
        assert found.chosen_cost == pytest.approx(record.cost, rel=1e-9)
        assert len(found.costs) == record.feasible
        previous = current
