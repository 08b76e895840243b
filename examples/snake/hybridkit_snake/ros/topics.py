"""The snake's ``[ros]`` table as [`hybridkit.ros.RosTopics`][hybridkit.ros.topics.RosTopics],
and Table 1 as the pitch joints' goals of a mode."""

from __future__ import annotations

from collections.abc import Sequence

from hybridkit import FloatArray, Mode
from hybridkit.ros import RosTopics
from hybridkit_snake.hardware.pitch import grounded_from_pitch, pitch_targets
from hybridkit_snake.scenario import Scenario


def snake_topics(scenario: Scenario) -> RosTopics:
    """The topics and joints of ``scenario``'s ``[ros]`` table (its defaults if absent):
    the yaw joints driven by velocity, the pitch joints as the contact joints."""
    ros = scenario.ros_or_default
    return RosTopics(
        joint_names=ros.yaw_joints,
        joint_states=ros.joint_states,
        joint_commands=ros.yaw_commands,
        command_interface="velocity",
        contact_joint_names=ros.pitch_joints,
        contact_commands=ros.pitch_commands,
        head_pose=ros.head_pose,
        obstacle_pose=ros.obstacle_pose,
        frame_id=ros.frame_id,
    )


class LiftGoals:
    """Table 1's pitch goals of a mode: each wheeled link grounded while its row is
    active."""

    def __init__(self, wheels: int, alpha: float) -> None:
        self.wheels, self.alpha = wheels, alpha

    def __call__(self, mode: Mode) -> list[float]:
        grounded = [row in mode.active for row in range(self.wheels)]
        return [float(g) for g in pitch_targets(grounded, self.alpha)]


class GroundedRows:
    """The rows grounded by pitch angles (Table 1 inverted, undecided links keeping their
    previous state)."""

    def __init__(self, wheels: int, alpha: float) -> None:
        self.alpha = alpha
        self.previous: tuple[bool, ...] = (True,) * wheels

    def __call__(self, psi: FloatArray) -> Sequence[int]:
        self.previous = grounded_from_pitch(list(psi), self.alpha, self.previous)
        return [row for row, down in enumerate(self.previous) if down]
