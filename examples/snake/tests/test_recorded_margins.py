"""Issue 25, in part: a run records its flow guards' margins with the compiled glue
(``guard_margins``), checks its stop guards (the obstacle's collision guard too) and
records the snake's clearance channels with their kernels where the system runs
compiled; all equal the numpy forms."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from hybridkit_snake import build_experiment, load_scenario
from hybridkit_snake.cli import bundled_scenario
from hybridkit_snake.experiment import run_experiment

from hybridkit import CompiledGuardMargin, FlowGuard, SelfCollisionGuard, evaluate_mode
from hybridkit.backend import flow_margins, guard_margin


@pytest.fixture(scope="module")
def paper():
    return build_experiment(load_scenario(bundled_scenario("paper")).with_overrides(duration=6.0))


def test_compiled_margins_equal_each_guards_numpy_margin_at_random_states(paper):
    system = paper.system
    assert system.backend_report().backend == "numba"
    compiled = flow_margins(system)
    numpy_margins = flow_margins(dataclasses.replace(system, backend="numpy"))
    rng = np.random.default_rng(25)
    checked = 0
    for _ in range(300):
        q = paper.q0.copy()
        q[:3] += rng.uniform(-0.2, 0.2, 3)
        q[3:] += rng.uniform(-1.2, 1.2, 5)  # past the joint limit and into the wheels too
        mode = paper.robot.modes.mode(int(rng.integers(1, paper.robot.modes.count + 1)))
        kinematics = evaluate_mode(system.model, q, mode)
        expected = np.array([guard.margin(kinematics, 0.0) for guard in system.flow_guards])
        np.testing.assert_allclose(compiled(kinematics, 0.0), expected, rtol=1e-12, atol=1e-14)
        np.testing.assert_array_equal(numpy_margins(kinematics, 0.0), expected)
        checked += int(np.any(expected < 0))
    assert checked > 20  # violated guards were among the states compared


def test_a_compiled_run_records_the_margins_a_numpy_run_does(paper):
    compiled = run_experiment(paper).result
    reference = run_experiment(
        dataclasses.replace(paper, system=dataclasses.replace(paper.system, backend="numpy"))
    ).result
    np.testing.assert_array_equal(compiled.times, reference.times)
    # each sample recorded in one kernel call (CompiledClosedLoop.sample) against numpy
    np.testing.assert_array_equal(compiled.modes, reference.modes)
    for name in ("q", "u", "det", "sigma_min", "cost"):
        np.testing.assert_allclose(
            getattr(compiled, name), getattr(reference, name), rtol=1e-9, atol=1e-12, err_msg=name
        )
    assert compiled.guard_margins.keys() == reference.guard_margins.keys()
    for name, values in reference.guard_margins.items():
        np.testing.assert_allclose(compiled.guard_margins[name], values, rtol=1e-9, atol=1e-12)
    assert compiled.channels.keys() == reference.channels.keys()
    for name, values in reference.channels.items():
        np.testing.assert_allclose(compiled.channels[name], values, rtol=1e-9, atol=1e-12)


def random_states(paper, count, seed, joints=1.2):
    rng = np.random.default_rng(seed)
    for _ in range(count):
        q = paper.q0.copy()
        q[:3] += rng.uniform(-0.2, 0.2, 3)
        q[3:] = rng.uniform(-joints, joints, 5)
        yield q, paper.robot.modes.mode(int(rng.integers(1, paper.robot.modes.count + 1)))


def test_the_compiled_stop_guards_equal_their_numpy_margins_at_random_states(paper):
    system = paper.system
    compiled = [guard_margin(system, guard) for guard in system.stop_guards]
    alone = [g.name for g, f in zip(system.stop_guards, compiled, strict=True) if f != g.margin]
    # the ones that read the bodies (the first also reads the obstacle's centre at t)
    assert alone == ["collision (obstacle touches a link)", "self-collision (two links touch)"]
    violated = 0
    for q, mode in random_states(paper, 300, 26):
        kinematics = evaluate_mode(system.model, q, mode)
        for guard, margin in zip(system.stop_guards, compiled, strict=True):
            expected = guard.margin(kinematics, 1.5)
            assert margin(kinematics, 1.5) == pytest.approx(expected, rel=1e-12, abs=1e-14)
            violated += int(expected < 0)
    assert violated > 20


def test_the_clearance_channels_compiled_equal_the_robots_numpy_clearances(paper):
    channels = paper.channels()
    for name in ("wheel_clearance", "self_clearance", "clearance"):
        assert isinstance(channels[name].compiled_margin(), CompiledGuardMargin), name
    touching = 0
    for number, (q, _) in enumerate(random_states(paper, 300, 27, joints=2.6)):
        t = 0.4 * number  # the obstacle crosses the body over the states
        wheels = paper.robot.wheel_clearances(q).min()
        links = paper.robot.link_clearances(q).min()
        obstacle = paper.clearance.clearance(q, t)
        assert channels["wheel_clearance"](q, t) == pytest.approx(wheels, abs=1e-14)
        assert channels["self_clearance"](q, t) == pytest.approx(links, abs=1e-14)
        assert channels["clearance"](q, t) == pytest.approx(obstacle, abs=1e-14)
        touching += int(wheels < 0) + int(links < 0) + int(obstacle < 0)
    assert touching > 20  # overlaps were among the states compared


def test_a_simulations_stop_events_read_only_kernels_and_equal_the_numpy_margins(paper):
    # solve_ivp's events: every stop guard's kernel alone, det from the compiled loop
    # (the right-hand side's at the state, else evaluated), no eq. (2) in numpy
    from hybridkit.backend import closed_loop
    from hybridkit.running.simulation import _StopChecks

    system = paper.system
    checks = _StopChecks(system, closed_loop(system))
    assert checks._alone is not None
    assert violations_where_checks_equal_numpy(checks, system, random_states(paper, 300, 28)) > 20


def violations_where_checks_equal_numpy(checks, system, states):
    """Asserts each stop guard's margin in ``checks`` equals its numpy ``margin`` at
    ``states`` (every other one just evaluated by the right-hand side); the count of
    violated margins among them."""
    violated = 0
    for number, (q, mode) in enumerate(states):
        t = 0.3 * number
        if number % 2:  # the state the right-hand side was just evaluated at
            checks._loop.q_rate(q, t, mode)
        kinematics = evaluate_mode(system.model, q, mode)
        for index, guard in enumerate(system.stop_guards):
            expected = guard.margin(kinematics, t)
            assert checks.margin(index, q, t, mode) == pytest.approx(expected, rel=1e-12, abs=1e-14)
            violated += int(expected < 0)
    return violated


def test_stop_guards_with_and_without_a_kernel_each_give_their_numpy_margin(paper):
    # a user's stop guard without a compiled form beside the robot's: it is evaluated in
    # numpy, the others still by their kernels (not all of them in numpy)
    from hybridkit.backend import closed_loop
    from hybridkit.running.simulation import _StopChecks

    @dataclasses.dataclass(frozen=True)
    class HeadInBox(FlowGuard):
        name: str = "head within 2 m of the start"

        def margin(self, kinematics, t):
            return 2.0 - float(np.hypot(*kinematics.q[:2]))

    class StricterLinks(SelfCollisionGuard):  # numpy maths changed below the kernel
        def margin(self, kinematics, t):
            return super().margin(kinematics, t) - 0.01

    robot_guards = paper.system.stop_guards
    extra = (HeadInBox(), StricterLinks(paper.system.model))
    system = dataclasses.replace(paper.system, stop_guards=(*robot_guards, *extra))
    checks = _StopChecks(system, closed_loop(system))
    kernels = [kernel is not None for kernel in checks._alone]
    assert kernels == [True] * len(robot_guards) + [False, False]
    assert violations_where_checks_equal_numpy(checks, system, random_states(paper, 200, 29)) > 20
