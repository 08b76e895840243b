"""The rover: its eq. (1) against finite differences, the scenario checks, and the claim
of its README (a fixed mode fails, optimal switching walks on)."""

from __future__ import annotations

import copy
import json
import math
import tomllib

import numpy as np
import pytest
from hybridkit_rover import (
    SUMMARY_KEYS,
    build_experiment,
    bundled_scenario,
    parse_scenario,
    run_scenario,
    summarize,
)
from hybridkit_rover.cli import main

from hybridkit import CompilationCache, SimulationResult
from hybridkit.errors import ConfigurationError


def walk(**tables):
    data = copy.deepcopy(tomllib.loads(bundled_scenario("walk").read_text()))
    for table, values in tables.items():
        data[table].update(values)
    return parse_scenario(data)


@pytest.fixture(scope="module")
def experiment():
    return build_experiment(walk(simulation={"duration": 20.0}), CompilationCache(None))


def test_the_no_slip_rows_match_finite_differences(experiment):
    """Row i is n_i . dp_i/dq: A = n . dp/dw, B = -n . dp/dphi, p_i the wheel."""
    model = experiment.rover.model
    q = np.array([0.1, -0.2, 0.3, 0.2, -0.1, 0.4, -0.3, 0.1, 0.25])
    A, B = model.constraint_matrices(q)
    step = 1e-6
    wheels = lambda state: experiment.rover.hips_and_wheels(state)[1]  # noqa: E731
    jacobian = np.stack(
        [(wheels(q + step * e) - wheels(q - step * e)) / (2 * step) for e in np.eye(q.size)], axis=2
    )  # (legs, 2, n_q)
    for i in range(6):
        angle = q[2] + math.radians(experiment.rover.geometry.legs[i].neutral_deg) + q[3 + i]
        normal = np.array([-math.sin(angle), math.cos(angle)])
        row = normal @ jacobian[i]
        np.testing.assert_allclose(A[i], row[:3], atol=1e-8)
        np.testing.assert_allclose(B[i], -row[3:], atol=1e-8)
    assert np.count_nonzero(np.abs(B) > 1e-12) == 6  # each wheel's row holds its own leg only


def test_a_fixed_mode_reaches_a_joint_limit_and_optimal_switching_walks_on(experiment):
    fixed = summarize(run_scenario(experiment, "fixed"))
    assert fixed["stopped_by"].startswith(
        "stop guard 'joint limit reached' reached zero at t = 6.79"
    )
    assert fixed["max_abs_joint_angle_deg"] == pytest.approx(50.0)
    optimal = summarize(run_scenario(experiment, "optimal"))
    assert optimal["completed"] is True
    assert optimal["duration"] == pytest.approx(20.0)
    assert optimal["distance"] == pytest.approx(0.4, abs=1e-6)  # 2 cm/s for 20 s
    assert optimal["max_abs_joint_angle_deg"] < 30.0
    assert optimal["switches"] >= 30
    assert optimal["min_det"] > experiment.scenario.controller.c_s
    assert tuple(optimal) == SUMMARY_KEYS


def test_the_planned_strategy_slows_down_out_of_the_trap_the_path_sets():
    """walk-fast: at 6 cm/s the wheels cannot swing the legs as fast as the chassis drags
    them, so the optimal search (the path as given) meets a joint limit within seconds;
    the planner, which may wait or halve the speed, walks the whole 1.2 m inside the
    limit and ends where the path does."""
    experiment = build_experiment(
        parse_scenario(tomllib.loads(bundled_scenario("walk-fast").read_text())),
        CompilationCache(None),
    )
    optimal = run_scenario(experiment, "optimal").result
    assert optimal.stopped_by.startswith("stop guard 'joint limit reached'")
    assert optimal.times[-1] < 5.0
    planned = run_scenario(experiment, "planned").result
    assert planned.stopped_by == ""
    speeds = [d.path_speed for d in planned.decisions]
    assert set(speeds) <= {0.0, 0.5, 1.0}
    assert min(speeds[:-1]) < 1.0  # it slowed down somewhere
    path_seconds = sum(0.5 * s for s in speeds[:-1])  # the path's 20 s, 0.5 s a decision
    assert path_seconds == pytest.approx(20.0, abs=1e-9)
    assert planned.times[-1] < 1.5 * 20.0
    assert planned.q[-1, 0] == pytest.approx(0.06 * 20.0, abs=0.03)  # the path's end
    assert np.abs(planned.phi).max() < math.radians(50.0)


@pytest.mark.parametrize(
    ("table", "values", "message"),
    [
        ("robot", {"legs": 4}, r"robot\.legs: unknown key"),
        ("robot", {"leg_length": 0.0}, r"robot\.leg_length: must be > 0"),
        ("initial", {"joints": [0.0] * 5}, r"initial\.joints: must be a list of 6 numbers"),
        ("controller", {"k_n": 0.5}, r"controller\.k_n: must be < 0"),
        ("controller", {"prediction_step": 1.0}, r"controller\.prediction_step: must not exceed"),
        ("simulation", {"strategy": "greedy"}, r"simulation\.strategy: must be one of"),
        ("simulation", {"backend": "gpu"}, r"simulation\.backend: must be one of"),
        (
            "simulation",
            {"fixed_mode": 50},
            r"simulation\.fixed_mode: mode 50 is out of range 1\.\.42",
        ),
    ],
)
def test_bad_values_name_their_key(table, values, message):
    with pytest.raises(ConfigurationError, match=message):
        build_experiment(walk(**{table: values}), CompilationCache(None))


def test_the_command_writes_every_output(tmp_path):
    scenario = tmp_path / "short.toml"
    scenario.write_text(
        bundled_scenario("walk").read_text().replace("duration = 60.0", "duration = 3.0")
    )
    assert main(["simulate", str(scenario), "--out", str(tmp_path / "out")]) == 0
    out = tmp_path / "out"
    for name in (
        "summary.json",
        "trajectory.csv",
        "run.mcap",
        "time.png",
        "motion.png",
        "gait.png",
    ):
        assert (out / name).stat().st_size > 0, name
    summary = json.loads((out / "summary.json").read_text())
    assert summary["duration"] == pytest.approx(3.0)
    assert SimulationResult.from_mcap(out / "run.mcap").times.size == 31
    assert main(["simulate", str(tmp_path / "missing.toml"), "--out", str(out)]) == 2


def test_backend_numpy_runs_the_reference_and_compiles_nothing(tmp_path, capsys, monkeypatch):
    monkeypatch.setenv("HYBRIDKIT_CACHE_DIR", str(tmp_path / "empty"))
    path = short_walk_file(tmp_path, duration=2.0)
    arguments = ["-v", "simulate", str(path), "--backend", "numpy", "--out", str(tmp_path / "o")]
    assert main(arguments) == 0
    captured = capsys.readouterr()
    assert "backend: numpy (backend = 'numpy'): the system's backend is numpy" in captured.out
    assert "compiling" not in captured.err
    assert not (tmp_path / "empty" / "kernels").exists()
    assert SimulationResult.load_csv(tmp_path / "o" / "trajectory.csv").times.size == 21


def short_walk_file(tmp_path, duration=6.0):
    data = tomllib.loads(bundled_scenario("walk").read_text())
    data["simulation"]["duration"] = duration
    lines = []
    for table, values in data.items():
        lines.append(f"[{table}]")
        lines.extend(f"{name} = {json.dumps(value)}" for name, value in values.items())
    path = tmp_path / "walk.toml"
    path.write_text("\n".join(lines) + "\n")
    return path


def test_ctrl_c_mid_run_writes_what_it_has_and_exits_130(tmp_path, monkeypatch, capsys):
    """Ctrl-C at the third switching instant: the finished intervals are written."""
    from hybridkit import FixedScheduler

    calls = []
    original = FixedScheduler.decide

    def interrupting(self, system, context, rng):
        calls.append(context.t)
        if len(calls) == 3:
            raise KeyboardInterrupt
        return original(self, system, context, rng)

    monkeypatch.setattr(FixedScheduler, "decide", interrupting)
    out = tmp_path / "out"
    status = main(
        ["simulate", str(short_walk_file(tmp_path)), "--strategy", "fixed", "--out", str(out)]
    )
    assert status == 130
    summary = json.loads((out / "summary.json").read_text())
    assert summary["stopped_by"].startswith("interrupted by Ctrl-C at t = ")
    back = SimulationResult.load_csv(out / "trajectory.csv")
    assert back.times.size > 0
    assert back.times[-1] == pytest.approx(summary["duration"])
    assert back.times[-1] < calls[2]  # the two finished intervals only
    assert "interrupted by Ctrl-C" in capsys.readouterr().out


@pytest.mark.parametrize(
    ("out", "message"), [("", "expected a folder path"), ("FILE", "is a file")]
)
def test_a_bad_output_folder_is_refused_before_the_run(out, message, tmp_path, capsys):
    blocker = tmp_path / "a-file"
    blocker.write_text("not a folder")
    target = str(blocker) if out == "FILE" else out
    try:
        status = main(["simulate", "walk", "--out", target])
    except SystemExit as exit:  # argparse's refusal of the empty path
        status = exit.code
    assert status == 2
    assert message in capsys.readouterr().err


def test_a_run_with_no_sample_prints_why(tmp_path, monkeypatch, capsys):
    from hybridkit import FixedScheduler
    from hybridkit.errors import NoFeasibleModeError

    def refusing(self, system, context, rng):
        raise NoFeasibleModeError(context.t, context.current, {})

    monkeypatch.setattr(FixedScheduler, "decide", refusing)
    status = main(
        [
            "simulate",
            str(short_walk_file(tmp_path)),
            "--strategy",
            "fixed",
            "--out",
            str(tmp_path / "o"),
        ]
    )
    assert status == 0
    line = capsys.readouterr().out
    assert "fixed: no sample; stopped: NoFeasibleModeError" in line
