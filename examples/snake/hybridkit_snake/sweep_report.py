"""A sweep's report, from its Parquet data alone: success rates, paired differences and
distributions.

A run *succeeds* when it ran (``status = "ok"``) and meets the robot's criterion
(``robot_success``: no collision, no self-collision, the joints inside the geometric
limit, 90 % of the path's progress; a sweep written before that column existed falls
back to "did not collide and was not stopped early"). ``report.md`` gives, per strategy,
the success rate with its 95 % Wilson score interval; then, for every two strategies,
their paired difference on the scenes both ran (the sweep runs every strategy on the
same drawn scenes) with the exact McNemar test's p-value; then the success rate against
each varied key
(numeric keys in quintile bins, others by value), and figures of both and of the
distributions of the least clearance, the least ``det(A~^T A~)`` and the median
decision time. The varied keys are the columns that are neither a run's bookkeeping
nor a summary key.
"""

from __future__ import annotations

import math
from collections import defaultdict
from dataclasses import dataclass
from itertools import combinations
from pathlib import Path
from typing import Any

import numpy as np
from scipy.stats import binomtest

from hybridkit import read_sweep
from hybridkit_snake.summary import SUMMARY_KEYS

BOOKKEEPING = ("run_id", "run_key", "strategy", "seed", "status", "error", "wall_s")


def wilson_interval(successes: int, count: int) -> tuple[float, float]:
    """The 95 % Wilson score interval of a binomial proportion (scipy's ``binomtest``;
    ``(0, 1)`` for no trial), clipped to ``[0, 1]``."""
    if count == 0:
        return 0.0, 1.0
    interval = binomtest(successes, count).proportion_ci(confidence_level=0.95, method="wilson")
    low, high = float(interval.low), float(interval.high)
    p = successes / count
    return max(0.0, min(low, p)), min(1.0, max(high, p))


def succeeded(row: dict[str, Any]) -> bool:
    """Ran and met the robot's criterion (``robot_success``); for a row without that
    column, ran, did not collide and was not stopped early."""
    if row["status"] != "ok":
        return False
    if "robot_success" in row:
        return bool(row["robot_success"])
    return not row.get("collided") and not row.get("stopped_by")


def scene_of(row: dict[str, Any]) -> str:
    """The scene a run played: its run id's number (``"optimal-000012"`` -> ``"000012"``),
    the same for every strategy of a paired sweep."""
    return str(row["run_id"]).rsplit("-", 1)[-1]


@dataclass(frozen=True)
class PairedDifference:
    """Two strategies on the scenes both ran.

    Attributes:
        scenes: How many scenes both ran.
        first_only: Scenes the first succeeded on and the second did not.
        second_only: Scenes the second succeeded on and the first did not.
        p_value: The exact (binomial) McNemar test's two-sided p-value of
            ``first_only`` against ``second_only`` (1 when both are 0).
    """

    scenes: int
    first_only: int
    second_only: int
    p_value: float

    @property
    def difference(self) -> float:
        """The first's success rate less the second's, on these scenes."""
        return (self.first_only - self.second_only) / self.scenes if self.scenes else 0.0


def paired_difference(
    first: list[dict[str, Any]], second: list[dict[str, Any]]
) -> PairedDifference:
    """[`PairedDifference`][hybridkit_snake.sweep_report.PairedDifference] of two
    strategies' rows, paired by [`scene_of`][hybridkit_snake.sweep_report.scene_of]."""
    mine = {scene_of(r): succeeded(r) for r in first}
    theirs = {scene_of(r): succeeded(r) for r in second}
    shared = sorted(set(mine) & set(theirs))
    first_only = sum(mine[s] and not theirs[s] for s in shared)
    second_only = sum(theirs[s] and not mine[s] for s in shared)
    discordant = first_only + second_only
    p = binomtest(first_only, discordant, 0.5).pvalue if discordant else 1.0
    return PairedDifference(len(shared), first_only, second_only, float(p))


def varied_keys(rows: list[dict[str, Any]]) -> list[str]:
    """Columns that are neither bookkeeping nor summary keys, in first-seen order."""
    seen: dict[str, None] = {}
    for row in rows:
        for key in row:
            if key not in BOOKKEEPING and key not in SUMMARY_KEYS:
                seen.setdefault(key)
    return list(seen)


def _bins(values: list[Any]) -> tuple[list[str], list[int]]:
    """Quintile bins of numeric values (labels, bin of each value), or the values."""
    if all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in values):
        array = np.asarray(values, dtype=float)
        edges = np.unique(np.quantile(array, np.linspace(0, 1, 6)))
        if edges.size < 2:
            return [f"{array[0]:.4g}"], [0] * len(values)
        index = np.clip(np.searchsorted(edges, array, side="right") - 1, 0, edges.size - 2)
        labels = [f"{edges[i]:.4g} to {edges[i + 1]:.4g}" for i in range(edges.size - 1)]
        return labels, [int(i) for i in index]
    labels = sorted({str(v) for v in values})
    return labels, [labels.index(str(v)) for v in values]


def write_report(folder: Path) -> Path:
    """Write ``folder/report.md`` and its figures from ``folder/runs.parquet``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = read_sweep(folder / "runs.parquet")
    strategies = sorted({str(r["strategy"]) for r in rows})
    by_strategy: dict[str, list[dict[str, Any]]] = defaultdict(list)
    for row in rows:
        by_strategy[str(row["strategy"])].append(row)
    lines = [
        "# Sweep report",
        "",
        f"{len(rows)} runs; {sum(r['status'] != 'ok' for r in rows)} failed to run. A run "
        + (
            "succeeds when it meets the robot's criterion (`robot_success`: no collision, "
            "no self-collision, the joints inside the geometric limit, at least 90 % of "
            "the path's progress)."
            if any("robot_success" in r for r in rows)
            else "succeeds when it ran its whole duration with no collision."
        ),
        "",
        "| strategy | runs | successes | success rate | 95 % interval (Wilson) |",
        "| --- | --- | --- | --- | --- |",
    ]
    rates = {}
    for strategy in strategies:
        group = by_strategy[strategy]
        wins = sum(succeeded(r) for r in group)
        low, high = wilson_interval(wins, len(group))
        rates[strategy] = (wins / len(group), low, high)
        lines.append(
            f"| {strategy} | {len(group)} | {wins} | {wins / len(group):.3f} | "
            f"{low:.3f}-{high:.3f} |"
        )
    figure, axes = plt.subplots(figsize=(5, 3))
    centres = [rates[s][0] for s in strategies]
    errors = [[c - rates[s][1] for s, c in zip(strategies, centres, strict=True)],
              [rates[s][2] - c for s, c in zip(strategies, centres, strict=True)]]  # fmt: skip
    axes.bar(strategies, centres, yerr=errors, capsize=4, color="tab:blue")
    axes.set(ylabel="success rate", ylim=(0, 1))
    figure.tight_layout()
    figure.savefig(folder / "success_by_strategy.png", dpi=110)
    plt.close(figure)
    lines += ["", "![success rate by strategy](success_by_strategy.png)"]
    if len(strategies) > 1:
        lines += [
            "",
            "## Paired differences",
            "",
            "Each two strategies on the scenes both ran; p is the exact McNemar test's.",
            "",
            "| first | second | scenes | first only | second only | difference | p |",
            "| --- | --- | --- | --- | --- | --- | --- |",
        ]
        for first, second in combinations(strategies, 2):
            paired = paired_difference(by_strategy[first], by_strategy[second])
            lines.append(
                f"| {first} | {second} | {paired.scenes} | {paired.first_only} | "
                f"{paired.second_only} | {paired.difference:+.3f} | {paired.p_value:.3g} |"
            )
    for key in varied_keys(rows):
        labels, index = _bins([r[key] for r in rows])
        lines += ["", f"## Success rate against `{key}`", ""]
        lines += ["| " + key + " | " + " | ".join(strategies) + " |"]
        lines += ["| --- |" + " --- |" * len(strategies)]
        counts = {  # (strategy, bin) -> (successes, runs)
            (strategy, b): (0, 0) for strategy in strategies for b in range(len(labels))
        }
        for row, b in zip(rows, index, strict=True):
            wins, runs = counts[(str(row["strategy"]), b)]
            counts[(str(row["strategy"]), b)] = (wins + succeeded(row), runs + 1)
        for b, label in enumerate(labels):
            cells = [
                f"{counts[(s, b)][0]}/{counts[(s, b)][1]}" if counts[(s, b)][1] else "-"
                for s in strategies
            ]
            lines.append(f"| {label} | " + " | ".join(cells) + " |")
        figure, axes = plt.subplots(figsize=(6, 3))
        for strategy in strategies:
            values = [
                counts[(strategy, b)][0] / counts[(strategy, b)][1]
                if counts[(strategy, b)][1]
                else math.nan
                for b in range(len(labels))
            ]
            axes.plot(labels, values, marker="o", label=strategy)
        axes.set(xlabel=key, ylabel="success rate", ylim=(0, 1.05))
        axes.legend(loc="best")
        axes.tick_params(axis="x", labelrotation=20)
        name = "success_vs_" + "".join(c if c.isalnum() else "_" for c in key) + ".png"
        figure.savefig(folder / name, dpi=110, bbox_inches="tight")
        plt.close(figure)
        lines += ["", f"![success against {key}]({name})"]
    figure, axes = plt.subplots(1, 3, figsize=(11, 3))
    for axis, (key, label) in zip(
        axes,
        (
            ("min_clearance", "least clearance [m]"),
            ("min_det", "least det(A~^T A~)"),
            ("decision_time_ms_median", "median decision time [ms]"),
        ),
        strict=True,
    ):
        for strategy in strategies:
            values = [
                r[key]
                for r in by_strategy[strategy]
                if r["status"] == "ok" and r.get(key) is not None
            ]
            if values:
                axis.hist(values, bins=20, alpha=0.5, label=strategy)
        axis.set(xlabel=label, ylabel="runs")
    axes[0].legend(loc="best")
    figure.tight_layout()
    figure.savefig(folder / "distributions.png", dpi=110)
    plt.close(figure)
    lines += ["", "## Distributions", "", "![distributions](distributions.png)", ""]
    failed = [r for r in rows if r["status"] != "ok"]
    if failed:
        lines += ["## Runs that failed to run", "", "| run | error |", "| --- | --- |"]
        lines += [f"| {r['run_id']} | {r['error']} |" for r in failed[:50]]
        lines.append("")
    path = folder / "report.md"
    path.write_text("\n".join(lines) + "\n")
    return path
