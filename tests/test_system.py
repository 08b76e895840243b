"""HybridSystem: one validated value; the cost and guard families' base-class defaults;
decisions that keep every candidate; the divergence report; input checks."""

from __future__ import annotations

import dataclasses
import warnings

import numpy as np
import pytest
import sympy as sp
from models import TRAIN_START, memory_cache, trailer_train, train_space, train_system
from scipy.integrate import solve_ivp

from hybridkit import (
    CommonSupportGuard,
    Cost,
    DecisionContext,
    DecisionRecord,
    DeterminantGuard,
    ExhaustiveScheduler,
    ExpressionCost,
    FixedScheduler,
    FlowGuard,
    KinematicModel,
    LazyModeGraph,
    LocalSearchScheduler,
    Mode,
    ModeGraph,
    ModeSpace,
    PredictionSettings,
    PrunedExactScheduler,
    SimulationSettings,
    SupportPolygonGuard,
    compile_scalar_function,
    predict,
    predict_batch,
    simulate,
)
from hybridkit.errors import (
    DefinitionError,
    ModelDefinitionError,
    ParameterError,
    PredictionDivergedWarning,
    SystemDefinitionError,
    UnknownModeError,
)
from hybridkit.kinematics.batch import evaluate_batch, row_masks
from hybridkit.prediction.settings import RK4_STABILITY_LIMIT
from hybridkit.prediction.timeline import closed_form_w


class ScalarOnly(Cost):
    """A user cost: only ``value_and_gradient``, here the train's eq. (9)-like cost."""

    def __init__(self, inner: Cost) -> None:
        self.inner = inner

    @property
    def needs_derivative(self) -> bool:
        return True

    def value_and_gradient(self, kinematics, t):
        return self.inner.value_and_gradient(kinematics, t)


def guards(model):
    return (SupportPolygonGuard(model), DeterminantGuard(0.03))


def test_base_cost_supplies_value_batch_and_prediction(train_model):
    builtin = train_system(train_model).cost
    user = ScalarOnly(builtin)
    modes = tuple(train_space())
    q = np.tile(np.array(TRAIN_START), (len(modes), 1)) + 0.03
    batch = evaluate_batch(train_model, q, modes, row_masks(modes, 4), True)
    values, gradients = user.value_and_gradient_batch(batch, 0.4)
    expected_values, expected_gradients = builtin.value_and_gradient_batch(batch, 0.4)
    np.testing.assert_allclose(values, expected_values, rtol=1e-12)
    np.testing.assert_allclose(gradients, expected_gradients, rtol=1e-9, atol=1e-12)
    single = batch.candidate(2)
    assert user.value(single, 0.4) == user.value_and_gradient(single, 0.4)[0]
    assert user.predicted(0.4, "constant_velocity") is user


def test_base_cost_batch_marks_a_singular_candidate_infinite(train_model):
    user = ScalarOnly(train_system(train_model).cost)
    modes = tuple(train_space())
    q = np.zeros((len(modes), 7))  # every axle parallel: singular in every mode
    values, gradients = user.value_and_gradient_batch(
        evaluate_batch(train_model, q, modes, row_masks(modes, 4), True), 0.0
    )
    assert np.all(values == np.inf)
    assert np.all(gradients == 0.0)


@pytest.mark.parametrize(
    "scheduler",
    [
        ExhaustiveScheduler(PredictionSettings(1.0, 0.1)),
        PrunedExactScheduler(PredictionSettings(1.0, 0.1), cost_is_nonnegative=True, bound_after=1),
        LocalSearchScheduler(PredictionSettings(1.0, 0.1), changes=1, random_candidates=2),
    ],
    ids=["exhaustive", "pruned", "local"],
)
def test_a_cost_with_only_value_and_gradient_runs_under_every_search(train_model, scheduler):
    # a static obstacle: the inherited predicted() (the cost itself) is then exact
    builtin = train_system(train_model, flow_guards=guards(train_model))
    user = dataclasses.replace(builtin, cost=ScalarOnly(builtin.cost))
    space = train_space()
    for current in (1, 3):
        mode = space.mode(current)
        context = DecisionContext(np.array(TRAIN_START) + 0.04, 0.5, mode, mode)
        expected = scheduler.decide(builtin, context, np.random.default_rng(5))
        found = scheduler.decide(user, context, np.random.default_rng(5))
        assert found.chosen == expected.chosen
        assert found.costs.keys() == expected.costs.keys()
        for candidate, cost in expected.costs.items():
            assert found.costs[candidate] == pytest.approx(cost, rel=1e-9)
        assert found.costs  # a real search, not a fallback


def test_guard_names_must_be_unique(train_model):
    with pytest.raises(SystemDefinitionError) as raised:
        train_system(
            train_model,
            flow_guards=[DeterminantGuard(0.03), DeterminantGuard(0.05)],
            stop_guards=[DeterminantGuard(0.01, name="eq. (10) CoG in common support polygon")],
        )
    assert raised.value.problems == (
        "guard name 'eq. (12) det(A~^T A~) > c_s' is used by 2 guards (flow, flow); each guard "
        "needs its own name (results record margins by name)",
        "guard name 'eq. (10) CoG in common support polygon' is used by 2 guards (stop, "
        "switch); each guard needs its own name (results record margins by name)",
    )


def test_a_system_reports_every_problem_at_once(train_model):
    class Nameless(FlowGuard):
        def margin(self, kinematics, t):
            return 1.0

    from hybridkit import LinearReference

    system = train_system(train_model)
    with pytest.raises(SystemDefinitionError) as raised:
        dataclasses.replace(
            system,
            modes=ModeSpace(5, min_active=3),
            reference=LinearReference([0.0, 0.0], [0.0, 0.0]),
            flow_guards=(Nameless(),),
        )
    assert raised.value.problems == (
        "the mode space has 5 rows but model 'trailer-train' has 4 constraint rows",
        "reference.value(0) has shape (2,), expected (3,) (one entry per controlled "
        "coordinate ['x', 'y', 'theta'])",
        "flow guard 1 (Nameless) has no name: give it a name string",
    )
    assert str(raised.value).startswith("the hybrid system has 3 problem(s):\n  - the mode")


def test_a_flow_guard_inherits_its_batch_margin(train_model):
    @dataclasses.dataclass(frozen=True)
    class Heading(FlowGuard):
        name: str = "heading"

        def margin(self, kinematics, t):
            return 0.3 - abs(float(kinematics.q[2])) - t

    modes = tuple(train_space())
    q = np.array(TRAIN_START) + np.linspace(-0.2, 0.2, len(modes))[:, None]
    batch = evaluate_batch(train_model, q, modes, row_masks(modes, 4), False)
    expected = [Heading().margin(batch.candidate(i), 0.1) for i in range(len(modes))]
    np.testing.assert_array_equal(Heading().margin_batch(batch, 0.1), expected)
    np.testing.assert_allclose(expected, 0.2 - np.abs(q[:, 2]), atol=1e-15)
    assert not Heading.shrinks_with_rows


def test_decision_records_keep_every_candidate(train_model, tmp_path):
    system = train_system(train_model, flow_guards=guards(train_model))
    scheduler = ExhaustiveScheduler(PredictionSettings(1.0, 0.1))
    space = train_space()
    result = simulate(
        system, scheduler, np.array(TRAIN_START), space.mode(2), SimulationSettings(2.0, 0.1, 1.0)
    )
    record = result.decisions[0]
    context = DecisionContext(np.array(TRAIN_START), 0.0, space.mode(2), space.mode(2))
    decision = scheduler.decide(system, context, np.random.default_rng(0))
    assert record.costs == {m.number: c for m, c in decision.costs.items()}
    assert set(record.costs) | set(record.rejections) == {m.number for m in space}
    assert record.cost == min(record.costs.values())
    loser = max(record.costs, key=record.costs.get)
    assert record.explain(loser).startswith(
        f"mode {loser}: predicted cost {record.costs[loser]:.6g} > {record.cost:.6g}; "
        f"mode {record.to_mode} was chosen at t = 0 s"
    )
    rejected = next(iter(record.rejections))
    assert record.explain(rejected).startswith(f"mode {rejected}: rejected, eq. (1")
    assert record.explain(record.to_mode).endswith(f"(least predicted cost {record.cost:.6g})")
    result.save_csv(tmp_path / "run.csv")
    result.save_npz(tmp_path / "run.npz")
    for loaded in (
        type(result).load_csv(tmp_path / "run.csv"),
        type(result).load_npz(tmp_path / "run.npz"),
    ):
        assert loaded.decisions == result.decisions
        assert isinstance(loaded.decisions[0], DecisionRecord)


def rate_jacobian(system, q0, mode):
    """Finite-difference Jacobian of the predicted phi' = u(w^(0), phi) at t = 0."""
    w_hat = closed_form_w(system, q0, 0.0)

    def rate(phi):
        return system.evaluate(np.concatenate([w_hat(0.0), phi]), 0.0, mode).control.u

    step = 1e-6
    phi = q0[3:]
    return np.column_stack(
        [(rate(phi + step * e) - rate(phi - step * e)) / (2 * step) for e in np.eye(phi.size)]
    )


def test_a_diverging_prediction_is_reported_and_not_ranked(train_model):
    # a stiff null-space gain: mode 2 (three axles) has one null-space direction
    q0, mode, h = np.array(TRAIN_START), train_space().mode(2), 0.1
    stiff = train_system(train_model, k_n=-5000.0)
    lam = np.abs(np.linalg.eigvals(rate_jacobian(stiff, q0, mode))).max()
    assert h * lam > RK4_STABILITY_LIMIT  # independent: fixed-step RK4 cannot be stable
    with pytest.warns(PredictionDivergedWarning, match=r"mode 2 \(axles on ground 0,1,2\) "):
        prediction = predict(stiff, q0, 0.0, mode, PredictionSettings(1.0, h))
    assert prediction.violation is not None
    assert prediction.violation.guard == "prediction diverged"
    assert prediction.violation.where.endswith("step 0")
    assert prediction.violation.margin == pytest.approx(h * lam, rel=0.05)
    assert not prediction.feasible
    with pytest.warns(PredictionDivergedWarning) as caught:
        decision = ExhaustiveScheduler(PredictionSettings(1.0, h)).decide(
            stiff, DecisionContext(q0, 0.0, mode, mode), np.random.default_rng(0)
        )
    assert {record.filename for record in caught} == {__file__}  # the user's call, not ours
    assert mode not in decision.costs
    assert decision.rejections[mode].guard == "prediction diverged"
    # warn=False (a lookahead's hypothetical intervals): the same outcome, silently, on
    # both backends
    for backend in ("numpy", "numba"):
        with warnings.catch_warnings():
            warnings.simplefilter("error", PredictionDivergedWarning)
            (quiet,) = predict_batch(
                dataclasses.replace(stiff, backend=backend),
                q0, 0.0, [mode], PredictionSettings(1.0, h), warn=False,
            )  # fmt: skip
        assert quiet.violation is not None
        assert quiet.violation.guard == "prediction diverged"
        assert quiet.violation.margin == pytest.approx(prediction.violation.margin, rel=1e-9)


def test_a_stable_stiff_prediction_is_accurate_and_silent(train_model):
    q0, mode, h = np.array(TRAIN_START), train_space().mode(2), 0.1
    system = train_system(train_model, k_n=-1000.0)  # h |lambda| = 0.7: within RK4's region
    with warnings.catch_warnings():
        warnings.simplefilter("error", PredictionDivergedWarning)
        prediction = predict(system, q0, 0.0, mode, PredictionSettings(1.0, h))
    assert prediction.feasible
    reference = solve_ivp(
        lambda t, q: system.evaluate(q, t, mode).q_rate,
        (0.0, 1.0),
        q0,
        method="Radau",
        rtol=1e-10,
        atol=1e-12,
        t_eval=prediction.times,
    )
    # RK4 damps the fast null-space mode by R(-0.7) = 0.4978 per step, exactly exp(-0.7) =
    # 0.4966: a 0.24 % error on an amplitude of about 0.2 rad
    np.testing.assert_allclose(prediction.q, reference.y.T, atol=1e-3)


def test_support_points_must_be_planar():
    x, y, th, a = sp.symbols("x y theta a")
    model = KinematicModel("three-d", w=[x, y, th], phi=[a])
    axle = (x - 0.2 * sp.cos(th + a), y - 0.2 * sp.sin(th + a))
    model.add_no_slip_constraint(
        "axle", axle, (-sp.sin(th + a), sp.cos(th + a)), [(axle[0], axle[1], sp.Integer(0))]
    )
    with pytest.raises(ModelDefinitionError) as raised:
        model.compile(memory_cache())
    assert raised.value.problems == (
        "constraint 'axle' has a support point with 3 coordinates, expected 2: support "
        "polygons (eqs. (10), (11)) lie in the ground plane",
    )


def test_a_mode_of_another_space_is_refused_by_name(train_model):
    system = train_system(train_model)
    foreign = ModeSpace(6, min_active=3).mode(1)  # rows 0..5: the train has 4
    settings = SimulationSettings(1.0, 0.1, 1.0)
    with pytest.raises(UnknownModeError, match=r"initial_mode: a mode of this space"):
        simulate(system, FixedScheduler(train_space().mode(1)), TRAIN_START, foreign, settings)
    with pytest.raises(UnknownModeError, match=r"FixedScheduler.mode: a mode of this space"):
        simulate(system, FixedScheduler(foreign), TRAIN_START, train_space().mode(1), settings)
    renumbered = Mode(2, train_space().mode(1).active)  # the right rows, the wrong number
    assert not train_space().includes(renumbered)
    assert train_space().includes(train_space().mode(np.int64(2)))


def test_rows_of_a_mode_must_be_non_negative_integers():
    with pytest.raises(ParameterError, match=r"active rows must be integers >= 0, got \[-1\]"):
        Mode(1, frozenset({-1, 2}))


def test_an_expression_without_parameters_needs_no_source(train_model):
    declaration = trailer_train()
    x, y = declaration.w[:2]
    function = compile_scalar_function("distance", x**2 + y**2, declaration.q, (), memory_cache())
    cost = ExpressionCost(function, weight=2.0)
    kinematics = train_system(train_model).kinematics(
        np.array(TRAIN_START) + 0.1, train_space().mode(1)
    )
    value, gradient = cost.value_and_gradient(kinematics, 0.0)
    assert value == pytest.approx(2.0 * (0.1**2 + 0.1**2), rel=1e-14)
    np.testing.assert_allclose(gradient[:3], [0.4, 0.4, 0.0], rtol=1e-14)
    assert cost.predicted(1.0, "constant_velocity") is cost
    ox = sp.Symbol("o_x")
    with_parameter = compile_scalar_function("gap", x - ox, declaration.q, (ox,), memory_cache())
    with pytest.raises(ParameterError, match="'gap' has 1 parameters: give a ParameterSource"):
        ExpressionCost(with_parameter)


def test_lazy_and_stored_graphs_expose_their_switch_guards(train_model):
    guard = CommonSupportGuard(train_model)
    stored = ModeGraph.complete(train_space(), [guard])
    assert stored.switch_guards() == (guard,)
    assert LazyModeGraph(train_space(), [guard]).switch_guards() == (guard,)
    assert ModeGraph.complete(train_space()).switch_guards() == ()


def test_one_base_catches_every_definition_problem(train_model):
    empty = KinematicModel("empty", w=[sp.Symbol("x")], phi=[])
    with pytest.raises(DefinitionError, match=r"^the model has 2 problem\(s\):"):
        empty.validate()
    with pytest.raises(DefinitionError, match=r"^the hybrid system has 1 problem\(s\):"):
        dataclasses.replace(train_system(train_model), modes=ModeSpace(9, min_active=3))


def test_a_fixed_mode_may_be_a_number_and_a_mode_of_another_kind_says_what_to_pass(train_model):
    system = train_system(train_model)
    context = DecisionContext(
        np.array(TRAIN_START), 0.0, system.modes.mode(1), system.modes.mode(1)
    )
    by_number = FixedScheduler(3).decide(system, context, np.random.default_rng(0))
    assert by_number.chosen == system.modes.mode(3)
    with pytest.raises(
        UnknownModeError, match=r"pass modes\.mode\(2\) \(this space has modes 1\.\.5\)"
    ):
        system.require_mode(2)  # type: ignore[arg-type]
    with pytest.raises(UnknownModeError, match=r"a mode number in 1\.\.5"):
        FixedScheduler(9).decide(system, context, np.random.default_rng(0))


def test_a_compiled_model_points_to_the_declaration_to_export(train_model):
    with pytest.raises(
        ParameterError, match=r"export the declaration instead, KinematicModel\.export"
    ):
        train_model.export("c", "out")
