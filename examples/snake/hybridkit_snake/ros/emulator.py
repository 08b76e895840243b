"""The snake's body as a ROS 2 node, for the section 5 loop with no robot:
[`emulated_snake`][hybridkit_snake.ros.emulator.emulated_snake].

A [`hybridkit.ros.EmulatedRobot`][hybridkit.ros.emulated_robot.EmulatedRobot] on the
scenario's ``[ros]`` topics: it starts in the scenario's initial shape and mode, takes the
yaw velocities and the pitch goals, decides the grounded wheels from the pitch angles
(Table 1 inverted), moves the head by eq. (2) in them, and publishes the joint states,
the head's pose and the scenario's obstacle (held at its start until the first non-zero
command).
"""

from __future__ import annotations

import math

from hybridkit.ros import EmulatedRobot, RosNode
from hybridkit_snake.experiment import Experiment
from hybridkit_snake.ros.topics import GroundedRows, LiftGoals, snake_topics


def emulated_snake(
    experiment: Experiment, node: RosNode, obstacle_until: float = math.inf
) -> EmulatedRobot:
    """The emulated body of ``experiment`` on ``node`` (see the module docstring);
    ``obstacle_until`` [s after the run began] stops the obstacle's poses there."""
    scenario = experiment.scenario
    wheels, alpha = scenario.robot.links - 1, scenario.hardware_or_default.alpha
    return EmulatedRobot(
        node,
        snake_topics(scenario),
        experiment.robot.model,
        experiment.q0,
        GroundedRows(wheels, alpha),
        LiftGoals(wheels, alpha)(experiment.initial_mode),
        obstacle=experiment.obstacle.center,
        obstacle_until=obstacle_until,
        rate=scenario.hardware_or_default.rate,
    )
