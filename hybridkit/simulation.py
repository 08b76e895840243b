r"""Simulating the hybrid loop of eq. (3): the loop of :mod:`hybridkit.hybrid_loop` with
an integrated plant.

Over :math:`[t_k, t_{k+1})` the :class:`OdePlant` integrates :math:`\dot q = (\dot w, u)`
with ``u`` of eq. (5) and :math:`\tilde A_\sigma \dot w = \tilde B_\sigma u` by
``scipy.integrate.solve_ivp`` (adaptive, error-controlled), sampled every ``dt``; the
system's stop guards are ``solve_ivp`` events that end the run where a margin crosses
zero.

:func:`simulate` is a pure function of its arguments and ``seed``: the only random
numbers come from ``numpy.random.default_rng(seed)``, handed to the scheduler, and every
argument pickles, so runs can be farmed out to process pools or Dask workers. Only the
measured decision times are not reproducible.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike
from scipy.integrate import solve_ivp

from hybridkit.errors import IntegrationError, NonFiniteStateError, ParameterError, RunInterrupted
from hybridkit.guards.base import FlowGuard
from hybridkit.hybrid_loop import (
    Channel,
    OnError,
    Recorder,
    run_hybrid_loop,
    stop_guard_reason,
    switching_times,
)
from hybridkit.kinematics import evaluate_mode
from hybridkit.modes import Mode
from hybridkit.result import SimulationResult
from hybridkit.scheduling.decision import ModeScheduler
from hybridkit.system import HybridSystem
from hybridkit.validation import FloatArray, as_vector, positive_float

IntegrationMethod = Literal["RK45", "DOP853", "Radau", "BDF", "LSODA"]

MAX_SAMPLES = 10_000_000
"""Most samples one run may record (``duration / dt``): 10^7 samples of a 30-link snake's
state are about 2.6 GB."""

MAX_SWITCHING_INSTANTS = 1_000_000
"""Most switching instants (decisions) one run may take (``duration / switch_period``)."""


@dataclass(frozen=True)
class SimulationSettings:
    """Timing and integration settings of a run.

    Args:
        duration: Simulated time [s].
        dt: Sampling period of the recorded trajectory [s].
        switch_period: The paper's ``Delta T`` between switching instants [s].
        method: A ``solve_ivp`` method.
        rtol, atol: Its relative and absolute tolerances.

    Raises:
        ParameterError: for a value out of range, or a run of more than
            :data:`MAX_SAMPLES` samples or :data:`MAX_SWITCHING_INSTANTS` decisions.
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
        if self.duration / self.dt > MAX_SAMPLES:
            raise ParameterError(
                f"dt = {self.dt!r} s over duration = {self.duration!r} s makes "
                f"{self.duration / self.dt:.3g} samples; expected at most {MAX_SAMPLES}"
            )
        if self.duration / self.switch_period > MAX_SWITCHING_INSTANTS:
            raise ParameterError(
                f"switch_period = {self.switch_period!r} s over duration = {self.duration!r} s "
                f"makes {self.duration / self.switch_period:.3g} decisions; expected at most "
                f"{MAX_SWITCHING_INSTANTS}"
            )
        if self.method not in ("RK45", "DOP853", "Radau", "BDF", "LSODA"):
            raise ParameterError(
                f"method {self.method!r} is unknown; expected RK45, DOP853, Radau, BDF or LSODA"
            )

    @property
    def sample_times(self) -> FloatArray:
        """``0, dt, 2 dt, ...`` up to ``duration``, and ``duration`` itself when ``dt``
        does not divide it (so a run always ends with a sample at its end)."""
        count = math.floor(self.duration / self.dt + 1e-9) + 1
        times = np.arange(count) * self.dt
        if self.duration - times[-1] > 1e-9 * self.duration:
            times = np.append(times, self.duration)
        return times

    @property
    def switching_times(self) -> FloatArray:
        """``t_k = k Delta T`` before ``duration``."""
        return switching_times(self.duration, self.switch_period)


def simulate(
    system: HybridSystem,
    scheduler: ModeScheduler,
    q0: ArrayLike,
    initial_mode: Mode,
    settings: SimulationSettings,
    channels: Mapping[str, Channel] | None = None,
    seed: int = 0,
    progress: Callable[[float, float], None] | None = None,
    on_error: OnError = "raise",
) -> SimulationResult:
    """Simulate ``system`` under ``scheduler`` from ``q0`` in ``initial_mode``.

    Args:
        system: Model, modes, graph, guards, controller, cost and reference.
        scheduler: Chooses the mode at each switching instant.
        q0: Initial configuration ``(w, phi)``.
        initial_mode: The mode in force before the first decision (:math:`\\sigma_{-1}`).
        settings: Duration, sampling, switching period and integrator.
        channels: Extra quantities to record, by name.
        seed: Seeds the generator handed to the scheduler.
        progress: Called with ``(t, duration)`` after each switching interval.
        on_error: ``"raise"`` lets the errors below propagate; ``"stop"`` ends the run
            at the start of the interval that failed and returns what was recorded,
            with the error's message in ``SimulationResult.stopped_by`` (a failed run
            is a data point in a batch of scenarios).

    The system's flow guards' margins are recorded at every sample; its stop guards end
    the run where a margin crosses zero, located by ``solve_ivp``'s event detection:
    that instant is the last sample and ``stopped_by`` names the guard.

    Raises:
        NonFiniteStateError: when the state or the input stops being finite.
        SingularConfigurationError: from the plain controller at a singular configuration.
        NoFeasibleModeError: from a scheduler that finds no admissible mode.
        UnknownModeError: if ``initial_mode`` is not a mode of ``system``.
        RunInterrupted: on Ctrl-C (a ``KeyboardInterrupt``), with the samples of every
            finished interval in ``.result``.
    """
    plant = OdePlant(system.model.check_q(q0), settings)
    recorder = Recorder(system, channels)
    try:
        stopped_by = run_hybrid_loop(
            system,
            scheduler,
            plant,
            initial_mode,
            settings.duration,
            settings.switch_period,
            recorder,
            np.random.default_rng(seed),
            on_error,
            progress,
        )
    except RunInterrupted as interrupted:
        interrupted.result = recorder.result(seed, interrupted.reason)
        raise
    return recorder.result(seed, stopped_by)


class OdePlant:
    """The model itself as the plant: eq. (3) integrated by ``solve_ivp``.

    Args:
        q0: The initial configuration.
        settings: Sampling, integrator and tolerances.
    """

    def __init__(self, q0: FloatArray, settings: SimulationSettings) -> None:
        self.q = q0
        self.settings = settings
        self.samples = settings.sample_times

    def state(self, t: float) -> tuple[float, FloatArray]:
        """``(t, q(t))``: the integrated state at the switching instant."""
        return t, self.q

    def flow(
        self, system: HybridSystem, mode: Mode, t_start: float, t_end: float, recorder: Recorder
    ) -> str:
        """Integrate from ``t_start`` to ``t_end`` or the first stop event; then record.

        Nothing of the interval is recorded if it fails part-way.
        """
        samples, last = self.samples, t_end >= self.settings.duration - 1e-12
        inside = samples[(samples >= t_start - 1e-12) & ((samples < t_end - 1e-12) | last)]
        event = _violated_at_start(system, self.q, t_start, mode)
        if event is not None:
            states, q_next = self.q[None, :], self.q
        else:
            states, q_next, event = _integrate(
                system,
                self.q,
                t_start,
                t_end,
                mode,
                inside,
                self.settings,
                len(recorder.decisions) - 1,
            )
        if event is not None:
            inside = np.append(inside[inside < event[1]], event[1])
            states = np.vstack([states[: inside.size - 1], q_next])
        evaluations = [
            system.evaluate(q_j, float(t_j), mode) for t_j, q_j in zip(inside, states, strict=True)
        ]
        for t_j, evaluation in zip(inside, evaluations, strict=True):
            recorder.sample(float(t_j), evaluation)
        self.q = q_next
        return "" if event is None else stop_guard_reason(*event)


def _violated_at_start(
    system: HybridSystem, q: FloatArray, t: float, mode: Mode
) -> tuple[str, float] | None:
    """The first stop guard already violated at ``(q, t)`` in ``mode``, as an event."""
    for guard in system.stop_guards:
        if not guard.margin(evaluate_mode(system.model, q, mode), t) >= 0.0:
            return guard.name, t
    return None


class _StopEvent:
    """A stop guard as a terminal ``solve_ivp`` event (margin falling through zero)."""

    terminal = True
    direction = -1.0

    def __init__(self, system: HybridSystem, mode: Mode, guard: FlowGuard) -> None:
        self.system, self.mode, self.guard = system, mode, guard

    def __call__(self, t: float, state: FloatArray) -> float:
        # guards read no dA/dq: skip it even when the cost needs it
        return self.guard.margin(evaluate_mode(self.system.model, state, self.mode), t)


def _integrate(
    system: HybridSystem,
    q: FloatArray,
    t_start: float,
    t_end: float,
    mode: Mode,
    sample_times: FloatArray,
    settings: SimulationSettings,
    step: int,
) -> tuple[FloatArray, FloatArray, tuple[str, float] | None]:
    """Flow in ``mode`` from ``(q, t_start)`` to ``t_end`` or the first stop event.

    Returns the states at the sample times reached, the final state, and the stop
    event (guard name, time) if one ended the interval.
    """

    def rate(t: float, state: FloatArray) -> FloatArray:
        if not np.all(np.isfinite(state)):
            raise NonFiniteStateError("state q", step, t, state)
        q_rate = system.evaluate(state, t, mode).q_rate
        if not np.all(np.isfinite(q_rate)):
            raise NonFiniteStateError("input u / rate w'", step, t, q_rate)
        return q_rate

    ends_on_sample = sample_times.size > 0 and abs(sample_times[-1] - t_end) <= 1e-12
    evaluate_at = np.clip(
        sample_times if ends_on_sample else np.append(sample_times, t_end), t_start, t_end
    )
    stop_guards = system.stop_guards
    events = [_StopEvent(system, mode, guard) for guard in stop_guards]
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
