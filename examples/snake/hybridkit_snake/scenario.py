"""Scenario files: the robot, its start, the reference, the obstacle and the controller.

A scenario is a TOML file with the tables below (the schema is documented in
``docs/snake.md``); unknown keys, wrong lengths, non-positive lengths or periods and
modes out of range are refused with a
[`hybridkit.errors.ConfigurationError`][hybridkit.errors.ConfigurationError] naming the
key.

.. code-block:: toml

    [robot]       # links, l_f, l_b, l_g, l_w, joint_limit, self_collision
    [initial]     # head (3 values), joints (links - 1 values), mode (default 1)
    [desired]     # start (3), rate (3): w_d = start + rate t
    [obstacle]    # start (2), velocity (2), radius
    [controller]  # K, k_n, a, b, c_s, switch_period, prediction_step, prediction,
                  # search, transition_aware, smoothing, obstacle_term, joint_barrier,
                  # infeasible, horizon
    [simulation]  # duration, dt, strategy, fixed_mode, seed, singular_det
    [plant]       # transition (optional table)
    [planner]     # speeds, lateral_rates, progress_weight, horizon, safety, ... (optional:
                  # the planned strategy)
"""

from __future__ import annotations

import dataclasses
import math
import tomllib
from collections.abc import Mapping
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any, Literal, get_args

from hybridkit import (
    BACKENDS,
    MAX_PREDICTION_STEPS,
    MAX_SAMPLES,
    Backend,
    PredictionPolicy,
    Setting,
    check_setting,
    read_table,
    setting,
    settings_of,
    settings_table,
)
from hybridkit.errors import ConfigurationError
from hybridkit_snake.robot import SnakeGeometry, default_joint_limit, snake_mode_space

PREDICTION_POLICIES: tuple[PredictionPolicy, ...] = get_args(PredictionPolicy)

Strategy = Literal["fixed", "random", "optimal", "planned"]
STRATEGIES: tuple[Strategy, ...] = ("fixed", "random", "optimal", "planned")
Search = Literal["exhaustive", "pruned", "local"]
SEARCHES: tuple[Search, ...] = ("exhaustive", "pruned", "local")
ObstacleTerm = Literal["center", "surface"]
OBSTACLE_TERMS: tuple[ObstacleTerm, ...] = ("center", "surface")
TransitionKind = Literal["instant", "pitch_servo"]
Infeasible = Literal["stop", "keep"]
INFEASIBLE: tuple[Infeasible, ...] = ("stop", "keep")

DEFAULT_JOINT_LIMIT = default_joint_limit(SnakeGeometry())
"""The paper robot's default yaw limit [rad]: where adjacent wheels touch, less 5 deg
([`hybridkit_snake.robot.default_joint_limit`][hybridkit_snake.robot.default_joint_limit],
96.7 deg); a scenario with other dimensions derives its own."""
"""The yaw joints' limit [rad], the hardware's (``[hardware] yaw_limit``)."""


@dataclass(frozen=True)
class RobotSection:
    """``[robot]``: number of links, their dimensions
    ([`SnakeGeometry`][hybridkit_snake.robot.SnakeGeometry], keys of the same table),
    the yaw joints' limit and whether bodies must stay apart."""

    links: int = setting(help="number of links", kind="integer", minimum=4)
    geometry: SnakeGeometry = dataclasses.field(default_factory=SnakeGeometry)
    joint_limit: float | None = setting(
        DEFAULT_JOINT_LIMIT,
        help="yaw joint limit, in (0, pi], or `false` for none (the paper)",
        unit="rad",
        above=0.0,
        maximum=math.pi,
        default_text="where adjacent wheels touch, less 5 deg (1.688, 96.7 deg)",
    )
    self_collision: bool = setting(
        True,
        help="keep non-adjacent links and adjacent links' wheels apart",
        kind="boolean",
    )


@dataclass(frozen=True)
class PlantSection:
    """``[plant]``: how the simulated robot's wheels follow a commanded mode."""

    transition: TransitionKind | float = setting(
        "instant",
        help='`"instant"` (the paper), `"pitch_servo"` (Table 1 and eq. (14) with the '
        "`[hardware]` gains: 0.918 s at K_P = 4, K_I = 0.1) or seconds in "
        "`[0, switch_period)`",
        kind="choice",
        choices=("instant", "pitch_servo"),
        default_text='`"instant"`',
    )


@dataclass(frozen=True)
class InitialSection:
    """``[initial]``: head pose ``w(0)``, joint angles ``phi(0)`` [rad], initial mode."""

    head: tuple[float, float, float] = setting(
        help="`w(0) = (x_h, y_h, theta_h)`", kind="vector", length=3, unit="m, m, rad"
    )
    joints: tuple[float, ...] = setting(
        help="`phi(0)`", kind="vector", length="links - 1", unit="rad"
    )
    mode: int = setting(1, help="the mode in force before the first decision", kind="integer")


@dataclass(frozen=True)
class DesiredSection:
    """``[desired]``: ``w_d(t) = start + rate t``."""

    start: tuple[float, float, float] = setting(
        help="`w_d(0)`", kind="vector", length=3, unit="m, m, rad"
    )
    rate: tuple[float, float, float] = setting(
        help="`w'_d`", kind="vector", length=3, unit="m/s, m/s, rad/s"
    )


@dataclass(frozen=True)
class ObstacleSection:
    """``[obstacle]``: centre ``start + velocity t`` [m], radius [m]."""

    start: tuple[float, float] = setting(help="centre at t = 0", kind="vector", length=2, unit="m")
    velocity: tuple[float, float] = setting(
        help="velocity of the centre", kind="vector", length=2, unit="m/s"
    )
    radius: float = setting(help="radius", above=0.0, unit="m")


@dataclass(frozen=True)
class ControllerSection:
    """``[controller]``: gains of eq. (5), weights of eq. (9), ``c_s`` of eq. (12),
    ``Delta T``, how eq. (13) is searched and predicted (each key's meaning in
    [`setting`][hybridkit.configuration.setting]'s ``help``, tabled in
    docs/snake.md)."""

    K: float = setting(help="feedback gain of eq. (5)", above=0.0, unit="1/s")
    k_n: float = setting(help="null-space gain of eq. (5) (negative decreases `V`)")
    a: float = setting(help="obstacle weight of eq. (9)", above=0.0)
    b: float = setting(help="singularity weight of eq. (9)", above=0.0)
    c_s: float = setting(help="threshold of eq. (12)", above=0.0)
    switch_period: float = setting(help="`Delta T`", above=0.0, unit="s")
    prediction_step: float = setting(0.1, help="RK4 step of the prediction", above=0.0, unit="s")
    prediction: PredictionPolicy = setting(
        "frozen",
        help="how the obstacle is predicted over the horizon",
        kind="choice",
        choices=PREDICTION_POLICIES,
    )
    search: Search = setting(
        "pruned",
        help="how the optimal strategy solves eq. (13): the exhaustive reference, the same "
        "minimiser pruned, or a local search (long snakes)",
        kind="choice",
        choices=SEARCHES,
    )
    local_changes: int = setting(
        2, help="local search radius `k` (toggled wheels)", kind="integer", minimum=1
    )
    local_random: int = setting(
        4, help="random modes added per local decision", kind="integer", minimum=0
    )
    local_descents: int = setting(
        1,
        help="local searches per decision, each around the best mode of the one before",
        kind="integer",
        minimum=1,
    )
    transition_aware: bool = setting(
        True,
        help="eq. (5) and eq. (13) follow the wheels the plant has down",
        kind="boolean",
    )
    smoothing: float = setting(0.0, help="blend time of `u` across a switch", minimum=0.0, unit="s")
    obstacle_term: ObstacleTerm = setting(
        "center",
        help="eq. (9)'s link centres to the obstacle centre, or `a sum 1/clearance` over "
        "the bodies' surfaces",
        kind="choice",
        choices=OBSTACLE_TERMS,
    )
    joint_barrier: float = setting(
        0.0, help="weight of the joint-range barrier (0: off)", minimum=0.0
    )
    infeasible: Infeasible = setting(
        "stop",
        help="when no mode is admissible: stop the run naming every candidate's violated "
        "guard, or keep the current mode while its guards hold",
        kind="choice",
        choices=INFEASIBLE,
    )
    horizon: float | None = setting(
        None,
        help="prediction horizon of eq. (13), >= `prediction_step`",
        above=0.0,
        unit="s",
        default_text="`switch_period`",
    )


@dataclass(frozen=True)
class SimulationSection:
    """``[simulation]``: duration and sampling [s], strategy, fixed mode, seed, the
    near-singular threshold that ends a run (the eq. (9) gradient grows as ``1/det^2``),
    and the backend the run's predictions and flow run on (the same decisions on each:
    ``tests/test_kernels.py``)."""

    duration: float = setting(help="simulated time", above=0.0, unit="s")
    dt: float = setting(help="sampling period", above=0.0, unit="s")
    strategy: Strategy = setting(
        "optimal", help="how modes are chosen", kind="choice", choices=STRATEGIES
    )
    fixed_mode: int = setting(1, help="mode of the fixed strategy, in `1..N_m`", kind="integer")
    seed: int = setting(0, help="seed of the random strategy", kind="integer", minimum=0)
    singular_det: float = setting(
        1e-3, help="`det(A~^T A~)` at which a run ends as near-singular", above=0.0
    )
    backend: Backend = setting(
        "auto",
        help="what runs the predictions and the flow: `auto` (numba where every part "
        "compiles, numpy while it compiles), `numba` (an error where it cannot) or `numpy` "
        "(the reference: never compiles)",
        kind="choice",
        choices=BACKENDS,
    )


@dataclass(frozen=True)
class PlannerSection:
    """``[planner]``: the head's motion the ``planned`` strategy chooses with the mode
    ([`hybridkit.PlannedScheduler`][hybridkit.scheduling.planned.PlannedScheduler]): the
    path of ``[desired]`` followed at one of ``speeds`` over each interval."""

    speeds: tuple[float, ...] = setting(
        (-1.0, 0.0, 0.5, 1.0, 2.0, 3.0),
        help="path speeds to choose among, times `[desired] rate` (1 nominal, 0 waits, "
        "negative backs along the path)",
        kind="vector",
    )
    progress_weight: float = setting(
        2.0,
        help="`lambda`: what a second of the path not gained over the horizon costs, in "
        "the units of the predicted integral of eq. (9)",
        minimum=0.0,
    )
    horizon: float | None = setting(
        None,
        help="prediction horizon of each (mode, speed) pair, >= `controller.prediction_step`",
        above=0.0,
        unit="s",
        default_text="the optimal search's",
    )
    lookahead: int = setting(
        2,
        help="intervals of one horizon each a first pair is judged over (chained pairs, "
        "the beam's cheapest carried on); 1 judges its own interval alone",
        kind="integer",
        minimum=1,
    )
    beam: int = setting(
        3,
        help="with `lookahead` > 1, the cheapest pairs carried to the next interval",
        kind="integer",
        minimum=1,
    )
    lateral_rates: tuple[float, ...] = setting(
        (-0.04, -0.02, 0.0, 0.02, 0.04),
        help="how fast the head may step off the path along its normal, each paired with "
        "every speed (positive to the path's left); `[0]` keeps to the path",
        kind="vector",
        unit="m/s",
    )
    lateral_limit: float = setting(
        0.25,
        help="how far off the path the head may step",
        above=0.0,
        unit="m",
    )
    offset_weight: float = setting(
        5.0,
        help="`mu`: what a metre off the path for a second costs, in the units of the "
        "predicted integral of eq. (9)",
        minimum=0.0,
    )
    changes: int | None = setting(
        None,
        help="a local planner (long snakes): only the modes within this many toggled "
        "wheels of the mode in force are paired with the motions",
        kind="integer",
        minimum=1,
        default_text="every allowed mode",
    )
    safety: float = setting(
        0.005,
        help="clearance from the predicted obstacle every pair keeps along its prediction",
        minimum=0.0,
        unit="m",
    )
    time_allowance: float = setting(
        1.5,
        help="a planned run may last this many times `simulation.duration` to reach the "
        "path's end (where it ends)",
        minimum=1.0,
    )


PoseKind = Literal["odometry", "mocap"]
ObstacleKind = Literal["scripted", "mocap"]


def _ones(context: Mapping[str, Any]) -> tuple[float, ...]:
    return (1.0,) * int(context["links - 1"])


def _zeros(context: Mapping[str, Any]) -> tuple[float, ...]:
    return (0.0,) * int(context["links - 1"])


def _yaw_ids(context: Mapping[str, Any]) -> tuple[int, ...]:
    return tuple(range(1, context["links - 1"] + 1))


def _pitch_ids(context: Mapping[str, Any]) -> tuple[int, ...]:
    joints = context["links - 1"]
    return tuple(range(joints + 1, 2 * joints + 1))


@dataclass(frozen=True)
class HardwareSection:
    """``[hardware]``: the servo bus, the section 5 lifting and the motion capture
    (defaults for any number of links). Servo ``yaw_ids[i]`` drives joint ``phi_{i+1}``,
    ``pitch_ids[i]`` the pitch joint of link ``i + 2``; a joint angle is ``sign * (servo
    angle - offset)`` [rad]."""

    port: str | None = setting(None, help="serial device of the servo bus", kind="text")
    baudrate: int = setting(1_000_000, help="bit rate", kind="integer", minimum=9600)
    protocol: int = setting(1, help="Dynamixel protocol", kind="choice", choices=(1, 2))
    yaw_ids: tuple[int, ...] = setting(
        help="servo id of each yaw joint `phi_1..`",
        kind="ids",
        length="links - 1",
        minimum=0,
        maximum=252,
        default_from=_yaw_ids,
        default_text="`1..n-1`",
    )
    pitch_ids: tuple[int, ...] = setting(
        help="servo id of each pitch joint, links `2..n`",
        kind="ids",
        length="links - 1",
        minimum=0,
        maximum=252,
        default_from=_pitch_ids,
        default_text="`n..2n-2`",
    )
    yaw_signs: tuple[float, ...] = setting(
        help="1 or -1 per yaw servo", kind="vector", length="links - 1", default_from=_ones,
        default_text="1 each",
    )  # fmt: skip
    yaw_offsets: tuple[float, ...] = setting(
        help="yaw servo angle at joint angle 0", kind="vector", length="links - 1", unit="rad",
        default_from=_zeros, default_text="0 each",
    )  # fmt: skip
    pitch_signs: tuple[float, ...] = setting(
        help="1 or -1 per pitch servo", kind="vector", length="links - 1", default_from=_ones,
        default_text="1 each",
    )  # fmt: skip
    pitch_offsets: tuple[float, ...] = setting(
        help="pitch servo angle at joint angle 0", kind="vector", length="links - 1", unit="rad",
        default_from=_zeros, default_text="0 each",
    )  # fmt: skip
    yaw_limit: float = setting(
        math.radians(150.0), help="`abs(yaw angle)` at most", above=0.0, unit="rad",
        default_text="150 deg",
    )  # fmt: skip
    pitch_limit: float = setting(
        math.radians(30.0), help="`abs(pitch angle)` at most", above=0.0, unit="rad",
        default_text="30 deg",
    )  # fmt: skip
    velocity_limit: float = setting(
        2.0,
        help="`abs(u)` at most, and the servos' speed limit (never sent as 0: on P1, 0 "
        "means maximum speed)",
        above=0.0,
        unit="rad/s",
    )
    rate: float = setting(100.0, help="control rate", above=0.0, unit="Hz")
    alpha: float = setting(
        math.pi / 120, help="Table 1's step of the pitch angle", above=0.0, unit="rad",
        default_text="pi/120",
    )  # fmt: skip
    K_P: float = setting(4.0, help="eq. (14)'s proportional gain", above=0.0)
    K_I: float = setting(0.1, help="eq. (14)'s integral gain", above=0.0)
    pose: PoseKind = setting(
        "odometry", help="where the head pose comes from", kind="choice",
        choices=("odometry", "mocap"),
    )  # fmt: skip
    max_pose_age: float = setting(0.1, help="staleness limit of the pose", above=0.0, unit="s")
    retries: int = setting(3, help="attempts per servo read", kind="integer", minimum=1)
    mocap_rigid_body: int = setting(
        1, help="the head's NatNet rigid body id", kind="integer", minimum=0
    )
    mocap_server: str = setting("127.0.0.1", help="NatNet server address", kind="text")
    mocap_local: str = setting("127.0.0.1", help="local address to receive on", kind="text")
    mocap_up_axis: Literal["y", "z"] = setting(
        "y", help="the capture's vertical axis", kind="choice", choices=("y", "z")
    )
    obstacle: ObstacleKind = setting(
        "scripted",
        help="the obstacle: the scenario's path, or measured by motion capture",
        kind="choice",
        choices=("scripted", "mocap"),
    )
    mocap_obstacle_body: int = setting(
        2, help="the obstacle's rigid body id", kind="integer", minimum=0
    )
    max_obstacle_age: float = setting(
        0.1, help="staleness limit of the obstacle", above=0.0, unit="s"
    )

    @property
    def servo_ids(self) -> tuple[int, ...]:
        """Every servo, yaw first."""
        return self.yaw_ids + self.pitch_ids


def _yaw_joints(context: Mapping[str, Any]) -> tuple[str, ...]:
    return tuple(f"yaw_joint_{i}" for i in range(1, context["links - 1"] + 1))


def _pitch_joints(context: Mapping[str, Any]) -> tuple[str, ...]:
    return tuple(f"pitch_joint_{i}" for i in range(2, context["links - 1"] + 2))


RosInput = Literal["topic", "odometry"]
RosObstacle = Literal["topic", "scripted"]


@dataclass(frozen=True)
class RosSection:
    """``[ros]``: the snake as a ROS 2 node (``hybridkit-snake ros``), in ros2_control's
    conventions: joint states from ``joint_state_broadcaster``, the yaw joints' velocities
    and the pitch joints' Table 1 goals to forward command controllers, the head and the
    obstacle as ``PoseStamped``. Rate, velocity limit and the pose and obstacle ages are
    ``[hardware]``'s."""

    yaw_joints: tuple[str, ...] = setting(
        help="joint name of each yaw joint `phi_1..`", kind="names", length="links - 1",
        default_from=_yaw_joints, default_text="`yaw_joint_1..`",
    )  # fmt: skip
    pitch_joints: tuple[str, ...] = setting(
        help="joint name of each pitch joint, links `2..n`", kind="names",
        length="links - 1", default_from=_pitch_joints, default_text="`pitch_joint_2..`",
    )  # fmt: skip
    joint_states: str = setting("/joint_states", help="`sensor_msgs/JointState` topic", kind="text")
    yaw_commands: str = setting(
        "/yaw_velocity_controller/commands",
        help="the yaw joints' velocity controller (`Float64MultiArray`)",
        kind="text",
    )
    pitch_commands: str = setting(
        "/pitch_position_controller/commands",
        help="the pitch joints' position controller (Table 1's goals)",
        kind="text",
    )
    head_pose: str = setting("/mocap/head/pose", help="the head's `PoseStamped`", kind="text")
    obstacle_pose: str = setting(
        "/mocap/obstacle/pose", help="the obstacle's `PoseStamped`", kind="text"
    )
    frame_id: str = setting("world", help="the poses' and the markers' frame", kind="text")
    head: RosInput = setting(
        "topic", help="the head pose: `head_pose`, or odometry of the joint states",
        kind="choice", choices=("topic", "odometry"),
    )  # fmt: skip
    obstacle: RosObstacle = setting(
        "topic", help="the obstacle: measured on `obstacle_pose`, or the scenario's path",
        kind="choice", choices=("topic", "scripted"),
    )  # fmt: skip
    max_joint_state_age: float = setting(
        0.1, help="staleness limit of the joint states", above=0.0, unit="s"
    )
    start_timeout: float = setting(
        10.0, help="how long to wait for the first joint state and poses", above=0.0, unit="s"
    )


@dataclass(frozen=True)
class Scenario:
    """A whole scenario file, validated."""

    robot: RobotSection
    initial: InitialSection
    desired: DesiredSection
    obstacle: ObstacleSection
    controller: ControllerSection
    simulation: SimulationSection
    name: str = "scenario"
    hardware: HardwareSection | None = None
    plant: PlantSection = dataclasses.field(default_factory=PlantSection)
    ros: RosSection | None = None
    planner: PlannerSection = dataclasses.field(default_factory=PlannerSection)

    @property
    def hardware_or_default(self) -> HardwareSection:
        """The ``[hardware]`` table, or its defaults for this many links."""
        return self.hardware or hardware_section({}, self.robot.links)

    @property
    def ros_or_default(self) -> RosSection:
        """The ``[ros]`` table, or its defaults for this many links."""
        return self.ros or ros_section({}, self.robot.links)

    def with_overrides(
        self,
        strategy: str | None = None,
        fixed_mode: int | None = None,
        seed: int | None = None,
        duration: float | None = None,
        backend: str | None = None,
    ) -> Scenario:
        """A copy with command-line overrides applied (and validated)."""
        values = {
            "strategy": strategy,
            "fixed_mode": fixed_mode,
            "seed": seed,
            "duration": duration,
            "backend": backend,
        }
        table = dict(vars(self.simulation).items())
        table.update({k: v for k, v in values.items() if v is not None})
        simulation = _simulation(table)
        _check_modes(self.robot.links, self.initial.mode, simulation)
        _check_timing(self.controller, simulation)
        _check_search(self.robot.links, self.controller, simulation, self.planner)
        return replace(self, simulation=simulation)


def n_modes(links: int) -> int:
    """Eq. (4): the number of modes of an ``links``-link snake."""
    return snake_mode_space(links).count


def load_scenario(path: Path | str) -> Scenario:
    """Read and validate a scenario file."""
    path = Path(path)
    try:
        data = tomllib.loads(path.read_bytes().decode("utf-8"))
    except IsADirectoryError as error:
        raise ConfigurationError(str(path), "is a folder, expected a scenario file") from error
    except OSError as error:
        raise ConfigurationError(str(path), f"cannot be read: {error.strerror}") from error
    except UnicodeDecodeError as error:
        raise ConfigurationError(
            str(path),
            f"is not UTF-8 text (byte {error.start} is 0x{error.object[error.start]:02x}); "
            "TOML files are UTF-8",
        ) from error
    except tomllib.TOMLDecodeError as error:
        raise ConfigurationError(str(path), f"is not valid TOML: {error}") from error
    return parse_scenario(data, path.stem)


_TABLES = ("robot", "initial", "desired", "obstacle", "controller", "simulation")
_OPTIONAL_TABLES = ("hardware", "plant", "ros", "planner")
_DIMENSIONS = tuple(field.name for field in dataclasses.fields(SnakeGeometry))


def parse_scenario(data: Mapping[str, Any], name: str = "scenario") -> Scenario:
    """Validate a scenario already read into nested mappings (each table against its
    section's declared keys,
    [`hybridkit.read_table`][hybridkit.configuration.read_table]; then the checks across
    keys)."""
    unknown = sorted(set(data) - set(_TABLES) - set(_OPTIONAL_TABLES))
    if unknown:
        raise ConfigurationError(
            unknown[0], f"unknown table; expected one of {list(_TABLES + _OPTIONAL_TABLES)}"
        )
    for table in _TABLES:
        if table not in data:
            raise ConfigurationError(table, "table is missing")
    robot = _robot(data["robot"])
    context = {"links - 1": robot.links - 1}
    initial = read_table(InitialSection, data["initial"], "initial", context)
    desired = read_table(DesiredSection, data["desired"], "desired")
    obstacle = read_table(ObstacleSection, data["obstacle"], "obstacle")
    controller = read_table(ControllerSection, data["controller"], "controller")
    simulation = _simulation(data["simulation"])
    _check_modes(robot.links, initial.mode, simulation)
    _check_timing(controller, simulation)
    hardware = hardware_section(data["hardware"], robot.links) if "hardware" in data else None
    plant = _plant(data["plant"], controller) if "plant" in data else PlantSection()
    ros = ros_section(data["ros"], robot.links) if "ros" in data else None
    planner = _planner(data["planner"], controller) if "planner" in data else PlannerSection()
    _check_search(robot.links, controller, simulation, planner)
    return Scenario(
        robot,
        initial,
        desired,
        obstacle,
        controller,
        simulation,
        name,
        hardware,
        plant,
        ros,
        planner,
    )


def _planner(raw: object, controller: ControllerSection) -> PlannerSection:
    planner = read_table(PlannerSection, raw, "planner")
    horizon = planner.horizon
    if horizon is not None and controller.prediction_step > horizon:
        raise ConfigurationError(
            "planner.horizon",
            f"{horizon!r} s is shorter than controller.prediction_step = "
            f"{controller.prediction_step!r} s",
        )
    if horizon is not None and horizon / controller.prediction_step > MAX_PREDICTION_STEPS:
        raise ConfigurationError(
            "planner.horizon",
            f"{horizon!r} s in steps of {controller.prediction_step!r} s makes "
            f"{horizon / controller.prediction_step:.3g} RK4 steps per prediction; expected at "
            f"most {MAX_PREDICTION_STEPS}",
        )
    for name, values in (("speeds", planner.speeds), ("lateral_rates", planner.lateral_rates)):
        what = "speed" if name == "speeds" else "rate"
        if not values:
            raise ConfigurationError(f"planner.{name}", f"is empty; expected at least one {what}")
        if len(set(values)) != len(values):
            raise ConfigurationError(f"planner.{name}", f"repeats a {what}: {list(values)}")
    return planner


def _robot(raw: object) -> RobotSection:
    """``[robot]``: [`RobotSection`][hybridkit_snake.scenario.RobotSection]'s keys and
    [`SnakeGeometry`][hybridkit_snake.robot.SnakeGeometry]'s, one table."""
    if not isinstance(raw, Mapping):
        raise ConfigurationError("robot", "must be a table")
    own = [key for key, _, _ in settings_of(RobotSection)]
    unknown = sorted(set(raw) - set(own) - set(_DIMENSIONS))
    if unknown:
        raise ConfigurationError(
            f"robot.{unknown[0]}", f"unknown key; expected one of {sorted([*own, *_DIMENSIONS])}"
        )
    geometry = read_table(
        SnakeGeometry, {k: v for k, v in raw.items() if k in _DIMENSIONS}, "robot"
    )
    rest = {k: v for k, v in raw.items() if k in own and k != "joint_limit"}
    section = read_table(RobotSection, rest, "robot", geometry=geometry)
    return replace(section, joint_limit=_joint_limit(raw, geometry))


def _joint_limit(raw: Mapping[str, Any], geometry: SnakeGeometry) -> float | None:
    value = raw.get("joint_limit", default_joint_limit(geometry))
    if value is False:
        return None
    # the range is checked below, with the message that also names `false`
    limit = float(check_setting("robot.joint_limit", value, Setting("", "number"), {}))
    if not 0.0 < limit <= math.pi:
        raise ConfigurationError(
            "robot.joint_limit",
            f"must be in (0, pi] rad per yaw joint, or false for none; got {value!r}",
        )
    return limit


def _plant(raw: object, controller: ControllerSection) -> PlantSection:
    if not isinstance(raw, Mapping):
        raise ConfigurationError("plant", "must be a table")
    value = raw.get("transition", "instant")
    if isinstance(value, str) or "transition" not in raw:
        return read_table(PlantSection, raw, "plant")
    read_table(PlantSection, {k: v for k, v in raw.items() if k != "transition"}, "plant")
    seconds = float(check_setting("plant.transition", value, Setting("", "number"), {}))
    if not 0.0 <= seconds < controller.switch_period:
        raise ConfigurationError(
            "plant.transition",
            f'must be "instant", "pitch_servo" or seconds in [0, switch_period = '
            f"{controller.switch_period:g}); got {value!r}",
        )
    return PlantSection(seconds)


def hardware_section(raw: object, links: int) -> HardwareSection:
    """Validate a ``[hardware]`` table for a ``links``-link snake (defaults filled in:
    yaw servos 1..n-1, pitch servos n..2n-2, signs +1, offsets 0, Protocol 1.0 at 1 Mbps,
    100 Hz, alpha = pi/120, K_P = 4, K_I = 0.1 (section 5), odometry)."""
    section = read_table(HardwareSection, raw, "hardware", {"links - 1": links - 1})
    repeated = sorted(set(section.yaw_ids) & set(section.pitch_ids))
    if repeated:
        raise ConfigurationError("hardware.pitch_ids", f"servo ids {repeated} are also yaw servos")
    for key in ("yaw_signs", "pitch_signs"):
        values = getattr(section, key)
        if any(v not in (1.0, -1.0) for v in values):
            raise ConfigurationError(f"hardware.{key}", f"must hold 1 or -1, got {list(values)}")
    return replace(section, protocol=int(section.protocol))


def ros_section(raw: object, links: int) -> RosSection:
    """Validate a ``[ros]`` table for a ``links``-link snake (defaults filled in: joints
    ``yaw_joint_1..``, ``pitch_joint_2..``, ros2_control's topic names)."""
    section = read_table(RosSection, raw, "ros", {"links - 1": links - 1})
    repeated = sorted(set(section.yaw_joints) & set(section.pitch_joints))
    if repeated:
        raise ConfigurationError("ros.pitch_joints", f"joints {repeated} are also yaw joints")
    return section


def _simulation(raw: object) -> SimulationSection:
    simulation = read_table(SimulationSection, raw, "simulation")
    if simulation.dt > simulation.duration:
        raise ConfigurationError(
            "simulation.dt",
            f"{simulation.dt} s is longer than simulation.duration = {simulation.duration} s",
        )
    return simulation


MAX_LISTED_MODES = 100_000
"""Most modes a search may list per decision: the exact searches and random switching
consider every mode, so beyond this a scenario needs ``search = "local"``."""


def _check_search(
    links: int,
    controller: ControllerSection,
    simulation: SimulationSection,
    planner: PlannerSection,
) -> None:
    """Refuse a strategy that would list more modes per decision than can be listed."""
    count = n_modes(links)
    if count <= MAX_LISTED_MODES:
        return
    if simulation.strategy == "planned" and planner.changes is None:
        raise ConfigurationError(
            "planner.changes",
            f"unset, the planner pairs all {count} modes of a {links}-link snake with its "
            f"motions at every decision; at most {MAX_LISTED_MODES} can be listed: set "
            "[planner] changes (a local planner)",
        )
    if simulation.strategy == "optimal" and controller.search != "local":
        raise ConfigurationError(
            "controller.search",
            f"{controller.search!r} considers all {count} modes of a {links}-link snake at "
            f'every decision; at most {MAX_LISTED_MODES} can be listed: use search = "local"',
        )
    if simulation.strategy == "random":
        raise ConfigurationError(
            "simulation.strategy",
            f"random switching draws among all {count} modes of a {links}-link snake; at most "
            f'{MAX_LISTED_MODES} can be listed: use "optimal" with search = "local", or "fixed"',
        )


def _check_timing(controller: ControllerSection, simulation: SimulationSection) -> None:
    """Refuse timing that would run out of memory, never finish, or truncate silently."""
    if simulation.duration / simulation.dt > MAX_SAMPLES:
        raise ConfigurationError(
            "simulation.dt",
            f"{simulation.dt!r} s over simulation.duration = {simulation.duration!r} s makes "
            f"{simulation.duration / simulation.dt:.3g} samples; expected at most {MAX_SAMPLES}",
        )
    if controller.prediction_step > controller.switch_period:
        raise ConfigurationError(
            "controller.prediction_step",
            f"{controller.prediction_step!r} s is longer than controller.switch_period = "
            f"{controller.switch_period!r} s: each prediction would be a single RK4 step",
        )
    horizon = min(controller.horizon or controller.switch_period, simulation.duration)
    if controller.horizon is not None and controller.prediction_step > controller.horizon:
        raise ConfigurationError(
            "controller.horizon",
            f"{controller.horizon!r} s is shorter than controller.prediction_step = "
            f"{controller.prediction_step!r} s",
        )
    if horizon / controller.prediction_step > MAX_PREDICTION_STEPS:
        raise ConfigurationError(
            "controller.prediction_step",
            f"{controller.prediction_step!r} s over a horizon of {horizon!r} s makes "
            f"{horizon / controller.prediction_step:.3g} RK4 steps per prediction; expected at "
            f"most {MAX_PREDICTION_STEPS}",
        )


def _check_modes(links: int, initial_mode: int, simulation: SimulationSection) -> None:
    count = n_modes(links)
    for key, value in (
        ("initial.mode", initial_mode),
        ("simulation.fixed_mode", simulation.fixed_mode),
    ):
        if not 1 <= value <= count:
            raise ConfigurationError(
                key, f"mode {value} is out of range; a {links}-link snake has modes 1..{count}"
            )


def keys_markdown() -> str:
    """The Markdown tables of every scenario key, from the sections' declarations (the
    tables of docs/snake.md: ``docs/snippets/snake-scenario-keys.md``)."""
    tables = [
        settings_table(RobotSection, "robot"),
        settings_table(SnakeGeometry, "robot").split("\n", 2)[2],
    ]
    parts = ["".join(tables)]
    for section, name in (
        (InitialSection, "initial"),
        (DesiredSection, "desired"),
        (ObstacleSection, "obstacle"),
        (ControllerSection, "controller"),
        (PlantSection, "plant"),
        (SimulationSection, "simulation"),
        (PlannerSection, "planner"),
    ):
        parts.append(settings_table(section, name))
    return "\n".join(parts)


def hardware_keys_markdown() -> str:
    """The Markdown table of the ``[hardware]`` keys (docs/snake.md:
    ``docs/snippets/snake-hardware-keys.md``)."""
    return settings_table(HardwareSection, "hardware")


def ros_keys_markdown() -> str:
    """The Markdown table of the ``[ros]`` keys (docs/ros.md:
    ``docs/snippets/snake-ros-keys.md``)."""
    return settings_table(RosSection, "ros")
