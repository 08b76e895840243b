"""Rover scenario files (TOML): the rover, its start, the path, the controller, the run.

.. code-block:: toml

    [robot]       # leg_length, leg_radius [m], joint_limit_deg
    [initial]     # pose (3: x, y, theta), joints (one per leg, rad), mode (default 1)
    [desired]     # rate (3): w_d(t) = pose(0) + rate t
    [controller]  # K, k_n, b, barrier, c_s, switch_period, prediction_step
    [simulation]  # duration, dt, strategy, fixed_mode, seed, singular_det, backend

Every key has a default (the bundled ``walk`` scenario's values); an unknown table or
key, a value of the wrong type or out of range is refused with a
[`hybridkit.errors.ConfigurationError`][hybridkit.errors.ConfigurationError] naming it.
"""

from __future__ import annotations

import tomllib
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

from hybridkit import BACKENDS, Backend, read_table, setting, settings_table
from hybridkit.errors import ConfigurationError

Strategy = Literal["fixed", "random", "optimal", "planned"]
STRATEGIES: tuple[Strategy, ...] = ("fixed", "random", "optimal", "planned")

LEGS = 6
"""The rover's legs, one yaw joint each."""


@dataclass(frozen=True)
class RobotSection:
    """``[robot]``: the legs and their yaw joints' limit."""

    leg_length: float = setting(0.15, help="hip to wheel", above=0.0, unit="m")
    leg_radius: float = setting(0.02, help="leg body radius", above=0.0, unit="m")
    joint_limit_deg: float = setting(
        50.0, help="yaw joint limit", above=0.0, maximum=180.0, unit="deg"
    )


@dataclass(frozen=True)
class InitialSection:
    """``[initial]``: the start."""

    pose: tuple[float, float, float] = setting(
        (0.0, 0.0, 0.0), help="`w(0) = (x, y, theta)`", kind="vector", length=3,
        unit="m, m, rad",
    )  # fmt: skip
    joints: tuple[float, ...] = setting(
        (0.0,) * LEGS, help="`phi(0)`, one per leg", kind="vector", length=LEGS, unit="rad"
    )
    mode: int = setting(1, help="the mode in force before the first decision", kind="integer",
                        minimum=1)  # fmt: skip


@dataclass(frozen=True)
class DesiredSection:
    """``[desired]``: ``w_d(t) = pose(0) + rate t``."""

    rate: tuple[float, float, float] = setting(
        (0.02, 0.0, 0.0), help="`w'_d`", kind="vector", length=3, unit="m/s, m/s, rad/s"
    )


@dataclass(frozen=True)
class ControllerSection:
    """``[controller]``: eq. (5)'s gains, the cost's weights, ``c_s``, ``Delta T``."""

    K: float = setting(1.0, help="feedback gain of eq. (5)", above=0.0, unit="1/s")
    k_n: float = setting(-2.0, help="null-space gain of eq. (5), < 0 (decreases `V`)")
    b: float = setting(0.01, help="singularity weight", above=0.0)
    barrier: float = setting(1.0, help="joint-range barrier weight", above=0.0)
    c_s: float = setting(1e-4, help="threshold of eq. (12)", above=0.0)
    switch_period: float = setting(0.5, help="`Delta T`", above=0.0, unit="s")
    prediction_step: float = setting(
        0.05, help="RK4 step of the prediction, <= `switch_period`", above=0.0, unit="s"
    )


@dataclass(frozen=True)
class SimulationSection:
    """``[simulation]``: the run."""

    duration: float = setting(60.0, help="simulated time", above=0.0, unit="s")
    dt: float = setting(0.1, help="sampling period", above=0.0, unit="s")
    strategy: Strategy = setting(
        "optimal", help="how modes are chosen", kind="choice", choices=STRATEGIES
    )
    fixed_mode: int = setting(1, help="mode of the fixed strategy", kind="integer", minimum=1)
    seed: int = setting(0, help="seed of the random strategy", kind="integer", minimum=0)
    singular_det: float = setting(
        1e-6, help="`det(A~^T A~)` at which a run ends as near-singular", above=0.0
    )
    backend: Backend = setting(
        "auto",
        help="what runs the predictions and the flow: `auto`, `numba` or `numpy` (never compiles)",
        kind="choice",
        choices=BACKENDS,
    )


@dataclass(frozen=True)
class PlannerSection:
    """``[planner]``: the path speeds the ``planned`` strategy chooses with the mode
    ([`hybridkit.PlannedScheduler`][hybridkit.scheduling.planned.PlannedScheduler])."""

    speeds: tuple[float, ...] = setting(
        (0.0, 0.5, 1.0), help="path speeds, times `[desired] rate` (0 waits)", kind="vector"
    )
    progress_weight: float = setting(
        1.0, help="`lambda`: what a second of the path not gained costs", minimum=0.0
    )
    time_allowance: float = setting(
        1.5, help="a planned run may last this many times `simulation.duration`", minimum=1.0
    )
    lookahead: int = setting(
        1, help="switching periods a first pair is judged over", kind="integer", minimum=1
    )
    beam: int = setting(
        3, help="with `lookahead` > 1, the cheapest pairs carried on", kind="integer", minimum=1
    )


SECTIONS: dict[str, type[Any]] = {
    "robot": RobotSection,
    "initial": InitialSection,
    "desired": DesiredSection,
    "controller": ControllerSection,
    "simulation": SimulationSection,
    "planner": PlannerSection,
}
"""Each table of a rover scenario and the section that declares its keys."""


@dataclass(frozen=True)
class RoverScenario:
    """A validated scenario: one section per table."""

    robot: RobotSection
    initial: InitialSection
    desired: DesiredSection
    controller: ControllerSection
    simulation: SimulationSection
    planner: PlannerSection = PlannerSection()
    name: str = "scenario"

    @property
    def strategy(self) -> Strategy:
        """The simulation's strategy."""
        return self.simulation.strategy


def parse_scenario(data: Mapping[str, Any], name: str = "scenario") -> RoverScenario:
    """Validate a scenario read into nested mappings (see the module doc)."""
    unknown = sorted(set(data) - set(SECTIONS))
    if unknown:
        raise ConfigurationError(unknown[0], f"unknown table; expected one of {list(SECTIONS)}")
    tables = {
        table: read_table(section, data.get(table, {}), table)
        for table, section in SECTIONS.items()
    }
    controller = tables["controller"]
    if controller.k_n >= 0:
        raise ConfigurationError(
            "controller.k_n",
            f"must be < 0 (the null-space term then decreases V), got {controller.k_n}",
        )
    if controller.prediction_step > controller.switch_period:
        raise ConfigurationError(
            "controller.prediction_step", "must not exceed controller.switch_period"
        )
    speeds = tables["planner"].speeds
    if not speeds or len(set(speeds)) != len(speeds):
        raise ConfigurationError(
            "planner.speeds", f"must list at least one speed, none twice, got {list(speeds)}"
        )
    return RoverScenario(**tables, name=name)


def load_scenario(path: Path | str) -> RoverScenario:
    """Read and validate a scenario file."""
    path = Path(path)
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except OSError as error:
        raise ConfigurationError(str(path), f"cannot be read: {error.strerror}") from error
    except (UnicodeDecodeError, tomllib.TOMLDecodeError) as error:
        raise ConfigurationError(str(path), f"is not a UTF-8 TOML file: {error}") from error
    return parse_scenario(data, path.stem)


def bundled_scenario(name: str) -> Path:
    """The path of a scenario shipped with the package (``walk``)."""
    return Path(__file__).parent / "scenarios" / f"{name}.toml"


def keys_markdown() -> str:
    """The Markdown tables of every scenario key (docs/rover.md:
    ``docs/snippets/rover-scenario-keys.md``)."""
    return "\n".join(settings_table(section, name) for name, section in SECTIONS.items())
