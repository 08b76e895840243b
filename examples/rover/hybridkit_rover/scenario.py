"""Rover scenario files (TOML): the rover, its start, the path, the controller, the run.

.. code-block:: toml

    [robot]       # leg_length, leg_radius [m], joint_limit_deg
    [initial]     # pose (3: x, y, theta), joints (one per leg, rad), mode (default 1)
    [desired]     # rate (3): w_d(t) = pose(0) + rate t
    [controller]  # K, k_n, b, barrier, c_s, switch_period, prediction_step
    [simulation]  # duration, dt, strategy, fixed_mode, seed, singular_det

Every key has a default (the bundled ``walk`` scenario's values); an unknown table or
key, a value of the wrong type or out of range is refused with a
:class:`hybridkit.errors.ConfigurationError` naming it.
"""

from __future__ import annotations

import math
import tomllib
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

from hybridkit.errors import ConfigurationError

Strategy = Literal["fixed", "random", "optimal"]
STRATEGIES: tuple[Strategy, ...] = ("fixed", "random", "optimal")

_SCHEMA: dict[str, dict[str, Any]] = {
    "robot": {"leg_length": 0.15, "leg_radius": 0.02, "joint_limit_deg": 50.0},
    "initial": {"pose": [0.0, 0.0, 0.0], "joints": [0.0] * 6, "mode": 1},
    "desired": {"rate": [0.02, 0.0, 0.0]},
    "controller": {
        "K": 1.0,
        "k_n": -2.0,
        "b": 0.01,
        "barrier": 1.0,
        "c_s": 1e-4,
        "switch_period": 0.5,
        "prediction_step": 0.05,
    },
    "simulation": {
        "duration": 60.0,
        "dt": 0.1,
        "strategy": "optimal",
        "fixed_mode": 1,
        "seed": 0,
        "singular_det": 1e-6,
    },
}
_POSITIVE = {
    "leg_length",
    "leg_radius",
    "joint_limit_deg",
    "K",
    "b",
    "barrier",
    "c_s",
    "switch_period",
    "prediction_step",
    "duration",
    "dt",
    "singular_det",
}


@dataclass(frozen=True)
class RoverScenario:
    """A validated scenario: one attribute per table, each a key -> value mapping."""

    robot: Mapping[str, Any]
    initial: Mapping[str, Any]
    desired: Mapping[str, Any]
    controller: Mapping[str, Any]
    simulation: Mapping[str, Any]
    name: str = "scenario"

    @property
    def strategy(self) -> Strategy:
        """The simulation's strategy."""
        value: Strategy = self.simulation["strategy"]
        return value


def _value(where: str, value: Any, default: Any) -> Any:
    if isinstance(default, list):
        if not isinstance(value, list) or len(value) != len(default):
            raise ConfigurationError(
                where, f"must be a list of {len(default)} numbers, got {value!r}"
            )
        return [_value(where, v, 0.0) for v in value]
    if isinstance(default, str):
        if value not in STRATEGIES:
            raise ConfigurationError(where, f"must be one of {list(STRATEGIES)}, got {value!r}")
        return value
    if isinstance(default, int):
        if isinstance(value, bool) or not isinstance(value, int) or value < 0:
            raise ConfigurationError(where, f"must be an integer >= 0, got {value!r}")
        return value
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise ConfigurationError(where, f"must be a finite number, got {value!r}")
    return float(value)


def parse_scenario(data: Mapping[str, Any], name: str = "scenario") -> RoverScenario:
    """Validate a scenario read into nested mappings (see the module doc)."""
    unknown = sorted(set(data) - set(_SCHEMA))
    if unknown:
        raise ConfigurationError(unknown[0], f"unknown table; expected one of {list(_SCHEMA)}")
    tables: dict[str, dict[str, Any]] = {}
    for table, defaults in _SCHEMA.items():
        raw = data.get(table, {})
        if not isinstance(raw, Mapping):
            raise ConfigurationError(table, "must be a table")
        extra = sorted(set(raw) - set(defaults))
        if extra:
            raise ConfigurationError(
                f"{table}.{extra[0]}", f"unknown key; expected one of {sorted(defaults)}"
            )
        values = {}
        for key, default in defaults.items():
            where = f"{table}.{key}"
            value = _value(where, raw.get(key, default), default)
            if key in _POSITIVE and not value > 0:
                raise ConfigurationError(where, f"must be > 0, got {value!r}")
            values[key] = value
        tables[table] = values
    k_n = tables["controller"]["k_n"]
    if k_n >= 0:
        raise ConfigurationError(
            "controller.k_n", f"must be < 0 (the null-space term then decreases V), got {k_n}"
        )
    if tables["controller"]["prediction_step"] > tables["controller"]["switch_period"]:
        raise ConfigurationError(
            "controller.prediction_step", "must not exceed controller.switch_period"
        )
    if tables["robot"]["joint_limit_deg"] > 180.0:
        raise ConfigurationError("robot.joint_limit_deg", "must be at most 180")
    for key in ("mode", "fixed_mode"):
        table = "initial" if key == "mode" else "simulation"
        if tables[table][key] < 1:
            raise ConfigurationError(
                f"{table}.{key}", f"must be a mode number >= 1, got {tables[table][key]}"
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
