r"""Simulating the hybrid loop of eq. (3): the loop of
[`hybridkit.running.hybrid_loop`][hybridkit.running.hybrid_loop] with an integrated
plant.

Over $[t_k, t_{k+1})$ the [`OdePlant`][hybridkit.running.simulation.OdePlant] integrates
$\dot q = (\dot w, u)$ with ``u`` of eq. (5) and $\tilde A_\sigma \dot w = \tilde
B_\sigma u$ by ``scipy.integrate.solve_ivp`` (adaptive, error-controlled), sampled every
``dt``; the system's stop guards are ``solve_ivp`` events that end the run where a
margin crosses zero. Where the system runs compiled and its parts allow it (a reference
and parameters linear in time, every stop guard with a compiled form, ``RK45``), each
piece is integrated by the same method in compiled code instead
([`hybridkit.kernels.flow`][hybridkit.kernels.flow]: the same states within 1e-8 over
the paper run, the same stops); ``solve_ivp`` integrates every other piece.

[`simulate`][hybridkit.running.simulation.simulate] is a pure function of its arguments
and ``seed``: the only random numbers come from ``numpy.random.default_rng(seed)``,
handed to the scheduler, and every argument pickles, so runs can be farmed out to
process pools or Dask workers. Only the measured decision times are not reproducible.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike
from scipy.integrate import solve_ivp

from hybridkit.backend import CompiledClosedLoop, closed_loop, guard_margin, runs_compiled
from hybridkit.control.switching import SwitchingController, mode_of_rows, row_residuals
from hybridkit.control.transitions import RowTransitions, TransitionModel
from hybridkit.errors import IntegrationError, NonFiniteStateError, ParameterError, RunInterrupted
from hybridkit.guards.base import FlowGuard
from hybridkit.kernels.flow import CompiledFlow, compiled_flow
from hybridkit.kernels.guard_margin import CompiledGuardMargin, compiled_guard_margin
from hybridkit.kernels.model_kernels import collision_ends_writer
from hybridkit.kinematics.mode import ModeKinematics, evaluate_mode
from hybridkit.modes.space import Mode
from hybridkit.records.result import SimulationResult
from hybridkit.running.hybrid_loop import (
    Channel,
    OnError,
    Recorder,
    run_hybrid_loop,
    stop_guard_reason,
    switching_times,
)
from hybridkit.scheduling.decision import ModeScheduler
from hybridkit.system import HybridSystem, LoopEvaluation, LoopSample, plant_rate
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
        rtol: Its relative tolerance.
        atol: Its absolute tolerance.

    Raises:
        ParameterError: for a value out of range, or a run of more than
            [`MAX_SAMPLES`][hybridkit.running.simulation.MAX_SAMPLES] samples or
            [`MAX_SWITCHING_INSTANTS`][hybridkit.running.simulation.MAX_SWITCHING_INSTANTS]
            decisions.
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
    plant_transitions: TransitionModel | None = None,
) -> SimulationResult:
    """Simulate ``system`` under ``scheduler`` from ``q0`` in ``initial_mode``.

    Args:
        system: Model, modes, graph, guards, controller, cost and reference.
        scheduler: Chooses the mode at each switching instant.
        q0: Initial configuration ``(w, phi)``.
        initial_mode: The mode in force before the first decision ($\\sigma_{-1}$).
        settings: Duration, sampling, switching period and integrator.
        channels: Extra quantities to record, by name.
        seed: Seeds the generator handed to the scheduler.
        progress: Called with ``(t, duration)`` after each switching interval.
        on_error: ``"raise"`` lets the errors below propagate; ``"stop"`` ends the run
            at the start of the interval that failed and returns what was recorded,
            with the error's message in ``SimulationResult.stopped_by`` (a failed run
            is a data point in a batch of scenarios).
        plant_transitions: How the simulated robot's rows follow a command (a wheel
            takes time to lift); the system's own assumption if None. A controller that
            assumes instant switches on a plant that lags is the paper's on a real robot.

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
        ParameterError: for a transition that outlasts the switching period.
    """
    for label, model in (("the system's", system.transitions), ("the plant's", plant_transitions)):
        if model is None:
            continue
        longest = model.longest(system.modes.n_rows)
        if longest >= settings.switch_period:
            raise ParameterError(
                f"{label} transitions take up to {longest:.6g} s, not shorter than "
                f"switch_period = {settings.switch_period!r} s: a switch must be complete "
                "before the next decision"
            )
    plant = OdePlant(system.model.check_q(q0), settings, initial_mode, plant_transitions)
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

    The plant's rows follow the commanded mode as ``transitions`` says (the system's
    assumption if None): over a transition the body moves with the rows physically on,
    ``A_P w' = B_P u`` in the least-squares sense (the motion that slips least, summed
    over the grounded rows), whatever rows the controller used. Each sample records the
    plant's ``lateral_slip``, the largest ``|A_i w' - B_i u|`` over the rows on (m/s for
    a unit no-slip direction), and ``physical_mode``, the number of the rows on (0 if
    they are no mode of the space).

    Args:
        q0: The initial configuration.
        settings: Sampling, integrator and tolerances.
        initial_mode: The mode whose rows are on at the start (the first command's if
            None).
        transitions: How the plant's rows follow a command.
    """

    def __init__(
        self,
        q0: FloatArray,
        settings: SimulationSettings,
        initial_mode: Mode | None = None,
        transitions: TransitionModel | None = None,
    ) -> None:
        self.q = q0
        self.settings = settings
        self.samples = settings.sample_times
        self.initial_mode = initial_mode
        self.transitions = transitions
        self.controller: SwitchingController | None = None
        self.physical: RowTransitions | None = None
        self._compiled: dict[tuple[int, bool], CompiledClosedLoop | None] = {}
        self._checks: dict[tuple[int, bool], _StopChecks] = {}
        self._flows: dict[tuple[int, bool], CompiledFlow | None] = {}

    def _compiled_loop(self, system: HybridSystem) -> CompiledClosedLoop | None:
        """The system's compiled closed loop where its backend allows one (built once
        per system and backend: a background compile switches a run's backend)."""
        key = (id(system), runs_compiled(system))
        if key not in self._compiled:
            self._compiled[key] = closed_loop(system)
        return self._compiled[key]

    def _compiled_flow(self, system: HybridSystem) -> CompiledFlow | None:
        """The system's flow in compiled code where its backend and its parts allow one
        ([`compiled_flow`][hybridkit.kernels.flow.compiled_flow]; built once per system
        and backend), else None (``solve_ivp`` integrates it)."""
        key = (id(system), runs_compiled(system))
        if key not in self._flows:
            self._flows[key] = (
                compiled_flow(system) if key[1] and self.settings.method == "RK45" else None
            )
        return self._flows[key]

    def _stop_checks(self, system: HybridSystem) -> _StopChecks:
        """The system's stop guards, built once per system and backend."""
        key = (id(system), runs_compiled(system))
        if key not in self._checks:
            self._checks[key] = _StopChecks(system, self._compiled_loop(system))
        return self._checks[key]

    def state(self, t: float) -> tuple[float, FloatArray]:
        """``(t, q(t))``: the integrated state at the switching instant."""
        return t, self.q

    def _command(
        self, system: HybridSystem, mode: Mode, t: float
    ) -> tuple[SwitchingController, RowTransitions]:
        """Command ``mode`` at ``t`` to the controller and the plant's rows."""
        start = self.initial_mode if self.initial_mode is not None else mode
        controller = self.controller or SwitchingController(system, start)
        controller.system = system  # this interval's reference (a planner retimes it)
        physical = self.physical or RowTransitions.settled(start.active)
        controller.command(mode, t)
        model = self.transitions if self.transitions is not None else system.transitions
        self.controller, self.physical = controller, physical.command(mode.active, t, model)
        return self.controller, self.physical

    def flow(
        self, system: HybridSystem, mode: Mode, t_start: float, t_end: float, recorder: Recorder
    ) -> str:
        """Integrate from ``t_start`` to ``t_end`` or the first stop event; then record.

        The interval is integrated piecewise between the instants where the plant's
        rows change or a blend of the controller starts or ends. Nothing of the interval
        is recorded if it fails part-way.
        """
        controller, physical = self._command(system, mode, t_start)
        closed_loop = _ClosedLoop(
            system, controller, physical, len(recorder.decisions) - 1, self._compiled_loop(system)
        )
        samples, last = self.samples, t_end >= self.settings.duration - 1e-12
        inside = samples[(samples >= t_start - 1e-12) & ((samples < t_end - 1e-12) | last)]
        cuts = sorted(
            set(physical.change_times(t_start, t_end))
            | set(controller.change_times(t_start, t_end))
        )
        bounds = [t_start, *cuts, t_end]
        checks = self._stop_checks(system)
        event = checks.violated(self.q, t_start, controller.mode_at(t_start))
        q = self.q
        pieces: list[FloatArray] = []
        if event is None:
            for index, (a, b) in enumerate(itertools.pairwise(bounds)):
                final = index == len(bounds) - 2
                chosen = (inside >= a - 1e-12) & ((inside < b - 1e-12) | final)
                states, q, event = _integrate(
                    checks,
                    closed_loop,
                    self._compiled_flow(system) if closed_loop.simple else None,
                    controller.mode_at(a),
                    q,
                    a,
                    b,
                    inside[chosen],
                    self.settings,
                    len(recorder.decisions) - 1,
                )
                pieces.append(states)
                if event is not None:
                    break
        states = np.vstack(pieces) if pieces else q[None, :]
        if event is not None:
            inside = np.append(inside[inside < event[1]], event[1])
            states = np.vstack([states[: inside.size - 1], q])
        for t_j, q_j in zip(inside, states, strict=True):
            evaluation, extra = closed_loop.sample(q_j, float(t_j))
            recorder.sample(float(t_j), evaluation, extra=extra)
        self.q = q
        if event is None:
            return ""
        guard, t_event = event
        return stop_guard_reason(
            guard.name,
            t_event,
            guard.explain(evaluate_mode(system.model, q, controller.mode_at(t_event)), t_event),
        )


class _ClosedLoop:
    """The controller and the plant's rows at one instant: ``q'`` and what a sample records."""

    def __init__(
        self,
        system: HybridSystem,
        controller: SwitchingController,
        physical: RowTransitions,
        step: int,
        compiled: CompiledClosedLoop | None = None,
    ) -> None:
        self.system, self.controller, self.physical, self.step = (
            system,
            controller,
            physical,
            step,
        )
        self.compiled = compiled
        self.simple = system.instant_switching and not physical.pending
        self._modes: dict[frozenset[int], Mode] = {}  # the plant's rows -> their mode

    def _physical(self, q: FloatArray, t: float, evaluation: LoopEvaluation) -> ModeKinematics:
        rows = self.physical.at(t)
        if rows == evaluation.kinematics.mode.active:
            return evaluation.kinematics
        mode = self._modes.get(rows)
        if mode is None:
            mode = self._modes[rows] = mode_of_rows(self.system, rows, evaluation.kinematics.mode)
        return evaluate_mode(self.system.model, q, mode)

    def rate(self, t: float, state: FloatArray) -> FloatArray:
        """``q' = (w', u)`` with ``w'`` of the rows physically on."""
        if not np.isfinite(state).all():
            raise NonFiniteStateError("state q", self.step, t, state)
        if self.simple:
            mode = self.controller.mode_at(t)
            fast = None if self.compiled is None else self.compiled.q_rate(state, t, mode)
            q_rate = self.system.evaluate(state, t, mode).q_rate if fast is None else fast
        else:
            evaluation = self.controller.evaluate(state, t)
            physical = self._physical(state, t, evaluation)
            w_rate = (
                evaluation.w_rate
                if physical is evaluation.kinematics
                else plant_rate(physical, evaluation.control.u)
            )
            q_rate = np.concatenate([w_rate, evaluation.control.u])
        if not np.isfinite(q_rate).all():
            raise NonFiniteStateError("input u / rate w'", self.step, t, q_rate)
        return q_rate

    def sample(
        self, q: FloatArray, t: float
    ) -> tuple[LoopEvaluation | LoopSample, dict[str, float]]:
        """The controller's evaluation at ``(q, t)`` and the plant's slip and rows: in one
        kernel call where the loop runs compiled and the plant's rows are the
        controller's
        ([`CompiledClosedLoop.sample`][hybridkit.kernels.closed_loop.CompiledClosedLoop.sample])."""
        if self.simple and self.compiled is not None:
            mode = self.controller.mode_at(t)
            sampled = self.compiled.sample(q, t, mode)
            if sampled is not None:
                recorded, slip = sampled
                return recorded, {"lateral_slip": slip, "physical_mode": float(mode.number)}
        evaluation = self.controller.evaluate(q, t)
        physical = self._physical(q, t, evaluation)
        u = evaluation.control.u
        w_rate = evaluation.w_rate if physical is evaluation.kinematics else plant_rate(physical, u)
        residuals = row_residuals(physical.A_tilde, physical.B_tilde, w_rate, u)
        slip = float(np.abs(residuals).max()) if residuals.size else math.nan
        return evaluation, {"lateral_slip": slip, "physical_mode": float(physical.mode.number)}


class _StopChecks:
    """A system's stop guards, each margin compiled where the system runs compiled
    ([`guard_margin`][hybridkit.backend.guard_margin]), the guards of one state sharing
    one evaluation of eq. (2) (``solve_ivp`` calls each event at the same state).

    Where the closed loop runs compiled, each stop guard with a kernel that runs alone
    is evaluated by it, reading ``q``, the mode's rows and the closed loop's
    $\\det(\\tilde A^T \\tilde A)$ at the state
    ([`CompiledClosedLoop.det`][hybridkit.kernels.closed_loop.CompiledClosedLoop.det]:
    the right-hand side's at the state an event is asked at, mostly); the others (a
    guard of a user's without a compiled form) by their numpy ``margin``, on one eq. (2)
    in numpy per state. Where every one has a kernel, no eq. (2) is evaluated in numpy.
    """

    def __init__(self, system: HybridSystem, loop: CompiledClosedLoop | None = None) -> None:
        self.system = system
        self.guards = system.stop_guards
        self.margins = tuple(guard_margin(system, guard) for guard in self.guards)
        self._last: tuple[float, Mode, bytes, ModeKinematics] | None = None
        self._loop = loop
        self._shared: tuple[float, Mode, bytes, float, FloatArray | None] | None = None
        self._alone: list[CompiledGuardMargin | None] = [
            compiled_guard_margin(system.model, guard) if loop is not None else None
            for guard in self.guards
        ]
        self._needs_bodies = any(k is not None and k.needs_bodies for k in self._alone)
        bodies = len(system.model.collision_body_names)
        self._ends_shape = (max(2 * bodies, 1), system.model.dimension)
        self._ends_writer: Callable[[FloatArray, FloatArray], None] | None = None

    def kinematics(self, state: FloatArray, t: float, mode: Mode) -> ModeKinematics:
        """Eq. (2) at ``state`` in ``mode`` (guards read no dA/dq: not computed)."""
        key = np.asarray(state, dtype=float).tobytes()
        last = self._last
        if last is not None and last[0] == t and last[1] == mode and last[2] == key:
            return last[3]
        kinematics = evaluate_mode(self.system.model, state, mode)
        self._last = (t, mode, key, kinematics)
        return kinematics

    def margin(self, index: int, state: FloatArray, t: float, mode: Mode) -> float:
        """Stop guard ``index``'s margin at ``(state, t)`` in ``mode``."""
        kernel = self._alone[index]
        if kernel is None or self._loop is None:
            return self.margins[index](self.kinematics(state, t, mode), t)
        q = np.ascontiguousarray(state, dtype=float)
        key = q.tobytes()
        shared = self._shared
        if shared is None or (shared[0], shared[1], shared[2]) != (t, mode, key):
            ends = None  # the bodies' ends, once per state for the guards that read them
            if self._needs_bodies:  # a new array: a state's ends stay with its key
                ends = np.zeros(self._ends_shape)
                if self._ends_writer is None:
                    self._ends_writer = collision_ends_writer(self.system.model)
                self._ends_writer(q, ends)
            shared = self._shared = (t, mode, key, self._loop.det(q, t, mode), ends)
        return kernel(q, shared[3], mode.rows, t, shared[4])

    def violated(self, q: FloatArray, t: float, mode: Mode) -> tuple[FlowGuard, float] | None:
        """The first stop guard already violated at ``(q, t)`` in ``mode``, as an event."""
        for index, guard in enumerate(self.guards):
            if not self.margin(index, q, t, mode) >= 0.0:
                return guard, t
        return None

    def events(self, mode: Mode) -> list[_StopEvent]:
        """Every stop guard as a terminal event of a piece flown in ``mode``."""
        return [_StopEvent(self, mode, index) for index in range(len(self.guards))]


class _StopEvent:
    """A stop guard as a terminal ``solve_ivp`` event (margin falling through zero)."""

    terminal = True
    direction = -1.0

    def __init__(self, checks: _StopChecks, mode: Mode, index: int) -> None:
        self.checks, self.mode, self.index = checks, mode, index

    def __call__(self, t: float, state: FloatArray) -> float:
        return self.checks.margin(self.index, state, t, self.mode)


def _integrate(
    checks: _StopChecks,
    closed_loop: _ClosedLoop,
    flow: CompiledFlow | None,
    mode: Mode,
    q: FloatArray,
    t_start: float,
    t_end: float,
    sample_times: FloatArray,
    settings: SimulationSettings,
    step: int,
) -> tuple[FloatArray, FloatArray, tuple[FlowGuard, float] | None]:
    """Flow from ``(q, t_start)`` to ``t_end`` or the first stop event (stop guards
    evaluated in ``mode``, the controller's rows over the piece).

    Returns the states at the sample times reached, the final state, and the stop
    event (guard, time) if one ended the piece. ``flow``, where given, integrates it in
    compiled code by the same method
    ([`hybridkit.kernels.flow`][hybridkit.kernels.flow]); ``solve_ivp`` integrates a
    piece it cannot.
    """
    ends_on_sample = sample_times.size > 0 and abs(sample_times[-1] - t_end) <= 1e-12
    evaluate_at = np.clip(
        sample_times if ends_on_sample else np.append(sample_times, t_end), t_start, t_end
    )
    stop_guards = checks.guards
    piece = None
    if flow is not None:
        piece = flow.integrate(q, t_start, t_end, evaluate_at, mode, settings.rtol, settings.atol)
    if piece is not None:
        if piece.stop is not None:
            return piece.states, piece.final, (stop_guards[piece.stop], piece.t_stop)
        states = piece.states
        return (states if ends_on_sample else states[:-1]), piece.final, None
    events = checks.events(mode)
    solution = solve_ivp(
        closed_loop.rate,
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
    if not np.isfinite(states).all():
        raise NonFiniteStateError("state q", step, t_end, states[-1] if states.size else q)
    if solution.status == 1:
        fired = next(i for i, times in enumerate(solution.t_events) if times.size)
        t_event = float(solution.t_events[fired][0])
        final = as_vector("q", solution.y_events[fired][0])
        return states, final, (stop_guards[fired], t_event)
    samples = states if ends_on_sample else states[:-1]
    return samples, as_vector("q", states[-1]), None
