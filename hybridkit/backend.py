"""Where each prediction of eq. (13) and each closed-loop evaluation runs: numpy or compiled.

The one place that acts on a system's backend:
[`hybridkit.HybridSystem.backend_report`][hybridkit.system.HybridSystem.backend_report]
resolves it (once per system, from every part's compiled form), and these functions run
the numpy reference ([`hybridkit.prediction`][hybridkit.prediction]) or the compiled
kernels ([`hybridkit.kernels`][hybridkit.kernels]) accordingly. The schedulers and the
running layer call them, never the kernels.

A command line that would otherwise wait for numba can
[`compile_in_background`][hybridkit.backend.compile_in_background]: while that compile
runs, [`runs_compiled`][hybridkit.backend.runs_compiled] answers False for every system
of this process, so everything runs on numpy; the first call after it has finished loads
the kernels, and from then on the run goes on compiled. The two paths take the same
decisions (tested), so such a run decides as a compiled one does; its states agree with
one to rounding, not bit for bit (where the switch falls depends on the machine).
"""

from __future__ import annotations

import math
import threading
import warnings
from collections.abc import Callable, Sequence

import numpy as np

from hybridkit.errors import KernelCompileWarning, ParameterError
from hybridkit.guards.base import FlowGuard, SwitchGuard
from hybridkit.kernels import numba_cache
from hybridkit.kernels import prediction as compiled_prediction
from hybridkit.kernels.background import CANCELLED, BackgroundCompilation
from hybridkit.kernels.closed_loop import CompiledClosedLoop
from hybridkit.kernels.flow import compiled_flow
from hybridkit.kernels.guard_margin import CompiledGuardMargin, compiled_guard_margin
from hybridkit.kernels.switch_margin import compiled_switch_margins
from hybridkit.kinematics.mode import ModeKinematics
from hybridkit.modes.space import Mode
from hybridkit.prediction.batch import predict_batch_numpy
from hybridkit.prediction.outcome import Prediction
from hybridkit.prediction.settings import PredictionSettings
from hybridkit.system import HybridSystem
from hybridkit.validation import FloatArray, user_stacklevel

__all__ = [
    "BackgroundCompilation",
    "CompiledClosedLoop",
    "closed_loop",
    "compile_in_background",
    "compiled_flow_margins",
    "flow_margins",
    "guard_margin",
    "predict",
    "predict_batch",
    "predict_serially",
    "runs_compiled",
    "switch_margin_batch",
    "warm_up",
]


def runs_compiled(system: HybridSystem) -> bool:
    """Whether ``system``'s predictions and closed loop run compiled.

    Raises:
        ParameterError: for ``backend = "numba"`` when the system cannot be compiled
            (the message names why, as
            [`backend_report`][hybridkit.system.HybridSystem.backend_report] does).
    """
    return _compiles(system) and not _compiling_elsewhere()


def _compiles(system: HybridSystem) -> bool:
    """Whether ``system``'s backend report says numba (a compile elsewhere aside)."""
    report = system.backend_report()
    if report.requested == "numba" and report.backend != "numba":
        raise ParameterError(f"backend = 'numba' cannot compile this system: {report.reason}")
    return report.backend == "numba"


_BACKGROUND: list[BackgroundCompilation] = []
_FAILED: list[str] = []
_SWITCH = threading.RLock()


def compile_in_background(systems: Sequence[HybridSystem]) -> BackgroundCompilation | None:
    """Compile the kernels of those of ``systems`` that run compiled and are neither in
    numba's cache nor being compiled by an earlier call, in another process
    ([`BackgroundCompilation`][hybridkit.kernels.background.BackgroundCompilation]),
    and run this process on numpy until that is done (see the module doc); None where
    there is nothing to compile (the caller then calls
    [`warm_up`][hybridkit.backend.warm_up], which loads them).

    Meant for a command line's first run: a robot's loop or a sweep calls ``warm_up``,
    so that every run of it is the same function of its inputs.

    A compile that fails in the other process is reported by one
    [`KernelCompileWarning`][hybridkit.errors.KernelCompileWarning], naming why, and this
    process stays on numpy. One that was cancelled is as if it had never begun: the
    next call that runs compiled compiles here.
    """
    with _SWITCH:
        pending = {compiled_prediction.kernels_of(s) for c in _BACKGROUND for s in c.systems}
        missing: dict[tuple[object, ...], HybridSystem] = {}
        for system in systems:
            if _compiles(system) and not _cached(system):
                kernels = compiled_prediction.kernels_of(system)
                if kernels not in pending:  # one compile per kernel module
                    missing.setdefault(kernels, system)
        if not missing:
            return None
        compilation = BackgroundCompilation(list(missing.values()), warm_up)
        _BACKGROUND.append(compilation)
    return compilation


def _cached(system: HybridSystem) -> bool:
    """Whether loading ``system``'s kernels would compile nothing."""
    if not compiled_prediction.kernels_cached(system):
        return False
    alone = (compiled_guard_margin(system.model, guard) for guard in system.stop_guards)
    if not all(numba_cache.is_cached(kernel.dispatcher()) for kernel in alone if kernel):
        return False
    flow = compiled_flow(system)  # the flow between switches, where it runs compiled
    return flow is None or flow.is_cached()


def _compiling_elsewhere() -> bool:
    """Whether this process waits for a background compile (or stays on numpy after one
    failed); the first call after one succeeded loads its kernels here."""
    if not _BACKGROUND:
        return bool(_FAILED)
    with _SWITCH:
        finished = []
        while _BACKGROUND and _BACKGROUND[0].done():
            finished.append(_BACKGROUND.pop(0))
        for compilation in finished:
            if compilation.error not in (None, CANCELLED):  # cancelled: as if never begun
                _FAILED.append(compilation.error)
                warnings.warn(
                    f"the kernels' background compile failed ({compilation.error}); this "
                    "process goes on with numpy",
                    KernelCompileWarning,
                    stacklevel=user_stacklevel(),
                )
        if _BACKGROUND or _FAILED:
            return True
        for compilation in finished:
            if compilation.error is None:
                for system in compilation.systems:  # from the cache now: no compile
                    warm_up(system)
    return False


def predict_batch(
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
    """Predict every mode of ``modes`` from ``(q0, t0)`` together
    ([`hybridkit.prediction.batch`][hybridkit.prediction.batch]).

    ``source`` is the mode in force before the switch; with it, a system whose
    transitions take time predicts each candidate through its transition. Without
    trajectories the compiled path runs where the system's backend report says numba.
    ``warn``: a diverged prediction warns
    ([`PredictionDivergedWarning`][hybridkit.errors.PredictionDivergedWarning]; False
    for predictions of hypothetical later intervals, as a planner's lookahead makes).

    Returns one [`Prediction`][hybridkit.prediction.outcome.Prediction] per mode, in
    order.

    Raises:
        ParameterError: with ``system.backend == "numba"`` when numba is missing or a part of the
            system has no compiled form (the message names it).
    """
    modes = tuple(modes)
    if not keep_trajectories and modes and runs_compiled(system):
        return compiled_prediction.compiled_predict_batch(
            system, q0, t0, modes, settings, bound, source, warn
        )
    return predict_batch_numpy(
        system, q0, t0, modes, settings, bound, keep_trajectories, source, warn
    )


def predict(
    system: HybridSystem,
    q0: FloatArray,
    t0: float,
    mode: Mode,
    settings: PredictionSettings,
    bound: float = math.inf,
    source: Mode | None = None,
) -> Prediction:
    """Predict ``mode`` alone from ``(q0, t0)``, keeping its trajectory
    ([`predict_batch`][hybridkit.backend.predict_batch])."""
    return predict_batch(
        system, q0, t0, (mode,), settings, bound, keep_trajectories=True, source=source
    )[0]


def closed_loop(system: HybridSystem) -> CompiledClosedLoop | None:
    """``system``'s compiled closed loop, or None where the numpy path runs."""
    return CompiledClosedLoop.of(system) if runs_compiled(system) else None


def warm_up(
    system: HybridSystem,
    announce: Callable[[], None] | None = None,
    after: float = 1.0,
    flow: bool = True,
) -> None:
    """Load (and, on a cold cache, compile) ``system``'s kernels now, so that no later
    call waits for the compiler; nothing where the numpy path runs. A robot run calls it
    before its clock starts, a command line before its progress bar.

    ``announce`` is called (from a timer thread) if loading has not finished after
    ``after`` seconds, which on this machine means numba is compiling: a command line
    says so ("compiling kernels for this robot, once") instead of letting a simulation's
    progress bar count the wait.

    ``flow`` False leaves out the flow a simulation integrates between switches
    ([`hybridkit.kernels.flow`][hybridkit.kernels.flow]): a robot's loop and a worker
    deciding ahead of it only predict."""
    if not runs_compiled(system):
        return
    timer = None
    if announce is not None:
        timer = threading.Timer(after, announce)
        timer.daemon = True
        timer.start()
    try:
        compiled_prediction.warm_up(system)
        for guard in system.stop_guards:  # the stop guards' kernels, each on its own
            compiled = compiled_guard_margin(system.model, guard)  # (a simulation's events)
            if compiled is not None:
                compiled.warm_up()
        simulated = compiled_flow(system) if flow else None  # the flow between switches
        if simulated is not None:
            simulated.warm_up()
    finally:
        if timer is not None:
            timer.cancel()


def predict_serially(serial: bool = True) -> None:
    """Keep this process's compiled predictions on one thread: a worker deciding beside
    a robot's control loop
    ([`AheadOfTimeScheduler`][hybridkit.scheduling.ahead.AheadOfTimeScheduler]) must
    leave the loop its core."""
    compiled_prediction.predict_serially(serial)


def flow_margins(system: HybridSystem) -> Callable[[ModeKinematics, float], FloatArray]:
    """A function of ``(kinematics, t)`` giving every flow guard's margin, in
    ``system.flow_guards``' order: compiled where ``system``'s backend report says
    numba (the glue's ``guard_margins``, equal to the numpy margins to rounding), each
    guard's numpy ``margin`` otherwise. What a run records per sample."""
    guards = system.flow_guards
    by_state = compiled_flow_margins(system)
    if by_state is not None:

        def margins(kinematics: ModeKinematics, t: float) -> FloatArray:
            return by_state(kinematics.q, t, kinematics.mode)

        return margins

    def numpy_margins(kinematics: ModeKinematics, t: float) -> FloatArray:
        return np.array([guard.margin(kinematics, t) for guard in guards], dtype=float)

    return numpy_margins


def compiled_flow_margins(
    system: HybridSystem,
) -> Callable[[FloatArray, float, Mode], FloatArray] | None:
    """Every flow guard's margin as a function of ``(q, t, mode)``, compiled (the glue's
    ``guard_margins``: what it reads is ``q`` and the mode's rows, no evaluation of eq.
    (2) in numpy), where ``system`` has flow guards and runs compiled; else None."""
    if not system.flow_guards or not runs_compiled(system):
        return None
    compiled = compiled_prediction.compiled_guard_margins(system)

    def margins(q: FloatArray, t: float, mode: Mode) -> FloatArray:
        return compiled(q, t, mode).copy()

    return margins


def guard_margin(
    system: HybridSystem, guard: FlowGuard
) -> Callable[[ModeKinematics, float], float]:
    """``guard``'s margin as a function of ``(kinematics, t)``: its kernel run on its own
    ([`CompiledGuardMargin`][hybridkit.kernels.guard_margin.CompiledGuardMargin]) where
    ``system`` runs compiled and the guard's compiled form allows it, its numpy
    ``margin`` otherwise. What a run evaluates for each stop guard at every sample and
    integration step.

    Only a guard that reads the collision bodies is compiled on its own (the polygon and
    segment clearances are where numpy costs milliseconds); the others' numpy forms are
    a few array operations, which a kernel call would not beat by its compile time."""
    compiled = _compiled_alone(system, guard) if runs_compiled(system) else None
    if compiled is None:
        return guard.margin

    def margin(kinematics: ModeKinematics, t: float) -> float:
        return compiled(kinematics.q, kinematics.det, kinematics.mode.rows, t)

    return margin


def switch_margin_batch(
    system: HybridSystem,
    guard: SwitchGuard,
    q: FloatArray,
    t: float,
    source: Mode,
    targets: tuple[Mode, ...],
) -> FloatArray:
    """``guard``'s margins of ``source -> target`` for every target at ``(q, t)``,
    ``(M,)``: its compiled form in one call
    ([`CompiledSwitchMargins`][hybridkit.kernels.switch_margin.CompiledSwitchMargins])
    where ``system`` runs compiled and the guard has one, its numpy ``margin_batch``
    otherwise. What every decision checks of its candidates first."""
    runner = compiled_switch_margins(system.model, guard) if runs_compiled(system) else None
    if runner is None:
        return guard.margin_batch(q, t, source, targets)
    return runner(q, source, targets)


def _compiled_alone(system: HybridSystem, guard: FlowGuard) -> CompiledGuardMargin | None:
    form = guard.compiled_form()
    if form is None or not form.needs_bodies:
        return None
    return compiled_guard_margin(system.model, guard)
