r"""Eq. (13) over (mode, head motion): the path's speed, and a step aside from it,
planned with the wheels.

The paper's outlook ends: "design the controller while planning the desired trajectory
of the robot's head". With the head's trajectory fixed, the wheels alone often cannot
take the body out of a moving obstacle's way; waiting, backing off or hurrying along the
same path can. At each switching instant $t_k$ this scheduler ranks every allowed pair of
a mode $\sigma$ and a path speed $r$ (a
[`RetimedReference`][hybridkit.control.reference.RetimedReference] of the path from
where its clock is, $s(t_k)$):

$$
J(\sigma, r, v) = \int_{t_k}^{t_k + T} V(\hat q)\,dt + \lambda\,\bigl(T - \Delta s(r)\bigr)
  + \mu \int_{t_k}^{t_k + T} |d(t)|\,dt,
\qquad \Delta s(r) = s(t_k + T) - s(t_k),
$$

each integral predicted as eq. (13)'s are (the same batch predictor, compiled where the
system is, pruned by the same switch and flow guards), $T$ the prediction horizon and
$\lambda$ the ``progress_weight`` [cost per second of the path's clock]: standing still
costs $\lambda T$, the nominal speed nothing, a faster one earns some back. Where a
robot allows, the head also steps aside: each speed is paired with each of
``PathSpeeds.lateral_rates`` $v$, the reference moving off the path along its normal
(its lateral distance $d(t)$, carried from one interval to the next, bounded by
``lateral_limit``), and $\mu$, the ``offset_weight``, prices the time spent off it. The
least $J$ wins (ties to the speed nearest nominal, then the lateral rate nearest none,
then the lower mode number); the decision
carries the chosen reference, which the hybrid loop follows over the interval
([`run_hybrid_loop`][hybridkit.running.hybrid_loop.run_hybrid_loop]). Once the path's
clock reaches its end the decision says ``complete`` and the run ends there.

The planner's own ``guards`` (a predicted obstacle clearance, say) cost more per sample
than the system's. Every pair is first predicted with the system's guards alone; then,
in order of $J$, each pair is predicted again with the planner's guards until one holds.
That one is the least $J$ that holds over all the guards (the guards reject, they never
change an integral), so the answer is the full search's; the modes whose pairs were not
needed are reported as ``bounded``, as branch and bound reports them (tested against
predicting every pair with every guard).

**Lookahead.** With ``lookahead`` $H > 1$ a first pair is judged by what it leaves the
next intervals: each of the ``beam`` cheapest first pairs that hold every guard is
followed by the least $J$ of $H - 1$ chained intervals (one horizon each, the beam's
cheapest carried on at every level), each interval predicted from the end state the
previous one's prediction returns (compiled, as the first:
[`Prediction.end_q`][hybridkit.prediction.outcome.Prediction]), in the mode and at the
point of the path's clock it left, its parameters as the decision predicted them at $t_k$
([`HybridSystem.predicted`][hybridkit.system.HybridSystem.predicted]). The first pair
of the least total wins; where no chain holds over every interval, the first pair of
least $J$ alone (the one-interval answer). With a beam as wide as the pairs this is the
least total over every chain (tested against enumerating them); with a beam of one it
is the one-interval choice. The chained intervals' divergences are not warned of.
It chains horizons, so it is meant for a horizon of one switching period (the
default).

With the single speed 1 the scheduler is
[`ExhaustiveScheduler`][hybridkit.scheduling.exhaustive.ExhaustiveScheduler] exactly (same
candidates, same integrals, same choices; tested), whatever the weight.
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from dataclasses import dataclass, replace
from typing import Protocol

import numpy as np

from hybridkit.backend import predict_batch
from hybridkit.control.reference import (
    Reference,
    RetimedReference,
    lateral_axes_checked,
    path_and_progress,
    path_offset,
)
from hybridkit.errors import ParameterError
from hybridkit.guards.base import FlowGuard, GuardViolation
from hybridkit.modes.space import Mode, modes_within_changes
from hybridkit.prediction.outcome import Prediction
from hybridkit.prediction.settings import PredictionSettings
from hybridkit.scheduling.decision import (
    Decision,
    DecisionContext,
    least_cost_decision,
    switch_margins,
    switch_violations,
)
from hybridkit.system import HybridSystem
from hybridkit.validation import FloatArray

DEFAULT_SPEEDS = (-1.0, 0.0, 0.5, 1.0, 2.0, 3.0)
"""Path speeds a planner chooses among by default: backing off, waiting, slower, nominal
and faster."""

END_TOLERANCE = 1e-9
"""How close [s of the path's clock] to its end the path counts as complete."""


@dataclass(frozen=True)
class PathSpeeds:
    """The head motions a planner may choose for an interval: speeds along one path
    and, where a robot allows, rates of stepping aside from it.

    Args:
        speeds: The path's clock rates to choose among (1 = nominal, 0 waits, negative
            backs along the path); distinct and finite.
        path_start: Where the path starts [s of its clock]: a backing head stops there.
        path_end: Where it ends [s of its clock]: a hurrying head stops there, and the
            run is complete once it is reached; infinite, no end.
        lateral_rates: How fast the reference moves off the path along its normal over
            an interval [units of ``w`` per s; positive to the path's left]: every speed
            is paired with every rate. The default ``(0,)`` keeps to the path.
        lateral_limit: How far off the path the reference may go [units of ``w``]; > 0.
        lateral_axes: The two entries of ``w`` the offset is in (the head's ``x``, ``y``).

    Raises:
        ParameterError: for no speed or lateral rate, a repeated or non-finite one, an
            end before the start, a ``lateral_limit`` that is not > 0, or
            ``lateral_axes`` that are not two distinct entries.
    """

    speeds: tuple[float, ...] = DEFAULT_SPEEDS
    path_start: float = 0.0
    path_end: float = math.inf
    lateral_rates: tuple[float, ...] = (0.0,)
    lateral_limit: float = math.inf
    lateral_axes: tuple[int, int] = (0, 1)

    def __post_init__(self) -> None:
        # ties go to the speed nearest nominal, then the lateral rate nearest none: the
        # search meets them first
        speeds = _distinct_numbers("speeds", "path speed", self.speeds)
        object.__setattr__(self, "speeds", tuple(sorted(speeds, key=lambda s: (abs(s - 1.0), s))))
        rates = _distinct_numbers("lateral_rates", "lateral rate", self.lateral_rates)
        object.__setattr__(self, "lateral_rates", tuple(sorted(rates, key=lambda v: (abs(v), v))))
        if not (self.path_end > self.path_start and math.isfinite(self.path_start)):
            raise ParameterError(
                f"path_end = {self.path_end!r} s, path_start = {self.path_start!r} s: "
                "expected a finite start before the end"
            )
        limit = self.lateral_limit
        if isinstance(limit, bool) or not isinstance(limit, (int, float)) or not limit > 0.0:
            raise ParameterError(f"lateral_limit = {limit!r}, expected a number > 0")
        object.__setattr__(self, "lateral_axes", lateral_axes_checked(self.lateral_axes))

    @property
    def motions(self) -> tuple[tuple[float, float], ...]:
        """Every ``(speed, lateral rate)`` pair, in the order ties are broken."""
        return tuple((speed, rate) for speed in self.speeds for rate in self.lateral_rates)

    def at_end(self, progress: float) -> bool:
        """Whether the path's clock ``progress`` [s] has reached the end."""
        return progress >= self.path_end - END_TOLERANCE

    def retimed(
        self,
        path: Reference,
        t: float,
        progress: float,
        speed: float,
        offset: tuple[float, float] = (0.0, 0.0),
        lateral_rate: float = 0.0,
    ) -> RetimedReference:
        """``path`` from ``progress`` on at ``speed``, starting at ``t``, held inside
        the path's start and end, ``offset`` off it and moving off at ``lateral_rate``."""
        return RetimedReference(
            path, t, progress, speed, self.path_start, self.path_end,
            offset, lateral_rate, self.lateral_limit, self.lateral_axes,
        )  # fmt: skip

    def replayed(
        self, path: Reference, decisions: Sequence[PlannedMotion]
    ) -> tuple[RetimedReference, ...]:
        """The reference each decision's interval followed, from what the run recorded
        (its instant, ``path_speed`` and ``lateral_rate``): the path's clock and offset
        where the interval before left them, as the planner had them."""
        references: list[RetimedReference] = []
        progress, offset = 0.0, (0.0, 0.0)
        for decision in decisions:
            t = float(decision.time)
            if references:
                progress, offset = references[-1].progress(t), references[-1].offset_at(t)
            references.append(
                self.retimed(path, t, progress, decision.path_speed, offset, decision.lateral_rate)
            )
        return tuple(references)

    def in_force(
        self, path: Reference, decisions: Sequence[PlannedMotion], times: FloatArray
    ) -> list[RetimedReference]:
        """The [`replayed`][hybridkit.scheduling.planned.PathSpeeds.replayed] reference
        in force at each of ``times`` (from the first decision on): that of the interval
        the time is in."""
        references = self.replayed(path, decisions)
        instants = np.array([float(d.time) for d in decisions])
        which = np.clip(np.searchsorted(instants, np.asarray(times) + 1e-12, "right") - 1, 0, None)
        return [references[k] for k in which]

    def desired(
        self, path: Reference, decisions: Sequence[PlannedMotion], times: FloatArray
    ) -> FloatArray:
        """``w_d`` the run followed at each of ``times``: the reference
        [`in_force`][hybridkit.scheduling.planned.PathSpeeds.in_force] there."""
        forces = self.in_force(path, decisions, times)
        rows = [reference.value(float(t)) for reference, t in zip(forces, times, strict=True)]
        return np.array(rows, dtype=float).reshape(len(rows), -1)


class PlannedMotion(Protocol):
    """What a run records of a decision's head motion
    ([`Decision`][hybridkit.scheduling.decision.Decision] or its
    [`DecisionRecord`][hybridkit.records.decision_record.DecisionRecord])."""

    @property
    def time(self) -> float: ...

    @property
    def path_speed(self) -> float: ...

    @property
    def lateral_rate(self) -> float: ...


def _distinct_numbers(name: str, what: str, values: tuple[float, ...]) -> tuple[float, ...]:
    numbers = tuple(values)
    if not numbers:
        raise ParameterError(f"{name} is empty: expected at least one {what}")
    for number in numbers:
        if isinstance(number, bool) or not isinstance(number, (int, float)):
            raise ParameterError(f"{what} {number!r} is not a number")
        if not math.isfinite(number):
            raise ParameterError(f"{what} {number!r} is not finite")
    if len(set(numbers)) != len(numbers):
        raise ParameterError(f"{name} = {list(numbers)} repeats a {what.split()[-1]}")
    return tuple(float(n) for n in numbers)


@dataclass(frozen=True)
class PlannedScheduler:
    """Eq. (13) over (mode, path speed) pairs (see the module docstring).

    Args:
        settings: Horizon, step and parameter-prediction policy.
        speeds: The head motions to choose among, and where the path starts and ends.
        progress_weight: $\\lambda$, what a second of the path's clock not gained over
            the horizon costs (in the units of $\\int V\\,dt$ per second); >= 0.
        keep_current: When no pair is feasible over the whole horizon, take the pair
            whose predicted violation comes last (the one that delays it most; a
            ``fallback`` decision), or where every violation is at ``t_k`` itself keep
            the current mode at the nominal speed while its own guards hold (True); or
            raise [`NoFeasibleModeError`][hybridkit.errors.NoFeasibleModeError] (False).
        guards: Flow guards the planner checks along its predictions after the
            system's own (a predicted obstacle clearance,
            [`ObstacleClearanceGuard`][hybridkit.guards.obstacle_clearance.ObstacleClearanceGuard]):
            a pair whose predicted flow violates one is rejected, by its name.
        lookahead: $H$, how many intervals of one horizon each a first pair is judged
            over (1: the pair's own interval; see "Lookahead" in the module docstring).
        beam: With ``lookahead`` > 1, how many of the cheapest pairs that hold are
            carried to the next interval, at every level.
        offset_weight: $\\mu$, what being off the path costs over the horizon, per unit
            of lateral distance and second ($\\mu \\int |d|\\,dt$, the integral in closed
            form); >= 0. Only a planner with ``speeds.lateral_rates`` leaves the path.
        changes: A local planner: only the modes within this many lifted or grounded
            rows of the mode in force are paired with the motions (the mode itself
            included; at every interval of a lookahead, of that interval's mode), as
            [`LocalSearchScheduler`][hybridkit.scheduling.local.LocalSearchScheduler]
            searches for long robots; None pairs every allowed successor (the exact
            search over pairs).

    Raises:
        ParameterError: for a negative or non-finite ``progress_weight`` or
            ``offset_weight``, or a ``lookahead`` or ``beam`` that is no integer >= 1.
    """

    settings: PredictionSettings
    speeds: PathSpeeds = PathSpeeds()
    progress_weight: float = 1.0
    keep_current: bool = True
    guards: tuple[FlowGuard, ...] = ()
    lookahead: int = 1
    beam: int = 3
    offset_weight: float = 0.0
    changes: int | None = None

    def __post_init__(self) -> None:
        for name in ("progress_weight", "offset_weight"):
            weight = getattr(self, name)
            if isinstance(weight, bool) or not isinstance(weight, (int, float)):
                raise ParameterError(f"{name} = {weight!r}, expected a number >= 0")
            if not (math.isfinite(weight) and weight >= 0.0):
                raise ParameterError(f"{name} = {weight!r}, expected a finite number >= 0")
        for name in ("lookahead", "beam", "changes"):
            value = getattr(self, name)
            if name == "changes" and value is None:
                continue
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise ParameterError(f"{name} = {value!r}, expected an integer >= 1")
        object.__setattr__(self, "guards", tuple(self.guards))

    def planning_system(self, system: HybridSystem) -> HybridSystem:
        """``system`` as the planner predicts it: with its ``guards`` after the
        system's own flow guards (what to warm up before a run)."""
        return system.with_flow_guards(self.guards)

    def decide(
        self, system: HybridSystem, context: DecisionContext, rng: np.random.Generator
    ) -> Decision:
        """The feasible (mode, speed) pair of least ``J`` (see the module docstring)."""
        started = time.perf_counter()
        current, t = context.current, context.t
        path, progress = path_and_progress(system.reference, t)
        offset = path_offset(system.reference, t)
        if self.speeds.at_end(progress):
            at_end = self.speeds.retimed(path, t, progress, 0.0, offset)
            return Decision(
                t, current, current, (), elapsed_s=time.perf_counter() - started,
                reference=at_end, path_speed=0.0, complete=True,
            )  # fmt: skip
        plans = self._plans(path, t, progress, offset)
        candidates = self._candidates(system, current)
        rejections: dict[Mode, GuardViolation] = switch_violations(system, context, candidates)
        allowed = [candidate for candidate in candidates if candidate not in rejections]
        failures = _Failures(t)
        screened = self._screen(system, context, allowed, plans, failures) if allowed else []
        planning = self.planning_system(system) if self.guards else system
        if self.lookahead > 1:
            held, checked = self._verified(planning, context, screened, self.beam, failures)
            costs, chosen = self._looked_ahead(system, planning, context, path, held)
        elif self.guards:  # in order of J: the first that holds is the least J that does
            held, checked = self._verified(planning, context, screened, 1, failures)
            costs = {mode: total for total, mode, _, _ in held}
            chosen = {mode: plan for _, mode, plan, _ in held}
        else:  # every pair is checked: each mode's cheapest pair
            costs, chosen, checked = {}, {}, len(screened)
            for total, _, _, mode, plan, _ in screened:
                if mode not in costs:
                    costs[mode], chosen[mode] = total, plan
        if not costs and self.guards and allowed:
            # no pair holds: each pair's first violation over every guard, as the full
            # search finds it (a planner's guard may fail before the system's own)
            failures = _Failures(t)
            for plan in plans:
                for prediction in self._predict(planning, context, allowed, plan):
                    failures.add(prediction.mode, prediction.violation, plan)
        unchecked = {entry[3] for entry in screened[checked:]} - set(costs)
        bounded = tuple(sorted(unchecked, key=lambda m: m.number))
        rejections.update(
            {m: v for m, v in failures.first.items() if m not in costs and m not in unchecked}
        )
        if not costs and failures.latest is not None and self.keep_current:
            # no pair holds over the horizon: the one whose violation comes last
            _, mode, plan = failures.latest
            return Decision(
                t, current, mode, candidates, {}, rejections, float("nan"),
                time.perf_counter() - started, True, switch_margins(system, context, mode),
                reference=plan.reference, path_speed=plan.speed, lateral_rate=plan.lateral_rate,
            )  # fmt: skip
        decision = least_cost_decision(
            system, context, candidates, costs, rejections, started, bounded, self.keep_current
        )
        if decision.chosen in chosen and not decision.fallback:
            plan = chosen[decision.chosen]
        else:  # kept for want of a feasible pair: on along the path as given
            plan = Plan(1.0, self.speeds.retimed(path, t, progress, 1.0, offset))
        return replace(
            decision,
            elapsed_s=time.perf_counter() - started,
            reference=plan.reference,
            path_speed=plan.speed,
            lateral_rate=plan.lateral_rate,
        )

    def _candidates(self, system: HybridSystem, current: Mode) -> tuple[Mode, ...]:
        """The modes paired with the motions: every allowed successor of ``current``, or
        with ``changes`` those within that many rows of it (in order of number)."""
        graph = system.graph
        if self.changes is None:
            return graph.successors(current)
        near = modes_within_changes(system.modes, current, self.changes)
        chosen = {m.number: m for m in near if m == current or graph.allows(current, m)}
        return tuple(chosen[number] for number in sorted(chosen))

    def _plans(
        self, path: Reference, t: float, progress: float, offset: tuple[float, float]
    ) -> list[Plan]:
        """Every head motion of an interval from ``t``, in the order ties are broken."""
        return [
            Plan(speed, self.speeds.retimed(path, t, progress, speed, offset, rate), rate)
            for speed, rate in self.speeds.motions
        ]

    def _predict(
        self,
        system: HybridSystem,
        context: DecisionContext,
        modes: list[Mode],
        plan: Plan,
        warn: bool = True,
    ) -> tuple[Prediction, ...]:
        """The predictions of ``modes`` with ``system`` following ``plan``."""
        return predict_batch(
            system.with_reference(plan.reference), context.q, context.t, modes, self.settings,
            source=context.current, warn=warn,
        )  # fmt: skip

    def _verified(
        self,
        planning: HybridSystem,
        context: DecisionContext,
        screened: list[_Screened],
        wanted: int,
        failures: _Failures,
        warn: bool = True,
    ) -> tuple[list[_Held], int]:
        """The first ``wanted`` screened pairs (in order of J) that hold the planner's
        guards too, each with its prediction over every guard, and how many were
        checked; the violations into ``failures``."""
        held: list[_Held] = []
        checked = 0
        for total, _, _, mode, plan, prediction in screened:
            if len(held) == wanted:
                break
            checked += 1
            if self.guards:
                (prediction,) = self._predict(planning, context, [mode], plan, warn)
                if not prediction.feasible:
                    failures.add(mode, prediction.violation, plan)
                    continue
            held.append((total, mode, plan, prediction))
        return held, checked

    def _looked_ahead(
        self,
        system: HybridSystem,
        planning: HybridSystem,
        context: DecisionContext,
        path: Reference,
        held: list[_Held],
    ) -> tuple[dict[Mode, float], dict[Mode, Plan]]:
        """Each first pair of the beam ``held`` judged over ``lookahead`` intervals: its
        J plus the least J of the chained pairs after it (per mode, the cheapest). Where
        no chain holds over every interval, the first pair alone (the one-interval
        answer)."""
        policy = self.settings.policy
        later = _Later(
            path, system.predicted(context.t, policy), planning.predicted(context.t, policy)
        )
        t_next = context.t + self.settings.horizon
        costs: dict[Mode, float] = {}
        chosen: dict[Mode, Plan] = {}
        for total, mode, plan, prediction in held:
            rest = self._cost_to_go(
                later, prediction.end_q, t_next, mode, context.current, plan, self.lookahead - 1
            )
            if total + rest < costs.get(mode, math.inf):
                costs[mode], chosen[mode] = total + rest, plan
        if not costs and held:
            total, mode, plan, _ = held[0]
            costs[mode], chosen[mode] = total, plan
        return costs, chosen

    def _cost_to_go(
        self,
        later: _Later,
        q: FloatArray,
        t: float,
        current: Mode,
        previous: Mode,
        before: Plan,
        depth: int,
    ) -> float:
        """The least J over ``depth`` chained intervals from ``(q, t)`` in ``current``,
        the path's clock where ``before`` left it (0 once at the path's end; infinite
        where no chain holds)."""
        progress = before.reference.progress(t)
        if self.speeds.at_end(progress):
            return 0.0
        plans = self._plans(later.path, t, progress, before.reference.offset_at(t))
        context = DecisionContext(q, t, current, previous)
        candidates = self._candidates(later.system, current)
        rejections = switch_violations(later.system, context, candidates)
        allowed = [candidate for candidate in candidates if candidate not in rejections]
        if not allowed:
            return math.inf
        failures = _Failures(t)  # a later interval's violations are not the decision's
        # a later interval's divergence is a hypothetical's: it is not ranked, silently
        screened = self._screen(later.system, context, allowed, plans, failures, False)
        wanted = self.beam if depth > 1 else 1
        held, _ = self._verified(later.planning, context, screened, wanted, failures, False)
        best = math.inf
        for total, mode, plan, prediction in held:
            rest = 0.0
            if depth > 1:
                t_next = t + self.settings.horizon
                rest = self._cost_to_go(
                    later, prediction.end_q, t_next, mode, current, plan, depth - 1
                )
            best = min(best, total + rest)
        return best

    def _screen(
        self,
        system: HybridSystem,
        context: DecisionContext,
        allowed: list[Mode],
        plans: list[Plan],
        failures: _Failures,
        warn: bool = True,
    ) -> list[_Screened]:
        """Every pair that holds the system's own guards, as ``(J, mode number, speed
        order, mode, plan, prediction)`` sorted (ties to the lower mode, then the speed
        nearest nominal); the others' violations into ``failures``."""
        t, horizon = context.t, self.settings.horizon
        screened = []
        for order, plan in enumerate(plans):
            reference = plan.reference
            shortfall = horizon - (reference.progress(t + horizon) - reference.progress(t))
            priced = self.progress_weight * shortfall
            if self.offset_weight:
                off = reference.lateral_distance_integral(t, t + horizon)
                priced += self.offset_weight * off
            for prediction in self._predict(system, context, allowed, plan, warn):
                if prediction.feasible:
                    total = prediction.integral + priced
                    mode = prediction.mode
                    screened.append((total, mode.number, order, mode, plan, prediction))
                else:
                    failures.add(prediction.mode, prediction.violation, plan)
        screened.sort(key=lambda entry: entry[:3])
        return screened


_Screened = tuple[float, int, int, Mode, "Plan", Prediction]
"""A pair that held the system's guards: ``(J, mode number, speed order, mode, plan,
prediction)``."""

_Held = tuple[float, Mode, "Plan", Prediction]
"""A pair that held every guard: ``(J, mode, plan, prediction)``."""


@dataclass(frozen=True)
class _Later:
    """What the intervals after the first are predicted with: the path, and the system
    and planning system with their parameters as predicted at the decision."""

    path: Reference
    system: HybridSystem
    planning: HybridSystem


class _Failures:
    """The pairs that failed at ``t_k``: each mode's first violation, and the pair whose
    violation came last (after ``t_k``; ties to the earlier pair)."""

    def __init__(self, t: float) -> None:
        self.t = t
        self.first: dict[Mode, GuardViolation] = {}
        self.latest: tuple[float, Mode, Plan] | None = None

    def add(self, mode: Mode, violation: GuardViolation | None, plan: Plan) -> None:
        if violation is None:
            return
        self.first.setdefault(mode, violation)
        if violation.time > self.t and (self.latest is None or violation.time > self.latest[0]):
            self.latest = (violation.time, mode, plan)


@dataclass(frozen=True)
class Plan:
    """One head motion of a decision: its path speed, the reference it makes, and its
    lateral rate off the path."""

    speed: float
    reference: RetimedReference
    lateral_rate: float = 0.0
