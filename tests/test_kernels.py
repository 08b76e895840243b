"""The compiled path (hybridkit.kernels) against the numpy reference it mirrors."""

from __future__ import annotations

import dataclasses
import os
import platform
import subprocess
import sys
import textwrap
import warnings
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from models import TRAIN_START, train_space, train_system

from hybridkit import (
    DampedPseudoInverseController,
    DeterminantGuard,
    FlowGuard,
    PredictionSettings,
    PrunedExactScheduler,
    Recorder,
    predict_batch,
)
from hybridkit.backend import closed_loop
from hybridkit.compiled import geometry, linear_algebra
from hybridkit.errors import (
    CacheIntegrityWarning,
    ParameterError,
    PredictionDivergedWarning,
    SingularConfigurationError,
    SystemDefinitionError,
)
from hybridkit.kernels.closed_loop import CompiledClosedLoop
from hybridkit.kernels.compile import compiled
from hybridkit.kernels.loading import kernel_directory, kernel_key, load_kernel_module
from hybridkit.kinematics.geometry import segment_pair_distances
from hybridkit.kinematics.support_polygon import support_margin
from hybridkit.scheduling.decision import DecisionContext


def same_predictions(system, q0, t0, modes, settings_, source=None):
    """Predict with both backends; assert the same outcome for every candidate, and the
    same divergence warnings."""
    outcomes = []
    for backend in ("numpy", "numba"):
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always", PredictionDivergedWarning)
            predictions = predict_batch(
                dataclasses.replace(system, backend=backend),
                q0,
                t0,
                modes,
                settings_,
                source=source,
            )
        diverged = [str(w.message) for w in caught if w.category is PredictionDivergedWarning]
        outcomes.append((predictions, diverged))
    (reference, expected_warnings), (compiled, found_warnings) = outcomes
    assert sorted(found_warnings) == sorted(expected_warnings)  # numpy warns step by step
    for expected, found in zip(reference, compiled, strict=True):
        assert found.mode == expected.mode
        assert found.completed == expected.completed, expected.mode
        if expected.violation is None:
            assert found.violation is None, (expected.mode, found.violation)
        else:
            assert found.violation is not None, (expected.mode, expected.violation)
            assert found.violation.guard == expected.violation.guard
            assert found.violation.where == expected.violation.where
            assert found.violation.time == expected.violation.time
        integral_off = abs(found.integral - expected.integral) if expected.feasible else 0.0
        end_off = np.abs(found.end_q - expected.end_q).max() if expected.completed else 0.0
        if integral_off > 1e-9 * abs(expected.integral) + 1e-12 or end_off > 1e-9:
            # more than rounding, unless the prediction amplifies rounding that much:
            # numpy's own, from q0 moved by 1e-15 (at a state Hypothesis found, 8 links,
            # numpy moved by 9e-7 in end_q and the compiled one differed by 9e-8)
            spread_integral, spread_end = numpy_spread(
                system, q0, t0, expected.mode, settings_, source
            )
            assert integral_off <= 10.0 * spread_integral + 1e-12, expected.mode
            assert end_off <= 10.0 * spread_end + 1e-12, expected.mode
        if not expected.completed:
            assert found.end_q.size == expected.end_q.size == 0
    return reference


def numpy_spread(system, q0, t0, mode, settings_, source):
    """How far numpy's own integral and end state move when ``q0`` moves by a relative
    1e-15 (three draws): the rounding a prediction amplifies from this state."""
    reference = dataclasses.replace(system, backend="numpy")
    base = predict_batch(reference, q0, t0, [mode], settings_, source=source)[0]
    rng = np.random.default_rng(0)
    integral, end = 0.0, 0.0
    for _ in range(3):
        moved = q0 * (1.0 + 1e-15 * rng.standard_normal(q0.size))
        other = predict_batch(reference, moved, t0, [mode], settings_, source=source)[0]
        if base.feasible and other.feasible:
            integral = max(integral, abs(other.integral - base.integral))
        if base.completed and other.completed:
            end = max(end, float(np.abs(other.end_q - base.end_q).max()))
    return integral, end


# --- the snake, where every compiled guard and cost term is used ----------------------


def snake(name: str, links: int = 6, **controller):
    import tomllib

    from hybridkit_snake import build_experiment, parse_scenario
    from hybridkit_snake.cli import bundled_scenario

    data = tomllib.loads(bundled_scenario(name).read_text())
    if links != 6:
        data["robot"]["links"] = links
        data["initial"]["joints"] = [float(-0.5 * np.sin(0.9 * k + 0.3)) for k in range(links - 1)]
    data["controller"].update(controller)
    return build_experiment(parse_scenario(data))


@pytest.fixture(scope="module")
def constrained():
    """The default scene with joint limits, self-collision and the joint barrier."""
    return snake("paper", joint_barrier=0.01)


@pytest.fixture(scope="module")
def constrained_8():
    return snake("paper", links=8, joint_barrier=0.01)


def test_the_paper_run_takes_the_same_decisions_compiled(tmp_path):
    """The paper's controller (section 4) for 20 s: each decision, from the state the
    numpy run reached, is the same compiled, with the same predicted costs."""
    experiment = snake("paper-original")
    system = experiment.system
    numpy_system = dataclasses.replace(system, backend="numpy")
    settings_ = experiment.scheduler("optimal").settings
    from hybridkit import SimulationSettings, simulate

    run = simulate(
        numpy_system,
        PrunedExactScheduler(settings_, cost_is_nonnegative=True),
        experiment.q0,
        experiment.initial_mode,
        SimulationSettings(duration=20.0, switch_period=2.0, dt=0.1),
    )
    assert len(run.decisions) == 10
    compiled = PrunedExactScheduler(settings_, cost_is_nonnegative=True)
    rng = np.random.default_rng(0)
    for record in run.decisions:
        index = int(np.searchsorted(run.times, record.time))
        source = experiment.robot.modes.mode(record.from_mode)
        context = DecisionContext(run.q[index], record.time, source, source)
        decision = compiled.decide(system, context, rng)
        assert decision.chosen.number == record.to_mode
        assert decision.chosen_cost == pytest.approx(record.cost, rel=1e-9)
        same_predictions(
            system, run.q[index], record.time, system.graph.successors(source), settings_, source
        )


def test_a_predictions_end_state_is_the_last_state_of_its_trajectory(constrained):
    """``end_q`` (no trajectory kept, both backends) is the configuration the kept
    trajectory ends on, at ``t0 + horizon``."""
    system = constrained.system
    q0, source = constrained.q0, constrained.initial_mode
    settings_ = constrained.scheduler("optimal").settings
    modes = system.graph.successors(source)
    batch = same_predictions(system, q0, 0.0, modes, settings_, source)
    completed = [p for p in batch if p.completed]
    assert len(completed) >= 5
    for prediction in completed:
        kept = predict_batch(
            system, q0, 0.0, [prediction.mode], settings_, keep_trajectories=True, source=source
        )
        assert kept[0].times[-1] == pytest.approx(settings_.horizon)
        np.testing.assert_allclose(prediction.end_q, kept[0].q[-1], rtol=0, atol=1e-12)
        assert np.abs(prediction.end_q - q0).max() > 1e-3  # it moved


joints_6 = st.lists(st.floats(-1.3, 1.3), min_size=5, max_size=5)
joints_8 = st.lists(st.floats(-1.1, 1.1), min_size=7, max_size=7)
heads = st.tuples(st.floats(-0.3, 0.3), st.floats(-0.2, 0.2), st.floats(-0.6, 0.6))


@settings(
    max_examples=12, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(joints=joints_6, head=heads, t0=st.floats(0.0, 100.0), start=st.integers(1, 16))
def test_random_states_give_the_same_predictions_at_6_links(constrained, joints, head, t0, start):
    system = constrained.system
    q0 = constrained.robot.configuration(list(head), joints)
    source = constrained.robot.modes.mode(start)
    settings_ = constrained.scheduler("optimal").settings
    same_predictions(system, q0, t0, system.graph.successors(source), settings_, source)


@settings(
    max_examples=6, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(joints=joints_8, head=heads, t0=st.floats(0.0, 100.0))
def test_random_states_give_the_same_predictions_at_8_links(constrained_8, joints, head, t0):
    system = constrained_8.system
    q0 = constrained_8.robot.configuration(list(head), joints)
    source = constrained_8.robot.modes.mode(1)
    settings_ = constrained_8.scheduler("optimal").settings
    same_predictions(system, q0, t0, system.graph.successors(source), settings_, source)


def test_candidates_shared_among_threads_come_back_in_order_and_as_on_one(constrained_8):
    """Each thread runs every other candidate (numba gives a thread one contiguous block
    of the loop, and neighbouring modes often end alike); the predictions come back in
    the caller's order, bit for bit those of one thread."""
    from hybridkit.kernels import prediction

    assert prediction.balanced_order(7, 2).tolist() == [0, 2, 4, 6, 1, 3, 5]
    assert sorted(prediction.balanced_order(466, 3).tolist()) == list(range(466))
    system = constrained_8.system
    modes = system.graph.successors(constrained_8.robot.modes.mode(1))[::-1]
    assert len(modes) >= prediction.PARALLEL_FROM  # so that they run on threads
    settings_ = constrained_8.scheduler("optimal").settings
    threaded = predict_batch(system, constrained_8.q0, 0.0, modes, settings_)
    prediction.predict_serially(True)
    try:
        serial = predict_batch(system, constrained_8.q0, 0.0, modes, settings_)
    finally:
        prediction.predict_serially(False)
    assert [p.mode for p in threaded] == list(modes)
    assert sum(p.feasible for p in threaded) > 10
    for found, expected in zip(threaded, serial, strict=True):
        assert found.mode == expected.mode
        assert found.integral == expected.integral
        assert found.violation == expected.violation
        assert np.array_equal(found.end_q, expected.end_q)


def test_predictions_through_a_lagging_transition_are_the_same_compiled():
    """The pitch-servo plant: rows change inside the horizon (mask timelines)."""
    experiment = snake("paper-lagging")
    system = experiment.system
    source = experiment.robot.modes.mode(1)
    settings_ = experiment.scheduler("optimal").settings
    predictions = same_predictions(
        system, experiment.q0, 3.0, system.graph.successors(source), settings_, source
    )
    assert sum(p.feasible for p in predictions) >= 2


def random_snake_states(snake_experiment, count, seed):
    """``(q, mode, t)``: the 6-link snake's head near the start, random joints (past the
    joint limit too), a random mode and time."""
    rng = np.random.default_rng(seed)
    for _ in range(count):
        joints = rng.uniform(-1.2, 1.2, 5)
        q = snake_experiment.robot.configuration([0.1, -0.05, 0.3], list(joints))
        mode = snake_experiment.robot.modes.mode(int(rng.integers(1, 17)))
        yield q, mode, float(rng.uniform(0, 100))


def assert_close_conditioned(actual, expected, sigma_min):
    """Two stable solves of one system agree to rounding times its condition:
    ``max |actual - expected| <= 1e-12 max(1, max |expected|) max(1, sigma_min^-2)``
    (``M = A~^T A~`` has condition ~ sigma_min^-2; near a singular configuration an
    entry of -8.6 beside entries of 1e10 carries 1e10's rounding)."""
    scale = max(1.0, float(np.max(np.abs(expected)))) * max(1.0, sigma_min**-2)
    error = float(np.max(np.abs(np.asarray(actual) - np.asarray(expected))))
    assert error <= 1e-12 * scale, f"{error:.3g} > 1e-12 * {scale:.3g}"


def test_the_compiled_closed_loop_gives_u_and_w_rate_to_rounding_times_the_condition(
    constrained,
):
    system = dataclasses.replace(constrained.system, backend="numpy")  # the reference
    loop = closed_loop(constrained.system)
    assert closed_loop(system) is None
    assert isinstance(loop, CompiledClosedLoop)
    checked = 0
    for q, mode, t in random_snake_states(constrained, 40, seed=5):
        fast, value = loop.evaluate(q, t, mode)
        try:
            reference = system.evaluate(q, t, mode)
        except SingularConfigurationError:  # the compiled loop must refuse it too
            assert fast is None
            continue
        assert fast is not None
        sigma = reference.recorded.sigma_min
        assert_close_conditioned(fast[3:], reference.control.u, sigma)
        assert_close_conditioned(fast[:3], reference.w_rate, sigma)
        assert value == pytest.approx(reference.cost, rel=1e-12)
        checked += 1
    assert checked >= 20


def test_a_compiled_sample_records_what_the_numpy_evaluation_does(constrained):
    # what a simulation records at each sample, in one kernel call: det, sigma_min, u,
    # eq. (5)'s residual, V, and the plant's slip max |A~ w' - B~ u| over the rows
    system = dataclasses.replace(constrained.system, backend="numpy")  # the reference
    loop = closed_loop(constrained.system)
    checked = 0
    for q, mode, t in random_snake_states(constrained, 60, seed=6):
        sampled = loop.sample(q, t, mode)
        try:
            reference = system.evaluate(q, t, mode)
        except SingularConfigurationError:
            assert sampled is None
            continue
        recorded, slip = sampled
        expected = reference.recorded
        assert recorded.mode == expected.mode
        np.testing.assert_array_equal(recorded.q, q)
        assert_close_conditioned(recorded.u, expected.u, expected.sigma_min)  # u up to 1e10
        assert recorded.det == pytest.approx(expected.det, rel=1e-10)
        assert recorded.sigma_min == pytest.approx(expected.sigma_min, rel=1e-9)
        rounding = 1e-12 * max(1.0, float(np.abs(expected.u).max()))  # of B~ u, A~ w'
        assert recorded.residual == pytest.approx(expected.residual, rel=1e-7, abs=rounding)
        assert recorded.cost == pytest.approx(expected.cost, rel=1e-7)  # V ~ 1 / det near singular
        kinematics = reference.kinematics
        rows = kinematics.A_tilde @ reference.w_rate - kinematics.B_tilde @ reference.control.u
        assert slip == pytest.approx(np.abs(rows).max(), rel=1e-7, abs=rounding)
        checked += 1
    assert checked >= 30  # (test_tracking_residual.py compares non-zero residuals and slips)


def test_a_sample_without_its_matrices_records_what_the_whole_evaluation_does(constrained):
    # on the numpy path a LoopSample's flow margins come from eq. (2) evaluated again
    system = dataclasses.replace(constrained.system, backend="numpy")
    assert system.flow_guards
    q = constrained.robot.configuration([0.1, -0.05, 0.3], [0.4, -0.3, 0.5, -0.2, 0.1])
    mode = constrained.robot.modes.mode(1)
    evaluation = system.evaluate(q, 2.0, mode)
    whole, sampled = Recorder(system), Recorder(system)
    whole.sample(2.0, evaluation)
    sampled.sample(2.0, evaluation.recorded)
    assert whole.result(0, "").equals(sampled.result(0, ""))
    assert len(whole.margins) == len(system.flow_guards)  # margins were compared


# --- a second model: fallbacks and errors ---------------------------------------------


class Ceiling(FlowGuard):
    """A guard with no compiled form: the theta of the tractor below a bound."""

    name = "theta below 1"

    def margin(self, kinematics, t):
        return 1.0 - float(kinematics.q[2])


def test_auto_falls_back_to_numpy_and_numba_names_what_has_no_compiled_form(train_model):
    modes = tuple(train_space())
    q0 = np.array(TRAIN_START)
    settings_ = PredictionSettings(1.0, 0.1)
    for system, part in (
        (train_system(train_model, flow_guards=[Ceiling()]), "Ceiling"),
        (
            dataclasses.replace(
                train_system(train_model), controller=DampedPseudoInverseController(1.0, -0.1)
            ),
            "DampedPseudoInverseController",
        ),
    ):
        automatic = predict_batch(system, q0, 0.0, modes, settings_)
        reference = predict_batch(
            dataclasses.replace(system, backend="numpy"), q0, 0.0, modes, settings_
        )
        assert [p.integral for p in automatic] == [p.integral for p in reference]
        with pytest.raises(ParameterError, match=part):
            predict_batch(dataclasses.replace(system, backend="numba"), q0, 0.0, modes, settings_)


def test_the_trailer_train_predicts_the_same_compiled(train_model):
    system = train_system(train_model, flow_guards=[DeterminantGuard(0.05)])
    same_predictions(
        system, np.array(TRAIN_START), 0.0, tuple(train_space()), PredictionSettings(2.0, 0.1)
    )


def test_a_reference_stepping_aside_predicts_the_same_compiled(train_model):
    """A planner's reference off the path (offset carried in, moving off until its
    limit inside the horizon, the path's clock hurrying) gives the same predictions."""
    from hybridkit import RetimedReference

    system = train_system(train_model, flow_guards=[DeterminantGuard(0.05)])
    aside = RetimedReference(system.reference, 0.0, 0.0, 2.0, 0.0, 10.0, (0.004, -0.01), 0.03, 0.02)
    same_predictions(
        system.with_reference(aside),
        np.array(TRAIN_START),
        0.0,
        tuple(train_space()),
        PredictionSettings(2.0, 0.1),
    )


def test_an_unknown_backend_is_refused(train_model):
    with pytest.raises(SystemDefinitionError, match="backend = 'fast', expected one of"):
        dataclasses.replace(train_system(train_model), backend="fast")


# --- the kernels' building blocks ------------------------------------------------------

points_2d = st.lists(st.tuples(st.floats(-1, 1), st.floats(-1, 1)), min_size=1, max_size=9)


@settings(max_examples=200, deadline=None)
@given(
    points=points_2d,
    centre=st.tuples(st.floats(-1.2, 1.2), st.floats(-1.2, 1.2)),
    line=st.booleans(),
)
def test_the_compiled_support_margin_is_qhulls(points, centre, line):
    contacts = np.array(points, dtype=float)
    if line:  # collinear sets: a polygon of no area
        contacts[:, 1] = 0.3 * contacts[:, 0]
    expected = support_margin(np.array(centre), contacts)
    order = np.zeros(2 * len(points) + 2, dtype=np.int64)
    hull = np.zeros_like(order)
    found = compiled(geometry.support_margin)(
        contacts, np.ones(len(points), dtype=np.bool_), centre[0], centre[1], order, hull
    )
    assert found == pytest.approx(expected, abs=1e-9)


segments = st.lists(st.floats(-1, 1), min_size=12, max_size=12)


@settings(max_examples=200, deadline=None)
@given(values=segments, parallel=st.booleans())
def test_the_compiled_segment_distance_is_the_numpy_one(values, parallel):
    a0, a1, b0, b1 = (np.array(values[i : i + 3]) for i in range(0, 12, 3))
    if parallel:
        b1 = b0 + 0.7 * (a1 - a0)
    expected = segment_pair_distances(a0[None], a1[None], b0[None], b1[None])[0]
    found = compiled(geometry.segment_distance)(a0, a1, b0, b1, np.zeros(3), np.zeros(3))
    assert found == pytest.approx(expected, abs=1e-12)


@pytest.mark.parametrize("rank_deficient", [False, True])
def test_the_compiled_pseudo_inverse_is_numpys(rank_deficient):
    """B~^+ of the active rows (packed first) against np.linalg.pinv; a rank-deficient
    B~ takes the SVD fallback."""
    rng = np.random.default_rng(3)
    for _ in range(20):
        count = int(rng.integers(1, 7))
        B = np.zeros((6, 5))
        B[:count] = rng.normal(size=(count, 5))
        if rank_deficient and count >= 2:
            B[1] = B[0]  # two equal rows: B B^T singular, so the SVD fallback
        right = rng.normal(size=6)
        result = np.zeros(5)
        compiled(linear_algebra.pseudo_inverse_apply)(
            B,
            count,
            right,
            1e-10,
            np.zeros((6, 6)),
            result,
            np.zeros(6, dtype=np.bool_),
            np.zeros(6),
        )
        expected = np.linalg.pinv(B[:count], rcond=1e-10) @ right[:count]
        np.testing.assert_allclose(result, expected, atol=1e-9)


def test_jacobi_eigenvalues_are_eigvalsh():
    rng = np.random.default_rng(4)
    for size in (2, 3, 5):
        M = rng.normal(size=(size, size))
        G = M @ M.T
        eigenvalues = compiled(linear_algebra.smallest_largest_eigenvalues)
        least, greatest = eigenvalues(G, np.zeros((size, size)))
        expected = np.linalg.eigvalsh(G)
        assert least == pytest.approx(expected[0], rel=1e-10, abs=1e-13)
        assert greatest == pytest.approx(expected[-1], rel=1e-12)


# --- the on-disk cache -------------------------------------------------------------------


def test_a_damaged_kernel_file_is_reported_and_rewritten(tmp_path, monkeypatch):
    monkeypatch.setenv("HYBRIDKIT_CACHE_DIR", str(tmp_path))
    source = "from numba import njit\n\n@njit(cache=True)\ndef twice(x):\n    return 2.0 * x\n"
    path = kernel_directory() / f"k_{kernel_key(source, {})}.py"
    path.parent.mkdir(parents=True)
    path.write_text("garbage = 1\n")
    with pytest.warns(CacheIntegrityWarning, match=path.name):
        module = load_kernel_module(source, {})
    assert module.twice(1.5) == 3.0
    assert path.read_text() == source


WARM_START = textwrap.dedent(
    """
    import json, sys, time, warnings
    warnings.simplefilter("always")
    caught = warnings.catch_warnings(record=True)
    notes = caught.__enter__()
    started = time.perf_counter()
    import numpy as np
    from hybridkit_snake import build_experiment, parse_scenario
    from hybridkit_snake.cli import bundled_scenario
    import tomllib
    from hybridkit.kernels.prediction import _MODULES
    from hybridkit.scheduling.decision import DecisionContext
    text = bundled_scenario("paper-original").read_text()
    experiment = build_experiment(parse_scenario(tomllib.loads(text)))
    mode = experiment.initial_mode
    context = DecisionContext(experiment.q0, 0.0, mode, mode)
    scheduler = experiment.scheduler("optimal")
    decision = scheduler.decide(experiment.system, context, np.random.default_rng(0))
    (module,) = _MODULES.values()
    stats = [module.predict_serial.stats, module._candidate.stats]
    print(json.dumps({
        "chosen": decision.chosen.number,
        "hits": sum(sum(s.cache_hits.values()) for s in stats),
        "misses": sum(sum(s.cache_misses.values()) for s in stats),
        "seconds": time.perf_counter() - started,
        "cache_warnings": [str(w.message) for w in notes if "numba cache" in str(w.message)],
    }))
    """
)


def damage(path: Path, how: int) -> None:
    """Four ways a cache file breaks: cut in half, emptied, garbage, a stray digit."""
    data = path.read_bytes()
    if how == 0:
        path.write_bytes(data[: len(data) // 2])
    elif how == 1:
        path.write_bytes(b"")
    elif how == 2:
        path.write_bytes(bytes(range(256)) * 4)
    else:
        path.write_bytes(b"\x80\x05K" + b"9" * 40)


def test_a_process_with_warm_caches_compiles_nothing_and_damaged_ones_are_repaired(tmp_path):
    """The first process compiles the snake's kernels into the cache; the second loads
    them (numba cache hits, no misses) and takes the same first decision. Then every
    numba cache file of the kernels is damaged: the third process removes them with one
    warning, compiles again and decides the same; the fourth loads warm again."""
    environment = {**os.environ, "HYBRIDKIT_CACHE_DIR": str(tmp_path)}
    environment.pop("NUMBA_CACHE_DIR", None)  # numba's files beside the modules, as checked
    import json

    def run() -> dict:
        return json.loads(_run_python(WARM_START, environment).strip().splitlines()[-1])

    runs = [run(), run()]
    assert runs[0]["misses"] > 0
    assert runs[1]["misses"] == 0
    assert runs[1]["hits"] > 0
    assert runs[1]["chosen"] == runs[0]["chosen"]
    assert any(Path(tmp_path, "kernels").glob("k_*.py"))
    cached = sorted(Path(tmp_path, "kernels").rglob("k_*.nb[ic]"))
    assert cached
    for how, path in enumerate(cached):
        damage(path, how % 4)
    repaired, warm = run(), run()
    assert repaired["chosen"] == runs[0]["chosen"]
    assert len(repaired["cache_warnings"]) == 1  # said once, naming the files
    assert "could not be read were removed" in repaired["cache_warnings"][0]
    assert repaired["misses"] > 0
    assert warm["cache_warnings"] == []
    assert warm["misses"] == 0
    assert warm["chosen"] == runs[0]["chosen"]


def test_the_compiled_gram_determinant_is_numpys_also_where_it_cannot_factor():
    """det(A~^T A~) from the Cholesky pivots where the Gram matrix is positive definite,
    else np.linalg.det (the fallback, an allocating kernel of its own)."""
    rng = np.random.default_rng(6)
    gram = compiled(linear_algebra.gram_cholesky)
    At = np.zeros((5, 3))
    At[:4] = rng.normal(size=(4, 3))
    det, factored = gram(At, 4, np.zeros((3, 3)), np.zeros((3, 3)))
    assert factored
    assert det == pytest.approx(np.linalg.det(At[:4].T @ At[:4]), rel=1e-12)
    At[:2] = [[1.0, 2.0, 0.0], [2.0, 4.0, 0.0]]  # rank one: a zero pivot, exactly
    G = np.zeros((3, 3))
    det, factored = gram(At, 2, G, np.zeros((3, 3)))
    assert not factored
    np.testing.assert_array_equal(G, At[:2].T @ At[:2])
    assert det == np.linalg.det(G)


FORK_AFTER_PARALLEL = textwrap.dedent(
    """
    import os, numpy as np, numba
    from numba import njit, prange
    from hybridkit.kernels.prediction import _choose_threading_layer
    _choose_threading_layer()

    @njit(parallel=True)
    def fill(a):
        for i in prange(a.size):
            a[i] = i

    fill(np.zeros(100))
    pid = os.fork()  # as an AheadOfTimeScheduler's worker is, after a parallel region
    if pid == 0:
        b = np.zeros(100)
        fill(b)
        os._exit(0 if b.sum() == 4950.0 else 3)
    _, status = os.waitpid(pid, 0)
    print(numba.threading_layer(), os.waitstatus_to_exitcode(status))
    """
)


@pytest.mark.parametrize("layer", [None, "workqueue"])
def test_predictions_run_under_tbb_and_a_process_forked_after_one_predicts_too(layer):
    """Where the tbb package is installed (x86-64), predictions run under TBB, else under
    numba's work queue; never GNU OpenMP, under which the child below would abort.
    ``NUMBA_THREADING_LAYER`` still decides when set."""
    environment = {k: v for k, v in os.environ.items() if not k.startswith("NUMBA_THREADING")}
    if layer is not None:
        environment["NUMBA_THREADING_LAYER"] = layer
    printed = _run_python(FORK_AFTER_PARALLEL, environment)
    with_tbb = platform.machine() in ("x86_64", "AMD64")
    expected = layer or ("tbb" if with_tbb else "workqueue")
    assert printed.split() == [expected, "0"]


def _run_python(source: str, environment: dict[str, str]) -> str:
    """What ``source`` prints, run by a new interpreter in ``environment``; the end of
    its stderr where it fails."""
    completed = subprocess.run(
        [sys.executable, "-c", source],
        env=environment,
        capture_output=True,
        text=True,
        check=False,
    )
    assert completed.returncode == 0, completed.stderr[-3000:]
    return completed.stdout
