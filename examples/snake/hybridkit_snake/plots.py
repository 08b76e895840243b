"""Figures like the paper's: the motion (figs. 9-11), ``w`` and ``w_d`` (12), ``phi`` (13),
``u`` and ``sigma`` (14), ``det``, ``d_min`` and ``V`` (15), the head's progress along
its path (the planned strategy's path clock beside it), and a GIF of the motion."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt
import numpy as np
from matplotlib.animation import FuncAnimation, PillowWriter
from matplotlib.axes import Axes
from matplotlib.figure import Figure
from matplotlib.patches import Circle

from hybridkit_snake.experiment import SnakeRun
from hybridkit_snake.summary import desired_path, path_clock

FIGURES = ("motion.png", "w.png", "phi.png", "u_sigma.png", "det_dmin_V.png", "progress.png")
"""The figures every run with samples writes (figs. 9-15, and the head's progress along
its path)."""


def _draw_robot(axes: Axes, run: SnakeRun, index: int, alpha: float = 1.0) -> None:
    robot, result = run.experiment.robot, run.result
    q = result.q[index]
    joints = robot.joint_positions(q)
    axes.plot(joints[:, 0], joints[:, 1], "-", color="tab:blue", alpha=alpha, lw=1.5)
    mode = robot.modes.mode(int(result.modes[index]))
    wheels = robot.wheel_contacts(q, mode)
    axes.plot(wheels[:, 0], wheels[:, 1], "o", color="black", ms=2, alpha=alpha)
    axes.plot(joints[0, 0], joints[0, 1], "o", color="tab:red", ms=3, alpha=alpha)
    centre = (result.channels["x_ob"][index], result.channels["y_ob"][index])
    axes.add_patch(
        Circle(centre, run.experiment.obstacle.radius, fill=False, color="tab:orange", alpha=alpha)
    )


def motion_figure(run: SnakeRun, snapshots: int = 7) -> Figure:
    """Snapshots of the robot (grounded wheels as dots) and the obstacle, as in figs. 9-11."""
    figure, axes = plt.subplots(figsize=(7, 5))
    indices = np.linspace(0, run.result.times.size - 1, snapshots).round().astype(int)
    for k, index in enumerate(indices):
        _draw_robot(axes, run, int(index), alpha=0.25 + 0.75 * k / max(len(indices) - 1, 1))
        joints = run.experiment.robot.joint_positions(run.result.q[index])
        axes.annotate(f"{run.result.times[index]:.0f} s", joints[0], fontsize=7)
    axes.plot(run.result.q[:, 0], run.result.q[:, 1], ":", color="tab:red", lw=1, label="head")
    axes.set_aspect("equal")
    axes.set(xlabel="x [m]", ylabel="y [m]", title=f"motion, {run.strategy} switching")
    axes.legend(loc="best")
    return figure


def time_figures(run: SnakeRun) -> dict[str, Figure]:
    """Figs. 12-15 of the paper for this run."""
    result, times = run.result, run.result.times
    clock = path_clock(run.experiment, result)
    reference = desired_path(run.experiment, result)
    figures: dict[str, Figure] = {}

    figure, axes = plt.subplots(3, 1, sharex=True, figsize=(7, 6))
    for i, (name, unit) in enumerate((("x_h", "m"), ("y_h", "m"), ("theta_h", "rad"))):
        axes[i].plot(times, result.q[:, i], label=name)
        axes[i].plot(times, reference[:, i], "--", label=f"{name} desired")
        axes[i].set_ylabel(f"{name} [{unit}]")
        axes[i].legend(loc="best", fontsize=7)
    axes[-1].set_xlabel("t [s]")
    figures["w.png"] = figure

    figure, axes = plt.subplots(figsize=(7, 4))
    for i, name in enumerate(result.phi_names):
        axes.plot(times, result.phi[:, i], label=name)
    axes.set(xlabel="t [s]", ylabel="phi [rad]")
    axes.legend(loc="best", fontsize=7)
    figures["phi.png"] = figure

    figure, axes = plt.subplots(2, 1, sharex=True, figsize=(7, 5))
    for i in range(result.u.shape[1]):
        axes[0].plot(times, result.u[:, i], label=f"u_{i + 1}")
    axes[0].set_ylabel("u [rad/s]")
    axes[0].legend(loc="best", fontsize=7)
    axes[1].step(times, result.modes, where="post")
    axes[1].set(xlabel="t [s]", ylabel="mode sigma")
    figures["u_sigma.png"] = figure

    figure, axes = plt.subplots(3, 1, sharex=True, figsize=(7, 6))
    axes[0].plot(times, result.det)
    axes[0].axhline(run.experiment.scenario.controller.c_s, color="grey", ls="--", label="c_s")
    axes[0].set_ylabel("det(A~^T A~)")
    axes[0].legend(loc="best", fontsize=7)
    axes[1].plot(times, result.channels["d_min"])
    axes[1].set_ylabel("d_min [m]")
    axes[2].semilogy(times, result.cost)
    axes[2].set(xlabel="t [s]", ylabel="V")
    figures["det_dmin_V.png"] = figure

    desired = run.experiment.scenario.desired
    duration = run.experiment.scenario.simulation.duration
    velocity = np.asarray(desired.rate[:2], dtype=float)
    speed = float(np.hypot(*velocity))
    figure, axes = plt.subplots(3, 1, sharex=True, figsize=(7, 6.5))
    axes[0].plot(times, clock / duration, label="planned (path clock)")
    if speed > 0.0:
        along = (result.q[:, :2] - np.asarray(desired.start[:2])) @ velocity / speed
        axes[0].plot(times, along / (speed * duration), "--", label="head, measured")
    axes[0].axhline(0.9, color="grey", ls=":", label="criterion (0.9)")
    axes[0].set_ylabel("progress along the path")
    axes[0].legend(loc="best", fontsize=7)
    speeds = [d.path_speed for d in result.decisions]
    axes[1].step([d.time for d in result.decisions], speeds, where="post")
    axes[1].set_ylabel("path speed (x nominal)")
    if speed > 0.0:  # the planned step aside and the head's, left of the path positive
        normal = np.array([-velocity[1], velocity[0]]) / speed
        start = np.asarray(desired.start[:2])
        axes[2].plot(times, (reference[:, :2] - start) @ normal * 1e3, label="planned")
        axes[2].plot(times, (result.q[:, :2] - start) @ normal * 1e3, "--", label="head")
        axes[2].legend(loc="best", fontsize=7)
    axes[2].set(xlabel="t [s]", ylabel="off the path [mm]")
    figures["progress.png"] = figure
    return figures


def write_figures(run: SnakeRun, directory: Path) -> list[Path]:
    """Write every figure of [`FIGURES`][hybridkit_snake.plots.FIGURES] into
    ``directory``."""
    figures = {"motion.png": motion_figure(run), **time_figures(run)}
    written = []
    for name in FIGURES:
        path = directory / name
        figures[name].tight_layout()
        figures[name].savefig(path, dpi=110)
        plt.close(figures[name])
        written.append(path)
    return written


def write_animation(run: SnakeRun, path: Path, frames: int = 60) -> Path:
    """A GIF of the motion (Pillow writer, bundled with matplotlib's dependencies)."""
    figure, axes = plt.subplots(figsize=(6, 4.5))
    result = run.result
    everything = np.vstack(
        [
            run.experiment.robot.joint_positions(q)
            for q in result.q[:: max(1, result.times.size // 50)]
        ]
    )
    obstacle = np.column_stack([result.channels["x_ob"], result.channels["y_ob"]])
    low = np.minimum(everything.min(axis=0), obstacle.min(axis=0)) - 0.1
    high = np.maximum(everything.max(axis=0), obstacle.max(axis=0)) + 0.1
    indices = np.linspace(0, result.times.size - 1, frames).round().astype(int)

    def draw(frame: int) -> None:
        axes.clear()
        axes.set_xlim(low[0], high[0])
        axes.set_ylim(low[1], high[1])
        axes.set_aspect("equal")
        index = int(indices[frame])
        _draw_robot(axes, run, index)
        axes.set_title(f"t = {result.times[index]:.1f} s, mode {result.modes[index]}")

    animation = FuncAnimation(figure, draw, frames=len(indices))
    animation.save(path, writer=PillowWriter(fps=10))
    plt.close(figure)
    return path


def comparison_figure(runs: list[SnakeRun]) -> Figure:
    """Clearance and ``det(A~^T A~)`` of several strategies on one scenario."""
    figure, axes = plt.subplots(2, 1, sharex=True, figsize=(7, 5))
    for run in runs:
        axes[0].plot(run.result.times, run.result.channels["clearance"], label=run.strategy)
        axes[1].plot(run.result.times, run.result.det, label=run.strategy)
    axes[0].axhline(0.0, color="grey", lw=0.8)
    axes[0].set_ylabel("clearance [m]")
    axes[0].legend(loc="best")
    axes[1].axhline(runs[0].experiment.scenario.controller.c_s, color="grey", ls="--", lw=0.8)
    axes[1].set(xlabel="t [s]", ylabel="det(A~^T A~)")
    figure.tight_layout()
    return figure


def controllers_figure(runs: list[SnakeRun], labels: list[str]) -> Figure:
    """``|w - w_d|`` and the lateral slip of grounded axles over time, one line per run,
    with the switching instants (mode changes) marked."""
    figure, axes = plt.subplots(2, 1, sharex=True, figsize=(8, 6))
    for run, label in zip(runs, labels, strict=True):
        result = run.result
        if not result.times.size:
            continue
        errors = run.experiment.system.tracking_errors(result.times, result.w)
        axes[0].semilogy(result.times, np.maximum(errors, 1e-12), label=label, lw=1.0)
        axes[1].plot(result.times, result.channels["lateral_slip"] * 1e3, label=label, lw=1.0)
    first = runs[0].result
    for decision in first.decisions:
        if decision.to_mode != decision.from_mode:
            for axis in axes:
                axis.axvline(decision.time, color="grey", lw=0.4, alpha=0.5)
    axes[0].set_ylabel("|w - w_d|")
    axes[0].legend(loc="best", fontsize=8)
    axes[1].set(xlabel="t [s]", ylabel="lateral slip [mm/s]")
    figure.tight_layout()
    return figure
