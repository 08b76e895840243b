"""Time plots of any [`SimulationResult`][hybridkit.records.result.SimulationResult],
for any robot.

One figure, one panel per quantity over time: the controlled coordinates ``w`` (with
``w_d`` when the reference is given), the actuated ones ``phi``, the inputs ``u``,
``det(A~^T A~)``, every recorded guard margin, and the mode sequence. Every switching
instant at which the mode changed is marked by a thin vertical line on every panel. A
new robot gets its figures without plotting code; matplotlib (the ``plot`` extra) is
imported only here.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np

from hybridkit.errors import ParameterError

if TYPE_CHECKING:
    from matplotlib.figure import Figure

    from hybridkit.control.reference import Reference
    from hybridkit.records.result import SimulationResult


def switch_instants(result: SimulationResult) -> list[float]:
    """The switching instants at which the mode changed [s]."""
    return [d.time for d in result.decisions if d.to_mode != d.from_mode]


def plot_result(
    result: SimulationResult, reference: Reference | None = None, title: str = ""
) -> Figure:
    """The figure of the module doc.

    Raises:
        ParameterError: for a result with no sample.
        ImportError: without matplotlib (``pip install hybridkit[plot]``).
    """
    if result.times.size == 0:
        raise ParameterError(
            f"the result has no sample to plot (stopped_by: {result.stopped_by!r})"
        )
    import matplotlib.pyplot as plt

    t = result.times
    panels: list[tuple[str, Any]] = [("w", None), ("phi", None), ("u", None), ("det", None)]
    if result.guard_margins:
        panels.append(("margins", None))
    panels.append(("mode", None))
    figure, axes = plt.subplots(len(panels), 1, sharex=True, figsize=(8, 1.9 * len(panels)))
    for axis, (kind, _) in zip(axes, panels, strict=True):
        if kind == "w":
            for i, name in enumerate(result.w_names):
                line = axis.plot(t, result.w[:, i], label=name)[0]
                if reference is not None:
                    desired = np.array([reference.value(float(x))[i] for x in t])
                    axis.plot(
                        t, desired, "--", color=line.get_color(), lw=0.8, label=f"{name} desired"
                    )
            axis.set_ylabel("w")
        elif kind == "phi":
            for i, name in enumerate(result.phi_names):
                axis.plot(t, result.phi[:, i], label=name)
            axis.set_ylabel("phi [rad]")
        elif kind == "u":
            for i, name in enumerate(result.phi_names):
                axis.plot(t, result.u[:, i], label=f"u ({name})")
            axis.set_ylabel("u [rad/s]")
        elif kind == "det":
            axis.plot(t, result.det, color="tab:purple")
            axis.set_ylabel("det(A~^T A~)")
        elif kind == "margins":
            for name, values in result.guard_margins.items():
                axis.plot(t, values, label=name)
            axis.axhline(0.0, color="grey", lw=0.8)
            axis.set_ylabel("guard margins")
        else:
            axis.step(t, result.modes, where="post", color="tab:green")
            axis.set_ylabel("mode")
        if kind in ("w", "phi", "u", "margins"):
            axis.legend(loc="upper right", fontsize=7, ncol=2)
        for instant in switch_instants(result):
            axis.axvline(instant, color="grey", lw=0.4, alpha=0.5)
    axes[-1].set_xlabel("t [s]")
    if title:
        axes[0].set_title(title)
    figure.tight_layout()
    return figure
