"""Issue 23, item 4: robustness that compares like with like. Every strategy runs the
same drawn scenes; the report gives the paired difference with McNemar's exact test;
every summary carries the head's progress along the path and the robot's criterion."""

from __future__ import annotations

import math

import pytest
from hybridkit_snake import build_experiment, load_scenario
from hybridkit_snake.cli import bundled_scenario
from hybridkit_snake.experiment import run_experiment
from hybridkit_snake.robot import default_joint_limit
from hybridkit_snake.summary import PROGRESS_REQUIRED, path_progress, robot_success, summarize
from hybridkit_snake.sweep_report import paired_difference, scene_of
from hybridkit_snake.sweep_spec import parse_sweep_spec

from hybridkit import CompilationCache
from hybridkit.errors import ConfigurationError


@pytest.mark.parametrize(
    ("head", "expected"),
    [
        ((0.25, 0.1), 0.5),  # half-way, off to the side: only the along-path part counts
        ((0.5, -0.2), 1.0),
        ((-0.05, 0.0), -0.1),  # behind its start
        ((0.0, 0.3), 0.0),
    ],
)
def test_path_progress_is_the_displacement_along_the_path_over_its_length(head, expected):
    # w_d(t) = (0, 0) + (0.005, 0) t over 100 s: a 0.5 m path along +x
    assert path_progress(head, (0.0, 0.0, 0.0), (0.005, 0.0, 0.0), 100.0) == pytest.approx(
        expected, abs=1e-12
    )


def test_path_progress_along_a_diagonal_path_and_of_a_path_that_does_not_move():
    # (3, 4) / 5 m/s for 2 s: 10 m along (0.6, 0.8); the head at 5 m along it, 1 m aside
    head = (1.0 + 5 * 0.6 - 0.8, 2.0 + 5 * 0.8 + 0.6)
    assert path_progress(head, (1.0, 2.0, 0.0), (3.0, 4.0, 0.1), 2.0) == pytest.approx(0.5)
    assert path_progress((1.0, 1.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.2), 10.0) is None


CLEAN = {
    "collided": False,
    "self_collided": False,
    "max_abs_joint_angle": 1.0,
    "path_progress": 0.95,
}


@pytest.mark.parametrize(
    ("change", "success"),
    [
        ({}, True),
        ({"collided": True}, False),
        ({"self_collided": True}, False),
        ({"max_abs_joint_angle": 1.2}, False),  # past the 1.1 rad limit below
        ({"path_progress": PROGRESS_REQUIRED - 1e-9}, False),
        ({"path_progress": PROGRESS_REQUIRED}, True),
        ({"path_progress": None}, False),
    ],
)
def test_the_robot_criterion_needs_every_part(change, success):
    assert robot_success({**CLEAN, **change}, joint_limit=1.1) is success


def test_a_paper_run_on_schedule_is_a_robot_success_with_its_progress():
    """6 s of the paper's scene: the head tracks w_d (x = 0.005 t), so its progress is
    its final x over 0.005 * 6 (from trajectory's last sample), near 1."""
    scenario = load_scenario(bundled_scenario("paper")).with_overrides(duration=6.0)
    run = run_experiment(build_experiment(scenario, CompilationCache(None)))
    summary = summarize(run)
    x_end = float(run.result.w[-1, 0])
    assert summary["path_progress"] == pytest.approx(x_end / (0.005 * 6.0), rel=1e-12)
    assert summary["path_progress"] == pytest.approx(1.0, abs=0.01)
    assert summary["max_abs_joint_angle"] < default_joint_limit(scenario.robot.geometry)
    assert summary["robot_success"] is True


SPEC = {
    "sweep": {
        "scenario": "paper",
        "runs": 4,
        "seed": 11,
        "strategies": ["fixed", "random", "optimal"],
    },
    "vary": {
        "obstacle.radius": {"uniform": [0.01, 0.06]},
        "obstacle.start.0": {"uniform": [-0.8, -0.4]},
        "simulation.duration": [4.0, 8.0],
    },
}


def test_every_strategy_runs_the_same_drawn_scenes():
    runs = parse_sweep_spec(SPEC).sweep_runs()
    assert len(runs) == 3 * 2 * 4
    by_scene: dict[str, list] = {}
    for run in runs:
        by_scene.setdefault(run.run_id.rsplit("-", 1)[1], []).append(run)
    assert len(by_scene) == 8
    for scene, played in by_scene.items():
        assert [r.parameters["strategy"] for r in played] == ["fixed", "random", "optimal"]
        strip = [{k: v for k, v in r.parameters.items() if k != "strategy"} for r in played]
        assert strip[0] == strip[1] == strip[2], scene  # the strategy is not in the draw
        assert len({r.seed for r in played}) == 1
    radii = [played[0].parameters["obstacle.radius"] for played in by_scene.values()]
    assert len(set(radii)) == 8  # scenes differ from one another


@pytest.mark.parametrize(
    ("scenes", "chosen"),
    [
        ([5, 1, 6], [5, 1, 6]),
        ({"from": 5}, [5, 6, 7]),
        ({"from": 2, "to": 4}, [2, 3]),
        ({"to": 1}, [0]),
    ],
)
def test_a_selection_of_scenes_runs_each_exactly_as_the_whole_sweep_draws_it(scenes, chosen):
    whole = {r.run_id: r for r in parse_sweep_spec(SPEC).sweep_runs()}
    spec = parse_sweep_spec({**SPEC, "sweep": {**SPEC["sweep"], "scenes": scenes}})
    runs = spec.sweep_runs()
    assert [r.run_id for r in runs] == [
        f"{strategy}-{scene:06d}" for strategy in ("fixed", "random", "optimal") for scene in chosen
    ]
    for run in runs:  # the same parameters (grid point and draws) and seed, scene by scene
        assert run.parameters == whole[run.run_id].parameters
        assert run.seed == whole[run.run_id].seed
    assert spec.identity != parse_sweep_spec(SPEC).identity  # its own results folder


@pytest.mark.parametrize(
    ("scenes", "message"),
    [
        ([], r"sweep\.scenes: expected a list of distinct scene indices from 0 to 7"),
        ([1, 1], r"sweep\.scenes: expected a list of distinct"),
        ([8], r"sweep\.scenes: must be an integer from 0 to 7, got 8"),
        ([True], r"sweep\.scenes: must be an integer from 0 to 7, got True"),
        ({"from": 9}, r"sweep\.scenes\.from: must be an integer from 0 to 7, got 9"),
        ({"to": 9}, r"sweep\.scenes\.to: must be an integer from 0 to 8, got 9"),
        ({"from": 3, "to": 3}, r"sweep\.scenes: must end after it starts \(from 3 to 3\)"),
        ({"start": 3}, r"sweep\.scenes: expected a list .* or \{ from = I, to = J \}"),
        ("0-3", r"sweep\.scenes: expected a list"),
    ],
)
def test_a_selection_of_scenes_outside_the_sweep_is_refused_by_name(scenes, message):
    with pytest.raises(ConfigurationError, match=message):
        parse_sweep_spec({**SPEC, "sweep": {**SPEC["sweep"], "scenes": scenes}})


def rows(strategy: str, wins: set[int], scenes: int = 10) -> list[dict]:
    return [
        {"run_id": f"{strategy}-{s:06d}", "status": "ok", "robot_success": s in wins}
        for s in range(scenes)
    ]


def test_the_paired_difference_counts_discordant_scenes_and_mcnemars_exact_p():
    first, second = rows("planned", set(range(9))), rows("optimal", {0, 1, 2, 9})
    paired = paired_difference(first, second)
    assert (paired.scenes, paired.first_only, paired.second_only) == (10, 6, 1)
    assert paired.difference == pytest.approx(0.5)
    # exact McNemar: 2 P(X >= 6), X ~ Binomial(7, 1/2) = 2 (7 + 1) / 128
    assert paired.p_value == pytest.approx(2 * (math.comb(7, 6) + math.comb(7, 7)) / 2**7)
    assert scene_of(first[3]) == scene_of(second[3]) == "000003"


def test_a_run_that_failed_to_run_counts_as_no_success_and_unpaired_scenes_are_left_out():
    first = rows("fixed", {0, 1, 2})
    first[1]["status"] = "failed"
    second = rows("optimal", {0}, scenes=8)
    paired = paired_difference(first, second)
    assert (paired.scenes, paired.first_only, paired.second_only) == (8, 1, 0)
    assert paired.p_value == pytest.approx(1.0)
    same = paired_difference(second, second)
    assert (same.first_only, same.second_only, same.p_value) == (0, 0, 1.0)
