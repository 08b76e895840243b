"""Short end-to-end runs of each strategy, the start check and the outputs."""

from __future__ import annotations

import csv
import json
import math
import pickle

import numpy as np
import pytest
from hybridkit_snake import build_experiment, load_scenario, run_experiment
from hybridkit_snake.cli import bundled_scenario, main
from hybridkit_snake.summary import SUMMARY_KEYS, summarize

from hybridkit import CompilationCache, SimulationResult
from hybridkit.errors import ConfigurationError


@pytest.fixture(scope="module")
def experiment():
    scenario = load_scenario(bundled_scenario("paper")).with_overrides(duration=8.0)
    return build_experiment(scenario, CompilationCache(None))


@pytest.mark.parametrize("strategy", ["fixed", "random", "optimal"])
def test_each_strategy_runs_and_tracks(experiment, strategy):
    run = run_experiment(experiment, strategy)
    result = run.result
    assert result.stopped_by == ""
    assert result.times[-1] == pytest.approx(8.0)
    # eq. (7): |e(t)| = exp(-K t) |e(0)| with K = 1, in every mode used
    errors = experiment.system.tracking_errors(result.times, result.w)
    np.testing.assert_allclose(errors, np.exp(-result.times) * errors[0], rtol=1e-5, atol=1e-9)
    if strategy == "fixed":
        assert set(result.modes.tolist()) == {5}
    if strategy == "optimal":
        assert result.det.min() > experiment.scenario.controller.c_s
        assert all(d.feasible > 0 for d in result.decisions)
    summary = summarize(run)
    assert tuple(summary) == SUMMARY_KEYS
    assert summary["collided"] is False


def test_runs_are_pure_functions_of_scenario_and_seed(experiment):
    first = run_experiment(experiment, "random").result
    again = run_experiment(pickle.loads(pickle.dumps(experiment)), "random").result
    assert first.equals(again, include_timing=False)


def test_printed_scenario_is_refused_with_every_determinant():
    experiment = build_experiment(
        load_scenario(bundled_scenario("paper-as-printed")), CompilationCache(None)
    )
    with pytest.raises(ConfigurationError) as raised:
        run_experiment(experiment)
    text = str(raised.value)
    assert text.startswith("initial.joints: the start is singular: det(A~^T A~) = ")
    assert "in mode 1, which the run starts in" in text
    for number in range(1, 17):
        assert f"{number}: " in text.split("by mode: ")[1]


def test_cli_refuses_the_printed_scenario(capsys):
    assert main(["simulate", str(bundled_scenario("paper-as-printed")), "--out", "unused"]) == 2
    error = capsys.readouterr().err.strip().splitlines()[-1]
    assert error.startswith("hybridkit-snake: error: initial.joints: the start is singular")


def test_cli_simulate_writes_every_file(tmp_path, capsys):
    status = main(
        [
            "simulate",
            "paper",
            "--strategy",
            "optimal",
            "--duration",
            "4",
            "--animate",
            "--out",
            str(tmp_path),
        ]
    )
    assert status == 0
    for name in (
        "summary.json",
        "trajectory.csv",
        "run.mcap",
        "motion.png",
        "w.png",
        "phi.png",
        "u_sigma.png",
        "det_dmin_V.png",
        "progress.png",
        "motion.gif",
    ):
        assert (tmp_path / name).stat().st_size > 0, name
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert list(summary) == list(SUMMARY_KEYS)
    assert summary["duration"] == pytest.approx(4.0)
    with (tmp_path / "trajectory.csv").open() as stream:
        header = next(csv.reader(line for line in stream if not line.startswith("#")))
    assert header[: 4 + 5 + 5 + 4] == (
        ["t", "x_h", "y_h", "theta_h"]
        + [f"phi_{i}" for i in range(1, 6)]
        + [f"u_{i}" for i in range(1, 6)]
        + ["mode", "det", "sigma_min", "V"]
    )
    channels = {name for name in header if name.startswith("channel:")}
    assert channels >= {
        f"channel:{name}"
        for name in ("d_min", "x_ob", "y_ob", "physical_mode", "lateral_slip", "self_clearance")
    }
    back = SimulationResult.load_csv(tmp_path / "trajectory.csv")  # one format, the library's
    assert back.times.size == 41
    np.testing.assert_array_equal(back.q, SimulationResult.from_mcap(tmp_path / "run.mcap").q)
    modes = {path.name: path.stat().st_mode & 0o777 for path in tmp_path.iterdir()}
    assert modes["trajectory.csv"] == modes["summary.json"]  # not mkstemp's 0600
    assert "optimal: no collision" in capsys.readouterr().out
    log = SimulationResult.from_mcap(tmp_path / "run.mcap")
    assert log.times.size == 41  # 0 .. 4 s every 0.1 s
    assert set(log.channels) >= {"clearance", "self_clearance", "x_ob", "lateral_slip"}


def test_cli_compare_and_modes(tmp_path, capsys):
    assert main(["compare", "paper", "--duration", "4", "--out", str(tmp_path)]) == 0
    for name in ("comparison.png", "comparison.csv", "comparison.json"):
        assert (tmp_path / name).stat().st_size > 0
    rows = json.loads((tmp_path / "comparison.json").read_text())
    assert [s["strategy"] for s in rows] == ["fixed", "random", "optimal", "planned"]
    # the planner hurries along the 4 s of path (3x, 2 cm) and ends at the decision of
    # t = 2 s; by eq. (7) the head is then where the path ends, 0.02 m, but for the
    # start's error x(0) - x_d(0) = -0.01 m decayed as exp(-K t): x = 0.02 - 0.01 e^-1.9
    assert rows[3]["duration"] == pytest.approx(1.9)
    x_end = 0.02 - 0.01 * math.exp(-1.9)
    assert rows[3]["path_progress"] == pytest.approx(x_end / 0.02, abs=1e-3)
    capsys.readouterr()
    out = tmp_path / "controllers"
    assert (
        main(["compare", "paper-lagging", "--controllers", "--duration", "30", "--out", str(out)])
        == 0
    )
    rows = json.loads((out / "comparison.json").read_text())
    assert [(r["controller"], r["plant"]) for r in rows] == [
        ("paper", "instant"),
        ("constrained", "instant"),
        ("paper", "pitch_servo"),
        ("constrained", "pitch_servo"),
    ]
    assert rows[3]["max_lateral_slip"] < 1e-9 < rows[2]["max_lateral_slip"]
    assert (out / "controllers.png").stat().st_size > 0
    assert capsys.readouterr().out.splitlines()[2].startswith("paper / pitch_servo optimal: ")
    assert main(["modes", "--links", "6"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines[0] == "16 modes of a 6-link snake (eq. (4)):"
    assert lines[1].split() == ["1", "grounded", "links", "2", "3", "4", "5", "6"]
    assert lines[-1].split() == ["16", "grounded", "links", "4", "5", "6"]


def test_a_collision_ends_the_run_and_is_reported():
    scenario = load_scenario(bundled_scenario("paper")).with_overrides(
        strategy="fixed", duration=80.0
    )
    run = run_experiment(build_experiment(scenario, CompilationCache(None)))
    summary = summarize(run)
    assert run.result.stopped_by.startswith(
        "stop guard 'collision (obstacle touches a link)' reached zero at t = "
    )
    assert summary["collided"] is True
    assert summary["first_collision_time"] == pytest.approx(run.result.times[-1])
    assert 60.0 < summary["first_collision_time"] < 80.0
    assert abs(summary["min_clearance"]) < 1e-9


def test_a_run_that_stops_before_its_first_sample_still_summarises():
    import tomllib

    from hybridkit_snake import parse_scenario

    data = tomllib.loads(bundled_scenario("paper").read_text())
    data["controller"]["c_s"] = 100.0  # above every mode's det (0.35 at most): nothing feasible
    run = run_experiment(build_experiment(parse_scenario(data), CompilationCache(None)), "optimal")
    summary = summarize(run)
    assert run.result.times.size == 0
    assert run.result.stopped_by.startswith("NoFeasibleModeError: no feasible mode at t = 0 s")
    assert tuple(summary) == SUMMARY_KEYS
    assert summary["duration"] == 0.0
    assert summary["min_det"] is None
    assert summary["decision_time_ms_median"] is None


def test_the_paper_run_keeps_the_numbers_in_results_md():
    """docs/results.md's section 4 table, measured: the paper's controller, optimal
    switching (paper-original.toml), and what a robot would feel of it."""
    scenario = load_scenario(bundled_scenario("paper-original"))
    run = run_experiment(build_experiment(scenario, CompilationCache(None)), "optimal")
    summary = summarize(run)
    assert summary["stopped_by"] == ""
    assert summary["duration"] == 120.0
    assert not summary["collided"]
    assert summary["min_det"] == pytest.approx(0.0547, abs=5e-5)  # > c_s = 0.05
    assert summary["min_clearance"] == pytest.approx(0.0057, abs=5e-5)  # 5.7 mm
    assert summary["min_center_distance"] == pytest.approx(0.098, abs=5e-4)
    assert summary["switches"] == 30
    assert summary["modes_used"] == [1, 2, 4, 5, 9, 12]
    assert summary["max_tracking_error_after_10s"] == pytest.approx(4.5e-6, rel=0.02)
    # issue 11: links cross and phi_3 winds past 280 deg
    assert summary["self_collided"]
    assert summary["min_self_clearance"] == pytest.approx(-0.086)  # crossing: -2 l_w
    assert np.degrees(summary["max_abs_joint_angle"]) == pytest.approx(282.1, abs=0.1)
    assert summary["max_lateral_slip"] < 1e-12  # instant plant: nothing slips


def test_the_constrained_paper_run_keeps_the_numbers_in_results_md():
    """docs/results.md's constrained run: the defaults (joint limits where adjacent wheels
    touch, less 5 deg; the link bodies and adjacent wheels kept apart) on paper.toml:
    within the body's limits, then the obstacle at 109.0 s."""
    scenario = load_scenario(bundled_scenario("paper"))
    run = run_experiment(build_experiment(scenario, CompilationCache(None)), "optimal")
    summary = summarize(run)
    assert summary["collided"]
    assert summary["first_collision_time"] == pytest.approx(109.0, abs=0.05)
    assert not summary["self_collided"]
    assert summary["min_det"] == pytest.approx(0.0526, abs=5e-5)  # > c_s = 0.05
    assert summary["min_self_clearance"] == pytest.approx(0.0890, abs=5e-5)
    assert summary["min_wheel_clearance"] == pytest.approx(0.0074, abs=5e-5)
    assert np.degrees(summary["max_abs_joint_angle"]) == pytest.approx(96.2, abs=0.1)
    assert summary["max_abs_joint_angle"] <= scenario.robot.joint_limit
    assert summary["switches"] == 29
    assert summary["modes_used"] == [1, 3, 4, 5, 9, 12]


def test_the_fixed_run_collides_when_results_md_says():
    scenario = load_scenario(bundled_scenario("paper-original"))
    run = run_experiment(build_experiment(scenario, CompilationCache(None)), "fixed")
    summary = summarize(run)
    assert summary["collided"]
    assert summary["first_collision_time"] == pytest.approx(71.1, abs=0.05)
    assert summary["min_det"] == pytest.approx(0.074, abs=5e-4)


def test_the_random_run_collides_when_results_md_says():
    scenario = load_scenario(bundled_scenario("paper-original"))
    run = run_experiment(build_experiment(scenario, CompilationCache(None)), "random")
    summary = summarize(run)
    assert summary["collided"]
    assert summary["first_collision_time"] == pytest.approx(83.6, abs=0.05)  # seed 0
