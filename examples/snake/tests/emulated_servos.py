"""Setting up the servo-bus emulator for a test."""

from __future__ import annotations

from hybridkit_snake.experiment import Experiment
from hybridkit_snake.hardware import ServoBusEmulator


def start_at_q0(emulator: ServoBusEmulator, experiment: Experiment) -> None:
    """Put every yaw servo at the scenario's start shape (no homing needed)."""
    hardware = experiment.scenario.hardware_or_default
    for angle, servo_id in zip(experiment.q0[3:], hardware.yaw_ids, strict=True):
        servo = emulator.servos[servo_id]
        steps = emulator.model.radians_to_steps(angle)
        servo.position = float(steps)
        # the registers too: a loaded machine may serve the first read before the
        # emulator's motion thread has copied the position into them
        servo.set("present_position", steps)
        servo.set("goal_position", steps)
