"""The rover seen from above, and its gait: which wheels are down when."""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt
import numpy as np
from matplotlib.figure import Figure

from hybridkit_rover.experiment import RoverRun


def top_view(run: RoverRun, snapshots: int = 6) -> Figure:
    """The chassis and legs at ``snapshots`` instants; lifted legs dashed."""
    rover, result = run.experiment.rover, run.result
    figure, axes = plt.subplots(figsize=(8, 3.5))
    for k, index in enumerate(np.linspace(0, result.times.size - 1, snapshots).astype(int)):
        alpha = 0.3 + 0.7 * k / max(snapshots - 1, 1)
        q = result.q[index]
        outline = rover.chassis_corners(q)
        axes.plot(outline[:, 0], outline[:, 1], color="tab:blue", alpha=alpha)
        hips, wheels = rover.hips_and_wheels(q)
        down = rover.modes.mode(int(result.modes[index])).active
        for leg, (hip, wheel) in enumerate(zip(hips, wheels, strict=True)):
            style = "-" if leg in down else "--"
            axes.plot(
                [hip[0], wheel[0]], [hip[1], wheel[1]], style, color="tab:orange", alpha=alpha
            )
            if leg in down:
                axes.plot(*wheel, "o", color="black", ms=3, alpha=alpha)
        axes.annotate(f"{result.times[index]:.0f} s", (q[0], q[1]), fontsize=7, ha="center")
    axes.set(
        xlabel="x [m]",
        ylabel="y [m]",
        aspect="equal",
        title=f"{run.strategy} ({run.result.stopped_by or 'completed'})"[:90],
    )
    figure.tight_layout()
    return figure


def gait(run: RoverRun) -> Figure:
    """Wheels down (filled) over time, one row per leg: the gait eq. (13) found."""
    rover, result = run.experiment.rover, run.result
    legs = rover.model.n_phi
    down = np.array(
        [[leg in rover.modes.mode(int(m)).active for leg in range(legs)] for m in result.modes]
    )
    figure, axes = plt.subplots(figsize=(8, 2.5))
    axes.imshow(
        down.T,
        aspect="auto",
        cmap="Greys",
        interpolation="nearest",
        extent=(result.times[0], result.times[-1], legs + 0.5, 0.5),
    )
    axes.set(xlabel="t [s]", ylabel="leg", yticks=range(1, legs + 1), title="wheels down (black)")
    figure.tight_layout()
    return figure
