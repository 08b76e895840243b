"""The head's motion planned with the mode: retimed references and the planned search."""

from __future__ import annotations

import numpy as np
import pytest
from models import TRAIN_START, train_space, train_system

from hybridkit import (
    DecisionContext,
    DeterminantGuard,
    ExhaustiveScheduler,
    LinearReference,
    PathSpeeds,
    PlannedScheduler,
    PredictionSettings,
    RetimedReference,
    SimulationResult,
    SimulationSettings,
    SupportPolygonGuard,
    ZeroCost,
    simulate,
)
from hybridkit.errors import ParameterError, SystemDefinitionError

PATH = LinearReference([1.0, 2.0, 3.0], [0.01, -0.02, 0.5])


def test_a_retimed_reference_is_the_path_on_its_own_clock():
    retimed = RetimedReference(PATH, 4.0, 3.0, 2.0, 0.0, 10.0)
    for t in (4.0, 4.7, 6.2):
        s = 3.0 + 2.0 * (t - 4.0)
        assert retimed.progress(t) == pytest.approx(s, abs=1e-15)
        np.testing.assert_allclose(retimed.value(t), PATH.value(s), atol=1e-15)
        h = 1e-6  # the rate against a central difference of the value
        difference = (retimed.value(t + h) - retimed.value(t - h)) / (2 * h)
        np.testing.assert_allclose(retimed.rate(t), difference, atol=1e-8)
        np.testing.assert_allclose(retimed.rate(t), 2.0 * PATH.velocity, atol=1e-15)
    # past the path's end (s = 10 at t = 7.5) it holds there, at rest
    np.testing.assert_allclose(retimed.value(9.0), PATH.value(10.0), atol=1e-15)
    np.testing.assert_array_equal(retimed.rate(9.0), np.zeros(3))
    backing = RetimedReference(PATH, 0.0, 1.0, -1.0, 0.0, 10.0)
    np.testing.assert_allclose(backing.value(0.5), PATH.value(0.5), atol=1e-15)
    np.testing.assert_allclose(backing.value(3.0), PATH.value(0.0), atol=1e-15)
    np.testing.assert_array_equal(backing.rate(3.0), np.zeros(3))
    np.testing.assert_allclose(backing.rate(0.5), -PATH.velocity, atol=1e-15)


def test_a_retimed_reference_refuses_what_is_no_clock():
    with pytest.raises(ParameterError, match=r"speed = nan, expected a finite number"):
        RetimedReference(PATH, 0.0, 0.0, float("nan"))
    with pytest.raises(ParameterError, match=r"path_end = 1.0 s is before path_start = 2.0 s"):
        RetimedReference(PATH, 0.0, 0.0, 1.0, 2.0, 1.0)
    with pytest.raises(ParameterError, match=r"path is a str"):
        RetimedReference("line", 0.0, 0.0, 1.0)  # type: ignore[arg-type]
    with pytest.raises(ParameterError, match=r"speeds is empty"):
        PathSpeeds(())
    with pytest.raises(ParameterError, match=r"repeats a speed"):
        PathSpeeds((1.0, 2.0, 1.0))
    with pytest.raises(ParameterError, match=r"path speed inf is not finite"):
        PathSpeeds((1.0, float("inf")))
    with pytest.raises(ParameterError, match=r"expected a finite start before the end"):
        PathSpeeds((1.0,), path_start=5.0, path_end=5.0)
    with pytest.raises(ParameterError, match=r"progress_weight = -1.0"):
        PlannedScheduler(PredictionSettings(1.0, 0.1), progress_weight=-1.0)


def test_with_reference_changes_the_desired_trajectory_only(train_model):
    system = train_system(train_model)
    retimed = RetimedReference(system.reference, 0.0, 0.0, 2.0)
    other = system.with_reference(retimed)
    assert other.reference is retimed
    assert system.reference is not retimed
    for part in ("model", "modes", "graph", "controller", "cost", "flow_guards", "stop_guards"):
        assert getattr(other, part) is getattr(system, part)
    assert other.backend_report() == system.backend_report()
    assert system.with_reference(system.reference) is system
    with pytest.raises(SystemDefinitionError, match=r"shape \(2,\), expected \(3,\)"):
        system.with_reference(LinearReference([0.0, 0.0], [1.0, 0.0]))


def _contexts(space):
    q = np.array(TRAIN_START)
    moved = q + np.array([0.02, -0.01, 0.05, 0, 0, 0, 0])
    return [
        DecisionContext(q, 0.0, space.mode(1), space.mode(1)),
        DecisionContext(moved, 1.0, space.mode(2), space.mode(1)),
    ]


def test_the_nominal_speed_alone_is_the_exhaustive_search(train_model):
    guards = (SupportPolygonGuard(train_model), DeterminantGuard(0.03))
    system = train_system(train_model, obstacle_velocity=(0.02, -0.01), flow_guards=guards)
    settings = PredictionSettings(1.0, 0.1, "constant_velocity")
    planner = PlannedScheduler(settings, PathSpeeds((1.0,)), progress_weight=7.0)
    exhaustive = ExhaustiveScheduler(settings)
    rng = np.random.default_rng(0)
    for context in _contexts(train_space()):
        planned, reference = (
            planner.decide(system, context, rng),
            exhaustive.decide(system, context, rng),
        )
        assert planned.chosen == reference.chosen
        assert planned.costs.keys() == reference.costs.keys()
        for mode, cost in reference.costs.items():
            assert planned.costs[mode] == pytest.approx(cost, rel=1e-12)
        assert {m: v.guard for m, v in planned.rejections.items()} == {
            m: v.guard for m, v in reference.rejections.items()
        }
        assert planned.path_speed == 1.0
        assert not planned.complete


def test_the_progress_term_prices_the_path_not_gained(train_model):
    # with V = 0 the objective is the progress term alone: J = weight T (1 - r)
    system = train_system(train_model, cost=ZeroCost())
    horizon, weight = 1.0, 3.0
    planner = PlannedScheduler(
        PredictionSettings(horizon, 0.1), PathSpeeds((0.0, 1.0, 2.0)), weight
    )
    context = _contexts(train_space())[0]
    decision = planner.decide(system, context, np.random.default_rng(0))
    assert decision.path_speed == 2.0
    assert decision.chosen_cost == pytest.approx(weight * horizon * (1.0 - 2.0), abs=1e-12)
    assert isinstance(decision.reference, RetimedReference)
    assert decision.reference.speed == 2.0
    assert decision.reference.start_time == 0.0
    # near the path's end the clock is held there: 0.4 s of path left is all 2x gains
    near_end = PlannedScheduler(
        PredictionSettings(horizon, 0.1), PathSpeeds((0.0, 1.0, 2.0), path_end=0.4), weight
    )
    decision = near_end.decide(system, context, np.random.default_rng(0))
    assert decision.chosen_cost == pytest.approx(weight * (horizon - 0.4), abs=1e-12)
    assert decision.path_speed == 1.0  # the tie of 1x and 2x goes to the nominal speed


def reloaded(result, folder):
    """``result`` written as CSV and as NPZ into ``folder``, and read back from each."""
    result.save_csv(folder / "run.csv")
    result.save_npz(folder / "run.npz")
    return (
        SimulationResult.load_csv(folder / "run.csv"),
        SimulationResult.load_npz(folder / "run.npz"),
    )


def test_a_planned_run_follows_its_speed_and_ends_at_the_path_end(train_model, tmp_path):
    system = train_system(train_model, cost=ZeroCost())
    planner = PlannedScheduler(
        PredictionSettings(1.0, 0.1), PathSpeeds((1.0, 2.0), path_end=4.0), progress_weight=1.0
    )
    q0 = np.array(TRAIN_START) + np.array([0.03, -0.02, 0.04, 0, 0, 0, 0])
    settings = SimulationSettings(duration=10.0, dt=0.1, switch_period=1.0)
    result = simulate(system, planner, q0, train_space().mode(1), settings)
    assert result.stopped_by == ""
    # speed 2 throughout: the path's clock reaches 4 s at t = 2 s, where the run ends
    assert [d.path_speed for d in result.decisions] == [2.0, 2.0, 0.0]
    assert result.decisions[-1].time == 2.0
    assert result.decisions[-1].candidates == 0
    assert result.times[-1] == pytest.approx(1.9)
    # eq. (7) on the retimed reference: w(t) = w_d(2 t) + exp(-K t) (w(0) - w_d(0)), K = 1
    for index in (5, 12, 19):
        t = result.times[index]
        expected = system.reference.value(2.0 * t) + np.exp(-t) * (
            q0[:3] - system.reference.value(0.0)
        )
        np.testing.assert_allclose(result.w[index], expected, atol=1e-5)
    for loaded in reloaded(result, tmp_path):
        assert loaded.equals(result)
        assert [d.path_speed for d in loaded.decisions] == [2.0, 2.0, 0.0]


def test_the_guarded_search_is_the_least_j_over_every_pair_with_every_guard(capsule_model):
    """Screened with the system's guards, then checked in order of J with the planner's:
    the same pair as predicting every pair with every guard (an obstacle heading for the
    train makes the planner's guard reject the cheapest pairs)."""
    from hybridkit import LinearMotion, ObstacleClearanceGuard, predict_batch

    start = np.array(TRAIN_START)
    tractor = capsule_model.unchecked.collision_ends(start)[0]
    # 1.5 cm of clearance ahead of the tractor: 2 cm of path at twice the speed meets it
    obstacle = LinearMotion(tractor + np.array([0.06, 0.0]), [0.0, 0.0])
    guard = ObstacleClearanceGuard(capsule_model, obstacle, 0.01, safety=0.005)
    system = train_system(capsule_model, flow_guards=(DeterminantGuard(0.03),))
    settings = PredictionSettings(1.0, 0.1, "constant_velocity")
    speeds = PathSpeeds((-1.0, 0.0, 1.0, 2.0), path_end=50.0)
    planner = PlannedScheduler(settings, speeds, 0.05, guards=(guard,))
    space = train_space()
    context = DecisionContext(start, 0.0, space.mode(1), space.mode(1))
    decision = planner.decide(system, context, np.random.default_rng(0))
    # the reference: every pair predicted with every guard, the least J that holds
    planning = system.with_flow_guards((guard,))
    allowed = [m for m in space if not decision.rejections.get(m) or
               not decision.rejections[m].where.startswith("switch")]  # fmt: skip
    pairs, failed = {}, set()
    for speed in speeds.speeds:
        reference = speeds.retimed(system.reference, 0.0, 0.0, speed)
        shortfall = 1.0 - reference.progress(1.0)
        for p in predict_batch(planning.with_reference(reference), start, 0.0, allowed, settings):
            if p.feasible:
                pairs[(p.mode, speed)] = p.integral + 0.05 * shortfall
            else:
                failed.add((p.mode, speed))
    assert {speed for _, speed in failed} == {2.0}  # the guard rejects the hurrying pairs
    hurrying = speeds.retimed(system.reference, 0.0, 0.0, 2.0)
    unguarded = predict_batch(system.with_reference(hurrying), start, 0.0, allowed, settings)
    cheapest = min(p.integral - 0.05 for p in unguarded if p.feasible)
    assert cheapest < decision.chosen_cost  # the screen's best pairs were the guard's to reject
    best = min(pairs, key=lambda pair: (pairs[pair], pair[0].number))
    assert (decision.chosen, decision.path_speed) == best
    assert decision.chosen_cost == pytest.approx(pairs[best], rel=1e-12)
    assert set(decision.costs) | set(decision.rejections) | set(decision.bounded) == set(space)
    for mode in decision.bounded:  # cut only where a pair of it could still have held
        assert min(v for (m, _), v in pairs.items() if m == mode) >= decision.chosen_cost - 1e-12


def test_where_no_pair_holds_the_one_that_fails_last_is_taken(capsule_model):
    """A planner guard every pair fails at t = 0.95 s, and an obstacle that hurrying
    (speed 2) meets sooner: the fallback takes a pair failing last, nearest nominal."""
    from dataclasses import dataclass

    from hybridkit import FlowGuard, LinearMotion, ObstacleClearanceGuard

    @dataclass(frozen=True)
    class Deadline(FlowGuard):
        name: str = "deadline"

        def margin(self, kinematics, t):
            return 0.95 - t

    start = np.array(TRAIN_START)
    tractor = capsule_model.unchecked.collision_ends(start)[0]
    obstacle = LinearMotion(tractor + np.array([0.06, 0.0]), [0.0, 0.0])
    guard = ObstacleClearanceGuard(capsule_model, obstacle, 0.01, safety=0.005)
    system = train_system(capsule_model)
    speeds = PathSpeeds((0.0, 1.0, 2.0), path_end=50.0)
    planner = PlannedScheduler(
        PredictionSettings(1.0, 0.1), speeds, 0.05, guards=(guard, Deadline())
    )
    space = train_space()
    context = DecisionContext(start, 0.0, space.mode(1), space.mode(1))
    decision = planner.decide(system, context, np.random.default_rng(0))
    assert decision.fallback
    assert decision.path_speed == 1.0  # 0 and 1 fail at 0.95 s (ties to nominal), 2 sooner
    assert decision.costs == {}
    assert {v.guard for v in decision.rejections.values()} <= {
        "deadline",
        guard.name,
        "eq. (10) CoG in common support polygon",
    }
    assert max(v.time for v in decision.rejections.values()) == pytest.approx(1.0)


def test_the_lookahead_is_the_least_two_interval_cost_over_every_chain(capsule_model):
    """H = 2 with a beam wide enough for every pair: the first pair of the chain of least
    J1 + J2 over every (mode, speed) pair of both intervals, each predicted with every
    guard, the second from the first's last kept state (numpy, trajectories kept). An
    obstacle coming at the train makes the lookahead wait where one interval hurries."""
    from hybridkit import LinearMotion, ObstacleClearanceGuard, predict, predict_batch
    from hybridkit.scheduling.decision import first_switch_violation

    start = np.array(TRAIN_START)
    tractor = capsule_model.unchecked.collision_ends(start)[0]
    obstacle = LinearMotion(tractor + np.array([0.08, 0.0]), [-0.01, 0.0])
    guard = ObstacleClearanceGuard(capsule_model, obstacle, 0.01, safety=0.005)
    system = train_system(capsule_model, flow_guards=(DeterminantGuard(0.03),))
    settings = PredictionSettings(1.0, 0.1, "constant_velocity")
    speeds = PathSpeeds((-1.0, 0.0, 1.0, 2.0), path_end=50.0)
    weight = 0.05
    space = train_space()
    context = DecisionContext(start, 0.0, space.mode(1), space.mode(1))

    def decide(lookahead, beam):
        planner = PlannedScheduler(
            settings, speeds, weight, guards=(guard,), lookahead=lookahead, beam=beam
        )
        return planner.decide(system, context, np.random.default_rng(0))

    planning = system.with_flow_guards((guard,))

    def pairs(q, t, current, progress):
        """Every feasible pair from (q, t) after ``current``: (mode, speed) -> (J, end
        state, the path's clock at the end)."""
        here = DecisionContext(q, t, current, current)
        allowed = [m for m in space if first_switch_violation(system, here, m) is None]
        found = {}
        for speed in speeds.speeds:
            reference = speeds.retimed(system.reference, t, progress, speed)
            shortfall = 1.0 - (reference.progress(t + 1.0) - progress)
            for p in predict_batch(planning.with_reference(reference), q, t, allowed, settings,
                                   source=current):  # fmt: skip
                if p.feasible:
                    kept = predict(planning.with_reference(reference), q, t, p.mode, settings,
                                   source=current)  # fmt: skip
                    found[(p.mode, speed)] = (
                        p.integral + weight * shortfall,
                        kept.q[-1],
                        reference.progress(t + 1.0),
                    )
        return found

    first = pairs(start, 0.0, space.mode(1), 0.0)
    totals = {}
    for (mode, speed), (cost, end, progress) in first.items():
        second = pairs(end, 1.0, mode, progress)
        if second:
            totals[(mode, speed)] = cost + min(c for c, _, _ in second.values())
    best = min(totals, key=lambda pair: (totals[pair], pair[0].number))
    one = min(first, key=lambda pair: (first[pair][0], pair[0].number))
    assert best != one  # the lookahead changes the decision here
    assert best[1] == 0.0
    assert one[1] == 2.0
    decision = decide(2, 100)
    assert (decision.chosen, decision.path_speed) == best
    assert decision.chosen_cost == pytest.approx(totals[best], rel=1e-9)
    # a beam of one judges the one-interval winner alone: the same pair as H = 1
    narrow, single = decide(2, 1), decide(1, 1)
    assert (narrow.chosen, narrow.path_speed) == (single.chosen, single.path_speed) == one
    assert narrow.chosen_cost == pytest.approx(totals[one], rel=1e-9)


@pytest.mark.parametrize(
    ("name", "value"), [("lookahead", 0), ("beam", 0), ("beam", 2.5), ("lookahead", True)]
)
def test_a_lookahead_or_beam_that_is_no_positive_integer_is_refused(name, value):
    with pytest.raises(ParameterError, match=f"{name} = {value!r}, expected an integer >= 1"):
        PlannedScheduler(PredictionSettings(1.0, 0.1), **{name: value})


# -- stepping aside from the path --------------------------------------------------------

ASIDE = RetimedReference(
    PATH, 4.0, 3.0, 2.0, 0.0, 10.0, offset=(0.003, 0.001), lateral_rate=0.01, lateral_limit=0.02
)


def test_a_reference_stepping_aside_moves_along_the_paths_normal_until_its_limit():
    tangent = PATH.velocity[:2] / np.hypot(*PATH.velocity[:2])
    normal = np.array([-tangent[1], tangent[0]])  # the path's left
    np.testing.assert_allclose(ASIDE.normal, normal, atol=1e-15)
    d0 = normal @ np.array([0.003, 0.001])
    stops = 4.0 + (0.02 - d0) / 0.01  # where d reaches the limit
    for t in (4.0, 4.7, 6.2, stops - 0.1, stops + 0.1, 7.4, 9.0):
        d = min(d0 + 0.01 * (t - 4.0), 0.02)
        offset = np.array([0.003, 0.001]) + normal * (d - d0)
        np.testing.assert_allclose(ASIDE.offset_at(t), offset, atol=1e-15)
        expected = PATH.value(ASIDE.progress(t))
        expected[:2] += offset
        np.testing.assert_allclose(ASIDE.value(t), expected, atol=1e-15)
        h = 1e-6  # the rate against a central difference of the value
        difference = (ASIDE.value(t + h) - ASIDE.value(t - h)) / (2 * h)
        np.testing.assert_allclose(ASIDE.rate(t), difference, atol=1e-8)
    np.testing.assert_array_equal(ASIDE.rate(9.0), np.zeros(3))  # the path's end and the limit
    # the next interval starts where this one left the reference: continuous
    later = RetimedReference(
        PATH, 6.0, ASIDE.progress(6.0), -1.0, 0.0, 10.0, ASIDE.offset_at(6.0), -0.02, 0.02
    )
    np.testing.assert_allclose(later.value(6.0), ASIDE.value(6.0), atol=1e-15)
    # the default: no offset, the path as retimed, bit for bit
    plain = RetimedReference(PATH, 4.0, 3.0, 2.0, 0.0, 10.0)
    np.testing.assert_array_equal(plain.value(5.0), PATH.value(5.0))
    assert plain.offset_at(5.0) == (0.0, 0.0)


@pytest.mark.parametrize("rate", [0.01, -0.004, 0.0])
def test_the_lateral_distance_integral_is_the_quadrature_of_the_distance(rate):
    from scipy.integrate import quad

    aside = RetimedReference(
        PATH, 4.0, 3.0, 1.0, offset=(0.003, 0.001), lateral_rate=rate, lateral_limit=0.02
    )

    def distance(t):
        return abs(np.dot(aside.normal, aside.offset_at(t)))

    d0 = float(np.dot(aside.normal, (0.003, 0.001)))
    kinks = [4.0 - d0 / rate, 4.0 + (0.02 - d0) / rate] if rate else []  # crossing, stop
    for start, end in ((4.0, 9.0), (4.5, 4.9), (4.0, 4.0)):
        expected = quad(distance, start, end, points=[k for k in kinks if start < k < end],
                        limit=400, epsabs=1e-13)[0]  # fmt: skip
        assert aside.lateral_distance_integral(start, end) == pytest.approx(expected, abs=1e-13)


def test_a_reference_or_planner_stepping_aside_refuses_what_it_cannot_follow():
    at_rest = LinearReference([1.0, 2.0, 3.0], [0.0, 0.0, 0.5])
    with pytest.raises(ParameterError, match=r"entries \(0, 1\) are at rest at s = 0 s"):
        RetimedReference(at_rest, 0.0, 0.0, 1.0, lateral_rate=0.01)
    with pytest.raises(ParameterError, match=r"lateral_limit = 0.0, expected a number > 0"):
        RetimedReference(PATH, 0.0, 0.0, 1.0, lateral_limit=0.0)
    with pytest.raises(ParameterError, match=r"offset = \(1.0,\), expected 2 numbers"):
        RetimedReference(PATH, 0.0, 0.0, 1.0, offset=(1.0,))  # type: ignore[arg-type]
    with pytest.raises(ParameterError, match=r"lateral_axes = \(1, 1\), expected two distinct"):
        RetimedReference(PATH, 0.0, 0.0, 1.0, lateral_axes=(1, 1))
    with pytest.raises(ParameterError, match=r"lateral_rate = inf, expected a finite number"):
        RetimedReference(PATH, 0.0, 0.0, 1.0, lateral_rate=float("inf"))
    with pytest.raises(ParameterError, match=r"lateral_rates = \[0.0, 0.0\] repeats a rate"):
        PathSpeeds((1.0,), lateral_rates=(0.0, 0.0))
    with pytest.raises(ParameterError, match=r"lateral_limit = -1.0, expected a number > 0"):
        PathSpeeds((1.0,), lateral_limit=-1.0)
    with pytest.raises(ParameterError, match=r"lateral_axes = \(0, -1\), expected two distinct"):
        PathSpeeds((1.0,), lateral_axes=(0, -1))
    with pytest.raises(ParameterError, match=r"names entry 5 of w, which has 3 entries"):
        RetimedReference(PATH, 0.0, 0.0, 1.0, lateral_rate=0.01, lateral_axes=(0, 5))
    with pytest.raises(ParameterError, match=r"offset_weight = nan, expected a finite number"):
        PlannedScheduler(PredictionSettings(1.0, 0.1), offset_weight=float("nan"))
    # the motions of a planner, in the order ties are broken: nearest nominal, then none
    motions = PathSpeeds((2.0, 1.0), lateral_rates=(0.01, 0.0, -0.01)).motions
    assert motions == ((1.0, 0.0), (1.0, -0.01), (1.0, 0.01), (2.0, 0.0), (2.0, -0.01),
                       (2.0, 0.01))  # fmt: skip


def test_stepping_aside_is_the_least_j_over_every_triple_and_passes_an_obstacle_on_the_path(
    capsule_model,
):
    """An obstacle at rest on the train's path: every pair along the path at twice the
    speed meets it; stepping aside at 5 cm/s gets past. The decision is the least J over
    every (mode, speed, lateral rate) with every guard, the offset priced in closed
    form."""
    from hybridkit import LinearMotion, ObstacleClearanceGuard, predict_batch

    start = np.array(TRAIN_START)
    tractor = capsule_model.unchecked.collision_ends(start)[0]
    obstacle = LinearMotion(tractor + np.array([0.06, 0.0]), [0.0, 0.0])
    guard = ObstacleClearanceGuard(capsule_model, obstacle, 0.01, safety=0.005)
    system = train_system(capsule_model, flow_guards=(DeterminantGuard(0.03),))
    settings = PredictionSettings(1.0, 0.1, "constant_velocity")
    speeds = PathSpeeds((0.0, 1.0, 2.0), 0.0, 50.0, (-0.05, 0.0, 0.05), lateral_limit=0.1)
    progress_weight, offset_weight = 0.05, 0.5
    planner = PlannedScheduler(
        settings, speeds, progress_weight, guards=(guard,), offset_weight=offset_weight
    )
    space = train_space()
    context = DecisionContext(start, 0.0, space.mode(1), space.mode(1))
    decision = planner.decide(system, context, np.random.default_rng(0))
    planning = system.with_flow_guards((guard,))
    allowed = [m for m in space if not decision.rejections.get(m) or
               not decision.rejections[m].where.startswith("switch")]  # fmt: skip
    triples = {}
    for order, (speed, rate) in enumerate(speeds.motions):
        reference = speeds.retimed(system.reference, 0.0, 0.0, speed, (0.0, 0.0), rate)
        d = abs(rate) * 1.0  # |d| grows linearly from 0 over the 1 s horizon
        priced = progress_weight * (1.0 - reference.progress(1.0)) + offset_weight * d / 2
        for p in predict_batch(planning.with_reference(reference), start, 0.0, allowed, settings):
            if p.feasible:
                triples[(p.mode, speed, rate)] = (p.integral + priced, order)
    held = {(speed, rate) for _, speed, rate in triples}
    assert (2.0, 0.0) not in held  # along the path at twice the speed it meets the obstacle
    assert (2.0, 0.05) in held  # aside, the train gets past
    best = min(triples, key=lambda k: (triples[k][0], k[0].number, triples[k][1]))
    assert best[2] != 0.0  # the planner steps aside
    assert (decision.chosen, decision.path_speed, decision.lateral_rate) == best
    assert decision.chosen_cost == pytest.approx(triples[best][0], rel=1e-12)
    assert decision.reference.lateral_rate == best[2]
    # the same decision with no lateral rate is the best pair along the path
    along = PlannedScheduler(
        settings, PathSpeeds((0.0, 1.0, 2.0), 0.0, 50.0), progress_weight, guards=(guard,)
    ).decide(system, context, np.random.default_rng(0))
    on_path = {k: v for k, v in triples.items() if k[2] == 0.0}
    best_on_path = min(on_path, key=lambda k: (on_path[k][0], k[0].number, on_path[k][1]))
    assert (along.chosen, along.path_speed, along.lateral_rate) == best_on_path
    assert decision.chosen_cost < along.chosen_cost


def test_a_planned_run_carries_its_offset_across_decisions_and_tracks_it(train_model, tmp_path):
    """The only motion steps left at 2 cm/s up to 3 cm off the path: the offset grows
    over two decisions and stops at the limit inside the second interval; eq. (7) holds
    on the reference as stepped aside, and the records keep the lateral rate."""
    system = train_system(train_model, cost=ZeroCost())
    speeds = PathSpeeds((1.0,), lateral_rates=(0.02,), lateral_limit=0.03)
    planner = PlannedScheduler(PredictionSettings(1.0, 0.1), speeds, offset_weight=1.0)
    q0 = np.array(TRAIN_START) + np.array([0.03, -0.02, 0.04, 0, 0, 0, 0])
    settings = SimulationSettings(duration=3.0, dt=0.1, switch_period=1.0)
    result = simulate(system, planner, q0, train_space().mode(1), settings)
    assert result.stopped_by == ""
    assert [d.lateral_rate for d in result.decisions] == [0.02, 0.02, 0.02]
    replayed = speeds.desired(system.reference, result.decisions, result.times)
    for index in (5, 12, 15, 18, 25):
        t = result.times[index]
        desired = system.reference.value(t) + np.array([0.0, min(0.02 * t, 0.03), 0.0])
        np.testing.assert_allclose(replayed[index], desired, atol=1e-15)  # from the records
        expected = desired + np.exp(-t) * (q0[:3] - system.reference.value(0.0))
        np.testing.assert_allclose(result.w[index], expected, atol=1e-5)
    for loaded in reloaded(result, tmp_path):
        assert loaded.equals(result)
        assert [d.lateral_rate for d in loaded.decisions] == [0.02, 0.02, 0.02]


# -- a local planner ----------------------------------------------------------------------


def test_a_local_planner_is_the_least_j_over_the_pairs_of_the_modes_near_the_mode_in_force(
    train_model,
):
    """``changes = 1``: the least J over (mode, speed) pairs whose mode toggles at most
    one row of the mode in force, each pair predicted with every guard (brute force);
    with ``changes`` as large as the free rows, the full planner's decision."""
    from dataclasses import replace

    from hybridkit import predict_batch
    from hybridkit.control.reference import path_and_progress
    from hybridkit.modes.space import modes_within_changes
    from hybridkit.scheduling.decision import first_switch_violation

    guards = (SupportPolygonGuard(train_model), DeterminantGuard(0.03))
    system = train_system(train_model, obstacle_velocity=(0.02, -0.01), flow_guards=guards)
    settings = PredictionSettings(1.0, 0.1, "constant_velocity")
    speeds = PathSpeeds((0.0, 1.0, 2.0), path_end=50.0)
    full = PlannedScheduler(settings, speeds, progress_weight=0.5)
    local = replace(full, changes=1)
    space = train_space()
    discriminating = 0
    for context in _contexts(space):
        near = {m.number for m in modes_within_changes(space, context.current, 1)}
        allowed = [
            m
            for m in space
            if m.number in near and first_switch_violation(system, context, m) is None
        ]
        path, progress = path_and_progress(system.reference, context.t)
        totals = {}
        for speed in speeds.speeds:
            reference = speeds.retimed(path, context.t, progress, speed)
            shortfall = 1.0 - (reference.progress(context.t + 1.0) - reference.progress(context.t))
            for p in predict_batch(
                system.with_reference(reference), context.q, context.t, allowed, settings,
                source=context.current,
            ):  # fmt: skip
                if p.feasible:
                    totals[(p.mode, speed)] = p.integral + 0.5 * shortfall
        best = min(totals, key=lambda pair: (totals[pair], pair[0].number, abs(pair[1] - 1.0)))
        decision = local.decide(system, context, np.random.default_rng(0))
        assert {m.number for m in decision.candidates} <= near
        assert (decision.chosen, decision.path_speed) == best
        assert decision.chosen_cost == pytest.approx(totals[best], rel=1e-12)
        exact = full.decide(system, context, np.random.default_rng(0))
        assert decision.chosen_cost >= exact.chosen_cost - 1e-12
        discriminating += len(exact.candidates) > len(decision.candidates)
        wide = replace(full, changes=len(space.free_rows)).decide(
            system, context, np.random.default_rng(0)
        )
        assert (wide.chosen, wide.path_speed, wide.costs) == (
            exact.chosen,
            exact.path_speed,
            exact.costs,
        )
    # from every axle down each mode is one change away; from mode 2 three are two away
    assert discriminating == 1


@pytest.mark.parametrize("value", [0, True, 1.5])
def test_a_local_planner_s_changes_must_be_a_positive_integer(value):
    with pytest.raises(ParameterError, match=f"changes = {value!r}, expected an integer >= 1"):
        PlannedScheduler(PredictionSettings(1.0, 0.1), changes=value)
