"""``summary.json`` and ``trajectory.csv`` of a snake run (their keys and columns are fixed)."""

from __future__ import annotations

import json
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from hybridkit import FloatArray, SimulationResult
from hybridkit_snake.experiment import Experiment, SnakeRun
from hybridkit_snake.robot import default_joint_limit

CONTACT_TOLERANCE = 1e-12
"""[m]: a collision event is located to about this, from either side."""

SUMMARY_KEYS = (
    "strategy",
    "links",
    "duration",
    "collided",
    "first_collision_time",
    "min_clearance",
    "min_center_distance",
    "min_det",
    "max_tracking_error_after_10s",
    "final_tracking_error",
    "switches",
    "modes_used",
    "decision_time_ms_median",
    "self_collided",
    "min_self_clearance",
    "min_wheel_clearance",
    "max_abs_joint_angle",
    "max_lateral_slip",
    "peak_joint_acceleration",
    "path_progress",
    "robot_success",
    "wall_time_s",
    "stopped_by",
)
"""The keys of a simulated run's ``summary.json``, in order."""

PROGRESS_REQUIRED = 0.9
"""The least ``path_progress`` of a run the robot criterion counts as a success."""


def path_progress(
    head: FloatArray,
    start: Sequence[float],
    rate: Sequence[float],
    duration: float,
) -> float | None:
    """The head's progress along the desired path over its nominal length: the head's
    displacement from ``w_d(0)`` along the path's direction, over ``|rate_xy| duration``
    (1 where it ends where ``w_d(duration)`` is, 0 where it started, negative behind it);
    None for a path that does not move (``rate_xy = 0``) or no sample.

    Args:
        head: ``(x, y)`` of the head at the run's last sample [m].
        start: ``w_d(0)`` (its ``x``, ``y`` are read).
        rate: ``w'_d`` (its ``x``, ``y`` are read).
        duration: The run's nominal duration [s].
    """
    velocity = np.asarray(rate[:2], dtype=float)
    speed = float(np.hypot(*velocity))
    if not speed > 0.0 or not duration > 0.0 or not np.all(np.isfinite(head)):
        return None
    along = (np.asarray(head, dtype=float) - np.asarray(start[:2], dtype=float)) @ velocity
    return float(along / speed / (speed * duration))


def robot_success(summary: Mapping[str, Any], joint_limit: float) -> bool:
    """The robot's criterion: no obstacle collision, no self-collision (wheels
    included), every joint inside the geometric ``joint_limit`` [rad] (the wheels'
    touching bend less its margin,
    [`default_joint_limit`][hybridkit_snake.robot.default_joint_limit]) and
    ``path_progress`` at least
    [`PROGRESS_REQUIRED`][hybridkit_snake.summary.PROGRESS_REQUIRED] by the end."""
    progress = summary.get("path_progress")
    angle = summary.get("max_abs_joint_angle")
    return bool(
        not summary.get("collided")
        and not summary.get("self_collided")
        and angle is not None
        and angle <= joint_limit
        and progress is not None
        and progress >= PROGRESS_REQUIRED
    )


def summarize(run: SnakeRun) -> dict[str, Any]:
    """The summary of a run.

    ``duration`` is the simulated time reached (shorter than the scenario's when a
    collision or a near-singular configuration ended the run); ``collided`` is geometric
    (the obstacle disc touches a link's widened body, to within
    [`CONTACT_TOLERANCE`][hybridkit_snake.summary.CONTACT_TOLERANCE]), ``min_clearance``
    the least such gap, ``min_center_distance`` the paper's ``d_min``; tracking errors
    are ``|w - w_d|``; ``stopped_by`` is why the run ended early ("" if it ran its
    duration). ``path_progress`` is the head's progress along the desired path over its
    nominal length ([`path_progress`][hybridkit_snake.summary.path_progress]),
    ``robot_success`` the robot's criterion
    ([`robot_success`][hybridkit_snake.summary.robot_success]). The motion measures
    ([`motion_statistics`][hybridkit_snake.summary.motion_statistics]) say whether a
    robot could make the run. A run with no sample has null measures; ``wall_time_s`` is
    null when Ctrl-C cut the run short.
    """
    result = run.result
    if result.times.size == 0:  # stopped before the first sample (see result.stopped_by)
        empty: dict[str, Any] = dict.fromkeys(SUMMARY_KEYS)
        empty.update(
            strategy=run.strategy,
            links=run.experiment.robot.n_links,
            duration=0.0,
            collided=False,
            switches=decision_statistics(result)["switches"],
            modes_used=[],
            self_collided=False,
            robot_success=False,
            wall_time_s=_finite_or_none(run.wall_time_s),
            stopped_by=result.stopped_by,
        )
        return empty
    clearance = result.channels["clearance"]
    touching = np.nonzero(clearance <= CONTACT_TOLERANCE)[0]
    summary = {
        "strategy": run.strategy,
        "links": run.experiment.robot.n_links,
        "duration": float(result.times[-1]) if result.times.size else 0.0,
        "collided": bool(touching.size),
        "first_collision_time": float(result.times[touching[0]]) if touching.size else None,
        "min_clearance": float(clearance.min()),
        "min_center_distance": float(result.channels["d_min"].min()),
        "min_det": float(result.det.min()),
        **tracking_statistics(run.experiment, result),
        **decision_statistics(result),
        **motion_statistics(result),
        "wall_time_s": _finite_or_none(run.wall_time_s),
        "stopped_by": result.stopped_by,
    }
    scenario = run.experiment.scenario
    desired, duration = scenario.desired, scenario.simulation.duration
    summary["path_progress"] = path_progress(
        result.w[-1, :2], desired.start, desired.rate, duration
    )
    summary["robot_success"] = robot_success(summary, default_joint_limit(scenario.robot.geometry))
    return {key: summary[key] for key in SUMMARY_KEYS}


def _finite_or_none(value: float) -> float | None:
    return value if np.isfinite(value) else None


def path_clock(experiment: Experiment, result: SimulationResult) -> FloatArray:
    """The path's clock ``s(t)`` [s] at each sample: ``t`` itself for a strategy that
    plans no motion, else each decision's ``path_speed`` from its instant on, held
    inside ``[0, simulation.duration]``: ``w_d(s(t))`` is the path's point the run
    followed (off it by [`desired_path`][hybridkit_snake.summary.desired_path]'s
    offset where the planner stepped aside)."""
    times, decisions = result.times, result.decisions
    if not decisions:
        return np.array(times, dtype=float)
    forces = experiment.path_speeds().in_force(experiment.system.reference, decisions, times)
    return np.array(
        [reference.progress(float(t)) for reference, t in zip(forces, times, strict=True)]
    )


def desired_path(experiment: Experiment, result: SimulationResult) -> FloatArray:
    """``w_d`` the run followed at each sample, replayed from its decisions
    ([`PathSpeeds.desired`][hybridkit.scheduling.planned.PathSpeeds.desired]): the path
    as given for a strategy that plans no motion."""
    reference = experiment.system.reference
    if not result.decisions:
        return np.array([reference.value(float(t)) for t in result.times])
    return experiment.path_speeds().desired(reference, result.decisions, result.times)


def tracking_errors(experiment: Experiment, result: SimulationResult) -> FloatArray:
    """``|w - w_d|`` at each sample, ``w_d`` the reference the run followed
    ([`desired_path`][hybridkit_snake.summary.desired_path])."""
    errors: FloatArray = np.linalg.norm(result.w - desired_path(experiment, result), axis=1)
    return errors


def tracking_statistics(experiment: Experiment, result: SimulationResult) -> dict[str, Any]:
    """``max_tracking_error_after_10s`` and ``final_tracking_error`` of ``|w - w_d|``,
    ``w_d`` the reference the run followed (the planned one for the planned strategy:
    [`desired_path`][hybridkit_snake.summary.desired_path]); None without samples; shared
    by simulation and hardware summaries."""
    if result.times.size == 0:
        return {"max_tracking_error_after_10s": None, "final_tracking_error": None}
    errors = tracking_errors(experiment, result)
    after = errors[result.times >= 10.0]
    return {
        "max_tracking_error_after_10s": float(after.max()) if after.size else None,
        "final_tracking_error": float(errors[-1]),
    }


def decision_statistics(result: SimulationResult) -> dict[str, Any]:
    """``switches``, ``modes_used`` and ``decision_time_ms_median`` of a run."""
    decisions = result.decisions
    return {
        "switches": sum(1 for d in decisions if d.to_mode != d.from_mode),
        "modes_used": sorted({int(m) for m in result.modes}),
        "decision_time_ms_median": (
            float(np.median([d.elapsed_s for d in decisions]) * 1e3) if decisions else None
        ),
    }


def switch_tracking_statistics(experiment: Experiment, result: SimulationResult) -> dict[str, Any]:
    """``|w - w_d|`` after the switches: for each decision that changed the mode at
    ``t_k``, the largest error over ``[t_k, t_k + Delta T)``; the median and the largest
    of those (None without a switch). The paper blames its experiment's tracking errors
    on switches (section 5)."""
    period = experiment.scenario.controller.switch_period
    errors = tracking_errors(experiment, result)
    peaks = []
    for decision in result.decisions:
        if decision.to_mode == decision.from_mode:
            continue
        window = (result.times >= decision.time) & (result.times < decision.time + period)
        if np.any(window):
            peaks.append(float(errors[window].max()))
    return {
        "switch_tracking_error_median": float(np.median(peaks)) if peaks else None,
        "switch_tracking_error_max": float(np.max(peaks)) if peaks else None,
    }


def motion_statistics(result: SimulationResult) -> dict[str, Any]:
    """What a robot would feel of a run.

    - ``self_collided``: whether two bodies touched, links or wheels;
    - ``min_self_clearance``: how near the widened bodies of two non-adjacent links came
      [m] (the ``self_clearance`` channel);
    - ``min_wheel_clearance``: how near the wheels of two adjacent links came [m] (the
      ``wheel_clearance`` channel: their boxes seen from above, negative overlapping);
    - ``max_abs_joint_angle``: the largest ``|phi_i|`` [rad];
    - ``max_lateral_slip``: the largest sideways speed of a grounded axle [m/s], the
      violation of its no-slip row (zero when the controller uses the rows the plant
      has down);
    - ``peak_joint_acceleration``: the largest ``|u(t_j+1) - u(t_j)| / dt`` over the
      samples [rad/s^2]: a jump of ``u`` at a switch reads as jump / dt.
    """
    clearance = result.channels["self_clearance"]
    wheels = result.channels["wheel_clearance"]
    rates = (
        np.abs(np.diff(result.u, axis=0)) / np.diff(result.times)[:, None]
        if result.times.size > 1
        else np.zeros((0, result.u.shape[1]))
    )
    slip = result.channels.get("lateral_slip", np.full(result.times.size, np.nan))
    return {
        "self_collided": bool(np.any(np.minimum(clearance, wheels) <= CONTACT_TOLERANCE)),
        "min_self_clearance": float(clearance.min()),
        "min_wheel_clearance": float(wheels.min()),
        "max_abs_joint_angle": float(np.abs(result.phi).max()),
        "max_lateral_slip": _finite_or_none(
            float(np.nanmax(slip)) if np.any(np.isfinite(slip)) else np.nan
        ),
        "peak_joint_acceleration": float(rates.max()) if rates.size else None,
    }


def write_summary(run: SnakeRun, path: Path) -> dict[str, Any]:
    """Write ``summary.json``; return the summary."""
    summary = summarize(run)
    path.write_text(json.dumps(summary, indent=2) + "\n")
    return summary


def trajectory_columns(result: SimulationResult) -> dict[str, Any]:
    """The columns every ``trajectory.csv`` starts with: t, x_h, y_h, theta_h, phi_*,
    u_*, mode, det (simulated or measured)."""
    columns: dict[str, Any] = {"t": result.times}
    for i, name in enumerate(result.w_names + result.phi_names):
        columns[name] = result.q[:, i]
    for i in range(len(result.phi_names)):
        columns[f"u_{i + 1}"] = result.u[:, i]
    columns.update(mode=result.modes, det=result.det)
    return columns


def write_trajectory(run: SnakeRun, path: Path) -> None:
    """Write ``trajectory.csv``:
    [`hybridkit.SimulationResult.save_csv`][hybridkit.records.result.SimulationResult.save_csv],
    which [`load_csv`][hybridkit.records.result.SimulationResult.load_csv] reads back
    (and ``pandas.read_csv(path, comment="#")``), with its decisions beside it in
    ``trajectory.decisions.csv``.

    Columns: t, x_h, y_h, theta_h, phi_*, u_*, mode, det, sigma_min, V, a ``margin:``
    column per flow guard and a ``channel:`` column per recorded quantity (``d_min``,
    ``clearance``, ``x_ob``, ``y_ob``, ``self_clearance``, ``physical_mode``,
    ``lateral_slip`` [m/s] ...).
    """
    run.result.save_csv(path)
