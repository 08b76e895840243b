"""Run any [`HybridSystem`][hybridkit.system.HybridSystem] as a ROS 2 node:
[`run_ros`][hybridkit.ros.run.run_ros].

The loop is [`hybridkit.run_realtime`][hybridkit.running.realtime.run_realtime]'s, with
[`RosActuators`][hybridkit.ros.actuators.RosActuators] for the robot,
[`PoseStampedSource`][hybridkit.ros.poses.PoseStampedSource] for the head (unless another
pose source is given) and [`RosOutputs`][hybridkit.ros.outputs.RosOutputs] publishing
what it decides. So it ends as every robot run does: whatever ends it (its duration, a
stop guard, a stale joint state, pose or obstacle, any exception, Ctrl-C, SIGTERM,
SIGHUP), the last command published is zero velocities, and the samples gathered so far
are kept in the run returned or carried by the error raised.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping

from hybridkit.modes.space import Mode
from hybridkit.records.scene import RobotScene
from hybridkit.ros.actuators import ContactGoals, RosActuators
from hybridkit.ros.node import RosNode
from hybridkit.ros.outputs import RosOutputs
from hybridkit.ros.poses import PoseStampedSource
from hybridkit.ros.topics import RosTopics
from hybridkit.running.hybrid_loop import Channel, RecordSink, RecordSinks
from hybridkit.running.pose_sources import PoseSource
from hybridkit.running.realtime import RealTimeRun, RealTimeSettings, run_realtime
from hybridkit.scheduling.decision import ModeScheduler
from hybridkit.system import HybridSystem


def run_ros(
    system: HybridSystem,
    scheduler: ModeScheduler,
    initial_mode: Mode,
    settings: RealTimeSettings,
    node: RosNode,
    topics: RosTopics,
    *,
    contact_goals: ContactGoals | None = None,
    pose_source: PoseSource | None = None,
    start_requires: Mapping[str, Callable[[], bool]] | None = None,
    scene: RobotScene | None = None,
    channels: Mapping[str, Channel] | None = None,
    seed: int = 0,
    sink: RecordSink | None = None,
    max_state_age: float = 0.1,
    start_timeout: float = 10.0,
) -> RealTimeRun:
    """Run ``system`` on the robot behind ``topics`` (see the module docstring).

    Args:
        system: The switched system.
        scheduler: Its mode scheduler.
        initial_mode: The mode at ``t = 0``.
        settings: Rate, duration, switching period, velocity limit, pose age.
        node: The node to run on (the caller closes it).
        topics: Topic and joint names.
        contact_goals: The contact joints' goals of a mode, if the robot's contacts are
            commanded.
        pose_source: Where ``w`` comes from; the ``PoseStamped`` of
            ``topics.head_pose`` if None.
        start_requires: Other inputs to wait for before the first cycle (topic ->
            heard), the head pose's added.
        scene: What ``~/markers`` draws; none without it.
        channels: Extra quantities recorded per sample.
        seed: The run's seed.
        sink: Also receives every sample and decision (an MCAP log).
        max_state_age: A joint state older than this stops the run [s].
        start_timeout: How long to wait for the first joint state and pose [s].

    Returns:
        The run, when it lasts its duration.

    Raises:
        StopRequestedError: on Ctrl-C, SIGTERM or SIGHUP, with the run so far in ``.run``.
        HardwareError: on anything else that ends the run early, with the run so far.
    """
    required = dict(start_requires or {})
    if pose_source is None:
        head = PoseStampedSource(node, topics.head_pose, topics.frame_id)
        required[topics.head_pose] = lambda: head.pose.latest() is not None
        pose_source = head
    actuators = RosActuators(node, topics, contact_goals, max_state_age, start_timeout, required)
    outputs = RosOutputs(
        node, [guard.name for guard in system.flow_guards], settings.period, scene, topics.frame_id
    )
    sinks: RecordSink = outputs if sink is None else RecordSinks(outputs, sink)
    return run_realtime(
        system,
        scheduler,
        actuators,
        pose_source,
        initial_mode,
        settings,
        channels=channels,
        seed=seed,
        sink=sinks,
    )
