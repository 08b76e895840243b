"""Where a switched robot's node reads and writes on ROS 2:
[`RosTopics`][hybridkit.ros.topics.RosTopics].

The defaults follow ros2_control's conventions: joint states on ``/joint_states``
(``joint_state_broadcaster``), commands as ``std_msgs/Float64MultiArray`` on
``/<controller>/commands`` of a forward command controller, one for the joints the
controller drives (velocities, or positions) and one for the joints that make or break
contact (a wheel's lift joint, a foot's gripper: their goals per mode); the head pose and
a live obstacle as ``geometry_msgs/PoseStamped``, as motion-capture drivers publish them.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

from hybridkit.errors import ParameterError

CommandInterface = Literal["velocity", "position"]

DECISION = "~/decision"
MARGINS = "~/margins"
MARKERS = "~/markers"
DIAGNOSTICS = "/diagnostics"


@dataclass(frozen=True)
class RosTopics:
    """The topics and joint names of a switched robot on ROS 2 (see the module doc).

    Args:
        joint_names: The joint of each actuated coordinate ``phi``, in order (as
            ``sensor_msgs/JointState`` names them).
        joint_states: Where the joint states come from.
        joint_commands: The forward command controller of ``joint_names``.
        command_interface: ``"velocity"`` (the controller's ``u``; a stop sends zeros)
            or ``"position"`` (``u`` integrated into goals; a stop holds the measured
            positions).
        contact_joint_names: The joints that make or break contact (a wheel's lift),
            in the order of their controller's command; none for a robot whose contacts
            are not commanded.
        contact_commands: Their forward (position) command controller.
        head_pose: The pose of the controlled coordinates ``w`` (a motion-capture
            rigid body), in ``frame_id``.
        obstacle_pose: A live obstacle's pose, in ``frame_id``.
        frame_id: The fixed frame the poses are in and the markers are drawn in.
    """

    joint_names: tuple[str, ...]
    joint_states: str = "/joint_states"
    joint_commands: str = "/joint_velocity_controller/commands"
    command_interface: CommandInterface = "velocity"
    contact_joint_names: tuple[str, ...] = ()
    contact_commands: str = "/contact_position_controller/commands"
    head_pose: str = "/mocap/head/pose"
    obstacle_pose: str = "/mocap/obstacle/pose"
    frame_id: str = "world"
    _all: tuple[str, ...] = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "joint_names", tuple(self.joint_names))
        object.__setattr__(self, "contact_joint_names", tuple(self.contact_joint_names))
        names = self.joint_names + self.contact_joint_names
        if not self.joint_names or any(not isinstance(n, str) or not n for n in names):
            raise ParameterError(
                f"joint_names = {list(self.joint_names)!r}, contact_joint_names = "
                f"{list(self.contact_joint_names)!r}: expected non-empty strings, at least "
                "one joint"
            )
        repeated = sorted({n for n in names if names.count(n) > 1})
        if repeated:
            raise ParameterError(f"joint names {repeated} appear twice among {list(names)}")
        if self.command_interface not in ("velocity", "position"):
            raise ParameterError(
                f"command_interface = {self.command_interface!r}: expected 'velocity' or 'position'"
            )
        object.__setattr__(self, "_all", names)

    @property
    def all_joint_names(self) -> tuple[str, ...]:
        """``joint_names`` then ``contact_joint_names``."""
        return self._all
