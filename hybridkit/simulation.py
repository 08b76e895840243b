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
from hybridkit.errors import IntegrationError, NonFiniteStateError, ParameterError
from hybridkit.guards import FlowGuard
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
    recorded_q = np.empty((n, model.n_q))
    recorded_u = np.empty((n, model.n_phi))
    modes = np.empty(n, dtype=int)
    det, sigma_min, cost = np.empty(n), np.empty(n), np.empty(n)
    margins = {guard.name: np.empty(n) for guard in flow_guards}
    extra = {name: np.empty(n) for name in channels}
    decisions: list[DecisionRecord] = []
    current = previous = initial_mode
    switching = settings.switching_times
    filled = 0
    for k, t_k in enumerate(switching):
        decision = scheduler.decide(DecisionContext(q, float(t_k), current, previous, k), rng)
        decisions.append(DecisionRecord.from_decision(decision))
        previous, current = current, decision.chosen
        t_end = min(float(t_k) + settings.switch_period, settings.duration)
        last = k == len(switching) - 1
        inside = samples[(samples >= t_k - 1e-12) & ((samples < t_end - 1e-12) | last)]
        states, q = _integrate(loop, q, float(t_k), t_end, current, inside, settings, k)
        for t_j, q_j in zip(inside, states, strict=True):
            evaluation = loop.evaluate(q_j, float(t_j), current)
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
            progress(t_end, settings.duration)
    return SimulationResult(
        model.w_names,
        model.phi_names,
        samples[:filled],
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
    )


def _integrate(
    loop: ClosedLoop,
    q: FloatArray,
    t_start: float,
    t_end: float,
    mode: Mode,
    sample_times: FloatArray,
    settings: SimulationSettings,
    step: int,
) -> tuple[FloatArray, FloatArray]:
    """States at ``sample_times`` and at ``t_end``, flowing in ``mode`` from ``(q, t_start)``."""

    def rate(t: float, state: FloatArray) -> FloatArray:
        if not np.all(np.isfinite(state)):
            raise NonFiniteStateError("state q", step, t, state)
        q_rate = loop.evaluate(state, t, mode).q_rate
        if not np.all(np.isfinite(q_rate)):
            raise NonFiniteStateError("input u / rate w'", step, t, q_rate)
        return q_rate

    evaluate_at = np.append(sample_times, t_end)
    evaluate_at = np.clip(evaluate_at, t_start, t_end)
    solution = solve_ivp(
        rate,
        (t_start, t_end),
        q,
        method=settings.method,
        t_eval=evaluate_at,
        rtol=settings.rtol,
        atol=settings.atol,
    )
    if solution.status < 0:
        raise IntegrationError(
            f"integration failed in step {step} ({mode}) between t = {t_start:.6g} s and "
            f"{t_end:.6g} s: {solution.message}"
        )
    states = solution.y.T
    if not np.all(np.isfinite(states)):
        raise NonFiniteStateError("state q", step, t_end, states[-1])
    return states[:-1], as_vector("q", states[-1])
