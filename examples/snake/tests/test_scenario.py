"""Scenario files: the schema's every refusal names its key."""

from __future__ import annotations

import copy
import math
import tomllib

import numpy as np
import pytest
from hybridkit_snake.cli import bundled_scenario
from hybridkit_snake.scenario import load_scenario, n_modes, parse_scenario

from hybridkit.errors import ConfigurationError


def paper_data():
    return tomllib.loads(bundled_scenario("paper").read_text())


def test_paper_scenario_holds_section_4_values():
    scenario = load_scenario(bundled_scenario("paper"))
    assert scenario.robot.links == 6
    assert scenario.initial.head == (-0.01, -0.01, 3.24)
    assert scenario.initial.joints == pytest.approx(
        (-np.pi / 6, -np.pi / 6, np.pi / 6, np.pi / 6, np.pi / 6)
    )
    assert scenario.desired.start == pytest.approx((0.0, 0.0, np.pi))
    assert scenario.desired.rate == (0.005, 0.0, 0.0)
    assert scenario.obstacle.start == (-0.6, -0.3)
    assert scenario.obstacle.velocity == (0.0055, 0.0045)
    c = scenario.controller
    assert (c.K, c.switch_period, c.k_n, c.a, c.b, c.c_s) == (1.0, 2.0, -0.05, 10.0, 1.0, 0.05)
    printed = load_scenario(bundled_scenario("paper-as-printed"))
    assert printed.initial.joints == pytest.approx((-np.pi / 6,) + (np.pi / 6,) * 4)


def test_eq_4():
    assert [n_modes(n) for n in (6, 8, 10)] == [16, 99, 466]


def edit(path, value):
    data = copy.deepcopy(paper_data())
    table, key = path.split(".")
    if value is KeyError:
        del data[table][key]
    else:
        data.setdefault(table, {})[key] = value
    return data


@pytest.mark.parametrize(
    ("path", "value", "message"),
    [
        ("robot.wheels", 4, r"robot\.wheels: unknown key; expected one of"),
        ("robot.l_f", 0.0, r"robot\.l_f: must be > 0, got 0\.0"),
        ("robot.l_w", -0.043, r"robot\.l_w: must be > 0, got -0\.043"),
        ("robot.links", 3, r"robot\.links: must be >= 4, got 3"),
        ("robot.links", 6.5, r"robot\.links: must be an integer, got 6\.5"),
        (
            "initial.joints",
            [0.1, 0.2],
            r"initial\.joints: must be a list of 5 numbers, got 2 values",
        ),
        ("initial.head", [0, 0, "x"], r"initial\.head: must hold finite numbers, got 'x'"),
        (
            "initial.mode",
            17,
            r"initial\.mode: mode 17 is out of range; a 6-link snake has modes 1\.\.16",
        ),
        ("desired.rate", [0.005, 0], r"desired\.rate: must be a list of 3 numbers"),
        ("obstacle.radius", 0, r"obstacle\.radius: must be > 0, got 0"),
        ("controller.switch_period", 0.0, r"controller\.switch_period: must be > 0, got 0\.0"),
        ("controller.K", -1.0, r"controller\.K: must be > 0"),
        (
            "controller.prediction",
            "psychic",
            r"controller\.prediction: must be one of \['frozen', 'constant_velocity'\]",
        ),
        ("controller.c_s", KeyError, r"controller\.c_s: is missing"),
        ("simulation.dt", 0.0, r"simulation\.dt: must be > 0"),
        (
            "simulation.dt",
            500.0,
            r"simulation\.dt: 500\.0 s is longer than simulation\.duration = 120\.0 s",
        ),
        (
            "simulation.strategy",
            "greedy",
            r"simulation\.strategy: must be one of \['fixed', 'random', 'optimal', 'planned'\]",
        ),
        (
            "simulation.backend",
            "gpu",
            r"simulation\.backend: must be one of \['auto', 'numba', 'numpy'\], got 'gpu'",
        ),
        ("simulation.fixed_mode", 0, r"simulation\.fixed_mode: mode 0 is out of range"),
        ("simulation.seed", -1, r"simulation\.seed: must be >= 0, got -1"),
        ("robot.joint_limit", 0.0, r"robot\.joint_limit: must be in \(0, pi\] rad"),
        ("robot.joint_limit", 4.0, r"robot\.joint_limit: must be in \(0, pi\] rad"),
        ("robot.joint_limit", True, r"robot\.joint_limit: must be a finite number, got True"),
        ("robot.self_collision", "yes", r"robot\.self_collision: must be true or false"),
        (
            "plant.transition",
            "slow",
            r"plant\.transition: must be one of \['instant', 'pitch_servo'\]",
        ),
        (
            "plant.transition",
            2.0,
            r"plant\.transition: must be .* seconds in \[0, switch_period = 2\)",
        ),
        ("plant.transition", -0.5, r"plant\.transition: must be .* got -0\.5"),
        ("plant.lag", 1.0, r"plant\.lag: unknown key"),
        ("controller.transition_aware", 1, r"controller\.transition_aware: must be true or false"),
        ("controller.smoothing", -0.1, r"controller\.smoothing: must be >= 0, got -0\.1"),
        ("controller.obstacle_term", "edge", r"controller\.obstacle_term: must be one of"),
        ("controller.joint_barrier", -1.0, r"controller\.joint_barrier: must be >= 0"),
        (
            "controller.infeasible",
            "wait",
            r"controller\.infeasible: must be one of \['stop', 'keep'\]",
        ),
    ],
)
def test_bad_values_name_their_key(path, value, message):
    with pytest.raises(ConfigurationError, match=message):
        parse_scenario(edit(path, value))


def test_motion_keys_and_their_defaults():
    scenario = load_scenario(bundled_scenario("paper"))
    assert math.degrees(scenario.robot.joint_limit) == pytest.approx(96.74, abs=0.01)  # wheels
    assert scenario.robot.geometry.wheel_width == 0.010
    assert scenario.robot.self_collision is True
    assert scenario.plant.transition == "instant"
    c = scenario.controller
    assert (c.transition_aware, c.smoothing, c.obstacle_term, c.joint_barrier) == (
        True,
        0.0,
        "center",
        0.0,
    )
    original = load_scenario(bundled_scenario("paper-original"))
    assert original.robot.joint_limit is None
    assert original.robot.self_collision is False
    assert original.controller.transition_aware is False
    lagging = parse_scenario(edit("plant.transition", "pitch_servo"))
    assert lagging.plant.transition == "pitch_servo"
    assert parse_scenario(edit("plant.transition", 0.5)).plant.transition == 0.5


def test_unknown_and_missing_tables():
    data = paper_data()
    data["hardwear"] = {}
    with pytest.raises(ConfigurationError, match=r"hardwear: unknown table"):
        parse_scenario(data)
    data = paper_data()
    del data["obstacle"]
    with pytest.raises(ConfigurationError, match=r"obstacle: table is missing"):
        parse_scenario(data)


def test_unreadable_files(tmp_path):
    (tmp_path / "broken.toml").write_text("[robot\nlinks = 6")
    with pytest.raises(ConfigurationError, match="is not valid TOML"):
        load_scenario(tmp_path / "broken.toml")
    with pytest.raises(ConfigurationError, match="cannot be read"):
        load_scenario(tmp_path / "absent.toml")


def test_overrides_are_validated():
    scenario = load_scenario(bundled_scenario("paper"))
    assert scenario.with_overrides(strategy="fixed", fixed_mode=3).simulation.fixed_mode == 3
    with pytest.raises(
        ConfigurationError, match=r"simulation\.fixed_mode: mode 99 is out of range"
    ):
        scenario.with_overrides(fixed_mode=99)


def test_the_docs_key_tables_are_generated_from_the_declarations():
    """docs/snake.md and the rover's README include these files; regenerate them with
    ``keys_markdown()`` when a key changes."""
    from pathlib import Path

    from hybridkit_rover.scenario import keys_markdown as rover_keys
    from hybridkit_snake.scenario import hardware_keys_markdown, keys_markdown

    snippets = Path(__file__).resolve().parents[3] / "docs" / "snippets"
    assert (snippets / "snake-scenario-keys.md").read_text() == keys_markdown()
    assert (snippets / "snake-hardware-keys.md").read_text() == hardware_keys_markdown()
    assert (snippets / "rover-scenario-keys.md").read_text() == rover_keys()
    assert "| `K` | feedback gain of eq. (5) [1/s] | a number, > 0 | required |" in keys_markdown()
