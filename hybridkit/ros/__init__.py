"""Any [`HybridSystem`][hybridkit.system.HybridSystem] as a ROS 2 node (extra
``hybridkit[ros]``): ros2_control's topics for the joints and the contacts,
``PoseStamped`` for the head and a live obstacle, the decisions, margins, markers and
diagnostics published; and an emulated robot behind the same topics.

Importing it imports rclpy; without ROS 2's Python packages it raises
[`MissingDependencyError`][hybridkit.errors.MissingDependencyError]. Set the discovery
range (``ROS_AUTOMATIC_DISCOVERY_RANGE``) and ``ROS_DOMAIN_ID`` before the process
starts: ROS 2 reads them once.
"""

from hybridkit.validation import require_module

require_module("rclpy", "hybridkit[ros]", "hybridkit.ros")  # before any submodule imports it

from hybridkit.ros.actuators import ContactGoals, RosActuators, contacts_as_flags  # noqa: E402
from hybridkit.ros.emulated_robot import EmulatedRobot  # noqa: E402
from hybridkit.ros.node import RosNode, discovery_settings  # noqa: E402
from hybridkit.ros.outputs import RosOutputs  # noqa: E402
from hybridkit.ros.poses import PoseStampedParameters, PoseStampedSource, planar_pose  # noqa: E402
from hybridkit.ros.run import run_ros  # noqa: E402
from hybridkit.ros.topics import RosTopics  # noqa: E402

__all__ = [
    "ContactGoals",
    "EmulatedRobot",
    "PoseStampedParameters",
    "PoseStampedSource",
    "RosActuators",
    "RosNode",
    "RosOutputs",
    "RosTopics",
    "contacts_as_flags",
    "discovery_settings",
    "planar_pose",
    "run_ros",
]
