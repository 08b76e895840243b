r"""The numpy reference: predicting candidate modes over the horizon of eq. (13), many at once.

Over $[t_k, t_k + \Delta T]$ the controlled coordinates follow the closed-form solution
of eq. (7), $\hat w(t) = w_d(t) + e^{-K(t-t_k)}(w(t_k) - w_d(t_k))$, and $\hat\phi$ is
integrated from $\dot{\hat\phi} = u_\sigma(\hat q, t)$ of eq. (5) with the classical
fourth-order Runge-Kutta method on a fixed step (a fixed, predictable cost per
decision). The cost's time-varying parameters are predicted from $t_k$ (frozen by
default, as in the paper), and so are a flow guard's (a predicted obstacle clearance,
[`ObstacleClearanceGuard`][hybridkit.guards.obstacle_clearance.ObstacleClearanceGuard]).
At every sample the system's flow guards are checked (eqs.
(11), (12)), then the controller's singularity criterion; the integral of $V$
(trapezoidal rule) is the objective of eq. (13).

[`predict_batch`][hybridkit.backend.predict_batch] predicts ``M`` candidates together:
lifted rows are masked ([`hybridkit.kinematics.batch`][hybridkit.kinematics.batch]), so
each RK4 stage is one numpy evaluation for all of them. A candidate leaves the batch

- at its first violated flow guard, or where ``A~`` is singular (a
  [`GuardViolation`][hybridkit.guards.base.GuardViolation] named ``"singular
  configuration"``), or where ``V`` is not finite;
- where the fixed step is too long for its dynamics (a
  [`PredictionDivergedWarning`][hybridkit.errors.PredictionDivergedWarning] names the
  candidate and the step; it is rejected as ``"prediction diverged"``, never ranked).
  The test is the classical stiffness estimate of the RK4 stages, $|h\lambda| \approx
  2\|k_3 - k_2\| / \|k_2 - k_1\|$ (exact for $\dot y = \lambda y$), against RK4's
  stability limit on the negative real axis, 2.785; a non-finite state diverges too;
- once its partial integral exceeds ``bound`` (valid as a bound for non-negative costs).

When the system's transitions take time
([`hybridkit.control.transitions`][hybridkit.control.transitions]) and the mode in force
before the switch is given (``source``), each candidate is predicted with the rows that
are on at each instant: the source's rows until they change, as the transition model
says, then the candidate's. The instants of those changes are added to the fixed grid,
so no RK4 step straddles one. The blend of a smoothed controller (``system.smoothing``)
is not predicted: it lasts a fraction of the horizon, and both its laws give the same
``w'``.

[`hybridkit.predict`][hybridkit.backend.predict] is a batch of one that keeps its
trajectory; [`hybridkit.predict_batch`][hybridkit.backend.predict_batch] runs this
reference or the compiled kernels ([`hybridkit.backend`][hybridkit.backend]).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from hybridkit.guards.base import GuardViolation
from hybridkit.kinematics.batch import BatchKinematics, evaluate_batch, row_masks, select
from hybridkit.modes.space import Mode
from hybridkit.prediction.outcome import (
    DIVERGED,
    NON_FINITE_COST,
    SINGULAR,
    Prediction,
    warn_diverged,
)
from hybridkit.prediction.settings import RK4_STABILITY_LIMIT, PredictionSettings
from hybridkit.prediction.timeline import RowTimeline, closed_form_w, sample_times
from hybridkit.system import HybridSystem
from hybridkit.validation import FloatArray


class _Trajectories:
    """Per-candidate samples, kept only when asked for."""

    def __init__(self, count: int, keep: bool) -> None:
        self.keep = keep
        self.times: list[list[float]] = [[] for _ in range(count)]
        self.states: list[list[FloatArray]] = [[] for _ in range(count)]
        self.costs: list[list[float]] = [[] for _ in range(count)]

    def states_at(self, t: float, alive: np.ndarray, q: FloatArray) -> None:
        if self.keep:
            for row, index in enumerate(alive):
                self.times[index].append(t)
                self.states[index].append(q[row].copy())

    def costs_at(self, alive: np.ndarray, values: FloatArray) -> None:
        if self.keep:
            for row, index in enumerate(alive):
                self.costs[index].append(float(values[row]))

    def of(self, index: int, n_q: int) -> tuple[FloatArray, FloatArray, FloatArray]:
        states = np.array(self.states[index]) if self.states[index] else np.zeros((0, n_q))
        return np.array(self.times[index]), states, np.array(self.costs[index])


def predict_batch_numpy(
    system: HybridSystem,
    q0: FloatArray,
    t0: float,
    modes: Sequence[Mode],
    settings: PredictionSettings,
    bound: float = math.inf,
    keep_trajectories: bool = False,
    source: Mode | None = None,
    warn: bool = True,
) -> tuple[Prediction, ...]:
    """Predict every mode of ``modes`` from ``(q0, t0)`` together (see the module doc).

    ``source`` is the mode in force before the switch; with it, a system whose
    transitions take time predicts each candidate through its transition. ``warn``: a
    diverged candidate warns (as well as leaving the batch).

    Returns one [`Prediction`][hybridkit.prediction.outcome.Prediction] per mode, in
    order.
    """
    modes = tuple(modes)
    count = len(modes)
    model, controller, reference = system.model, system.controller, system.reference
    n_w = model.n_w
    cost = system.cost.predicted(t0, settings.policy)
    guards = [guard.predicted(t0, settings.policy) for guard in system.flow_guards]
    needs = cost.needs_derivative
    steps = settings.steps
    h = settings.horizon / steps
    w_hat = closed_form_w(system, q0, t0)
    masks = row_masks(modes, model.n_constraints)
    timeline = RowTimeline(system, modes, masks, t0, source)
    grid = sample_times(t0, h, steps, timeline.times)
    steps = grid.size - 1
    phi = np.tile(q0[n_w:], (count, 1))
    integral = np.zeros(count)
    previous = np.zeros(count)
    violations: list[GuardViolation | None] = [None] * count
    completed = np.zeros(count, dtype=bool)
    alive = np.arange(count)
    kept = _Trajectories(count, keep_trajectories)

    def configurations(t: float, phi_rows: FloatArray) -> FloatArray:
        return np.hstack([np.broadcast_to(w_hat(t), (phi_rows.shape[0], n_w)), phi_rows])

    def control(t: float, kinematics: BatchKinematics, gradients: FloatArray) -> FloatArray:
        """Eq. (5) for every candidate of ``kinematics``."""
        return controller.compute_batch(
            kinematics.A_tilde,
            kinematics.B_tilde,
            w_hat(t),
            reference.value(t),
            reference.rate(t),
            gradients[:, n_w:],
        )

    def stage(
        t: float, phi_rows: FloatArray, like: BatchKinematics, rows: np.ndarray
    ) -> FloatArray:
        """An RK4 stage: ``u`` at ``(w^(t), phi_rows)`` for the candidates ``rows``."""
        kinematics = evaluate_batch(
            model, configurations(t, phi_rows), like.modes, timeline.at(t, False)[rows], needs
        )
        return control(t, kinematics, cost.value_and_gradient_batch(kinematics, t)[1])

    def reject(
        batch: BatchKinematics,
        alive: np.ndarray,
        keep: np.ndarray,
        guard: str,
        margins: FloatArray,
        t: float,
        where: str,
    ) -> tuple[BatchKinematics, np.ndarray]:
        """Record why the candidates where ``keep`` is false leave; return the rest."""
        if keep.all():
            return batch, alive
        for row in np.flatnonzero(~keep):
            index = alive[row]
            violations[index] = GuardViolation(
                guard, float(margins[row]), t, f"prediction of {modes[index]}, {where}"
            )
        return select(batch, keep), alive[keep]

    for j in range(steps + 1):
        t = float(grid[j])
        if j > 0:
            h = t - float(grid[j - 1])
        q = configurations(t, phi[alive])
        kept.states_at(t, alive, q)
        batch = evaluate_batch(
            model, q, tuple(modes[i] for i in alive), timeline.at(t)[alive], needs
        )
        for guard in guards:  # in order, so the first failing guard is cited
            margins = guard.margin_batch(batch, t)
            batch, alive = reject(
                batch, alive, margins >= 0.0, guard.name, margins, t, f"sample {j}"
            )
        regular = ~controller.singular(*batch.singular_values)
        batch, alive = reject(batch, alive, regular, SINGULAR, batch.det, t, f"sample {j}")
        if alive.size == 0:
            break
        values, gradients = cost.value_and_gradient_batch(batch, t)
        finite = np.isfinite(values)
        kept.costs_at(alive[finite], values[finite])
        if not finite.all():
            batch, alive = reject(batch, alive, finite, NON_FINITE_COST, values, t, f"sample {j}")
            values, gradients = values[finite], gradients[finite]
            if alive.size == 0:
                break
        if j > 0:
            integral[alive] += 0.5 * h * (previous[alive] + values)
        previous[alive] = values
        over = integral[alive] > bound
        if over.any():
            alive, batch, gradients = alive[~over], select(batch, ~over), gradients[~over]
            if alive.size == 0:
                break
        if j == steps:
            completed[alive] = True
            break
        h = float(grid[j + 1]) - t
        current = phi[alive]
        k1 = control(t, batch, gradients)
        k2 = stage(t + h / 2, current + h / 2 * k1, batch, alive)
        k3 = stage(t + h / 2, current + h / 2 * k2, batch, alive)
        k4 = stage(t + h, current + h * k3, batch, alive)
        advanced = current + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        stiffness = _stiffness(k1, k2, k3)
        diverged = (stiffness > RK4_STABILITY_LIMIT) | ~np.all(np.isfinite(advanced), axis=1)
        phi[alive] = np.where(diverged[:, None], current, advanced)
        if diverged.any():
            for row in np.flatnonzero(diverged if warn else ()):
                warn_diverged(modes[alive[row]], t0, j, t, float(stiffness[row]), h)
            batch, alive = reject(batch, alive, ~diverged, DIVERGED, stiffness, t, f"step {j}")
            if alive.size == 0:
                break
    predictions = []
    w_end = w_hat(float(grid[-1]))
    for index, mode in enumerate(modes):
        times, states, costs = kept.of(index, model.n_q)
        end_q = np.concatenate([w_end, phi[index]]) if completed[index] else np.zeros(0)
        predictions.append(
            Prediction(
                mode,
                float(integral[index]),
                violations[index],
                bool(completed[index]),
                times,
                states,
                costs,
                end_q,
            )
        )
    return tuple(predictions)


def _stiffness(k1: FloatArray, k2: FloatArray, k3: FloatArray) -> FloatArray:
    r"""$|h\lambda| \approx 2\|k_3 - k_2\|/\|k_2 - k_1\|$ per candidate (0 where the
    stages agree to rounding, which no stiff mode does); infinite where they are not
    finite."""
    first = np.linalg.norm(k2 - k1, axis=1)
    second = np.linalg.norm(k3 - k2, axis=1)
    scale = np.linalg.norm(k1, axis=1)
    meaningful = first > 1e-9 * np.maximum(scale, 1e-12)
    with np.errstate(divide="ignore", invalid="ignore"):
        estimate = np.where(meaningful, 2.0 * second / np.where(meaningful, first, 1.0), 0.0)
    result: FloatArray = np.where(np.isfinite(estimate), estimate, np.inf)
    return result
