"""The planner's lookahead against one interval on the same scenes (issue 23).

``python benchmarks/lookahead_study.py out/h1 out/h2`` after two sweeps of the planned
strategy that differ only in ``[planner] lookahead`` (same seed, same draws, so run
``planned-<i>`` of each is the same scene; ``examples/snake/sweeps/robustness-lookahead.toml``
is the H = 2 arm, ``robustness-planned.toml``'s planned rows the H = 1 arm): per obstacle
speed each arm's robot-criterion success with its 95 % Wilson interval, the paired
difference with McNemar's exact p-value, why each arm's runs failed, and the median of
the runs' median decision times. It only prints what the rows say.
"""

from __future__ import annotations

import argparse
from collections import Counter
from pathlib import Path
from typing import Any

from hybridkit_snake.sweep_report import paired_difference, succeeded, wilson_interval
from paired_study import speed_of, why

from hybridkit import read_sweep


def planned_rows(folder: Path) -> list[dict[str, Any]]:
    """The planned runs of one sweep folder."""
    return [r for r in read_sweep(folder / "runs.parquet") if r["strategy"] == "planned"]


def median(values: list[float]) -> float:
    ordered = sorted(values)
    return ordered[len(ordered) // 2] if ordered else float("nan")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("first", type=Path, help="the sweep folder of one arm (H = 1)")
    parser.add_argument("second", type=Path, help="the sweep folder of the other (H > 1)")
    arguments = parser.parse_args()
    first, second = planned_rows(arguments.first), planned_rows(arguments.second)
    shared = {str(r["run_id"]) for r in first} & {str(r["run_id"]) for r in second}
    first = [r for r in first if str(r["run_id"]) in shared]
    second = [r for r in second if str(r["run_id"]) in shared]
    names = (arguments.first.name, arguments.second.name)
    print(f"{len(shared)} paired scenes")
    print(f"| obstacle speed | {names[0]} | {names[1]} | {names[1]} - {names[0]} (McNemar p) |")
    print("| --- | --- | --- | --- |")
    for speed in [*sorted({speed_of(r) for r in first}), 0]:  # 0: every speed
        cells = []
        arms = []
        for rows in (first, second):
            group = [r for r in rows if speed == 0 or speed_of(r) == speed]
            wins = sum(succeeded(r) for r in group)
            low, high = wilson_interval(wins, len(group))
            cells.append(f"{wins}/{len(group)} = {wins / len(group):.2f} ({low:.2f}-{high:.2f})")
            arms.append(group)
        paired = paired_difference(arms[1], arms[0])
        label = "all" if speed == 0 else f"{speed}x"
        print(
            f"| {label} | " + " | ".join(cells) + f" | {paired.difference:+.2f} "
            f"({paired.first_only} vs {paired.second_only}, p = {paired.p_value:.2g}) |"
        )
    print()
    for name, rows in zip(names, (first, second), strict=True):
        failures = Counter(why(r) for r in rows if not succeeded(r))
        times = [
            float(r["decision_time_ms_median"])
            for r in rows
            if r.get("decision_time_ms_median") is not None
        ]
        print(f"{name} failures:", dict(failures.most_common()))
        print(f"{name} decision, median of the runs' medians: {median(times):.1f} ms")


if __name__ == "__main__":
    main()
