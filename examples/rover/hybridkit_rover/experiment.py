"""From a rover scenario to a run: the cost, the guards, the schedulers.

- cost: ``V = b / det(A~^T A~) + barrier * (joint-range barrier)``: away from the
  singular configuration, and every leg back towards its neutral angle (only a lifted
  leg can follow it);
- flow guards: eq. (12) ``det > c_s``, eq. (11) the centre of gravity in the support
  polygon of the wheels down, the joint limits; switch guard eq. (10);
- stop guards: a joint at its limit, a near-singular configuration.

[`run_scenario`][hybridkit_rover.experiment.run_scenario] is a pure function of the
scenario (and its seed).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np

from hybridkit import (
    CommonSupportGuard,
    CompilationCache,
    DeterminantGuard,
    ExhaustiveScheduler,
    FixedScheduler,
    FloatArray,
    HybridSystem,
    InverseDeterminantCost,
    JointLimitBarrierCost,
    JointLimitGuard,
    LinearReference,
    Mode,
    ModeGraph,
    ModeScheduler,
    PathSpeeds,
    PlannedScheduler,
    PredictionSettings,
    PseudoInverseController,
    RandomScheduler,
    RobotScene,
    SimulationResult,
    SimulationSettings,
    SumCost,
    SupportPolygonGuard,
    simulate,
)
from hybridkit.errors import ConfigurationError
from hybridkit_rover.robot import Rover, RoverGeometry
from hybridkit_rover.scenario import RoverScenario, Strategy


@dataclass(frozen=True)
class RoverExperiment:
    """Everything a scenario builds: the rover, the system, the start."""

    scenario: RoverScenario
    rover: Rover
    system: HybridSystem
    q0: FloatArray
    initial_mode: Mode

    def scene(self) -> RobotScene:
        """What Foxglove's 3D panel draws: the chassis frame and each leg, green while
        its wheel is down, grey while lifted."""
        return RobotScene(self.rover.model, self.rover.modes, base_frame="chassis")

    def scheduler(self, strategy: Strategy | None = None) -> ModeScheduler:
        """The scheduler of ``strategy`` (the scenario's if None)."""
        chosen = strategy or self.scenario.strategy
        if chosen == "fixed":
            return FixedScheduler(self.rover.modes.mode(self.scenario.simulation.fixed_mode))
        if chosen == "random":
            return RandomScheduler()
        c = self.scenario.controller
        settings = PredictionSettings(c.switch_period, c.prediction_step)
        if chosen == "planned":
            planner = self.scenario.planner
            speeds = PathSpeeds(planner.speeds, 0.0, self.scenario.simulation.duration)
            return PlannedScheduler(
                settings,
                speeds,
                planner.progress_weight,
                lookahead=planner.lookahead,
                beam=planner.beam,
            )
        return ExhaustiveScheduler(settings)


def build_experiment(
    scenario: RoverScenario, cache: CompilationCache | None = None
) -> RoverExperiment:
    """Assemble the rover and its
    [`hybridkit.HybridSystem`][hybridkit.system.HybridSystem] (see the module doc)."""
    r, c = scenario.robot, scenario.controller
    rover = Rover(RoverGeometry(leg_length=r.leg_length, leg_radius=r.leg_radius), cache)
    model = rover.model
    for table, key in (("initial", "mode"), ("simulation", "fixed_mode")):
        number = getattr(getattr(scenario, table), key)
        if not 1 <= number <= rover.modes.count:
            raise ConfigurationError(
                f"{table}.{key}", f"mode {number} is out of range 1..{rover.modes.count}"
            )
    limit = math.radians(r.joint_limit_deg)
    limits = JointLimitGuard(model, limit, name="joint limits")
    pose = np.array(scenario.initial.pose, dtype=float)
    system = HybridSystem(
        model,
        rover.modes,
        ModeGraph.complete(rover.modes, [CommonSupportGuard(model)], name="rover"),
        PseudoInverseController(c.K, c.k_n),
        SumCost([InverseDeterminantCost(c.b), JointLimitBarrierCost(limits, c.barrier)]),
        LinearReference(pose, scenario.desired.rate),
        flow_guards=(DeterminantGuard(c.c_s), SupportPolygonGuard(model), limits),
        stop_guards=(
            JointLimitGuard(model, limit, name="joint limit reached"),
            DeterminantGuard(scenario.simulation.singular_det, name="near-singular"),
        ),
        backend=scenario.simulation.backend,
    )
    q0 = model.check_q(np.concatenate([pose, scenario.initial.joints]))
    return RoverExperiment(scenario, rover, system, q0, rover.modes.mode(scenario.initial.mode))


@dataclass(frozen=True)
class RoverRun:
    """A finished run: the experiment, the strategy, the result, its wall time [s]."""

    experiment: RoverExperiment
    strategy: Strategy
    result: SimulationResult
    wall_time_s: float


def run_scenario(experiment: RoverExperiment, strategy: Strategy | None = None) -> RoverRun:
    """Simulate ``experiment``; a run that a guard or an error ends says why. A
    ``planned`` run ends where the path does, and may last ``[planner] time_allowance``
    times ``simulation.duration`` to get there."""
    chosen: Strategy = strategy or experiment.scenario.strategy
    s, c = experiment.scenario.simulation, experiment.scenario.controller
    duration = s.duration
    if chosen == "planned":  # time to reach the path's end, where the run ends
        duration *= experiment.scenario.planner.time_allowance
    started = time.perf_counter()
    result = simulate(
        experiment.system,
        experiment.scheduler(chosen),
        experiment.q0,
        experiment.initial_mode,
        SimulationSettings(duration, s.dt, c.switch_period),
        seed=s.seed,
        on_error="stop",
    )
    return RoverRun(experiment, chosen, result, time.perf_counter() - started)


SUMMARY_KEYS = (
    "strategy",
    "duration",
    "distance",
    "completed",
    "stopped_by",
    "switches",
    "max_abs_joint_angle_deg",
    "min_det",
    "max_tracking_error",
    "decision_time_ms_median",
    "wall_time_s",
)
"""The keys of a rover run's ``summary.json``, in order."""


def summarize(run: RoverRun) -> dict[str, object]:
    """The run's summary (keys
    [`SUMMARY_KEYS`][hybridkit_rover.experiment.SUMMARY_KEYS]): ``distance`` is how far
    the chassis centre travelled [m]; ``completed`` whether it ran its duration."""
    result = run.result
    if result.times.size == 0:
        return dict.fromkeys(SUMMARY_KEYS) | {
            "strategy": run.strategy,
            "stopped_by": result.stopped_by,
        }
    errors = run.experiment.system.tracking_errors(result.times, result.w)
    return {
        "strategy": run.strategy,
        "duration": float(result.times[-1]),
        "distance": float(np.linalg.norm(result.w[-1, :2] - result.w[0, :2])),
        "completed": not result.stopped_by,
        "stopped_by": result.stopped_by,
        "switches": sum(1 for d in result.decisions if d.to_mode != d.from_mode),
        "max_abs_joint_angle_deg": float(np.degrees(np.abs(result.phi).max())),
        "min_det": float(result.det.min()),
        "max_tracking_error": float(errors.max()),
        "decision_time_ms_median": float(np.median([d.elapsed_s for d in result.decisions]) * 1e3),
        "wall_time_s": run.wall_time_s,
    }
