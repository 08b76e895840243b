"""Sweep specifications: which scenario, which strategies, which keys vary and how.

.. code-block:: toml

    [sweep]
    scenario = "paper"                  # a bundled name, or a path (relative to this file)
    runs = 500                          # draws per strategy (a pure grid ignores it)
    seed = 1                            # the master seed
    strategies = ["fixed", "random", "optimal"]
    scenes = { from = 300 }             # optional: only some of the scenes (held out)

    [vary]                              # scenario keys; a list is a grid, a table a draw
    "obstacle.radius" = { uniform = [0.01, 0.06] }
    "obstacle.velocity" = { choice = [[0.0055, 0.0045], [0.011, 0.009]] }
    "obstacle.start.0" = { uniform = [-0.8, -0.4] }   # one component of a vector key
    "simulation.duration" = [60.0]

Draws are ``uniform = [low, high]``, ``normal = [mean, sd]`` or ``choice = [...]``. The
runs are every strategy times every grid point times ``runs`` draws (one when nothing
is drawn). The scenes are paired: scene ``i`` (a grid point and a draw) gets the
``i``-th seed of ``SeedSequence(seed)``, its draws and its simulation seed come from
it, and every strategy runs it (run ``"<strategy>-<i>"``; the strategy is not in the
draw), so strategies are compared on the same scenes and a sweep's table does not
depend on how it is run.
Every run's scenario is built and validated before any run starts, so an unknown key,
a bad distribution or an out-of-range value is refused naming the key.
"""

from __future__ import annotations

import copy
import hashlib
import json
import math
import tomllib
from collections.abc import Mapping
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from hybridkit import SweepRun, spawn_seeds, sweep_grid
from hybridkit.errors import ConfigurationError
from hybridkit_snake.arguments import scenario_path
from hybridkit_snake.scenario import STRATEGIES, Scenario, Strategy, parse_scenario

DISTRIBUTIONS = ("uniform", "normal", "choice")


@dataclass(frozen=True)
class SweepSpec:
    """A validated sweep specification (see the module docstring)."""

    base: Mapping[str, Any]
    scenario_name: str
    runs: int
    seed: int
    strategies: tuple[Strategy, ...]
    grid: Mapping[str, list[Any]]
    draws: Mapping[str, tuple[str, Any]]
    scenes: tuple[int, ...] | None = None
    """The scene indices run (every scene when None)."""

    @property
    def identity(self) -> str:
        """A hash of everything that decides the runs' rows: the base scenario, the
        strategies, the grid, the draws, the number of runs, the master seed and how
        scenes are drawn (paired)."""
        content = {
            "pairing": "scene",
            "base": self.base,
            "scenario": self.scenario_name,
            "runs": self.runs,
            "seed": self.seed,
            "strategies": list(self.strategies),
            "grid": self.grid,
            "draws": {key: [kind, list(argument)] for key, (kind, argument) in self.draws.items()},
        }
        if self.scenes is not None:
            content["scenes"] = list(self.scenes)
        text = json.dumps(content, sort_keys=True, default=str)
        return "sweep-" + hashlib.sha256(text.encode()).hexdigest()[:16]

    @property
    def varied(self) -> tuple[str, ...]:
        """The varied keys, as named in the spec."""
        return (*self.grid, *self.draws)

    @property
    def scene_count(self) -> int:
        """How many scenes the sweep draws: every grid point times ``runs`` draws."""
        return len(sweep_grid(self.grid)) * (self.runs if self.draws else 1)

    def sweep_runs(self) -> list[SweepRun]:
        """Every run, in order (strategy by strategy, scene by scene), with its
        parameters and seed: scene ``i``'s draws and seed are the same for every
        strategy, and the same whether or not ``scenes`` selects it."""
        points = sweep_grid(self.grid)
        per_point = self.runs if self.draws else 1
        scenes = self.scene_count
        seeds = spawn_seeds(self.seed, scenes)
        drawn = []
        for scene in range(scenes):
            rng = np.random.default_rng(seeds[scene])
            drawn.append(
                {key: _draw(rng, kind, argument) for key, (kind, argument) in self.draws.items()}
            )
        return [
            SweepRun(
                f"{strategy}-{scene:06d}",
                {"strategy": strategy, **points[scene // per_point], **drawn[scene]},
                seeds[scene],
            )
            for strategy in self.strategies
            for scene in (range(scenes) if self.scenes is None else self.scenes)
        ]

    def scenario_of(self, parameters: Mapping[str, Any], seed: int) -> Scenario:
        """The scenario of one run (raises ConfigurationError naming a bad key)."""
        return parse_scenario(apply(self.base, parameters, seed), self.scenario_name)


def apply(base: Mapping[str, Any], parameters: Mapping[str, Any], seed: int) -> dict[str, Any]:
    """The scenario data with ``parameters`` (dotted keys, and ``strategy``) and ``seed``."""
    data = copy.deepcopy(dict(base))
    for key, value in parameters.items():
        if key == "strategy":
            data["simulation"]["strategy"] = value
            continue
        table, name, *component = key.split(".")
        if component:  # TABLE.KEY.INDEX: one entry of a vector
            vector = list(data.setdefault(table, {})[name])
            vector[int(component[0])] = value
            data[table][name] = vector
        else:
            data.setdefault(table, {})[name] = value
    data["simulation"]["seed"] = seed % 2**31
    return data


def _draw(rng: np.random.Generator, kind: str, argument: Any) -> Any:
    if kind == "uniform":
        return float(rng.uniform(argument[0], argument[1]))
    if kind == "normal":
        return float(rng.normal(argument[0], argument[1]))
    return argument[int(rng.integers(len(argument)))]


def load_sweep_spec(path: Path | str) -> SweepSpec:
    """Read and validate a sweep file: every run's scenario is built once to check it."""
    path = Path(path)
    try:
        data = tomllib.loads(path.read_bytes().decode("utf-8"))
    except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError) as error:
        raise ConfigurationError(
            str(path), f"is not a readable TOML sweep file: {error}"
        ) from error
    spec = parse_sweep_spec(data, path.parent)
    for run in spec.sweep_runs():
        try:
            spec.scenario_of(run.parameters, run.seed)
        except ConfigurationError as error:
            values = ", ".join(f"{k} = {v!r}" for k, v in run.parameters.items())
            raise ConfigurationError(
                error.key, f"{error.problem} (in run {run.run_id}: {values})"
            ) from error
    return spec


def parse_sweep_spec(data: Mapping[str, Any], folder: Path = Path(".")) -> SweepSpec:
    """Validate a sweep file's tables (the runs' scenarios are checked by
    [`load_sweep_spec`][hybridkit_snake.sweep_spec.load_sweep_spec])."""
    unknown = sorted(set(data) - {"sweep", "vary"})
    if unknown:
        raise ConfigurationError(unknown[0], "unknown table; expected [sweep] and [vary]")
    sweep = data.get("sweep")
    if not isinstance(sweep, Mapping):
        raise ConfigurationError("sweep", "table is missing")
    extra = sorted(set(sweep) - {"scenario", "runs", "seed", "strategies", "scenes"})
    if extra:
        raise ConfigurationError(
            f"sweep.{extra[0]}", "unknown key; expected scenario, runs, seed, strategies, scenes"
        )
    name = sweep.get("scenario")
    if not isinstance(name, str) or not name:
        raise ConfigurationError("sweep.scenario", f"must be a scenario name or path, got {name!r}")
    candidate = folder / name
    try:
        file = candidate if candidate.is_file() else scenario_path(name)
    except ConfigurationError as error:
        raise ConfigurationError("sweep.scenario", f"{name!r} cannot be read: {error}") from None
    try:
        base = tomllib.loads(file.read_bytes().decode("utf-8"))
    except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError) as error:
        raise ConfigurationError("sweep.scenario", f"{name!r} cannot be read: {error}") from error
    runs, seed = sweep.get("runs", 1), sweep.get("seed", 0)
    for key, value, minimum in (("runs", runs, 1), ("seed", seed, 0)):
        if isinstance(value, bool) or not isinstance(value, int) or value < minimum:
            raise ConfigurationError(
                f"sweep.{key}", f"must be an integer >= {minimum}, got {value!r}"
            )
    strategies = sweep.get("strategies", ["optimal"])
    if (
        not isinstance(strategies, list)
        or not strategies
        or any(s not in STRATEGIES for s in strategies)
        or len(set(strategies)) != len(strategies)
    ):
        raise ConfigurationError(
            "sweep.strategies",
            f"must list distinct strategies of {list(STRATEGIES)}, got {strategies!r}",
        )
    grid_values: dict[str, list[Any]] = {}
    draws: dict[str, tuple[str, Any]] = {}
    vary = data.get("vary", {})
    if not isinstance(vary, Mapping):
        raise ConfigurationError("vary", "must be a table")
    for key, value in vary.items():
        where = f"vary.{key}"
        if "." not in key or key.startswith("simulation.strategy") or key == "simulation.seed":
            raise ConfigurationError(
                where, "expected a scenario key TABLE.KEY (strategy and seed come from [sweep])"
            )
        _check_vector_key(where, key, base)
        if isinstance(value, list):
            if not value:
                raise ConfigurationError(where, "a grid needs at least one value")
            grid_values[key] = value
        elif isinstance(value, Mapping):
            draws[key] = _distribution(where, value)
        else:
            raise ConfigurationError(
                where, f"expected a list (a grid) or a table (a draw), got {value!r}"
            )
    spec = SweepSpec(base, Path(name).stem, runs, seed, tuple(strategies), grid_values, draws)
    if "scenes" not in sweep:
        return spec
    return replace(spec, scenes=_scenes(sweep["scenes"], spec.scene_count))


def _scenes(value: Any, count: int) -> tuple[int, ...]:
    """``[sweep] scenes``: a list of distinct scene indices, or ``{ from, to }``, each
    index below ``count`` (the scenes the sweep draws)."""
    where = "sweep.scenes"
    expected = f"a list of distinct scene indices from 0 to {count - 1}, or {{ from = I, to = J }}"

    def index(name: str, entry: Any, top: int) -> int:
        if isinstance(entry, bool) or not isinstance(entry, int) or not 0 <= entry <= top:
            raise ConfigurationError(
                f"{where}{name}", f"must be an integer from 0 to {top}, got {entry!r}"
            )
        return entry

    if isinstance(value, list):
        chosen = tuple(index("", entry, count - 1) for entry in value)
        if not chosen or len(set(chosen)) != len(chosen):
            raise ConfigurationError(where, f"expected {expected}, got {value!r}")
        return chosen
    if isinstance(value, Mapping) and value and set(value) <= {"from", "to"}:
        start = index(".from", value.get("from", 0), count - 1)
        stop = index(".to", value.get("to", count), count)
        if stop <= start:
            raise ConfigurationError(
                where, f"must end after it starts (from {start} to {stop}), got {dict(value)!r}"
            )
        return tuple(range(start, stop))
    raise ConfigurationError(where, f"expected {expected}, got {value!r}")


def _check_vector_key(where: str, key: str, base: Mapping[str, Any]) -> None:
    """``TABLE.KEY.INDEX`` must name an entry of a vector the base scenario has."""
    parts = key.split(".")
    if len(parts) == 2:
        return
    if len(parts) != 3:
        raise ConfigurationError(where, "expected TABLE.KEY or TABLE.KEY.INDEX")
    table, name, index = parts
    vector = base.get(table, {}).get(name) if isinstance(base.get(table), Mapping) else None
    if not isinstance(vector, list):
        what = "missing from the scenario" if vector is None else f"{vector!r}, not a vector"
        raise ConfigurationError(where, f"{table}.{name} is {what}: no entry {index!r} to vary")
    if not index.isdigit() or not int(index) < len(vector):
        raise ConfigurationError(
            where,
            f"expected an index of {table}.{name} from 0 to {len(vector) - 1}, got {index!r}",
        )


def _distribution(where: str, table: Mapping[str, Any]) -> tuple[str, Any]:
    if len(table) != 1 or next(iter(table)) not in DISTRIBUTIONS:
        raise ConfigurationError(
            where, f"expected one of {list(DISTRIBUTIONS)}, got {dict(table)!r}"
        )
    kind, argument = next(iter(table.items()))
    if kind == "choice":
        if not isinstance(argument, list) or not argument:
            raise ConfigurationError(where, f"choice needs a non-empty list, got {argument!r}")
        return kind, argument
    if (
        not isinstance(argument, list)
        or len(argument) != 2
        or not all(
            isinstance(a, (int, float)) and not isinstance(a, bool) and math.isfinite(a)
            for a in argument
        )
    ):
        raise ConfigurationError(where, f"{kind} needs two finite numbers, got {argument!r}")
    low, high = float(argument[0]), float(argument[1])
    if kind == "uniform" and not low < high:
        raise ConfigurationError(where, f"uniform needs low < high, got {argument!r}")
    if kind == "normal" and not high > 0:
        raise ConfigurationError(where, f"normal needs a standard deviation > 0, got {argument!r}")
    return kind, (low, high)
