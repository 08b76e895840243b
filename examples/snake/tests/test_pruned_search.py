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
    data["controller"]["search"] = "exhaustive"  # the reference drives the runs
    if links != 6:  # a non-singular wavy start for the longer snake
        data["robot"]["links"] = links
        data["initial"]["joints"] = [float(-0.5 * np.sin(0.9 * k + 0.3)) for k in range(links - 1)]
    return build_experiment(parse_scenario(data), CompilationCache(None))


@pytest.mark.parametrize(("links", "duration"), [(6, 10.0), (8, 4.0)])
def test_every_decision_agrees(links, duration):
    setup = experiment(links, duration)
    exhaustive = setup.scheduler("optimal")
    pruned = PrunedExactScheduler(exhaustive.settings)
    run = run_experiment(setup, "optimal")
    indices = np.searchsorted(run.result.times, [d.time for d in run.result.decisions])
    assert len(indices) == round(duration / 2.0)
    previous = setup.initial_mode
    for record, index in zip(run.result.decisions, indices, strict=True):
        current = setup.robot.modes.mode(record.from_mode)
        context = DecisionContext(run.result.q[index], record.time, current, previous)
        found = pruned.decide(setup.system, context, np.random.default_rng(0))
        assert found.chosen.number == record.to_mode
        assert found.chosen_cost == pytest.approx(record.cost, rel=1e-9)
        assert len(found.costs) == record.feasible
        previous = current


def test_local_search_over_every_wheel_is_the_exact_search():
    from hybridkit import LocalSearchScheduler

    links = 8
    setup = experiment(links, 4.0)
    reference = setup.scheduler("optimal")
    local = LocalSearchScheduler(
        reference.settings,
        changes=links - 1,  # k = n - 1: every mode of the 8-link snake is a neighbour
        random_candidates=0,
        cost_is_nonnegative=True,
    )
    run = run_experiment(setup, "optimal")
    indices = np.searchsorted(run.result.times, [d.time for d in run.result.decisions])
    for record, index in zip(run.result.decisions, indices, strict=True):
        current = setup.robot.modes.mode(record.from_mode)
        context = DecisionContext(run.result.q[index], record.time, current, current)
        found = local.decide(setup.system, context, np.random.default_rng(0))
        assert len(found.candidates) == record.candidates == 99
        assert found.chosen.number == record.to_mode
        assert found.chosen_cost == pytest.approx(record.cost, rel=1e-9)


def test_shipped_long_snakes_parse_and_long_10_starts_non_singular():
    from hybridkit_snake import load_scenario

    for links in (10, 20, 30):
        scenario = load_scenario(bundled_scenario(f"long-{links}"))
        assert scenario.robot.links == links
        assert scenario.controller.search == ("pruned" if links == 10 else "local")
    setup = build_experiment(load_scenario(bundled_scenario("long-10")), CompilationCache(None))
    setup.check_start()
    assert setup.determinants([1])[1] > 1.0
