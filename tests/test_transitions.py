"""Mode transitions that take time, transition-aware and smoothed control (issue 11)."""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
import pytest
from models import TRAIN_START, train_system

from hybridkit import (
    Decision,
    ExhaustiveScheduler,
    FixedTransition,
    InstantTransition,
    PredictionSettings,
    PrunedExactScheduler,
    RowTransitions,
    SimulationSettings,
    predict,
    simulate,
)
from hybridkit.errors import ParameterError, SystemDefinitionError
from hybridkit.scheduling.decision import DecisionContext


@dataclass(frozen=True)
class Script:
    """Mode ``numbers[k]`` at switching instant ``k``."""

    numbers: tuple[int, ...]

    def decide(self, system, context, rng):
        mode = system.modes.mode(self.numbers[min(context.step, len(self.numbers) - 1)])
        return Decision(context.t, context.current, mode, (mode,))


SCRIPT = Script((1, 2, 3, 1, 4, 5))
SETTINGS = SimulationSettings(12.0, 0.05, 2.0)


def test_rows_follow_commands_after_their_delays():
    lag = FixedTransition(on=0.5, off=0.8)
    state = RowTransitions.settled({0, 1, 2}).command({0, 1, 3}, 2.0, lag)
    assert state.at(2.49) == {0, 1, 2}
    assert state.at(2.5) == {0, 1, 2, 3}  # put down first ...
    assert state.at(2.8) == {0, 1, 3}  # ... then lifted: never fewer rows than either mode
    assert state.change_times(2.0, 4.0) == (2.5, 2.8)
    again = state.command({0, 1, 2}, 2.6, lag)  # row 2 wanted again before it is up
    assert again.at(2.7) == {0, 1, 2, 3}
    assert again.at(3.39) == {0, 1, 2, 3}
    assert again.at(3.41) == {0, 1, 2}  # row 3 goes off 0.8 s after the new command
    assert RowTransitions.settled({1}).command({2}, 0.0, InstantTransition()).active == {2}


def test_a_row_may_not_go_off_before_the_rows_coming_on():
    with pytest.raises(ParameterError, match="make before break"):
        FixedTransition(on=0.8, off=0.5)
    with pytest.raises(ParameterError, match="on must be >= 0"):
        FixedTransition(on=-0.1)


def test_the_system_refuses_bad_switching_settings(train_model):
    system = train_system(train_model)
    with pytest.raises(SystemDefinitionError, match="smoothing = -1"):
        replace(system, smoothing=-1.0)
    with pytest.raises(SystemDefinitionError, match=r"expected a hybridkit\.TransitionModel"):
        replace(system, transitions=0.5)
    with pytest.raises(ParameterError, match="not shorter than switch_period"):
        simulate(
            system,
            SCRIPT,
            TRAIN_START,
            system.modes.mode(1),
            SETTINGS,
            plant_transitions=FixedTransition(2.0),
        )


def run(system, plant=None):
    return simulate(
        system, SCRIPT, TRAIN_START, system.modes.mode(1), SETTINGS, plant_transitions=plant
    )


def test_a_lagging_plant_switches_its_rows_at_the_stated_times(train_model):
    system = train_system(train_model)
    result = run(system, FixedTransition(0.6))
    physical = result.channels["physical_mode"]
    commanded = result.modes
    for k, t_k in enumerate(np.arange(0.0, 12.0, 2.0)):
        before = (result.times >= t_k + 1e-9) & (result.times < t_k + 0.6 - 1e-9)
        after = (result.times >= t_k + 0.6 - 1e-9) & (result.times < t_k + 2.0 - 1e-9)
        previous = SCRIPT.numbers[k - 1] if k else 1
        assert np.all(physical[before] == previous)
        assert np.all(physical[after] == SCRIPT.numbers[k])
        assert np.all(commanded[before | after] == SCRIPT.numbers[k])


def slip_inside_transitions(result, delay):
    phase = np.mod(result.times, 2.0)
    inside = (phase < delay - 1e-9) & (result.times > 1.0)
    return result.channels["lateral_slip"][inside], result.channels["lateral_slip"][~inside]


def test_the_paper_controller_slips_on_a_lagging_plant(train_model):
    result = run(train_system(train_model), FixedTransition(0.6))
    during, otherwise = slip_inside_transitions(result, 0.6)
    assert during.max() > 1e-3  # m/s: the lifted axle is dragged sideways
    assert otherwise.max() < 1e-9


@pytest.mark.parametrize("smoothing", [0.0, 0.4])
def test_a_transition_aware_controller_keeps_grounded_axles_from_slipping(train_model, smoothing):
    lag = FixedTransition(0.6)
    system = replace(train_system(train_model), transitions=lag, smoothing=smoothing)
    result = run(system, lag)
    assert np.nanmax(result.channels["lateral_slip"]) < 1e-9
    # and w follows eq. (7) exactly: e(t) = e(0) exp(-K t)
    errors = system.tracking_errors(result.times, result.w)
    np.testing.assert_allclose(errors, errors[0] * np.exp(-result.times), rtol=1e-5, atol=1e-9)


def test_smoothing_makes_the_input_continuous(train_model):
    lag = FixedTransition(0.6)
    jumps = {}
    for smoothing in (0.0, 0.4):
        system = replace(train_system(train_model), transitions=lag, smoothing=smoothing)
        result = run(system, lag)
        rates = np.abs(np.diff(result.u, axis=0)).max(axis=1) / np.diff(result.times)
        jumps[smoothing] = rates.max()
    # a jump reads as (jump / dt); a C1 blend over 0.4 s peaks at 1.5 |jump| / 0.4
    assert jumps[0.4] < jumps[0.0] / 5


def test_the_prediction_goes_through_the_transition(train_model):
    lag = FixedTransition(0.6)
    system = replace(train_system(train_model), transitions=lag)
    source, target = system.modes.mode(1), system.modes.mode(2)
    settings = PredictionSettings(2.0, 0.05)
    q0 = np.array(TRAIN_START)
    predicted = predict(system, q0, 0.0, target, settings, source=source)
    instant = predict(system, q0, 0.0, target, settings)
    simulated = simulate(
        system,
        Script((2,)),
        q0,
        source,
        SimulationSettings(2.0, 0.05, 2.0, rtol=1e-10, atol=1e-12),
        plant_transitions=lag,
    )
    np.testing.assert_allclose(predicted.q[-1], simulated.q[-1], atol=1e-6)
    assert np.abs(instant.q[-1] - simulated.q[-1]).max() > 1e-3


def test_pruned_and_exhaustive_searches_agree_with_transitions(train_model):
    system = replace(train_system(train_model), transitions=FixedTransition(0.5))
    settings = PredictionSettings(2.0, 0.1)
    rng = np.random.default_rng(0)
    for current in tuple(system.modes)[:4]:  # from mode 5 no switch keeps the CoG supported
        context = DecisionContext(np.array(TRAIN_START), 0.0, current, current, 0)
        exact = ExhaustiveScheduler(settings).decide(system, context, rng)
        pruned = PrunedExactScheduler(settings, cost_is_nonnegative=True, bound_after=0).decide(
            system, context, rng
        )
        assert pruned.chosen == exact.chosen
        assert pruned.costs[pruned.chosen] == pytest.approx(exact.costs[exact.chosen], rel=1e-12)


def test_a_strict_search_stops_where_no_mode_is_admissible(train_model):
    """keep_current=False raises at once; the default keeps the current mode."""
    from hybridkit import DeterminantGuard
    from hybridkit.errors import NoFeasibleModeError

    system = train_system(train_model, flow_guards=(DeterminantGuard(1e6),))  # none passes
    context = DecisionContext(
        np.array(TRAIN_START), 0.0, system.modes.mode(1), system.modes.mode(1), 0
    )
    settings = PredictionSettings(2.0, 0.1)
    for scheduler in (ExhaustiveScheduler, PrunedExactScheduler):
        with pytest.raises(NoFeasibleModeError, match="is not kept: the scheduler stops instead"):
            scheduler(settings, keep_current=False).decide(
                system, context, np.random.default_rng(0)
            )
        with pytest.raises(NoFeasibleModeError, match="violates its own guards too"):
            scheduler(settings).decide(system, context, np.random.default_rng(0))
