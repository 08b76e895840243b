r"""The controller's side of a switch: which rows eq. (5) uses when, and smooth inputs.

The paper switches eq. (5) from $\tilde A_{\sigma_{k-1}}$ to $\tilde A_{\sigma_k}$ at
$t_k$, so $u$ jumps there. A
[`SwitchingController`][hybridkit.control.switching.SwitchingController] generalises
this in two ways, both set on the [`HybridSystem`][hybridkit.system.HybridSystem]:

- **transition-aware** (``system.transitions`` not instant): the controller follows the
  rows it knows to be physically on
  ([`RowTransitions`][hybridkit.control.transitions.RowTransitions] under the system's
  transition model): a row being switched off counts until it is off, a row being
  switched on once it is on;
- **smoothed** (``system.smoothing = tau > 0``): each change of the controller's rows is
  blended over ``tau`` seconds, $u = (1 - s)\,u_{old} + s\,u_{new}$ with the C1 ramp $s
  = 3x^2 - 2x^3$, $x = (t - t_c)/\tau$, so $u$ is continuous. A row that will come on at
  a known instant $T$ joins the law from $T - \tau$ (no earlier than its command), so
  its blend is complete when it starts to hold; a row going off leaves the law when it
  is off. While it is in the air a wheel's row constrains nothing physical, and both
  laws of a blend satisfy every row they share, so on a plant that follows the same
  transitions nothing slips.

With instant transitions and no smoothing this is the paper's controller exactly: one
stage per switch, evaluated as
[`HybridSystem.evaluate`][hybridkit.system.HybridSystem.evaluate] in the commanded mode.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

from hybridkit.control.pseudo_inverse import ControlStep
from hybridkit.control.transitions import RowTransitions
from hybridkit.modes.space import Mode
from hybridkit.system import HybridSystem, LoopEvaluation, plant_rate
from hybridkit.validation import FloatArray


def smoothstep(x: float) -> float:
    """``3x^2 - 2x^3`` on ``[0, 1]``, 0 below and 1 above: a C1 ramp."""
    if x <= 0.0:
        return 0.0
    if x >= 1.0:
        return 1.0
    return x * x * (3.0 - 2.0 * x)


@dataclass(frozen=True)
class BlendStage:
    """From ``start`` [s] eq. (5) blends (over the system's smoothing) toward ``mode``."""

    start: float
    mode: Mode


def mode_of_rows(system: HybridSystem, rows: frozenset[int], like: Mode) -> Mode:
    """``like`` if it has exactly ``rows``, else the space's mode of ``rows`` (or an
    unnumbered one, number 0, if the space has no such mode)."""
    if rows == like.active:
        return like
    space = system.modes
    if space.contains(rows):
        return space.from_active(rows)
    return Mode(0, rows, space.label_of(rows) + " (not a mode of the space)")


class SwitchingController:
    """Eq. (5) across switches, transition-aware and smoothed as the system says.

    Args:
        system: Supplies eq. (5), the transition model and the smoothing time.
        mode: The mode in force before the first command.
    """

    def __init__(self, system: HybridSystem, mode: Mode) -> None:
        self.system = system
        self.belief = RowTransitions.settled(mode.active)
        self.stages: list[BlendStage] = [BlendStage(-math.inf, mode)]

    def command(self, mode: Mode, t: float) -> None:
        """Command ``mode`` at ``t``: plan the rows eq. (5) uses and the blends."""
        system, tau = self.system, self.system.smoothing
        self.belief = self.belief.command(mode.active, t, system.transitions)
        self.stages = [s for s in self.stages if s.start <= t]
        self._collapse(t)
        arriving = [c for c in self.belief.pending if c.on]
        events = sorted(
            {t}
            | {max(t, c.time - tau) for c in arriving}
            | {c.time for c in self.belief.pending if not c.on}
        )
        for event in events:
            rows = self.belief.at(event) | {c.row for c in arriving if c.time - tau <= event}
            if rows != self.stages[-1].mode.active:
                self.stages.append(BlendStage(event, mode_of_rows(system, rows, mode)))

    def _collapse(self, t: float) -> None:
        """Drop the stages before the last one whose blend is complete at ``t``."""
        tau = self.system.smoothing
        complete = [i for i, s in enumerate(self.stages) if s.start + tau <= t]
        if complete:
            self.stages = self.stages[complete[-1] :]

    def mode_at(self, t: float) -> Mode:
        """The rows eq. (5) heads for at ``t``: the latest stage started by ``t``."""
        return next(s.mode for s in reversed(self.stages) if s.start <= t)

    def change_times(self, t_start: float, t_end: float) -> tuple[float, ...]:
        """Instants in ``(t_start, t_end)`` where a stage starts or its blend ends."""
        tau = self.system.smoothing
        times = {s.start for s in self.stages} | {s.start + tau for s in self.stages}
        return tuple(sorted(x for x in times if t_start < x < t_end))

    def blending(self, t: float) -> bool:
        """Whether a blend is under way at ``t``."""
        tau = self.system.smoothing
        return any(s.start <= t < s.start + tau for s in self.stages)

    def evaluate(self, q: FloatArray, t: float) -> LoopEvaluation:
        """Eq. (5) at ``(q, t)``: the blended input, and the kinematics, cost and ``w'``
        of the rows heading for
        ([`mode_at`][hybridkit.control.switching.SwitchingController.mode_at])."""
        tau = self.system.smoothing
        started = [s for s in self.stages if s.start <= t]
        base = max((i for i, s in enumerate(started) if s.start + tau <= t), default=0)
        evaluation = self.system.evaluate(q, t, started[base].mode)
        if base == len(started) - 1:
            return evaluation
        tracking, null_space = evaluation.control.tracking, evaluation.control.null_space
        for stage in started[base + 1 :]:
            evaluation = self.system.evaluate(q, t, stage.mode)
            s = smoothstep((t - stage.start) / tau)
            tracking = (1.0 - s) * tracking + s * evaluation.control.tracking
            null_space = (1.0 - s) * null_space + s * evaluation.control.null_space
        u = tracking + null_space
        control = ControlStep(  # the residual of the rows being blended into
            u,
            tracking,
            null_space,
            evaluation.control.det,
            evaluation.control.sigma_min,
            evaluation.control.residual,
        )
        return replace(evaluation, control=control, w_rate=plant_rate(evaluation.kinematics, u))


def row_residuals(A: FloatArray, B: FloatArray, w_rate: FloatArray, u: FloatArray) -> FloatArray:
    """``A w' - B u`` for each row: a no-slip row's violation (m/s for a unit direction)."""
    result: FloatArray = A @ w_rate - B @ u
    return result
