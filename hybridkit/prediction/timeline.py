r"""The instants a prediction of eq. (13) is sampled at, and what holds there.

- [`closed_form_w`][hybridkit.prediction.timeline.closed_form_w]: eq. (7) solved, $\hat
  w(t)$;
- [`RowTimeline`][hybridkit.prediction.timeline.RowTimeline]: each candidate's active
  rows over the horizon, when the system's transitions take time;
- [`sample_times`][hybridkit.prediction.timeline.sample_times]: the fixed grid, with the
  instants where rows change added.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from hybridkit.control.transitions import RowTransitions
from hybridkit.modes.space import Mode
from hybridkit.system import HybridSystem
from hybridkit.validation import FloatArray


def closed_form_w(system: HybridSystem, q0: FloatArray, t0: float) -> Callable[[float], FloatArray]:
    """Eq. (7) solved: ``w^(t) = w_d(t) + exp(-K (t - t0)) (w(t0) - w_d(t0))``."""
    n_w = system.model.n_w
    error0 = q0[:n_w] - system.reference.value(t0)

    def w_hat(t: float) -> FloatArray:
        decay = system.controller.error_transition(t - t0)
        result: FloatArray = system.reference.value(t) + (
            decay * error0 if decay.ndim == 0 else decay @ error0
        )
        return result

    return w_hat


class RowTimeline:
    """Each candidate's active rows over the horizon, as masks ``(M, m)`` by instant."""

    def __init__(
        self,
        system: HybridSystem,
        modes: tuple[Mode, ...],
        masks: FloatArray,
        t0: float,
        source: Mode | None,
    ) -> None:
        self.times: FloatArray = np.zeros(0)
        self.stacks = [masks]
        if source is None or system.transitions.is_instant(system.modes.n_rows):
            return
        start = RowTransitions.settled(source.active)
        timelines = [start.command(m.active, t0, system.transitions) for m in modes]
        times = sorted({c.time for rt in timelines for c in rt.pending if c.time > t0})
        self.times = np.array(times)
        self.stacks = []
        for instant in [t0, *times]:
            rows = [rt.at(instant) for rt in timelines]
            stack = np.zeros_like(masks)
            for i, active in enumerate(rows):
                stack[i, sorted(active)] = 1.0
            self.stacks.append(stack)

    def index(self, t: float, starting: bool = True) -> int:
        """Which of ``stacks`` is in force at ``t``: from ``t`` on if ``starting`` (a
        sample, the start of a step), else up to ``t`` (an RK4 stage inside or at the
        end of a step)."""
        if self.times.size == 0:
            return 0
        if starting:
            return int(np.searchsorted(self.times, t + 1e-12, side="right"))
        return int(np.searchsorted(self.times, t - 1e-12, side="left"))

    def at(self, t: float, starting: bool = True) -> FloatArray:
        """The masks in force at ``t`` (see
        [`index`][hybridkit.prediction.timeline.RowTimeline.index])."""
        return self.stacks[self.index(t, starting)]


def sample_times(t0: float, h: float, steps: int, changes: FloatArray) -> FloatArray:
    """The fixed grid ``t0 + j h``, with the instants where a candidate's rows change
    added, so that no RK4 step straddles a change."""
    grid = t0 + h * np.arange(steps + 1)
    inside = changes[(changes > grid[0] + 1e-9) & (changes < grid[-1] - 1e-9)]
    fresh = (
        inside[np.abs(inside[:, None] - grid[None, :]).min(axis=1) > 1e-9]
        if inside.size
        else inside
    )
    return np.sort(np.concatenate([grid, fresh])) if fresh.size else grid
