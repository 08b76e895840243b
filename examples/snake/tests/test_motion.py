"""The snake's physical motion (issue 11): pitch transitions, guards, costs and the
lagging plant, against independent references."""

from __future__ import annotations

import copy
import math
import tomllib

import numpy as np
import pytest
from hybridkit_snake import build_experiment, parse_scenario, run_experiment
from hybridkit_snake.cli import bundled_scenario
from hybridkit_snake.experiment import plant_transitions
from hybridkit_snake.hardware.pitch import PitchController
from hybridkit_snake.summary import summarize
from hybridkit_snake.transitions import (
    PitchServoTransition,
    pitch_error_ratio,
    pitch_settle_time,
)
from scipy.integrate import solve_ivp

from hybridkit import CompilationCache, evaluate_mode, segment_pair_distances
from hybridkit.errors import ParameterError


def scenario(**tables):
    data = copy.deepcopy(tomllib.loads(bundled_scenario("paper").read_text()))
    for table, values in tables.items():
        data.setdefault(table, {}).update(values)
    return parse_scenario(data)


def test_the_pitch_error_follows_eq_14():
    """The closed form against eq. (14) integrated by solve_ivp, for three gain pairs."""
    for K_P, K_I in ((4.0, 0.1), (4.0, 4.0), (1.0, 3.0)):  # over-, critically, under-damped

        def rate(t, state, K_P=K_P, K_I=K_I):
            error, integral = state
            return [-K_P * error - K_I * integral, error]

        times = np.linspace(0.0, 5.0, 51)
        solution = solve_ivp(rate, (0.0, 5.0), [1.0, 0.0], t_eval=times, rtol=1e-11, atol=1e-13)
        np.testing.assert_allclose(pitch_error_ratio(times, K_P, K_I), solution.y[0], atol=1e-9)


def test_the_settle_time_is_when_the_servo_loop_arrives():
    """0.918 s at section 5's gains; the discrete eq. (14) loop of the hardware code
    (PitchController at 1 kHz) reaches 2 % of its step within a millisecond of it."""
    delay = pitch_settle_time(4.0, 0.1)
    assert delay == pytest.approx(0.9176, abs=1e-4)
    controller = PitchController(4.0, 0.1, 1)
    psi, target, dt = np.array([math.pi / 120]), np.array([-math.pi / 120]), 1e-4
    step = psi - target
    t, last_outside = 0.0, 0.0
    while t < 5.0:
        psi = psi + controller.rate(psi, target, dt) * dt
        t += dt
        if abs(psi[0] - target[0]) > 0.02 * abs(step[0]):
            last_outside = t
    assert last_outside == pytest.approx(delay, abs=1e-3)
    assert PitchServoTransition(4.0, 0.1).on_delay(3) == pytest.approx(delay)
    with pytest.raises(ParameterError, match="settle must be in"):
        pitch_settle_time(4.0, 0.1, settle=1.5)


def test_the_scenario_builds_the_guards_and_transitions_it_names():
    default = build_experiment(scenario(), CompilationCache(None))
    names = [g.name for g in default.system.flow_guards]
    assert names[2:] == ["joint limits (|phi_i| <= joint_limit)", "self-collision (links apart)"]
    stops = [g.name for g in default.system.stop_guards]
    assert stops[2:] == ["joint limit reached", "self-collision (two links touch)"]
    lagging = scenario(plant={"transition": "pitch_servo"}, controller={"smoothing": 0.5})
    built = build_experiment(lagging, CompilationCache(None))
    assert built.system.transitions.on_delay(0) == pytest.approx(0.9176, abs=1e-4)
    assert built.system.smoothing == 0.5
    unaware = scenario(plant={"transition": 0.7}, controller={"transition_aware": False})
    assert build_experiment(unaware, CompilationCache(None)).system.transitions.on_delay(0) == 0.0
    assert plant_transitions(unaware).on_delay(0) == 0.7


def test_self_clearance_of_the_snake_against_dense_sampling():
    built = build_experiment(scenario(), CompilationCache(None))
    robot = built.robot
    rng = np.random.default_rng(5)
    for _ in range(20):
        q = robot.configuration([0.0, 0.0, 0.3], rng.uniform(-2.6, 2.6, 5))
        joints = robot.joint_positions(q)
        s = np.linspace(0, 1, 301)[:, None]
        reference = math.inf
        for i in range(6):
            for j in range(i + 2, 6):
                a = joints[i] + s * (joints[i + 1] - joints[i])
                b = joints[j] + s * (joints[j + 1] - joints[j])
                reference = min(reference, np.linalg.norm(a[:, None] - b[None], axis=2).min())
        got = robot.link_clearances(q).min()  # the link bodies (the wheels: test_robot.py)
        assert got == pytest.approx(reference - 2 * robot.l_w, abs=6e-4)  # grid: 0.59 mm
        assert got <= reference - 2 * robot.l_w + 1e-12
    direct = segment_pair_distances(
        joints[None, 0], joints[None, 1], joints[None, 2], joints[None, 3]
    )
    assert direct[0] >= 0.0


def test_the_surface_cost_is_the_clearance_the_collision_check_measures():
    built = build_experiment(
        scenario(controller={"obstacle_term": "surface"}), CompilationCache(None)
    )
    q, t = built.q0, 3.0
    kinematics = evaluate_mode(built.robot.model, q, built.initial_mode)
    joints = built.robot.joint_positions(q)
    centre = built.obstacle.center(t)
    gaps = []
    for i in range(6):
        edge = joints[i + 1] - joints[i]
        s = np.clip((centre - joints[i]) @ edge / (edge @ edge), 0, 1)
        gaps.append(np.linalg.norm(centre - joints[i] - s * edge) - 0.043 - 0.03)
    obstacle_term = built.system.cost.terms[0]
    assert obstacle_term.value(kinematics, t) == pytest.approx(10.0 * sum(1 / g for g in gaps))
    assert min(gaps) == pytest.approx(built.clearance.clearance(q, t), abs=1e-12)


@pytest.fixture(scope="module")
def lagging_runs():
    """The paper's controller and the aware, smoothed one on the pitch-servo plant, 30 s."""
    runs = {}
    for label, controller in (
        ("paper", {"transition_aware": False, "smoothing": 0.0}),
        ("aware", {"transition_aware": True, "smoothing": 0.5}),
    ):
        chosen = scenario(
            plant={"transition": "pitch_servo"},
            controller=controller,
            simulation={"duration": 30.0},
        )
        runs[label] = run_experiment(build_experiment(chosen, CompilationCache(None)))
    return runs


def test_the_aware_controller_does_not_slip_on_the_lagging_plant(lagging_runs):
    aware, paper = summarize(lagging_runs["aware"]), summarize(lagging_runs["paper"])
    assert aware["max_lateral_slip"] < 1e-9
    assert paper["max_lateral_slip"] > 1e-3
    assert aware["peak_joint_acceleration"] < paper["peak_joint_acceleration"]
    physical = lagging_runs["paper"].result.channels["physical_mode"]
    assert np.any(physical != lagging_runs["paper"].result.modes)  # the wheels lag


def test_with_no_admissible_mode_the_constrained_run_stops_there():
    """The printed phi(0) read tail-first: at t = 98 s no mode keeps det > c_s over the
    horizon; the run stops there, with det > c_s up to that instant (docs/results.md)."""
    chosen = scenario(initial={"joints": [math.pi / 6] * 4 + [-math.pi / 6]})
    summary = summarize(run_experiment(build_experiment(chosen, CompilationCache(None))))
    assert summary["stopped_by"].startswith("NoFeasibleModeError: no feasible mode at t = 98 s")
    assert "is not kept: the scheduler stops instead" in summary["stopped_by"]
    assert summary["min_det"] > chosen.controller.c_s
    assert summary["duration"] == pytest.approx(97.9)


def test_the_motion_tables_count_both_criteria():
    from hybridkit_snake.motion_report import motion_tables, speed_factor

    def row(radius, speed, collided=False, self_collided=False, angle=1.0, stopped=""):
        return {
            "status": "ok",
            "collided": collided,
            "stopped_by": stopped,
            "self_collided": self_collided,
            "max_abs_joint_angle": angle,
            "obstacle.radius": radius,
            "obstacle.velocity": f"{0.0055 * speed} {0.0045 * speed}",
            "controller.prediction": "frozen",
        }

    rows = [
        row(0.015, 1),
        row(0.015, 1, self_collided=True),  # the paper's success, not a robot's
        row(0.025, 2, angle=3.0),  # |phi| past 150 deg: likewise
        row(0.055, 4, collided=True),
        row(0.045, 3, stopped="NoFeasibleModeError: ..."),
    ]
    assert [speed_factor(r) for r in rows] == [1, 1, 2, 4, 3]
    text = motion_tables({"paper": rows})
    assert "| paper, frozen | 5 | 3/5 (0.60, " in text
    assert " | 1/5 (0.20, " in text
    assert "| 1x | 1/2 (0.50, " in text
    assert "| 1-2 cm | 1/2 (0.50, " in text
    assert "| 5-6 cm | 0/1 (0.00, " in text


def test_the_lagging_scenario_slips_not_and_stops_where_docs_say():
    """paper-lagging.toml (docs/results.md): on the pitch-servo plant, the aware, smoothed
    controller with a 4 s horizon slips not at all, keeps its joints within the wheels'
    limit and touches no body of its own, and meets the obstacle at 100.5 s."""
    from hybridkit_snake import load_scenario

    scenario = load_scenario(bundled_scenario("paper-lagging"))
    assert scenario.controller.horizon == 4.0
    summary = summarize(run_experiment(build_experiment(scenario, CompilationCache(None))))
    assert summary["collided"]
    assert summary["first_collision_time"] == pytest.approx(100.5, abs=0.05)
    assert not summary["self_collided"]
    assert summary["min_wheel_clearance"] > 0.0
    assert summary["max_abs_joint_angle"] <= scenario.robot.joint_limit + 1e-9
    assert summary["max_lateral_slip"] < 1e-12
    assert summary["min_det"] > scenario.controller.c_s
    assert summary["switches"] == 30
