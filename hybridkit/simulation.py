r"""Running the hybrid loop of eq. (3): switch at :math:`t_k = k\Delta T`, flow in between.

At each switching instant the scheduler chooses :math:`\sigma_k`; over
:math:`[t_k, t_{k+1})` the plant :math:`\dot q = (\dot w, u)` with ``u`` of eq. (5) and
:math:`\tilde A_\sigma \dot w = \tilde B_\sigma u` is integrated by
``scipy.integrate.solve_ivp`` (adaptive, error-controlled), and sampled every ``dt``.

:func:`simulate` is a pure function of its arguments and ``seed``: the only random
numbers come from ``numpy.random.default_rng(seed)``, handed to the scheduler, and every
argument pickles, so runs can be farmed out to process pools or Dask workers. Only the
measured decision times are not reproducible.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Literal, Protocol

import numpy as np
from numpy.typing import ArrayLike
from scipy.integrate import solve_ivp

from hybridkit.closed_loop import ClosedLoop
from hybridkit.errors import HybridkitError, IntegrationError, NonFiniteStateError, ParameterError
from hybridkit.guards import FlowGuard
from hybridkit.kinematics import evaluate_mode
from hybridkit.modes import Mode
from hybridkit.result import DecisionRecord, SimulationResult
from hybridkit.scheduling.decision import DecisionContext, ModeScheduler
from hybridkit.validation import FloatArray, as_vector, positive_float

IntegrationMethod = Literal["RK45", "DOP853", "Radau", "BDF", "LSODA"]


class Channel(Protocol):
    """An extra quantity recorded at every sample, from ``q`` and ``t``."""

    def __call__(self, q: FloatArray, t: float) -> float: ...


@dataclass(frozen=True)
class SimulationSettings:
    """Timing and integration settings of a run.

    Args:
        duration: Simulated time [s].
        dt: Sampling period of the recorded trajectory [s].
        switch_period: The paper's ``Delta T`` between switching instants [s].
        method: A ``solve_ivp`` method.
        rtol, atol: Its relative and absolute tolerances.
    """

    duration: float
    dt: float
    switch_period: float
    method: IntegrationMethod = "RK45"
    rtol: float = 1e-8
    atol: float = 1e-10

    def __post_init__(self) -> None:
        for name in ("duration", "dt", "switch_period", "rtol", "atol"):
            positive_float(name, getattr(self, name))
        if self.dt > self.duration:
            raise ParameterError(f"dt = {self.dt} s is longer than duration = {self.duration} s")
        if self.method not in ("RK45", "DOP853", "Radau", "BDF", "LSODA"):
            raise ParameterError(
                f"method {self.method!r} is unknown; expected RK45, DOP853, Radau, BDF or LSODA"
            )

    @property
    def sample_times(self) -> FloatArray:
        """``0, dt, 2 dt, ...`` up to ``duration``."""
        count = math.floor(self.duration / self.dt + 1e-9) + 1
        return np.arange(count) * self.dt

    @property
    def switching_times(self) -> FloatArray:
        """``t_k = k Delta T`` before ``duration``."""
        count = math.ceil(self.duration / self.switch_period - 1e-9)
        return np.arange(max(count, 1)) * self.switch_period


def simulate(
    loop: ClosedLoop,
    scheduler: ModeScheduler,
    q0: ArrayLike,
    initial_mode: Mode,
    settings: SimulationSettings,
    flow_guards: Sequence[FlowGuard] = (),
    channels: Mapping[str, Channel] | None = None,
    seed: int = 0,
    progress: Callable[[float, float], None] | None = None,
    on_error: Literal["raise", "stop"] = "raise",
    stop_guards: Sequence[FlowGuard] = (),
) -> SimulationResult:
    """Simulate the switched closed loop from ``q0`` in ``initial_mode``.

    Args:
        loop: Model, controller, cost and reference.
        scheduler: Chooses the mode at each switching instant.
        q0: Initial configuration ``(w, phi)``.
        initial_mode: The mode in force before the first decision (:math:`\\sigma_{-1}`).
        settings: Duration, sampling, switching period and integrator.
        flow_guards: Guards whose margins are recorded at each sample.
        channels: Extra quantities to record, by name.
        seed: Seeds the generator handed to the scheduler.
        progress: Called with ``(t, duration)`` after each switching interval.
        on_error: ``"raise"`` lets the errors below propagate; ``"stop"`` ends the run
            at the start of the interval that failed and returns what was recorded,
            with the error's message in ``SimulationResult.stopped_by`` (a failed run
            is a data point in a batch of scenarios).
        stop_guards: Conditions that end the run (a collision, a near-singular
            configuration): the run stops where a margin crosses zero, located by
            ``solve_ivp``'s event detection; that instant is the last sample and
            ``stopped_by`` names the guard.

    Raises:
        NonFiniteStateError: when the state or the input stops being finite.
        SingularConfigurationError: from the plain controller at a singular configuration.
        NoFeasibleModeError: from a scheduler that finds no admissible mode.
    """
    model = loop.model
    q = model.check_q(q0)
    channels = dict(channels or {})
    rng = np.random.default_rng(seed)
    samples = settings.sample_times
    n = samples.size
    times = np.empty(n)
    recorded_q = np.empty((n, model.n_q))
    recorded_u = np.empty((n, model.n_phi))
    modes = np.empty(n, dtype=int)
    det, sigma_min, cost = np.empty(n), np.empty(n), np.empty(n)
    margins = {guard.name: np.empty(n) for guard in flow_guards}
    extra = {name: np.empty(n) for name in channels}
    decisions: list[DecisionRecord] = []
    current = previous = initial_mode
    if on_error not in ("raise", "stop"):
        raise ParameterError(f"on_error must be 'raise' or 'stop', got {on_error!r}")
    switching = settings.switching_times
    filled = 0
    stopped_by = ""
    event: tuple[str, float] | None = None
    for k, t_k in enumerate(switching):
        t_end = min(float(t_k) + settings.switch_period, settings.duration)
        last = k == len(switching) - 1
        inside = samples[(samples >= t_k - 1e-12) & ((samples < t_end - 1e-12) | last)]
        try:
            context = DecisionContext(q, float(t_k), current, previous, k)
            decision = scheduler.decide(context, rng)
            event = _violated_at_start(loop, q, float(t_k), decision.chosen, stop_guards)
            if event is not None:
                states, q_next = q[None, :], q
            else:
                states, q_next, event = _integrate(
                    loop, q, float(t_k), t_end, decision.chosen, inside, settings, k, stop_guards
                )
            if event is not None:
                inside = np.append(inside[inside < event[1]], event[1])
                states = np.vstack([states[: inside.size - 1], q_next])
            evaluations = [
                loop.evaluate(q_j, float(t_j), decision.chosen)
                for t_j, q_j in zip(inside, states, strict=True)
            ]
        except HybridkitError as error:
            if on_error == "raise":
                raise
            stopped_by = f"{type(error).__name__}: {error}"
            break
        decisions.append(DecisionRecord.from_decision(decision))
        previous, current, q = current, decision.chosen, q_next
        for t_j, q_j, evaluation in zip(inside, states, evaluations, strict=True):
            times[filled] = t_j
            recorded_q[filled] = q_j
            recorded_u[filled] = evaluation.control.u
            modes[filled] = current.number
            det[filled] = evaluation.kinematics.det
            sigma_min[filled] = evaluation.kinematics.sigma_min
            cost[filled] = evaluation.cost
            for guard in flow_guards:
                margins[guard.name][filled] = guard.margin(evaluation.kinematics, float(t_j))
            for name, channel in channels.items():
                extra[name][filled] = channel(q_j, float(t_j))
            filled += 1
        if progress is not None:
            progress(t_end if event is None else event[1], settings.duration)
        if event is not None:
            stopped_by = f"stop guard {event[0]!r} reached zero at t = {event[1]:.6g} s"
            break
    return SimulationResult(
        model.w_names,
        model.phi_names,
        times[:filled],
        recorded_q[:filled],
        recorded_u[:filled],
        modes[:filled],
        det[:filled],
        sigma_min[:filled],
        cost[:filled],
        {name: values[:filled] for name, values in margins.items()},
        {name: values[:filled] for name, values in extra.items()},
        tuple(decisions),
        seed,
        stopped_by,
    )


def _violated_at_start(
    loop: ClosedLoop, q: FloatArray, t: float, mode: Mode, stop_guards: Sequence[FlowGuard]
) -> tuple[str, float] | None:
    """The first stop guard already violated at ``(q, t)`` in ``mode``, as an event."""
    for guard in stop_guards:
        if not guard.margin(evaluate_mode(loop.model, q, mode), t) >= 0.0:
            return guard.name, t
    return None


class _StopEvent:
    """A stop guard as a terminal ``solve_ivp`` event (margin falling through zero)."""

    terminal = True
    direction = -1.0

    def __init__(self, loop: ClosedLoop, mode: Mode, guard: FlowGuard) -> None:
        self.loop, self.mode, self.guard = loop, mode, guard

    def __call__(self, t: float, state: FloatArray) -> float:
        # guards read no dA/dq: skip it even when the cost needs it
        return self.guard.margin(evaluate_mode(self.loop.model, state, self.mode), t)


def _integrate(
    loop: ClosedLoop,
    q: FloatArray,
    t_start: float,
    t_end: float,
    mode: Mode,
    sample_times: FloatArray,
    settings: SimulationSettings,
    step: int,
    stop_guards: Sequence[FlowGuard] = (),
) -> tuple[FloatArray, FloatArray, tuple[str, float] | None]:
    """Flow in ``mode`` from ``(q, t_start)`` to ``t_end`` or the first stop event.

    Returns the states at the sample times reached, the final state, and the stop
    event (guard name, time) if one ended the interval.
    """

    def rate(t: float, state: FloatArray) -> FloatArray:
        if not np.all(np.isfinite(state)):
            raise NonFiniteStateError("state q", step, t, state)
        q_rate = loop.evaluate(state, t, mode).q_rate
        if not np.all(np.isfinite(q_rate)):
            raise NonFiniteStateError("input u / rate w'", step, t, q_rate)
        return q_rate

    ends_on_sample = sample_times.size > 0 and abs(sample_times[-1] - t_end) <= 1e-12
    evaluate_at = np.clip(
        sample_times if ends_on_sample else np.append(sample_times, t_end), t_start, t_end
    )
    events = [_StopEvent(loop, mode, guard) for guard in stop_guards]
    solution = solve_ivp(
        rate,
        (t_start, t_end),
        q,
        method=settings.method,
        t_eval=evaluate_at,
        rtol=settings.rtol,
        atol=settings.atol,
        events=events or None,
    )
    if solution.status < 0:
        raise IntegrationError(
            f"integration failed in step {step} ({mode}) between t = {t_start:.6g} s and "
            f"{t_end:.6g} s: {solution.message}"
        )
    states = solution.y.T
    if not np.all(np.isfinite(states)):
        raise NonFiniteStateError("state q", step, t_end, states[-1] if states.size else q)
    if solution.status == 1:
        fired = next(i for i, times in enumerate(solution.t_events) if times.size)
        t_event = float(solution.t_events[fired][0])
        final = as_vector("q", solution.y_events[fired][0])
        return states, final, (stop_guards[fired].name, t_event)
    samples = states if ends_on_sample else states[:-1]
    return samples, as_vector("q", states[-1]), None
