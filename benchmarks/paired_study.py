"""The paired robustness study of docs/results.md, from a sweep's folder (issue 23).

``python benchmarks/paired_study.py out/planned`` after
``hybridkit-snake sweep examples/snake/sweeps/robustness-planned.toml --out out/planned``:
per obstacle speed (1x-4x the paper's 0.0071 m/s) each strategy's robot-criterion
success with its 95 % Wilson interval, the paired difference of planned and optimal
with McNemar's exact p-value, why the planned runs that failed failed, and how many of
them met an obstacle faster than the head's fastest speed (along its path and stepping
aside, as the run's ``[planner]`` allowed). It only prints what the rows say.
"""

from __future__ import annotations

import argparse
import math
from collections import Counter
from pathlib import Path
from typing import Any

from hybridkit_snake.scenario import PlannerSection
from hybridkit_snake.sweep_report import paired_difference, succeeded, wilson_interval

from hybridkit import read_sweep

PAPER_SPEED = 0.0071
"""The paper's obstacle speed [m/s]."""

NOMINAL_HEAD = 0.005
"""The head's nominal speed along the path [m/s]: the paper's 5 mm/s."""


def _planner_vector(row: dict[str, Any], key: str, default: tuple[float, ...]) -> list[float]:
    """A ``[planner]`` vector as the row varied it (its values, space-separated), or the
    scenario's default."""
    value = row.get(f"planner.{key}")
    return [float(v) for v in str(value).split()] if value is not None else list(default)


def fastest_head(row: dict[str, Any]) -> float:
    """The planned head's fastest speed [m/s] in any direction the run allowed: its
    fastest speed along the path combined with its fastest step aside."""
    defaults = PlannerSection()
    speeds = _planner_vector(row, "speeds", defaults.speeds)
    lateral = _planner_vector(row, "lateral_rates", defaults.lateral_rates)
    return math.hypot(max(abs(s) for s in speeds) * NOMINAL_HEAD, max(abs(v) for v in lateral))


def velocity_of(row: dict[str, Any]) -> tuple[float, float]:
    """The obstacle's velocity [m/s] (a row holds a vector as its values, space-separated)."""
    vx, vy = (float(v) for v in str(row["obstacle.velocity"]).split())
    return vx, vy


def speed_of(row: dict[str, Any]) -> int:
    """The obstacle's speed in multiples of the paper's (1 to 4)."""
    return round(math.hypot(*velocity_of(row)) / PAPER_SPEED)


def why(row: dict[str, Any]) -> str:
    """What kept a run from the robot criterion, in a few words."""
    if row["status"] != "ok":
        return "did not run"
    if row.get("collided"):
        return "collision"
    if row.get("self_collided"):
        return "self-collision"
    stopped = str(row.get("stopped_by") or "")
    if stopped:
        return stopped.split(":")[0][:40]
    if (row.get("path_progress") or 0.0) < 0.9:
        return "short of 90 % of the path"
    return "joint past its limit"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("folder", type=Path)
    arguments = parser.parse_args()
    rows = read_sweep(arguments.folder / "runs.parquet")
    order = ["fixed", "random", "optimal", "planned"]
    strategies = sorted({str(r["strategy"]) for r in rows}, key=order.index)
    speeds = sorted({speed_of(r) for r in rows})
    print("| obstacle speed | " + " | ".join(strategies) + " | planned - optimal (McNemar p) |")
    print("| --- |" + " --- |" * (len(strategies) + 1))
    for speed in [*speeds, 0]:  # 0: every speed
        chosen = [r for r in rows if speed == 0 or speed_of(r) == speed]
        cells = []
        for strategy in strategies:
            group = [r for r in chosen if r["strategy"] == strategy]
            wins = sum(succeeded(r) for r in group)
            low, high = wilson_interval(wins, len(group))
            cells.append(f"{wins}/{len(group)} = {wins / len(group):.2f} ({low:.2f}-{high:.2f})")
        paired = paired_difference(
            [r for r in chosen if r["strategy"] == "planned"],
            [r for r in chosen if r["strategy"] == "optimal"],
        )
        label = "all" if speed == 0 else f"{speed}x"
        print(
            f"| {label} | " + " | ".join(cells) + f" | {paired.difference:+.2f} "
            f"({paired.first_only} vs {paired.second_only}, p = {paired.p_value:.2g}) |"
        )
    print()
    for strategy in ("optimal", "planned"):
        failures = Counter(why(r) for r in rows if r["strategy"] == strategy and not succeeded(r))
        print(f"{strategy} failures:", dict(failures.most_common()))
    faster = [
        r
        for r in rows
        if r["strategy"] == "planned"
        and not succeeded(r)
        and math.hypot(*velocity_of(r)) > fastest_head(r)
    ]
    print(
        "planned failures against an obstacle faster than the head's fastest (along the "
        f"path and aside): {len(faster)}"
    )
    durations = sorted(r["duration"] for r in rows if r["strategy"] == "planned" and succeeded(r))
    if durations:
        print(f"planned successes: median duration {durations[len(durations) // 2]:.1f} s")
    times = sorted(
        r["decision_time_ms_median"]
        for r in rows
        if r["strategy"] == "planned" and r.get("decision_time_ms_median") is not None
    )
    if times:
        print(f"planned decision, median of the runs' medians: {times[len(times) // 2]:.1f} ms")


if __name__ == "__main__":
    main()
