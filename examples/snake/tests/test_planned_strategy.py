"""Issue 23: the ``planned`` strategy, the head's speed along its path chosen with the
mode, on a scene of the robustness sweep where the paper's search collides."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from hybridkit_snake import build_experiment, load_scenario
from hybridkit_snake.cli import bundled_scenario
from hybridkit_snake.experiment import PLANNER_JOINT_LIMIT, run_experiment
from hybridkit_snake.robot import default_joint_limit
from hybridkit_snake.scenario import parse_scenario
from hybridkit_snake.summary import summarize

from hybridkit import CompilationCache, ObstacleClearanceGuard, SelfCollisionGuard
from hybridkit.errors import ConfigurationError

# scene 0 of examples/snake/sweeps/robustness.toml: twice the paper's obstacle speed
SCENE = {"start": [-0.6322253038179706, -0.33733319125535066], "radius": 0.024798526906003027,
         "velocity": [0.0134148, 0.004695]}  # fmt: skip


@pytest.fixture(scope="module")
def experiment():
    scenario = load_scenario(bundled_scenario("paper-original"))
    scenario = dataclasses.replace(
        scenario,
        obstacle=dataclasses.replace(scenario.obstacle, **SCENE),
        controller=dataclasses.replace(scenario.controller, prediction="constant_velocity"),
    )
    return build_experiment(scenario, CompilationCache(None))


def test_the_planner_checks_the_robot_criterion_along_its_predictions(experiment):
    planner = experiment.planner()
    obstacle, limit, body = planner.guards
    assert isinstance(obstacle, ObstacleClearanceGuard)
    assert obstacle.safety == 0.005
    assert obstacle.obstacle_radius == SCENE["radius"]
    # paper-original has neither guard of its own: the planner adds the criterion's
    assert limit.name == PLANNER_JOINT_LIMIT
    np.testing.assert_array_equal(limit.upper, default_joint_limit(experiment.robot.geometry))
    assert isinstance(body, SelfCollisionGuard)
    assert planner.speeds.speeds[0] == 1.0
    assert planner.speeds.path_end == 120.0
    assert planner.settings.horizon == 2.0
    assert planner.settings.policy == "constant_velocity"
    assert (planner.lookahead, planner.beam) == (2, 3)  # two intervals: docs/results.md


def test_a_planned_run_gets_past_the_obstacle_the_optimal_one_meets(experiment):
    optimal = summarize(run_experiment(experiment, "optimal"))
    assert optimal["collided"] is True
    assert optimal["robot_success"] is False
    run = run_experiment(experiment, "planned")
    summary, result = summarize(run), run.result
    assert summary["strategy"] == "planned"
    assert result.stopped_by == ""
    assert summary["collided"] is False
    assert summary["self_collided"] is False
    assert result.channels["clearance"].min() > 0.0
    assert summary["max_abs_joint_angle"] <= default_joint_limit(experiment.robot.geometry)
    speeds = [d.path_speed for d in result.decisions]
    assert set(speeds) <= {-1.0, 0.0, 0.5, 1.0, 2.0, 3.0}
    # the run ends at the decision that finds the path's clock at its end (120 s of path)
    assert speeds[-1] == 0.0
    assert result.decisions[-1].candidates == 0
    path_seconds = sum(2.0 * s for s in speeds[:-1])
    assert path_seconds == pytest.approx(120.0, abs=1e-9)
    assert result.decisions[-1].time < 1.5 * 120.0
    # where the path ends, the head is along it, within the tracking error eq. (7)
    # leaves; across it, where the planner stepped aside to (4.4 cm here)
    end = np.array([0.005 * 120.0, 0.0])
    assert abs(result.w[-1, 0] - end[0]) < 0.02
    assert abs(result.w[-1, 1] - end[1]) < experiment.scenario.planner.lateral_limit + 0.02
    assert summary["path_progress"] == pytest.approx(1.0, abs=0.03)
    assert summary["robot_success"] is True


def test_the_planner_table_is_checked_by_name():
    base = _raw("paper")
    for table, message in (
        ({"speeds": []}, "planner.speeds"),
        ({"speeds": [1.0, 2.0, 1.0]}, "repeats a speed"),
        ({"horizon": 0.05}, "shorter than controller.prediction_step"),
        ({"progress_weight": -1.0}, "planner.progress_weight"),
        ({"time_allowance": 0.5}, "planner.time_allowance"),
        ({"lookahead": 0}, "planner.lookahead"),
        ({"beam": 1.5}, "planner.beam"),
        ({"speed": [1.0]}, "planner.speed"),
        ({"lateral_rates": []}, "planner.lateral_rates"),
        ({"lateral_rates": [0.01, 0.01]}, "repeats a rate"),
        ({"lateral_limit": 0.0}, "planner.lateral_limit"),
        ({"offset_weight": -1.0}, "planner.offset_weight"),
    ):
        with pytest.raises(ConfigurationError, match=message):
            parse_scenario({**base, "planner": table})
    parsed = parse_scenario(
        {**base, "planner": {"speeds": [0.0, 1.0], "horizon": 4.0, "lookahead": 3, "beam": 2}}
    )
    assert parsed.planner.speeds == (0.0, 1.0)
    assert parsed.planner.horizon == 4.0
    planner = build_experiment(parsed, CompilationCache(None)).planner()
    assert (planner.lookahead, planner.beam) == (3, 2)
    # steps aside at 2 or 4 cm/s (docs/results.md, "Stepping aside, held out")
    assert planner.speeds.lateral_rates == (0.0, -0.02, 0.02, -0.04, 0.04)
    assert (planner.speeds.lateral_limit, planner.offset_weight) == (0.25, 5.0)
    aside = {"lateral_rates": [0.01, 0.0, -0.01], "lateral_limit": 0.2, "offset_weight": 3.0}
    planner = build_experiment(
        parse_scenario({**base, "planner": aside}), CompilationCache(None)
    ).planner()
    assert planner.speeds.lateral_rates == (0.0, -0.01, 0.01)  # ties: nearest none first
    assert (planner.speeds.lateral_limit, planner.offset_weight) == (0.2, 3.0)
    assert planner.speeds.lateral_axes == (0, 1)  # the head's x and y


def _raw(name: str) -> dict:
    import tomllib

    return tomllib.loads(bundled_scenario(name).read_text())


def test_the_path_clock_of_a_planned_run_is_its_speeds_integrated(experiment):
    """``progress.png``'s planned clock: at each decision the path seconds gained so far
    (2 s per interval times its speed), and ``t`` itself for the optimal strategy."""
    from hybridkit_snake.summary import desired_path, path_clock

    run = run_experiment(experiment, "planned")
    clock, times = path_clock(experiment, run.result), run.result.times
    gained = 0.0
    for record in run.result.decisions[:-1]:
        index = int(np.searchsorted(times, record.time - 1e-9))
        assert clock[index] == pytest.approx(gained, abs=1e-9)
        gained += 2.0 * record.path_speed
    fixed = run_experiment(experiment, "fixed")
    np.testing.assert_allclose(path_clock(experiment, fixed.result), fixed.result.times, atol=1e-9)
    # the summary's tracking error is to that reference, stepped aside where the planner
    # did: the head is on it at the end (0.4 m ahead of where the nominal w_d(t) is at
    # t = 40 s, and off the path by the planned offset)
    final = summarize(run)["final_tracking_error"]
    w, desired = run.result.w[-1], desired_path(experiment, run.result)[-1]
    assert final == pytest.approx(np.linalg.norm(w - desired))
    assert final < 0.01
    assert np.linalg.norm(w - experiment.system.reference.value(times[-1])) > 0.3
    assert any(d.lateral_rate != 0.0 for d in run.result.decisions)  # it did step aside
    # and that reference is off the path where the planner left it (4.4 cm here)
    off = desired[:2] - experiment.system.reference.value(clock[-1])[:2]
    assert 0.01 < np.hypot(*off) <= experiment.scenario.planner.lateral_limit + 1e-12
