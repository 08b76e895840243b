"""Success-rate tables of the motion sweeps (docs/results.md, "Physical motion").

Reads the Parquet data of one or more sweeps (``LABEL=DIR``, a controller each) and
tables the success rate, with 95 % Wilson intervals, by controller and obstacle
prediction, then against the obstacle's speed and its radius. Two criteria:

- the **paper's**: the run lasted its duration with no obstacle collision and nothing
  stopped it
  ([`hybridkit_snake.sweep_report.succeeded`][hybridkit_snake.sweep_report.succeeded]);
- a **robot's**: also no self-collision and every ``|phi_i|`` within the default limit
  ([`hybridkit_snake.scenario.DEFAULT_JOINT_LIMIT`][hybridkit_snake.scenario.DEFAULT_JOINT_LIMIT],
  where the wheels of adjacent links touch, less 5 deg).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from hybridkit import read_sweep
from hybridkit_snake.scenario import DEFAULT_JOINT_LIMIT
from hybridkit_snake.sweep_report import succeeded, wilson_interval

PAPER_SPEED = math.hypot(0.0055, 0.0045)
"""The section 4 obstacle's speed [m/s]."""

RADIUS_EDGES = (0.01, 0.02, 0.03, 0.04, 0.05, 0.06)
"""Radius bins [m]."""


def physically_succeeded(row: Mapping[str, Any]) -> bool:
    """The paper's criterion, with no self-collision (links or wheels) and every
    ``|phi|`` within
    [`DEFAULT_JOINT_LIMIT`][hybridkit_snake.scenario.DEFAULT_JOINT_LIMIT]."""
    if not succeeded(dict(row)) or row.get("self_collided"):
        return False
    angle = row.get("max_abs_joint_angle")
    return angle is not None and angle <= DEFAULT_JOINT_LIMIT + 1e-9


def speed_factor(row: Mapping[str, Any]) -> int:
    """The obstacle's speed as a multiple of the paper's, rounded."""
    value = row["obstacle.velocity"]  # a list, or its text "vx vy" as the Parquet keeps it
    parts = value.split() if isinstance(value, str) else value
    velocity = np.asarray(parts, dtype=float)
    return round(float(np.hypot(*velocity)) / PAPER_SPEED)


def radius_bin(row: Mapping[str, Any]) -> str:
    """The [`RADIUS_EDGES`][hybridkit_snake.motion_report.RADIUS_EDGES] bin of the
    obstacle's radius, in cm."""
    radius = float(row["obstacle.radius"])
    index = min(max(int(np.searchsorted(RADIUS_EDGES, radius, side="right")) - 1, 0), 4)
    return f"{RADIUS_EDGES[index] * 100:.0f}-{RADIUS_EDGES[index + 1] * 100:.0f} cm"


def _cell(rows: list[Mapping[str, Any]], criterion: Callable[[Mapping[str, Any]], bool]) -> str:
    if not rows:
        return "-"
    wins = sum(criterion(r) for r in rows)
    low, high = wilson_interval(wins, len(rows))
    return f"{wins}/{len(rows)} ({wins / len(rows):.2f}, {low:.2f}-{high:.2f})"


def motion_tables(sweeps: Mapping[str, Sequence[Mapping[str, Any]]]) -> str:
    """The Markdown tables of the module doc, for rows labelled by controller."""
    groups: list[tuple[str, list[Mapping[str, Any]]]] = []
    for label, rows in sweeps.items():
        for prediction in sorted({str(r.get("controller.prediction", "frozen")) for r in rows}):
            chosen = [
                r for r in rows if str(r.get("controller.prediction", "frozen")) == prediction
            ]
            groups.append((f"{label}, {prediction}", chosen))
    lines = [
        "| controller, obstacle prediction | runs | paper's criterion | robot's criterion |",
        "| --- | --- | --- | --- |",
    ]
    for name, rows in groups:
        lines.append(
            f"| {name} | {len(rows)} | {_cell(rows, succeeded_row)} | "
            f"{_cell(rows, physically_succeeded)} |"
        )
    for title, key in (("obstacle speed", speed_label), ("obstacle radius", radius_bin)):
        values = sorted({key(r) for _, rows in groups for r in rows})
        lines += [
            "",
            f"Robot's criterion against the {title}:",
            "",
            "| " + title + " | " + " | ".join(name for name, _ in groups) + " |",
            "| --- |" + " --- |" * len(groups),
        ]
        for value in values:
            cells = [
                _cell([r for r in rows if key(r) == value], physically_succeeded)
                for _, rows in groups
            ]
            lines.append(f"| {value} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def _prediction(row: Mapping[str, Any]) -> str:
    return str(row.get("controller.prediction", "frozen"))


def succeeded_row(row: Mapping[str, Any]) -> bool:
    """The paper's criterion on a read-only row."""
    return succeeded(dict(row))


def speed_label(row: Mapping[str, Any]) -> str:
    """``"1x"`` .. ``"4x"``."""
    return f"{speed_factor(row)}x"


def write_motion_report(sweeps: Mapping[str, Path], path: Path) -> Path:
    """Write [`motion_tables`][hybridkit_snake.motion_report.motion_tables] of the
    sweeps in ``sweeps`` (label -> folder)."""
    rows = {label: read_sweep(folder / "runs.parquet") for label, folder in sweeps.items()}
    path.write_text("# Motion sweeps\n\n" + motion_tables(rows))
    return path
