"""Scenario files: the robot, its start, the reference, the obstacle and the controller.

A scenario is a TOML file with the tables below (the schema is documented in
``docs/snake.md``); unknown keys, wrong lengths, non-positive lengths or periods and
modes out of range are refused with a :class:`hybridkit.errors.ConfigurationError`
naming the key.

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
"""

from __future__ import annotations

import dataclasses
import math
import tomllib
from collections.abc import Mapping
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any, Literal, get_args

from hybridkit import PredictionPolicy
from hybridkit.errors import ConfigurationError
from hybridkit_snake.robot import SnakeGeometry, default_joint_limit

PREDICTION_POLICIES: tuple[PredictionPolicy, ...] = get_args(PredictionPolicy)

Strategy = Literal["fixed", "random", "optimal"]
STRATEGIES: tuple[Strategy, ...] = ("fixed", "random", "optimal")
Search = Literal["exhaustive", "pruned", "local"]
SEARCHES: tuple[Search, ...] = ("exhaustive", "pruned", "local")
ObstacleTerm = Literal["center", "surface"]
OBSTACLE_TERMS: tuple[ObstacleTerm, ...] = ("center", "surface")
TransitionKind = Literal["instant", "pitch_servo"]
Infeasible = Literal["stop", "keep"]
INFEASIBLE: tuple[Infeasible, ...] = ("stop", "keep")

DEFAULT_JOINT_LIMIT = default_joint_limit(SnakeGeometry())
"""The paper robot's default yaw limit [rad]: where adjacent wheels touch, less 5 deg
(:func:`hybridkit_snake.robot.default_joint_limit`, 96.7 deg); a scenario with other
dimensions derives its own."""
"""The yaw joints' limit [rad], the hardware's (``[hardware] yaw_limit``)."""


@dataclass(frozen=True)
class RobotSection:
    """``[robot]``: number of links, dimensions [m] (``l_f``, ``l_b``, ``l_g``, ``l_w``,
    ``wheel_diameter``, ``wheel_width``), the yaw joints' limit [rad] (None: unlimited,
    the paper; by default where adjacent wheels touch, less 5 deg) and whether bodies
    (non-adjacent links, adjacent links' wheels) must stay apart."""

    links: int
    geometry: SnakeGeometry = dataclasses.field(default_factory=SnakeGeometry)
    joint_limit: float | None = DEFAULT_JOINT_LIMIT
    self_collision: bool = True


@dataclass(frozen=True)
class PlantSection:
    """``[plant]``: how the simulated robot's wheels follow a commanded mode.

    ``transition``: ``"instant"`` (the paper's assumption), ``"pitch_servo"`` (the pitch
    joints under Table 1 and eq. (14) with the ``[hardware]`` gains: 0.918 s at K_P = 4,
    K_I = 0.1) or a duration in seconds.
    """

    transition: TransitionKind | float = "instant"


@dataclass(frozen=True)
class InitialSection:
    """``[initial]``: head pose ``w(0)``, joint angles ``phi(0)`` [rad], initial mode."""

    head: tuple[float, float, float]
    joints: tuple[float, ...]
    mode: int = 1


@dataclass(frozen=True)
class DesiredSection:
    """``[desired]``: ``w_d(t) = start + rate t``."""

    start: tuple[float, float, float]
    rate: tuple[float, float, float]


@dataclass(frozen=True)
class ObstacleSection:
    """``[obstacle]``: centre ``start + velocity t`` [m], radius [m]."""

    start: tuple[float, float]
    velocity: tuple[float, float]
    radius: float


@dataclass(frozen=True)
class ControllerSection:
    """``[controller]``: gains of eq. (5), weights of eq. (9), ``c_s`` of eq. (12), ``Delta T``.

    ``search`` is how the optimal strategy solves eq. (13): ``"exhaustive"`` (the
    reference), ``"pruned"`` (the same minimiser, faster) or ``"local"`` (modes within
    ``local_changes`` toggled wheels plus ``local_random`` seeded random modes, for long
    snakes).

    ``transition_aware``: eq. (5) and the predictions use the wheels the plant has down
    (as ``[plant] transition`` says) rather than the commanded mode; ``smoothing``: seconds
    over which ``u`` is blended across each change (0: the paper's jump);
    ``obstacle_term``: ``"center"`` (eq. (9), link centres to the obstacle centre) or
    ``"surface"`` (``a sum 1/clearance`` over the widened links and the obstacle disc);
    ``joint_barrier``: the weight of the joint-range barrier term (0: off);
    ``infeasible``: what the optimal strategy does when no mode is admissible over the
    horizon: ``"stop"`` the run there, naming every candidate's violated guard, or
    ``"keep"`` the current mode while its guards hold at ``t_k`` (the behaviour before
    issue 11, kept by ``paper-original.toml``); ``horizon``: the prediction horizon of
    eq. (13) [s], the switching period if None (the paper). With wheels that take time to
    switch, a horizon of two periods lets a switch pay off after its transition.
    """

    K: float
    k_n: float
    a: float
    b: float
    c_s: float
    switch_period: float
    prediction_step: float = 0.1
    prediction: PredictionPolicy = "frozen"
    search: Search = "pruned"
    local_changes: int = 2
    local_random: int = 4
    transition_aware: bool = True
    smoothing: float = 0.0
    obstacle_term: ObstacleTerm = "center"
    joint_barrier: float = 0.0
    infeasible: Infeasible = "stop"
    horizon: float | None = None


@dataclass(frozen=True)
class SimulationSection:
    """``[simulation]``: duration and sampling [s], strategy, fixed mode, seed.

    ``singular_det``: the run ends as near-singular once ``det(A~^T A~)`` in the mode in
    force falls to this value (the eq. (9) gradient grows as ``1/det^2`` and the closed
    loop turns stiff).
    """

    duration: float
    dt: float
    strategy: Strategy = "optimal"
    fixed_mode: int = 1
    seed: int = 0
    singular_det: float = 1e-3


PoseKind = Literal["odometry", "mocap"]
ObstacleKind = Literal["scripted", "mocap"]


@dataclass(frozen=True)
class HardwareSection:
    """``[hardware]``: the servo bus and the section 5 lifting (defaults for any n).

    Servo ``yaw_ids[i]`` drives joint ``phi_{i+1}``, ``pitch_ids[i]`` the pitch joint of
    link ``i + 2``. A joint angle is ``sign * (servo angle - offset)`` [rad].
    """

    port: str | None
    baudrate: int
    protocol: int
    yaw_ids: tuple[int, ...]
    pitch_ids: tuple[int, ...]
    yaw_signs: tuple[float, ...]
    yaw_offsets: tuple[float, ...]
    pitch_signs: tuple[float, ...]
    pitch_offsets: tuple[float, ...]
    yaw_limit: float
    pitch_limit: float
    velocity_limit: float
    rate: float
    alpha: float
    K_P: float
    K_I: float
    pose: PoseKind
    max_pose_age: float
    retries: int
    mocap_rigid_body: int
    mocap_server: str
    mocap_local: str
    mocap_up_axis: Literal["y", "z"]
    obstacle: ObstacleKind = "scripted"
    mocap_obstacle_body: int = 2
    max_obstacle_age: float = 0.1

    @property
    def servo_ids(self) -> tuple[int, ...]:
        """Every servo, yaw first."""
        return self.yaw_ids + self.pitch_ids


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

    @property
    def hardware_or_default(self) -> HardwareSection:
        """The ``[hardware]`` table, or its defaults for this many links."""
        return self.hardware or hardware_section({}, self.robot.links)

    def with_overrides(
        self,
        strategy: str | None = None,
        fixed_mode: int | None = None,
        seed: int | None = None,
        duration: float | None = None,
    ) -> Scenario:
        """A copy with command-line overrides applied (and validated)."""
        values = {
            "strategy": strategy,
            "fixed_mode": fixed_mode,
            "seed": seed,
            "duration": duration,
        }
        table = dict(vars(self.simulation).items())
        table.update({k: v for k, v in values.items() if v is not None})
        simulation = _simulation(table)
        _check_modes(self.robot.links, self.initial.mode, simulation)
        _check_timing(self.controller, simulation)
        _check_search(self.robot.links, self.controller, simulation)
        return replace(self, simulation=simulation)


def n_modes(links: int) -> int:
    """Eq. (4): the number of modes of an ``links``-link snake."""
    return sum(math.comb(links - 1, j) for j in range(3, links))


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
_OPTIONAL_TABLES = ("hardware", "plant")


def parse_scenario(data: Mapping[str, Any], name: str = "scenario") -> Scenario:
    """Validate a scenario already read into nested mappings."""
    unknown = sorted(set(data) - set(_TABLES) - set(_OPTIONAL_TABLES))
    if unknown:
        raise ConfigurationError(
            unknown[0], f"unknown table; expected one of {list(_TABLES + _OPTIONAL_TABLES)}"
        )
    for table in _TABLES:
        if table not in data:
            raise ConfigurationError(table, "table is missing")
        if not isinstance(data[table], Mapping):
            raise ConfigurationError(table, "must be a table")
    defaults = SnakeGeometry()
    dimensions = {f.name: float(getattr(defaults, f.name)) for f in dataclasses.fields(defaults)}
    robot_table = _Table(
        "robot", data["robot"], {"links", "joint_limit", "self_collision", *dimensions}
    )
    links = robot_table.integer("links", minimum=4)
    geometry = SnakeGeometry(
        **{key: robot_table.positive(key, default) for key, default in dimensions.items()}
    )
    robot = RobotSection(
        links,
        geometry,
        _joint_limit(robot_table, geometry),
        robot_table.boolean("self_collision", True),
    )
    initial_table = _Table("initial", data["initial"], {"head", "joints", "mode"})
    initial = InitialSection(
        _triple(initial_table.vector("head", 3)),
        tuple(initial_table.vector("joints", links - 1)),
        initial_table.integer("mode", default=1),
    )
    desired_table = _Table("desired", data["desired"], {"start", "rate"})
    desired = DesiredSection(
        _triple(desired_table.vector("start", 3)), _triple(desired_table.vector("rate", 3))
    )
    obstacle_table = _Table("obstacle", data["obstacle"], {"start", "velocity", "radius"})
    start, velocity = obstacle_table.vector("start", 2), obstacle_table.vector("velocity", 2)
    obstacle = ObstacleSection(
        (start[0], start[1]), (velocity[0], velocity[1]), obstacle_table.positive("radius")
    )
    controller_table = _Table(
        "controller",
        data["controller"],
        {
            "K",
            "k_n",
            "a",
            "b",
            "c_s",
            "switch_period",
            "prediction_step",
            "prediction",
            "search",
            "local_changes",
            "local_random",
            "transition_aware",
            "smoothing",
            "obstacle_term",
            "joint_barrier",
            "infeasible",
            "horizon",
        },
    )
    controller = ControllerSection(
        K=controller_table.positive("K"),
        k_n=controller_table.number("k_n"),
        a=controller_table.positive("a"),
        b=controller_table.positive("b"),
        c_s=controller_table.positive("c_s"),
        switch_period=controller_table.positive("switch_period"),
        prediction_step=controller_table.positive("prediction_step", 0.1),
        prediction=controller_table.choice("prediction", PREDICTION_POLICIES, "frozen"),
        search=controller_table.choice("search", SEARCHES, "pruned"),
        local_changes=controller_table.integer("local_changes", default=2, minimum=1),
        local_random=controller_table.integer("local_random", default=4, minimum=0),
        transition_aware=controller_table.boolean("transition_aware", True),
        smoothing=controller_table.non_negative("smoothing", 0.0),
        obstacle_term=controller_table.choice("obstacle_term", OBSTACLE_TERMS, "center"),
        joint_barrier=controller_table.non_negative("joint_barrier", 0.0),
        infeasible=controller_table.choice("infeasible", INFEASIBLE, "stop"),
        horizon=(controller_table.positive("horizon") if "horizon" in data["controller"] else None),
    )
    simulation = _simulation(data["simulation"])
    _check_modes(links, initial.mode, simulation)
    _check_timing(controller, simulation)
    _check_search(links, controller, simulation)
    hardware = None
    if "hardware" in data:
        if not isinstance(data["hardware"], Mapping):
            raise ConfigurationError("hardware", "must be a table")
        hardware = hardware_section(data["hardware"], links)
    plant = PlantSection()
    if "plant" in data:
        if not isinstance(data["plant"], Mapping):
            raise ConfigurationError("plant", "must be a table")
        plant = _plant(data["plant"], controller)
    return Scenario(
        robot, initial, desired, obstacle, controller, simulation, name, hardware, plant
    )


def _joint_limit(table: _Table, geometry: SnakeGeometry) -> float | None:
    default = default_joint_limit(geometry)
    value = table.raw.get("joint_limit", default)
    if value is False:
        return None
    limit = table.number("joint_limit", default)
    if not 0.0 < limit <= math.pi:
        raise ConfigurationError(
            "robot.joint_limit",
            f"must be in (0, pi] rad per yaw joint, or false for none; got {value!r}",
        )
    return limit


def _plant(raw: Mapping[str, Any], controller: ControllerSection) -> PlantSection:
    table = _Table("plant", raw, {"transition"})
    value = raw.get("transition", "instant")
    if isinstance(value, str):
        return PlantSection(table.choice("transition", ("instant", "pitch_servo"), "instant"))
    seconds = table.number("transition")
    if not 0.0 <= seconds < controller.switch_period:
        raise ConfigurationError(
            "plant.transition",
            f'must be "instant", "pitch_servo" or seconds in [0, switch_period = '
            f"{controller.switch_period:g}); got {value!r}",
        )
    return PlantSection(seconds)


_HARDWARE_KEYS = {
    "port",
    "baudrate",
    "protocol",
    "yaw_ids",
    "pitch_ids",
    "yaw_signs",
    "yaw_offsets",
    "pitch_signs",
    "pitch_offsets",
    "yaw_limit",
    "pitch_limit",
    "velocity_limit",
    "rate",
    "alpha",
    "K_P",
    "K_I",
    "pose",
    "max_pose_age",
    "retries",
    "mocap_rigid_body",
    "mocap_server",
    "mocap_local",
    "mocap_up_axis",
    "obstacle",
    "mocap_obstacle_body",
    "max_obstacle_age",
}


def hardware_section(raw: Mapping[str, Any], links: int) -> HardwareSection:
    """Validate a ``[hardware]`` table for a ``links``-link snake (defaults filled in).

    Defaults: yaw servos 1..n-1, pitch servos n..2n-2, signs +1, offsets 0, Protocol 1.0
    at 1 Mbps, 100 Hz, alpha = pi/120, K_P = 4, K_I = 0.1 (section 5), odometry.
    """
    table = _Table("hardware", raw, _HARDWARE_KEYS)
    joints = links - 1
    port = raw.get("port")
    if port is not None and (not isinstance(port, str) or not port):
        raise ConfigurationError("hardware.port", f"must be a device path, got {port!r}")
    protocol = table.number("protocol", 1.0)
    if protocol not in (1.0, 2.0):
        raise ConfigurationError("hardware.protocol", f"must be 1.0 or 2.0, got {protocol!r}")
    yaw_ids = table.ids("yaw_ids", joints, range(1, joints + 1))
    pitch_ids = table.ids("pitch_ids", joints, range(joints + 1, 2 * joints + 1))
    repeated = sorted(set(yaw_ids) & set(pitch_ids))
    if repeated:
        raise ConfigurationError("hardware.pitch_ids", f"servo ids {repeated} are also yaw servos")
    signs = {}
    for key in ("yaw_signs", "pitch_signs"):
        values = table.vector(key, joints, [1.0] * joints)
        if any(v not in (1.0, -1.0) for v in values):
            raise ConfigurationError(f"hardware.{key}", f"must hold 1 or -1, got {values}")
        signs[key] = tuple(values)
    pose = table.choice("pose", ("odometry", "mocap"), "odometry")
    return HardwareSection(
        port=port,
        baudrate=table.integer("baudrate", default=1_000_000, minimum=9600),
        protocol=int(protocol),
        yaw_ids=yaw_ids,
        pitch_ids=pitch_ids,
        yaw_signs=signs["yaw_signs"],
        yaw_offsets=tuple(table.vector("yaw_offsets", joints, [0.0] * joints)),
        pitch_signs=signs["pitch_signs"],
        pitch_offsets=tuple(table.vector("pitch_offsets", joints, [0.0] * joints)),
        yaw_limit=table.positive("yaw_limit", math.radians(150.0)),
        pitch_limit=table.positive("pitch_limit", math.radians(30.0)),
        velocity_limit=table.positive("velocity_limit", 2.0),
        rate=table.positive("rate", 100.0),
        alpha=table.positive("alpha", math.pi / 120),
        K_P=table.positive("K_P", 4.0),
        K_I=table.positive("K_I", 0.1),
        pose=pose,
        max_pose_age=table.positive("max_pose_age", 0.1),
        retries=table.integer("retries", default=3, minimum=1),
        mocap_rigid_body=table.integer("mocap_rigid_body", default=1, minimum=0),
        mocap_server=str(table.choice_text("mocap_server", "127.0.0.1")),
        mocap_local=str(table.choice_text("mocap_local", "127.0.0.1")),
        mocap_up_axis=table.choice("mocap_up_axis", ("y", "z"), "y"),
        obstacle=table.choice("obstacle", ("scripted", "mocap"), "scripted"),
        mocap_obstacle_body=table.integer("mocap_obstacle_body", default=2, minimum=0),
        max_obstacle_age=table.positive("max_obstacle_age", 0.1),
    )


def _simulation(raw: Mapping[str, Any]) -> SimulationSection:
    table = _Table(
        "simulation", raw, {"duration", "dt", "strategy", "fixed_mode", "seed", "singular_det"}
    )
    duration, dt = table.positive("duration"), table.positive("dt")
    if dt > duration:
        raise ConfigurationError(
            "simulation.dt", f"{dt} s is longer than simulation.duration = {duration} s"
        )
    return SimulationSection(
        duration,
        dt,
        table.choice("strategy", STRATEGIES, "optimal"),
        table.integer("fixed_mode", default=1),
        table.integer("seed", default=0, minimum=0),
        table.positive("singular_det", 1e-3),
    )


MAX_SAMPLES = 10_000_000
"""Most samples a run may record (``duration / dt``), as ``hybridkit.simulate`` allows."""

MAX_PREDICTION_STEPS = 100_000
"""Most RK4 steps one prediction may take (``switch_period / prediction_step``)."""


MAX_LISTED_MODES = 100_000
"""Most modes a search may list per decision: the exact searches and random switching
consider every mode, so beyond this a scenario needs ``search = "local"``."""


def _check_search(links: int, controller: ControllerSection, simulation: SimulationSection) -> None:
    """Refuse a strategy that would list more modes per decision than can be listed."""
    count = n_modes(links)
    if count <= MAX_LISTED_MODES:
        return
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


def _triple(values: list[float]) -> tuple[float, float, float]:
    return (values[0], values[1], values[2])


class _Table:
    """Typed access to one table, remembering which keys were read."""

    def __init__(self, name: str, raw: Mapping[str, Any], allowed: set[str]) -> None:
        self.name = name
        self.raw = raw
        unknown = sorted(set(raw) - allowed)
        if unknown:
            raise ConfigurationError(
                f"{name}.{unknown[0]}", f"unknown key; expected one of {sorted(allowed)}"
            )

    def _get(self, key: str, default: Any) -> Any:
        if key in self.raw:
            return self.raw[key]
        if default is None:
            raise ConfigurationError(f"{self.name}.{key}", "is missing")
        return default

    def number(self, key: str, default: float | None = None) -> float:
        value = self._get(key, default)
        if (
            isinstance(value, bool)
            or not isinstance(value, (int, float))
            or not math.isfinite(value)
        ):
            raise ConfigurationError(
                f"{self.name}.{key}", f"must be a finite number, got {value!r}"
            )
        return float(value)

    def positive(self, key: str, default: float | None = None) -> float:
        value = self.number(key, default)
        if value <= 0:
            raise ConfigurationError(f"{self.name}.{key}", f"must be > 0, got {value!r}")
        return value

    def non_negative(self, key: str, default: float | None = None) -> float:
        value = self.number(key, default)
        if value < 0:
            raise ConfigurationError(f"{self.name}.{key}", f"must be >= 0, got {value!r}")
        return value

    def boolean(self, key: str, default: bool) -> bool:
        value = self._get(key, default)
        if not isinstance(value, bool):
            raise ConfigurationError(f"{self.name}.{key}", f"must be true or false, got {value!r}")
        return value

    def integer(self, key: str, default: int | None = None, minimum: int | None = None) -> int:
        value = self._get(key, default)
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigurationError(f"{self.name}.{key}", f"must be an integer, got {value!r}")
        if minimum is not None and value < minimum:
            raise ConfigurationError(f"{self.name}.{key}", f"must be >= {minimum}, got {value}")
        return value

    def ids(self, key: str, length: int, default: range) -> tuple[int, ...]:
        value = self._get(key, list(default))
        if not isinstance(value, list) or len(value) != length:
            got = f"{len(value)} values" if isinstance(value, list) else repr(value)
            raise ConfigurationError(
                f"{self.name}.{key}", f"must be a list of {length} servo ids, got {got}"
            )
        if any(isinstance(v, bool) or not isinstance(v, int) or not 0 <= v <= 252 for v in value):
            raise ConfigurationError(
                f"{self.name}.{key}", f"must hold servo ids in 0..252, got {value}"
            )
        if len(set(value)) != len(value):
            raise ConfigurationError(f"{self.name}.{key}", f"repeats a servo id: {value}")
        return tuple(value)

    def choice_text(self, key: str, default: str) -> str:
        value = self._get(key, default)
        if not isinstance(value, str) or not value:
            raise ConfigurationError(
                f"{self.name}.{key}", f"must be a non-empty string, got {value!r}"
            )
        return value

    def vector(self, key: str, length: int, default: list[float] | None = None) -> list[float]:
        value = self._get(key, default)
        if not isinstance(value, list) or len(value) != length:
            got = f"{len(value)} values" if isinstance(value, list) else repr(value)
            raise ConfigurationError(
                f"{self.name}.{key}", f"must be a list of {length} numbers, got {got}"
            )
        for item in value:
            if (
                isinstance(item, bool)
                or not isinstance(item, (int, float))
                or not math.isfinite(item)
            ):
                raise ConfigurationError(
                    f"{self.name}.{key}", f"must hold finite numbers, got {item!r}"
                )
        return [float(v) for v in value]

    def choice(self, key: str, choices: tuple[Any, ...], default: str) -> Any:
        value = self._get(key, default)
        if value not in choices:
            raise ConfigurationError(
                f"{self.name}.{key}", f"must be one of {list(choices)}, got {value!r}"
            )
        return value
