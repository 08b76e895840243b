r"""The hybrid loop of eq. (3), once, for every plant: switch at $t_k$, flow between.

At each switching instant $t_k = k\Delta T$ the loop asks the plant for the state, the
scheduler for $\sigma_k$, and the plant to flow in that mode until $t_{k+1}$; the plant
hands every sample to a [`Recorder`][hybridkit.running.hybrid_loop.Recorder]. The plant
is what differs between a simulation and a robot:

- [`OdePlant`][hybridkit.running.simulation.OdePlant] integrates $\dot q = (\dot w, u)$
  with ``solve_ivp`` ([`simulate`][hybridkit.running.simulation.simulate]);
- [`RealTimePlant`][hybridkit.running.realtime.RealTimePlant] reads measured joints and
  a pose source and writes joint goals through an
  [`Actuators`][hybridkit.running.realtime.Actuators] interface, at a fixed rate
  ([`run_realtime`][hybridkit.running.realtime.run_realtime]).

A scheduler that plans the head's motion too
([`PlannedScheduler`][hybridkit.scheduling.planned.PlannedScheduler]) hands each decision
the reference of its interval: the loop flows the system following it
([`with_reference`][hybridkit.system.HybridSystem.with_reference]), asks the next decision
of that system, and ends the run, complete, at a decision that says the path's end is
reached. A plant's flow may end the run early (a stop guard of the system reached zero) by
returning the reason; a [`HybridkitError`][hybridkit.errors.HybridkitError] ends it as
``on_error`` says. Every decision is recorded when it is made; a sample is recorded once
the plant has it, so whatever ends a run, the recorder holds everything gathered.
"""

from __future__ import annotations

import warnings
from collections.abc import Callable, Mapping
from typing import Literal, Protocol

import numpy as np

from hybridkit import stop_signals
from hybridkit.backend import compiled_flow_margins, flow_margins, runs_compiled
from hybridkit.errors import (
    HybridkitError,
    ParameterError,
    RunInterrupted,
    TrackingResidualWarning,
)
from hybridkit.kinematics.mode import ModeKinematics, evaluate_mode
from hybridkit.modes.space import Mode
from hybridkit.records.decision_record import DecisionRecord
from hybridkit.records.result import SimulationResult
from hybridkit.scheduling.decision import DecisionContext, ModeScheduler
from hybridkit.system import HybridSystem, LoopEvaluation, LoopSample
from hybridkit.validation import FloatArray, user_stacklevel

OnError = Literal["raise", "stop"]

TRACKING_RESIDUAL = "tracking_residual"
"""The channel every run records: eq. (5)'s ``|B~ u - A~ v|`` at each sample."""

TRACKING_TOLERANCE = 1e-6
"""A residual above this (in the units of ``A~ w'``, m/s for a no-slip row) is reported
once per run with a
[`TrackingResidualWarning`][hybridkit.errors.TrackingResidualWarning]."""


class Channel(Protocol):
    """An extra quantity recorded at every sample, from ``q`` and ``t``."""

    def __call__(self, q: FloatArray, t: float) -> float: ...


class RecordSink(Protocol):
    """Receives each sample and decision as a
    [`Recorder`][hybridkit.running.hybrid_loop.Recorder] records it."""

    def sample(
        self,
        t: float,
        q: FloatArray,
        u: FloatArray,
        mode: int,
        det: float,
        sigma_min: float,
        cost: float,
        margins: Mapping[str, float],
        channels: Mapping[str, float],
    ) -> None: ...

    def decision(self, record: DecisionRecord) -> None: ...


class RecordSinks:
    """Several [`RecordSink`][hybridkit.running.hybrid_loop.RecordSink] s as one: each
    sample and decision goes to each, in order (a robot's MCAP log and its ROS topics)."""

    def __init__(self, *sinks: RecordSink) -> None:
        self.sinks = sinks

    def sample(
        self,
        t: float,
        q: FloatArray,
        u: FloatArray,
        mode: int,
        det: float,
        sigma_min: float,
        cost: float,
        margins: Mapping[str, float],
        channels: Mapping[str, float],
    ) -> None:
        for sink in self.sinks:
            sink.sample(t, q, u, mode, det, sigma_min, cost, margins, channels)

    def decision(self, record: DecisionRecord) -> None:
        for sink in self.sinks:
            sink.decision(record)


class Recorder:
    """Collects the samples and decisions of one run, and makes its result.

    Args:
        system: The system run; its flow guards' margins are recorded by name.
        channels: Extra quantities to record, by name.
        sink: Also receives every sample and decision as it is recorded (a
            [`McapRunWriter`][hybridkit.records.mcap_log.McapRunWriter] streaming a
            robot's log).
    """

    def __init__(
        self,
        system: HybridSystem,
        channels: Mapping[str, Channel] | None = None,
        sink: RecordSink | None = None,
    ):
        self.sink = sink
        self.system = system
        self.channels = dict(channels or {})
        self.times: list[float] = []
        self.q: list[FloatArray] = []
        self.u: list[FloatArray] = []
        self.modes: list[int] = []
        self.det: list[float] = []
        self.sigma_min: list[float] = []
        self.cost: list[float] = []
        self.margins: dict[str, list[float]] = {g.name: [] for g in system.flow_guards}
        self.extra: dict[str, list[float]] = {name: [] for name in self.channels}
        self.decisions: list[DecisionRecord] = []
        self._residual_reported = False
        self._flow_margins: (
            tuple[
                bool,
                Callable[[ModeKinematics, float], FloatArray],
                Callable[[FloatArray, float, Mode], FloatArray] | None,
            ]
            | None
        ) = None

    def __len__(self) -> int:
        return len(self.times)

    def sample(
        self,
        t: float,
        evaluation: LoopEvaluation | LoopSample,
        u: FloatArray | None = None,
        extra: Mapping[str, float] | None = None,
    ) -> None:
        """Record one sample: ``evaluation`` at ``t`` (``u`` as applied, if it differs),
        whole or as what a run records of it (a
        [`LoopSample`][hybridkit.system.LoopSample], the compiled loop's).

        ``extra`` are plant quantities (a cycle time, an actuator's load); a name missing
        from a sample is recorded as NaN there.
        """
        recorded = evaluation if isinstance(evaluation, LoopSample) else evaluation.recorded
        q, mode = recorded.q, recorded.mode
        applied = recorded.u if u is None else u
        values_of_guards = self._margins(evaluation, t)
        margins = {
            g.name: float(m) for g, m in zip(self.system.flow_guards, values_of_guards, strict=True)
        }
        values = {name: channel(q, t) for name, channel in self.channels.items()}
        values.update({name: float(value) for name, value in (extra or {}).items()})
        residual = recorded.residual
        values[TRACKING_RESIDUAL] = residual
        if residual > TRACKING_TOLERANCE and not self._residual_reported:
            self._residual_reported = True
            warnings.warn(
                f"eq. (5) cannot track w_d exactly in {mode} at t = {t:.6g} s: "
                f"|B~ u - A~ v| = {residual:.3g} > {TRACKING_TOLERANCE:g} (A~ v is not in the "
                f"range of B~); the run goes on, recording it as channel "
                f"{TRACKING_RESIDUAL!r} (said once per run)",
                TrackingResidualWarning,
                stacklevel=user_stacklevel(),
            )
        with stop_signals.deferred():  # a sample is recorded whole or not at all
            count = len(self.times)
            for name in values:
                self.extra.setdefault(name, [np.nan] * count)
            for name, column in self.extra.items():
                column.append(values.get(name, np.nan))
            for name, margin in margins.items():
                self.margins[name].append(margin)
            self.q.append(q)
            self.u.append(applied)
            self.modes.append(mode.number)
            self.det.append(recorded.det)
            self.sigma_min.append(recorded.sigma_min)
            self.cost.append(recorded.cost)
            self.times.append(t)  # last: a sample counts once its time is in
            if self.sink is not None:
                channels = {name: column[-1] for name, column in self.extra.items()}
                self.sink.sample(
                    t,
                    q,
                    applied,
                    mode.number,
                    recorded.det,
                    recorded.sigma_min,
                    recorded.cost,
                    margins,
                    channels,
                )

    def _margins(self, evaluation: LoopEvaluation | LoopSample, t: float) -> FloatArray:
        """Every flow guard's margin at the sample: compiled where the system runs
        compiled (a background compile may switch it: asked at each sample), else each
        guard's numpy ``margin`` (eq. (2) evaluated for a sample given without it)."""
        compiled = runs_compiled(self.system)
        if self._flow_margins is None or self._flow_margins[0] != compiled:
            self._flow_margins = (  # a hot path
                compiled,
                flow_margins(self.system),
                compiled_flow_margins(self.system),
            )
        _, by_kinematics, by_state = self._flow_margins
        if isinstance(evaluation, LoopEvaluation):
            return by_kinematics(evaluation.kinematics, t)
        if by_state is not None:
            return by_state(evaluation.q, t, evaluation.mode)
        if not self.system.flow_guards:
            return np.zeros(0)
        return by_kinematics(evaluate_mode(self.system.model, evaluation.q, evaluation.mode), t)

    def decision(self, record: DecisionRecord) -> None:
        """Record one decision."""
        self.decisions.append(record)
        if self.sink is not None:
            self.sink.decision(record)

    def result(self, seed: int, stopped_by: str) -> SimulationResult:
        """The [`SimulationResult`][hybridkit.records.result.SimulationResult] of what
        was recorded."""
        model = self.system.model
        count = len(self.times)  # a sample cut short by Ctrl-C has no time: it is left out
        return SimulationResult(
            model.w_names,
            model.phi_names,
            np.array(self.times, dtype=float),
            np.array(self.q[:count], dtype=float).reshape(count, model.n_q),
            np.array(self.u[:count], dtype=float).reshape(count, model.n_phi),
            np.array(self.modes[:count], dtype=int),
            np.array(self.det[:count], dtype=float),
            np.array(self.sigma_min[:count], dtype=float),
            np.array(self.cost[:count], dtype=float),
            {name: np.array(v[:count], dtype=float) for name, v in self.margins.items()},
            {name: np.array(v[:count], dtype=float) for name, v in self.extra.items()},
            tuple(self.decisions),
            seed,
            stopped_by,
        )


class Plant(Protocol):
    """What the hybrid loop drives: an integrated model or a robot."""

    def state(self, t: float) -> tuple[float, FloatArray]:
        """The time and the configuration ``q`` at the switching instant ``t``.

        A simulation returns ``t`` itself; a robot the time it measured at.
        """
        ...

    def flow(
        self, system: HybridSystem, mode: Mode, t_start: float, t_end: float, recorder: Recorder
    ) -> str:
        """Flow in ``mode`` from ``t_start`` until ``t_end``, recording every sample.

        Returns "" when ``t_end`` is reached, else why the run ends there (a stop guard).
        """
        ...


def switching_times(duration: float, switch_period: float) -> FloatArray:
    """``t_k = k Delta T`` before ``duration`` (at least ``t_0 = 0``)."""
    count = int(np.ceil(duration / switch_period - 1e-9))
    return np.arange(max(count, 1)) * switch_period


def run_hybrid_loop(
    system: HybridSystem,
    scheduler: ModeScheduler,
    plant: Plant,
    initial_mode: Mode,
    duration: float,
    switch_period: float,
    recorder: Recorder,
    rng: np.random.Generator,
    on_error: OnError = "raise",
    progress: Callable[[float, float], None] | None = None,
) -> str:
    """Run eq. (3) on ``plant`` from ``initial_mode`` for ``duration`` (see the module doc).

    Returns "" for a complete run, else why it ended early.

    Raises:
        HybridkitError: from the scheduler or the plant, when ``on_error == "raise"``.
        RunInterrupted: on Ctrl-C (a ``KeyboardInterrupt``); the recorder keeps the run.
    """
    if on_error not in ("raise", "stop"):
        raise ParameterError(f"on_error must be 'raise' or 'stop', got {on_error!r}")
    system.require_mode(initial_mode, "initial_mode")
    current = previous = initial_mode
    following = system  # the system with the reference in force (a planner retimes it)
    try:
        for k, t_k in enumerate(switching_times(duration, switch_period)):
            t_end = min(float(t_k) + switch_period, duration)
            try:
                t, q = plant.state(float(t_k))
                context = DecisionContext(q, t, current, previous, k)
                decision = scheduler.decide(following, context, rng)
                recorder.decision(DecisionRecord.from_decision(decision))
                if decision.complete:
                    return ""
                previous, current = current, decision.chosen
                if decision.reference is not None:
                    following = system.with_reference(decision.reference)
                ended = plant.flow(following, current, t, t_end, recorder)
            except HybridkitError as error:
                if on_error == "raise":
                    raise
                return f"{type(error).__name__}: {error}"
            if progress is not None:
                progress(recorder.times[-1] if ended and recorder.times else t_end, duration)
            if ended:
                return ended
    except KeyboardInterrupt as interrupt:  # anywhere: the scheduler, the plant, a callback
        if isinstance(interrupt, RunInterrupted):
            raise
        reached = f"{recorder.times[-1]:.6g} s" if recorder.times else "the start"
        raise RunInterrupted(f"interrupted by Ctrl-C at t = {reached}") from None
    return ""


def stop_guard_reason(name: str, t: float, detail: str = "") -> str:
    """The ``stopped_by`` text of a stop guard that reached zero at ``t``, with the
    guard's ``explain`` (which links, which joint) when it has one."""
    reason = f"stop guard {name!r} reached zero at t = {t:.6g} s"
    return f"{reason}: {detail}" if detail else reason
