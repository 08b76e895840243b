"""From a scenario to a run: the robot, eq. (9), the guards (10)-(12) and the schedulers.

[`build_experiment`][hybridkit_snake.experiment.build_experiment] assembles the
[`hybridkit.HybridSystem`][hybridkit.system.HybridSystem] a scenario describes from
hybridkit's public parts; [`run_experiment`][hybridkit_snake.experiment.run_experiment]
checks the start and simulates it. Both are pure functions of the scenario (and its
seed), so runs can be farmed out.
"""

from __future__ import annotations

import functools
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from hybridkit import (
    Channel,
    CommonSupportGuard,
    CompilationCache,
    CompiledGuardMargin,
    Cost,
    DeterminantGuard,
    Disc,
    ExhaustiveScheduler,
    FixedScheduler,
    FixedTransition,
    FloatArray,
    FlowGuard,
    HybridSystem,
    InstantTransition,
    JointLimitBarrierCost,
    JointLimitGuard,
    LazyModeGraph,
    LinearReference,
    LocalSearchScheduler,
    Mode,
    ModeGraph,
    ModeScheduler,
    ObstacleClearanceGuard,
    ParameterSource,
    PathSpeeds,
    PlannedScheduler,
    PredictionSettings,
    PrunedExactScheduler,
    PseudoInverseController,
    RandomScheduler,
    RobotScene,
    SelfCollisionGuard,
    SimulationResult,
    SimulationSettings,
    SumCost,
    SupportPolygonGuard,
    SwitchGraph,
    TransitionModel,
    compiled_guard_margin,
    runs_compiled,
    simulate,
)
from hybridkit.errors import ConfigurationError
from hybridkit_snake.cost import paper_cost, surface_cost
from hybridkit_snake.obstacle import Clearance, MovingObstacle, collision_guard
from hybridkit_snake.robot import SnakeRobot, default_joint_limit
from hybridkit_snake.scenario import Scenario, Strategy
from hybridkit_snake.transitions import PitchServoTransition


class ObstacleCentre:
    """The obstacle's centre at a sample's instant, read once for all its coordinates: a
    measured obstacle may move between two reads (its stream updates it from another
    thread), and a sample's ``x_ob`` and ``y_ob`` must be one measurement's."""

    def __init__(self, obstacle: MovingObstacle) -> None:
        self.obstacle = obstacle
        self._last: tuple[float, FloatArray] | None = None

    def __call__(self, t: float) -> FloatArray:
        last = self._last
        if last is None or last[0] != t:
            last = (t, np.array(self.obstacle.center(t), dtype=float))
            self._last = last
        return last[1]


@dataclass(frozen=True)
class ObstacleCoordinate:
    """Channel: one coordinate of the obstacle centre [m] (of one read per sample)."""

    centre: ObstacleCentre
    axis: int

    def __call__(self, q: FloatArray, t: float) -> float:
        return float(self.centre(t)[self.axis])


class GuardChannel:
    """Channel: a guard's margin [m] at ``(q, t)``, through the guard's kernel
    ([`hybridkit.CompiledGuardMargin`][hybridkit.kernels.guard_margin.CompiledGuardMargin])
    while ``system`` runs compiled (asked at each sample, as a background compile
    switches a run to compiled), else ``numpy(q, t)``: a snake's self-clearance channels
    and its obstacle clearance."""

    def __init__(
        self, guard: FlowGuard, numpy: Channel, system: HybridSystem | None = None
    ) -> None:
        self.guard, self.numpy, self.system = guard, numpy, system
        self._compiled: CompiledGuardMargin | None = None

    def compiled_margin(self) -> CompiledGuardMargin | None:
        """The guard's kernel while the system runs compiled, else None (numpy)."""
        if self.system is None or not runs_compiled(self.system):
            return None
        if self._compiled is None:
            self._compiled = compiled_guard_margin(self.system.model, self.guard)
        return self._compiled

    def __call__(self, q: FloatArray, t: float) -> float:
        compiled = self.compiled_margin()
        if compiled is not None:
            return compiled(q, t=t)
        return self.numpy(q, t)


def _least_pair_clearance(guard: SelfCollisionGuard, q: FloatArray, t: float) -> float:
    return float(guard.clearances(q).min())


def pair_clearance(system: HybridSystem | None, guard: SelfCollisionGuard) -> GuardChannel:
    """The channel of ``guard``'s pairs, compiled while ``system`` runs compiled."""
    return GuardChannel(guard, functools.partial(_least_pair_clearance, guard), system)


@dataclass(frozen=True)
class Experiment:
    """Everything a scenario builds.

    Attributes:
        scenario: The validated scenario.
        robot: The snake model.
        obstacle: The moving obstacle.
        system: Eq. (5) control with the eq. (9) cost (or its surface form, plus the
            joint-range barrier) and the linear reference; the complete mode graph with
            the eq. (10) switch guard (stored in networkx up to ``STORED_GRAPH_MODES``
            modes, lazy beyond); flow guards (12), (11), then the joint limits and
            self-collision when the scenario has them; stop guards for a collision, a
            near-singular configuration, a joint at its limit and two links touching.
        q0: The initial configuration.
        initial_mode: The mode in force at the start.
        plant_transitions: How the simulated wheels follow a commanded mode
            (``[plant] transition``).
    """

    scenario: Scenario
    robot: SnakeRobot
    obstacle: MovingObstacle
    system: HybridSystem
    q0: FloatArray
    initial_mode: Mode
    plant_transitions: TransitionModel

    @property
    def clearance(self) -> Clearance:
        """Distance measures between this robot and this obstacle."""
        return Clearance(self.robot, self.obstacle)

    def channels(self) -> dict[str, Channel]:
        """What every run records beside the state: the obstacle's distances and centre
        (as measured, on a robot with a live obstacle) and the self-clearance."""
        clearance = self.clearance
        centre = ObstacleCentre(self.obstacle)
        return {
            "d_min": clearance.center_distance,
            "clearance": GuardChannel(
                collision_guard(self.robot, self.obstacle), clearance.clearance, self.system
            ),
            "self_clearance": pair_clearance(self.system, self.robot.link_pair_guard()),
            "wheel_clearance": pair_clearance(self.system, self.robot.wheel_pair_guard()),
            "x_ob": ObstacleCoordinate(centre, 0),
            "y_ob": ObstacleCoordinate(centre, 1),
        }

    def scene(self) -> RobotScene:
        """What Foxglove's 3D panel draws of a run: the head's frame, every link and
        wheel (green while grounded, grey while lifted) and the obstacle at its recorded
        centre (the ``x_ob``, ``y_ob`` channels)."""
        return RobotScene(
            self.robot.model,
            self.robot.modes,
            base_frame="head",
            discs=(Disc("obstacle", "x_ob", "y_ob", self.obstacle.radius),),
        )

    def scheduler(self, strategy: Strategy | None = None) -> ModeScheduler:
        """The scheduler of ``strategy`` (the scenario's if None)."""
        chosen = strategy or self.scenario.simulation.strategy
        if chosen == "fixed":
            return FixedScheduler(self.robot.modes.mode(self.scenario.simulation.fixed_mode))
        if chosen == "random":
            return RandomScheduler()
        controller = self.scenario.controller
        # eq. (13) over [t_k, t_k + horizon] (the switching period unless set), but never
        # past the end of the run
        horizon = min(
            controller.horizon or controller.switch_period, self.scenario.simulation.duration
        )
        step = min(controller.prediction_step, horizon)
        settings = PredictionSettings(horizon, step, controller.prediction)
        keep = controller.infeasible == "keep"
        if chosen == "planned":
            return self.planner(keep)
        if controller.search == "exhaustive":
            return ExhaustiveScheduler(settings, keep_current=keep)
        if controller.search == "pruned":  # eq. (9) is >= 0: branch and bound is exact
            return PrunedExactScheduler(settings, cost_is_nonnegative=True, keep_current=keep)
        return LocalSearchScheduler(
            settings,
            changes=controller.local_changes,
            random_candidates=controller.local_random,
            cost_is_nonnegative=True,
            keep_current=keep,
            descents=controller.local_descents,
        )

    def planner(self, keep_current: bool = True) -> PlannedScheduler:
        """The ``planned`` strategy's scheduler: the ``[planner]`` speeds along the
        ``[desired]`` path (from its start to where ``simulation.duration`` takes it),
        each pair predicted over ``[planner] horizon`` and kept clear of the predicted
        obstacle by ``[planner] safety``, judged over ``[planner] lookahead``
        intervals; the geometric joint limit and the
        self-collision of the robot criterion are checked along the predictions too,
        where the scenario's own guards do not."""
        scenario = self.scenario
        planner, controller = scenario.planner, scenario.controller
        horizon = planner.horizon or controller.horizon or controller.switch_period
        settings = PredictionSettings(
            horizon, min(controller.prediction_step, horizon), controller.prediction
        )
        speeds = self.path_speeds()
        guards: list[FlowGuard] = [
            ObstacleClearanceGuard(
                self.robot.model, self.obstacle.motion, self.obstacle.radius, planner.safety
            )
        ]
        if scenario.robot.joint_limit is None:
            limit = default_joint_limit(scenario.robot.geometry)
            guards.append(JointLimitGuard(self.robot.model, limit, name=PLANNER_JOINT_LIMIT))
        if not scenario.robot.self_collision:
            guards.append(SelfCollisionGuard(self.robot.model, name=PLANNER_SELF_COLLISION))
        return PlannedScheduler(
            settings,
            speeds,
            planner.progress_weight,
            keep_current,
            tuple(guards),
            planner.lookahead,
            planner.beam,
            planner.offset_weight,
            changes=planner.changes,
        )

    def path_speeds(self) -> PathSpeeds:
        """The head motions of ``[planner]``: its speeds along the ``[desired]`` path
        from its start to where ``simulation.duration`` takes it, and its lateral rates
        off it (in the head's ``x``, ``y``) up to ``lateral_limit``."""
        scenario = self.scenario
        planner = scenario.planner
        return PathSpeeds(
            planner.speeds, 0.0, scenario.simulation.duration, planner.lateral_rates,
            planner.lateral_limit, (0, 1),
        )  # fmt: skip

    def determinants(self, numbers: Sequence[int] | None = None) -> dict[int, float]:
        """``det(A~^T A~)`` at the start of the modes ``numbers`` (every mode if None)."""
        modes = self.robot.modes
        chosen = list(modes) if numbers is None else [modes.mode(n) for n in numbers]
        return {mode.number: self.robot.determinant(self.q0, mode) for mode in chosen}

    def check_start(self, strategy: Strategy | None = None) -> None:
        """Refuse a start that is singular in the mode(s) the run starts in.

        Singular means ``det(A~^T A~) <= simulation.singular_det``: the initial mode, and
        for the fixed strategy the fixed mode.

        Raises:
            ConfigurationError: naming ``initial.joints``, with every mode's determinant.
        """
        threshold = self.scenario.simulation.singular_det
        chosen = strategy or self.scenario.simulation.strategy
        first = [self.initial_mode.number]
        if chosen == "fixed":
            first.append(self.scenario.simulation.fixed_mode)
        determinants = self.determinants(first)
        bad = [m for m in first if not determinants[m] > threshold]
        if bad:
            if self.robot.modes.count <= LISTED_DETERMINANTS:
                determinants = self.determinants()
            listing = ", ".join(f"{m}: {d:.3g}" for m, d in determinants.items())
            raise ConfigurationError(
                "initial.joints",
                f"the start is singular: det(A~^T A~) = {determinants[bad[0]]:.3g} <= "
                f"simulation.singular_det = {threshold:g} in mode {bad[0]}, which the run starts "
                f"in; det(A~^T A~) by mode: {listing}",
            )


PLANNER_JOINT_LIMIT = "joint limits of the robot criterion (planned)"
"""The planner's joint-limit guard, where the scenario has none of its own."""

PLANNER_SELF_COLLISION = "self-collision of the robot criterion (planned)"
"""The planner's self-collision guard, where the scenario has none of its own."""

STORED_GRAPH_MODES = 1000
"""Mode graphs up to this many modes are stored (networkx); larger ones are lazy."""

LISTED_DETERMINANTS = 64
"""A refused start lists every mode's determinant up to this many modes."""


def plant_transitions(scenario: Scenario) -> TransitionModel:
    """The ``[plant] transition`` of ``scenario`` as a transition model."""
    kind = scenario.plant.transition
    if kind == "instant":
        return InstantTransition()
    if kind == "pitch_servo":
        hardware = scenario.hardware_or_default
        return PitchServoTransition(hardware.K_P, hardware.K_I)
    return FixedTransition(float(kind))


def motion_guards(robot: SnakeRobot, scenario: Scenario, stop: bool) -> tuple[FlowGuard, ...]:
    """The joint-limit and self-collision guards ``scenario`` asks for, named for flow
    guards (checked along predictions) or for stop guards (ending a run)."""
    guards: list[FlowGuard] = []
    limit = scenario.robot.joint_limit
    if limit is not None:
        name = "joint limit reached" if stop else "joint limits (|phi_i| <= joint_limit)"
        guards.append(JointLimitGuard(robot.model, limit, name=name))
    if scenario.robot.self_collision:
        name = "self-collision (two links touch)" if stop else "self-collision (links apart)"
        guards.append(SelfCollisionGuard(robot.model, name=name))
    return tuple(guards)


def build_cost(
    robot: SnakeRobot,
    obstacle: MovingObstacle,
    scenario: Scenario,
    cache: CompilationCache | None = None,
) -> Cost:
    """Eq. (9) (``obstacle_term = "center"``) or its surface form, plus the joint-range
    barrier when ``joint_barrier > 0``."""
    c = scenario.controller
    if c.obstacle_term == "center":
        cost: Cost = paper_cost(robot, obstacle.motion, c.a, c.b, cache)
    else:
        cost = surface_cost(robot, obstacle, c.a, c.b)
    if c.joint_barrier > 0.0:
        limit = scenario.robot.joint_limit or DEFAULT_BARRIER_LIMIT
        barrier = JointLimitBarrierCost(JointLimitGuard(robot.model, limit), c.joint_barrier)
        cost = SumCost([cost, barrier])
    return cost


DEFAULT_BARRIER_LIMIT = 2.618
"""The barrier's range [rad] when the scenario sets no joint limit (150 deg)."""


def build_experiment(
    scenario: Scenario,
    cache: CompilationCache | None = None,
    obstacle_source: ParameterSource | None = None,
) -> Experiment:
    """Assemble the robot, cost, guards, controller and mode graph of ``scenario``.

    ``obstacle_source`` replaces the scenario's scripted obstacle path by a measured one
    (section 5's motion capture,
    [`hybridkit.LiveParameters`][hybridkit.running.live_parameters.LiveParameters]): eq.
    (9), the predictions of eq. (13) and the collision stop all read it.
    """
    r, c = scenario.robot, scenario.controller
    robot = SnakeRobot(r.links, r.geometry, cache=cache)
    if obstacle_source is None:
        obstacle = MovingObstacle(
            scenario.obstacle.start, scenario.obstacle.velocity, scenario.obstacle.radius
        )
    else:
        obstacle = MovingObstacle.measured(obstacle_source, scenario.obstacle.radius)
    switch_guards = [CommonSupportGuard(robot.model)]
    graph: SwitchGraph
    if robot.modes.count <= STORED_GRAPH_MODES:
        graph = ModeGraph.complete(robot.modes, switch_guards, name=f"snake-{r.links}")
    else:
        graph = LazyModeGraph(robot.modes, switch_guards, name=f"snake-{r.links}")
    plant = plant_transitions(scenario)
    system = HybridSystem(
        robot.model,
        robot.modes,
        graph,
        PseudoInverseController(c.K, c.k_n),
        build_cost(robot, obstacle, scenario, cache),
        LinearReference(scenario.desired.start, scenario.desired.rate),
        # the cheap determinant first: a candidate failing both is cited for eq. (12)
        flow_guards=(
            DeterminantGuard(c.c_s),
            SupportPolygonGuard(robot.model),
            *motion_guards(robot, scenario, stop=False),
        ),
        stop_guards=(
            collision_guard(robot, obstacle),
            DeterminantGuard(scenario.simulation.singular_det, name="near-singular det(A~^T A~)"),
            *motion_guards(robot, scenario, stop=True),
        ),
        transitions=plant if c.transition_aware else InstantTransition(),
        smoothing=c.smoothing,
        backend=scenario.simulation.backend,
    )
    q0 = robot.configuration(scenario.initial.head, scenario.initial.joints)
    return Experiment(
        scenario, robot, obstacle, system, q0, robot.modes.mode(scenario.initial.mode), plant
    )


@dataclass(frozen=True)
class SnakeRun:
    """A finished run: the experiment, its result and the wall time it took [s]."""

    experiment: Experiment
    strategy: Strategy
    result: SimulationResult
    wall_time_s: float


def run_experiment(
    experiment: Experiment,
    strategy: Strategy | None = None,
    progress: Callable[[float, float], None] | None = None,
) -> SnakeRun:
    """Check the start and simulate ``experiment`` with ``strategy``.

    A run ends at the first collision or when ``det(A~^T A~)`` falls to
    ``simulation.singular_det`` (near-singular): the system's stop guards; one that meets a
    singular configuration or finds no feasible mode stops there too. The result says why
    in ``stopped_by``. A ``planned`` run ends where the head's path does, and may last up
    to ``[planner] time_allowance`` times ``simulation.duration`` to get there.
    """
    chosen: Strategy = strategy or experiment.scenario.simulation.strategy
    experiment.check_start(chosen)
    simulation, controller = experiment.scenario.simulation, experiment.scenario.controller
    duration = simulation.duration
    if chosen == "planned":  # time to reach the path's end, where the run ends
        duration *= experiment.scenario.planner.time_allowance
    started = time.perf_counter()
    result = simulate(
        experiment.system,
        experiment.scheduler(chosen),
        experiment.q0,
        experiment.initial_mode,
        SimulationSettings(duration, simulation.dt, controller.switch_period),
        channels=experiment.channels(),
        seed=simulation.seed,
        progress=progress,
        on_error="stop",
        plant_transitions=experiment.plant_transitions,
    )
    return SnakeRun(experiment, chosen, result, time.perf_counter() - started)
