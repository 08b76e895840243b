"""SimulationResult.plot: one panel per quantity, the data plotted is the result's."""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")

import numpy as np
import pytest
from models import TRAIN_START, train_system

from hybridkit import DeterminantGuard, RandomScheduler, SimulationSettings, simulate
from hybridkit.errors import ParameterError
from hybridkit.records.plots import switch_instants


def test_every_panel_plots_the_result(train_model):
    system = train_system(train_model, flow_guards=(DeterminantGuard(1e-6),))
    result = simulate(
        system,
        RandomScheduler(),
        TRAIN_START,
        system.modes.mode(1),
        SimulationSettings(8.0, 0.1, 2.0),
    )
    figure = result.plot(system.reference, title="train")
    axes = figure.axes
    assert [a.get_ylabel() for a in axes] == [
        "w",
        "phi [rad]",
        "u [rad/s]",
        "det(A~^T A~)",
        "guard margins",
        "mode",
    ]
    w_lines = axes[0].get_lines()
    np.testing.assert_array_equal(w_lines[0].get_ydata(), result.w[:, 0])
    desired = [system.reference.value(t)[0] for t in result.times]
    np.testing.assert_allclose(w_lines[1].get_ydata(), desired)
    np.testing.assert_array_equal(axes[3].get_lines()[0].get_ydata(), result.det)
    switches = switch_instants(result)
    assert switches  # random switching switches
    vertical = [line for line in axes[5].get_lines() if np.ptp(line.get_xdata()) == 0]
    assert sorted(line.get_xdata()[0] for line in vertical) == sorted(switches)
    assert axes[0].get_title() == "train"


def test_an_empty_result_is_refused(train_model):
    system = train_system(train_model)
    result = simulate(
        system,
        RandomScheduler(),
        TRAIN_START,
        system.modes.mode(1),
        SimulationSettings(1.0, 0.1, 2.0),
    )
    empty = type(result)(**{**result.__dict__, "times": np.zeros(0), "q": np.zeros((0, 7))})
    with pytest.raises(ParameterError, match="no sample to plot"):
        empty.plot()
