r"""Decisions computed ahead of time, so that a robot's control loop never waits for one.

A decision of eq. (13) takes tens to hundreds of milliseconds; a robot's control cycle
is 10 ms. Taken at $t_k$ inside the loop, it stalls the robot at every switching
instant. [`AheadOfTimeScheduler`][hybridkit.scheduling.ahead.AheadOfTimeScheduler] wraps
any scheduler:

- the first decision, at $t_0$, is made at once (the robot has not moved yet);
- each decision for $t_{k+1}$ starts as soon as $\sigma_k$ is known, in a worker process
  (or thread): the state at $t_{k+1}$ is predicted from $q(t_k)$ in $\sigma_k$
  ([`hybridkit.backend.predict`][hybridkit.backend.predict], eq. (7) and RK4 over
  $\Delta T$, along the reference $\sigma_k$'s decision planned where a planner chose
  one), and the wrapped scheduler decides from there;
- at $t_{k+1}$ the loop takes that decision if it is ready, and if the switch guards
  (eq. (10)) hold on the state measured then; otherwise it keeps the current mode
  (``fallback``). A decision not ready is recorded with ``late=True`` and counted
  (``AheadOfTimeScheduler.late``).

The worker holds its own copy of the system and the wrapped scheduler (sent once,
pickled), so the decision runs beside the loop, not in it. A worker process dies with
the loop's process, however that ends (SIGKILL included:
[`die_with_parent`][hybridkit.stop_signals.die_with_parent]), and ignores Ctrl-C,
which the loop's process handles. Close the scheduler
([`AheadOfTimeScheduler.close`][hybridkit.scheduling.ahead.AheadOfTimeScheduler.close],
or use it as a context manager) to stop the worker.
"""

from __future__ import annotations

import multiprocessing
import os
import signal
import time
from concurrent.futures import Executor, Future, ProcessPoolExecutor, ThreadPoolExecutor
from dataclasses import replace
from typing import Any, Literal

import numpy as np

from hybridkit import stop_signals
from hybridkit.backend import predict, predict_serially, warm_up
from hybridkit.errors import ParameterError
from hybridkit.prediction.settings import PredictionSettings
from hybridkit.scheduling.decision import (
    Decision,
    DecisionContext,
    ModeScheduler,
    first_switch_violation,
    predicting_systems,
)
from hybridkit.system import HybridSystem

WorkerKind = Literal["process", "thread"]

_WORKER: dict[str, Any] = {}


def _install(
    system: HybridSystem,
    inner: ModeScheduler,
    settings: PredictionSettings,
    parent: int | None,
) -> None:
    if parent is not None:  # a worker process: it ends with the loop's process
        stop_signals.forget_in_child()
        signal.signal(signal.SIGTERM, signal.SIG_DFL)
        signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C reaches the loop's process
        if hasattr(signal, "SIGHUP"):
            signal.signal(signal.SIGHUP, signal.SIG_DFL)
        stop_signals.die_with_parent(parent)
        predict_serially()  # and leaves the loop's core to the loop
    _WORKER.update(system=system, inner=inner, settings=settings)
    for predicting in predicting_systems(system, inner):  # a planner's own guards too
        warm_up(predicting, flow=False)


def _ready() -> None:
    """The worker's first task: it is up, its kernels loaded (the initializer ran)."""


def following(system: HybridSystem, chosen: Decision) -> HybridSystem:
    """``system`` following the reference ``chosen`` planned for its interval (a
    planner's: [`PlannedScheduler`][hybridkit.scheduling.planned.PlannedScheduler]), or
    itself where the decision planned none."""
    return system if chosen.reference is None else system.with_reference(chosen.reference)


def what_the_worker_reads(decision: Decision) -> Decision:
    """``decision`` without its candidates' costs, rejections and margins: what the
    worker reads of it is the mode and reference it chose
    ([`predicted_context`][hybridkit.scheduling.ahead.predicted_context],
    [`following`][hybridkit.scheduling.ahead.following]), and pickling a ten-link
    snake's 466 costs at the switching instant takes the loop's cycle 0.7 ms."""
    return replace(
        decision,
        candidates=(decision.chosen,),
        costs={},
        rejections={},
        switch_margins={},
        bounded=(),
    )


def predicted_context(
    system: HybridSystem, context: DecisionContext, chosen: Decision, settings: PredictionSettings
) -> DecisionContext:
    """The context at ``context.t + settings.horizon`` after ``chosen``: the state
    predicted in ``chosen.chosen`` (the current one where the prediction stops early),
    along the reference ``chosen`` planned where it planned one."""
    prediction = predict(following(system, chosen), context.q, context.t, chosen.chosen, settings)
    q = prediction.q[-1] if prediction.completed else context.q
    return DecisionContext(
        q, context.t + settings.horizon, chosen.chosen, context.current, context.step + 1
    )


def _decide_ahead(context: DecisionContext, chosen: Decision, seed: int) -> Decision:
    system: HybridSystem = _WORKER["system"]
    ahead = predicted_context(system, context, chosen, _WORKER["settings"])
    inner: ModeScheduler = _WORKER["inner"]
    # decided by the system as the loop will hold it then: following the chosen reference
    return inner.decide(following(system, chosen), ahead, np.random.default_rng(seed))


class AheadOfTimeScheduler:
    """Any scheduler, its decisions computed one switching period ahead (module doc).

    Args:
        inner: The scheduler that decides.
        switch_period: ``Delta T`` [s]: how far ahead the state is predicted.
        step: The RK4 step of that prediction [s].
        worker: ``"process"`` (the decision beside the loop, not sharing its
            interpreter) or ``"thread"``.
        seed: Seeds each decision's generator (``seed + k`` for decision ``k``).

    Attributes:
        late: How many decisions were not ready at their instant.
    """

    def __init__(
        self,
        inner: ModeScheduler,
        switch_period: float,
        step: float = 0.1,
        worker: WorkerKind = "process",
        seed: int = 0,
    ) -> None:
        if worker not in ("process", "thread"):
            raise ParameterError(f"worker must be 'process' or 'thread', got {worker!r}")
        self.inner = inner
        self.settings = PredictionSettings(switch_period, min(step, switch_period))
        self.worker = worker
        self.seed = seed
        self.late = 0
        self._executor: Executor | None = None
        self._pending: Future[Decision] | None = None
        self._workers: list[multiprocessing.process.BaseProcess] = []
        self._path_speed = 1.0  # the last decision's: a late one keeps its reference
        self._lateral_rate = 0.0

    def planning_system(self, system: HybridSystem) -> HybridSystem:
        """The system the wrapped scheduler predicts with (what to warm up before a run
        starts its clock): its own ``planning_system`` where it has one."""
        return predicting_systems(system, self.inner)[-1]

    def start(self, system: HybridSystem) -> None:
        """Start the worker now and wait until it is ready (its kernels loaded).

        [`decide`][hybridkit.scheduling.ahead.AheadOfTimeScheduler.decide] starts it
        when it has not been started; a robot run starts it before opening its ports, so
        that a worker process, which is a fork of this one, holds none of them. A stop
        signal during the fork is raised once the fork is done.
        """
        self._start(system).submit(_ready).result()

    def _start(self, system: HybridSystem) -> Executor:
        if self._executor is None:
            process = self.worker == "process"
            arguments = (system, self.inner, self.settings, os.getpid() if process else None)
            if process:
                executor = ProcessPoolExecutor(1, initializer=_install, initargs=arguments)
                before = set(multiprocessing.active_children())
                with stop_signals.deferred():  # the first submit forks the worker
                    self._executor = executor
                    executor.submit(_ready)
                    self._workers = [
                        child for child in multiprocessing.active_children() if child not in before
                    ]
            else:
                _install(*arguments)
                self._executor = ThreadPoolExecutor(1)
        return self._executor

    def decide(
        self, system: HybridSystem, context: DecisionContext, rng: np.random.Generator
    ) -> Decision:
        """The decision for ``context.t`` computed ahead of time (or at once for the first)."""
        executor = self._start(system)
        started = time.perf_counter()
        if self._pending is None:
            decision = self.inner.decide(system, context, rng)
        else:
            future = self._pending
            if future.done():
                ahead = future.result()
                # decided on the predicted state: the switch guards must hold on the real one
                kept = first_switch_violation(system, context, ahead.chosen) is not None
                decision = replace(
                    ahead,
                    time=context.t,
                    current=context.current,
                    chosen=context.current if kept else ahead.chosen,
                    fallback=ahead.fallback or kept,
                )
            else:
                future.cancel()
                self.late += 1
                decision = Decision(
                    context.t,
                    context.current,
                    context.current,
                    (context.current,),
                    elapsed_s=time.perf_counter() - started,
                    fallback=True,
                    late=True,
                    path_speed=self._path_speed,  # the reference in force goes on
                    lateral_rate=self._lateral_rate,
                )
        self._pending = executor.submit(
            _decide_ahead, context, what_the_worker_reads(decision), self.seed + context.step + 1
        )
        self._path_speed = decision.path_speed
        self._lateral_rate = decision.lateral_rate
        return decision

    def close(self) -> None:
        """Stop the worker and drop its pending decision; returns at once.

        A worker process is terminated, not waited for: one stopped while it is still
        compiling its kernels would otherwise hold this process's exit until it is done
        (``concurrent.futures`` joins its workers at exit), minutes on a busy machine.
        A worker thread cannot be stopped: a decision it is taking runs to its end, its
        result unread, and this process's exit waits for it (one decision: the thread's
        kernels were loaded before its first).
        """
        if self._executor is not None:
            self._executor.shutdown(wait=False, cancel_futures=True)
            for worker in self._workers:
                worker.terminate()
            for worker in self._workers:
                worker.join(timeout=5.0)
                if worker.is_alive():
                    worker.kill()
                    worker.join(timeout=5.0)
            self._workers = []
            self._executor = None
        self._pending = None

    def __enter__(self) -> AheadOfTimeScheduler:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
