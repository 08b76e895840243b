r"""The batch prediction of eq. (13) in compiled code: the same answers as numpy's.

[`compiled_predict_batch`][hybridkit.kernels.prediction.compiled_predict_batch] is
[`hybridkit.backend.predict_batch`][hybridkit.backend.predict_batch] without
trajectories, run by the generated module of the system's
[`KernelPlan`][hybridkit.kernels.plan.KernelPlan]. What depends on Python objects is
evaluated here once per decision, on the sample grid and its RK4 midpoints: the closed
form of eq. (7) $\hat w(t)$, the tracking input $v(t) = \dot w_d(t) - K(\hat w(t) -
w_d(t))$ of eq. (5) (the same for every candidate), the predicted cost parameters, and
the rows each candidate has on at each stage
([`RowTimeline`][hybridkit.prediction.timeline.RowTimeline]). The kernel then predicts
each candidate alone, with the early exits of the numpy path in the same order, so both
report the same violations at the same samples.

Candidates are shared among numba's threads (``prange``) from
[`PARALLEL_FROM`][hybridkit.kernels.prediction.PARALLEL_FROM] candidates on, under Intel
TBB where it is installed, else numba's work queue
([`THREADING_LAYERS`][hybridkit.kernels.prediction.THREADING_LAYERS]), and from the main
thread only: the work queue does not run two parallel regions at once, and a decision
taken in a worker thread
([`AheadOfTimeScheduler`][hybridkit.scheduling.ahead.AheadOfTimeScheduler]) would start a
second.
"""

from __future__ import annotations

import os
import threading
from collections.abc import Callable, Sequence
from types import ModuleType

import numpy as np

from hybridkit.guards.base import GuardViolation
from hybridkit.kernels import compile as compiling
from hybridkit.kernels import module_source as codes
from hybridkit.kernels import numba_cache
from hybridkit.kernels.loading import load_kernel_module
from hybridkit.kernels.module_source import CandidateInputs
from hybridkit.kernels.plan import KernelPlan, kernel_plan
from hybridkit.kernels.switch_margin import CompiledSwitchMargins, compiled_switch_margins
from hybridkit.kinematics.batch import row_masks
from hybridkit.modes.space import Mode
from hybridkit.prediction.outcome import (
    DIVERGED,
    NON_FINITE_COST,
    SINGULAR,
    Prediction,
    warn_diverged,
)
from hybridkit.prediction.settings import PredictionSettings
from hybridkit.prediction.timeline import RowTimeline, sample_times
from hybridkit.system import HybridSystem
from hybridkit.validation import FloatArray

PARALLEL_FROM = 64
"""Fewest candidates shared among threads; fewer run serially (a parallel region costs
tens of microseconds to start)."""


_MODULES: dict[tuple[str, str], ModuleType] = {}
_SERIAL: list[bool] = [False]


def predict_serially(serial: bool = True) -> None:
    """Keep this process's compiled predictions on one thread: a worker deciding beside
    a robot's control loop
    ([`AheadOfTimeScheduler`][hybridkit.scheduling.ahead.AheadOfTimeScheduler]) must
    leave the loop its core."""
    _SERIAL[0] = serial


def kernel_module(system: HybridSystem, plan: KernelPlan) -> ModuleType:
    """The compiled module of ``plan`` (generated, written and imported on first use)."""
    memo = (system.model.key, plan.structure)
    module = _MODULES.get(memo)
    if module is None:
        _choose_threading_layer()
        module = load_kernel_module(codes.module_source(plan, system.model), codes.injected(plan))
        numba_cache.repair([*numba_cache.dispatchers(module), *compiling.dispatchers()])
        _MODULES[memo] = module
    return module


def _choose_threading_layer() -> None:
    """Intel TBB where the ``tbb`` package is installed (a dependency on x86-64), else
    numba's built-in work queue; never GNU OpenMP, which numba's default tries before the
    work queue and which aborts a process forked after a parallel region ran ("fork()
    called from a process already using GNU OpenMP"), as an
    [`AheadOfTimeScheduler`][hybridkit.scheduling.ahead.AheadOfTimeScheduler]'s worker
    is. TBB survives a fork, runs parallel regions from several threads at once, and
    starts a region without the work queue's delay (whose threads sleep between regions):
    on this 2-core machine the second thread gained 1.77x on an n = 10 decision under
    TBB against 1.52x under the work queue (docs/performance.md). The work queue
    runs one parallel region at a time, which the main-thread rule ensures.
    ``NUMBA_THREADING_LAYER`` or ``NUMBA_THREADING_LAYER_PRIORITY`` still decides when
    set."""
    import numba

    chosen = ("NUMBA_THREADING_LAYER", "NUMBA_THREADING_LAYER_PRIORITY")
    if not any(name in os.environ for name in chosen):
        numba.config.THREADING_LAYER = "default"  # type: ignore[attr-defined]
        numba.config.THREADING_LAYER_PRIORITY = list(THREADING_LAYERS)  # type: ignore[attr-defined]


THREADING_LAYERS = ("tbb", "workqueue", "omp")
"""numba's threading layers in the order hybridkit tries them (numba asks for all three;
the work queue always loads, so GNU OpenMP is never reached)."""


def compiled_predict_batch(
    system: HybridSystem,
    q0: FloatArray,
    t0: float,
    modes: Sequence[Mode],
    settings: PredictionSettings,
    bound: float,
    source: Mode | None,
    warn: bool = True,
) -> tuple[Prediction, ...]:
    """The predictions of ``modes`` (as
    [`hybridkit.predict_batch`][hybridkit.backend.predict_batch] without trajectories),
    for a system whose backend report says numba."""
    policy = settings.policy
    guards = [guard.predicted(t0, policy) for guard in system.flow_guards]
    plan = kernel_plan(system, system.cost.predicted(t0, policy), guards)
    module = kernel_module(system, plan)
    modes = tuple(modes)
    model = system.model
    n_w = model.n_w
    count = len(modes)
    parallel = (
        count >= PARALLEL_FROM
        and not _SERIAL[0]
        and threading.current_thread() is threading.main_thread()
    )
    order = balanced_order(count, _thread_count()) if parallel else np.arange(count)
    ordered = tuple(modes[i] for i in order)
    masks = row_masks(ordered, model.n_constraints)
    timeline = RowTimeline(system, ordered, masks, t0, source)
    steps = settings.steps
    grid = sample_times(t0, settings.horizon / steps, steps, timeline.times)
    steps = grid.size - 1
    steps_h = np.diff(grid)
    times = np.empty(2 * steps + 1)
    times[0::2] = grid
    times[1::2] = grid[:-1] + steps_h / 2
    stage_w, stage_v = _tracking(system, q0, t0, times)
    stage_p = _parameters(plan, times)
    stacks = np.ascontiguousarray(np.stack(timeline.stacks))
    mask_index = np.zeros((steps + 1, 3), dtype=np.int64)  # sample, midpoints, end
    if timeline.times.size:
        for j in range(steps + 1):
            mask_index[j, 0] = timeline.index(float(grid[j]))
            if j < steps:
                mask_index[j, 1] = timeline.index(float(times[2 * j + 1]), starting=False)
                mask_index[j, 2] = timeline.index(float(grid[j + 1]), starting=False)
    inputs = CandidateInputs.allocated(
        plan, q0[n_w:], (stage_w, stage_v, stage_p), mask_index, stacks, steps_h, bound
    )
    run = module.predict_parallel if parallel else module.predict_serial
    run(*inputs)
    position = np.empty(count, dtype=np.int64)  # where each of ``modes`` ran
    position[order] = np.arange(count)
    status, step = inputs.status_out.tolist(), inputs.step_out.tolist()
    guard, margin = inputs.guard_out.tolist(), inputs.margin_out.tolist()
    integral = inputs.integral_out.tolist()
    ends = np.hstack([np.broadcast_to(stage_w[-1], (count, n_w)), inputs.phi_out])
    predictions = []
    empty, no_states = np.zeros(0), np.zeros((0, model.n_q))
    for mode, k in zip(modes, position.tolist(), strict=True):
        code = status[k]
        completed = code == codes.STATUS_COMPLETED
        violation = None
        if code > codes.STATUS_BOUNDED:
            violation = _violation(system, mode, code, step[k], guard[k], margin[k], grid)
            if code == codes.STATUS_DIVERGED and warn:
                j = step[k]
                warn_diverged(mode, t0, j, float(grid[j]), margin[k], float(steps_h[j]))
        predictions.append(
            Prediction(
                mode,
                integral[k],
                violation,
                completed,
                empty,
                no_states,
                empty,
                ends[k] if completed else empty,
            )
        )
    return tuple(predictions)


def balanced_order(count: int, threads: int) -> np.ndarray:
    """The order in which ``count`` candidates run on ``threads`` threads: numba gives
    each thread one contiguous block of a parallel loop, and neighbouring candidates
    (modes numbered close together) often end alike, all feasible or all rejected at
    sample 0; every ``threads``-th candidate in one block gives each thread the same
    mix."""
    return np.concatenate([np.arange(start, count, threads) for start in range(threads)])


def _thread_count() -> int:
    import numba

    threads: int = numba.get_num_threads()
    return threads


def _violation(
    system: HybridSystem,
    mode: Mode,
    code: int,
    j: int,
    guard: int,
    margin: float,
    grid: FloatArray,
) -> GuardViolation:
    """What the kernel's status ``code`` (a rejection) at sample or step ``j`` means."""
    t = float(grid[j])
    where = f"prediction of {mode}, sample {j}"
    if code == codes.STATUS_GUARD:
        return GuardViolation(system.flow_guards[guard].name, margin, t, where)
    if code == codes.STATUS_SINGULAR:
        return GuardViolation(SINGULAR, margin, t, where)
    if code == codes.STATUS_NON_FINITE:
        return GuardViolation(NON_FINITE_COST, margin, t, where)
    return GuardViolation(DIVERGED, margin, t, f"prediction of {mode}, step {j}")


def compiled_guard_margins(
    system: HybridSystem,
) -> Callable[[FloatArray, float, Mode], FloatArray]:
    """Every flow guard's margin at ``(q, t, mode)``, in ``system.flow_guards``' order,
    from the glue's ``guard_margins`` (for a system whose backend report says numba); a
    guard that reads parameters reads them at ``t``.

    The function returned reuses one output array: copy what it returns to keep it.
    """
    plan = kernel_plan(system, system.cost.predicted(0.0, "frozen"))
    module = kernel_module(system, plan)
    constants, rows = plan.constants, system.model.n_constraints
    out = np.zeros(len(plan.guards))
    mask = np.zeros(rows)
    parameters = np.zeros(plan.parameter_count)
    reads_parameters = any(term.parameter_count for term in plan.guards)

    def margins(q: FloatArray, t: float, mode: Mode) -> FloatArray:
        mask[:] = 0.0
        mask[list(mode.rows)] = 1.0
        if reads_parameters:
            plan.parameters_at(t, parameters)
        module.guard_margins(np.ascontiguousarray(q, dtype=float), mask, parameters, constants, out)
        return out

    return margins


def _tracking(
    system: HybridSystem, q0: FloatArray, t0: float, times: FloatArray
) -> tuple[FloatArray, FloatArray]:
    r"""$\hat w(t)$ of eq. (7) and $v(t) = \dot w_d - K(\hat w - w_d)$ at ``times``,
    each ``(len(times), n_w)``."""
    reference, controller = system.reference, system.controller
    n_w = system.model.n_w
    desired = np.array([reference.value(float(t)) for t in times]).reshape(-1, n_w)
    rates = np.array([reference.rate(float(t)) for t in times]).reshape(-1, n_w)
    error0 = q0[:n_w] - desired[0]
    decays = [controller.error_transition(float(t) - t0) for t in times]
    errors = np.array([d * error0 if d.ndim == 0 else d @ error0 for d in decays])
    w_hat = np.ascontiguousarray(desired + errors.reshape(-1, n_w))
    return w_hat, np.ascontiguousarray(controller.tracking_velocity(w_hat, desired, rates))


def _parameters(plan: KernelPlan, times: FloatArray) -> FloatArray:
    """The expression terms' predicted parameters at ``times``, ``(len(times), n_p)``."""
    result = np.zeros((times.size, plan.parameter_count))
    for row, t in zip(result, times, strict=True):
        plan.parameters_at(float(t), row)
    return result


def kernels_of(system: HybridSystem) -> tuple[object, ...]:
    """What names ``system``'s kernel modules (two systems with the same answer share
    them): its model and the structures of its prediction's and its closed loop's
    plans."""
    frozen = kernel_plan(system, system.cost.predicted(0.0, "frozen"))
    return (system.model.key, frozen.structure, kernel_plan(system, system.cost).structure)


def kernels_cached(system: HybridSystem) -> bool:
    """Whether numba's on-disk cache holds every entry point
    [`warm_up`][hybridkit.kernels.prediction.warm_up] runs for ``system`` (so that
    loading them compiles nothing); nothing is compiled."""
    plan = kernel_plan(system, system.cost.predicted(0.0, "frozen"))
    module = kernel_module(system, plan)
    loop = kernel_module(system, kernel_plan(system, system.cost))
    entries = [module.predict_serial, loop.closed_loop_rate]
    if system.modes.count >= PARALLEL_FROM:
        entries.append(module.predict_parallel)
    if plan.guards:
        entries.append(module.guard_margins)
    switches = all(runner.is_cached() for runner in _switch_runners(system))
    return switches and all(numba_cache.is_cached(entry) for entry in entries)


def _switch_runners(system: HybridSystem) -> list[CompiledSwitchMargins]:
    """The compiled forms of ``system``'s switch guards that run on their own."""
    runners = (compiled_switch_margins(system.model, g) for g in system.graph.switch_guards())
    return [runner for runner in runners if runner is not None]


def warm_up(system: HybridSystem) -> None:
    """Load (and, on a cold cache, compile) ``system``'s kernels now, by running each
    entry point once on a dummy input, so that no later call waits for the compiler
    (for a system whose backend report says numba).

    The parallel prediction is left out for a system with fewer modes than
    [`PARALLEL_FROM`][hybridkit.kernels.prediction.PARALLEL_FROM]: no decision of it
    has that many candidates, so it never runs, and its compile is the costliest of
    the module's.
    """
    plan = kernel_plan(system, system.cost.predicted(0.0, "frozen"))
    module = kernel_module(system, plan)
    model = system.model
    n_w, n_q, rows = model.n_w, model.n_q, model.n_constraints
    stages = (np.zeros((3, n_w)), np.zeros((3, n_w)), np.zeros((3, plan.parameter_count)))
    index = np.zeros((2, 3), dtype=np.int64)
    masks = np.ones((1, 1, rows))
    with np.errstate(all="ignore"):
        entries = [module.predict_serial]
        if system.modes.count >= PARALLEL_FROM:
            entries.append(module.predict_parallel)
        for run in entries:
            inputs = CandidateInputs.allocated(
                plan, np.zeros(model.n_phi), stages, index, masks, np.full(1, 0.1), np.inf
            )
            run(*inputs)
        if plan.guards:  # what a run records per sample
            module.guard_margins(
                np.zeros(n_q),
                np.ones(rows),
                np.zeros(plan.parameter_count),
                plan.constants,
                np.zeros(len(plan.guards)),
            )
        for runner in _switch_runners(system):  # what every decision checks first
            runner.warm_up()
        # the closed loop runs the plan of the cost itself (not the prediction's frozen
        # one): the same module where the structures agree, else its own
        loop_plan = kernel_plan(system, system.cost)
        kernel_module(system, loop_plan).closed_loop_rate(
            np.zeros(n_q),
            np.ones(rows),
            np.zeros(n_w),
            np.zeros(loop_plan.parameter_count),
            loop_plan.constants,
            loop_plan.k_n,
            loop_plan.rcond,
            np.zeros(n_q),
            np.zeros(n_q),
            np.zeros(3),
        )
