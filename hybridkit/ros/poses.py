r"""The head pose and a live obstacle from ``geometry_msgs/PoseStamped`` topics, the form
motion-capture drivers publish.

- [`PoseStampedSource`][hybridkit.ros.poses.PoseStampedSource] is a
  [`hybridkit.PoseSource`][hybridkit.running.pose_sources.PoseSource]: the latest pose
  on its topic, projected to the ground plane
  ([`planar_pose`][hybridkit.ros.poses.planar_pose], ``z`` up as ROS's REP 103 has it);
  read through [`checked_pose`][hybridkit.running.pose_sources.checked_pose], so a
  missing, stale or non-finite pose stops the robot with a
  [`PoseError`][hybridkit.errors.PoseError];
- [`PoseStampedParameters`][hybridkit.ros.poses.PoseStampedParameters] feeds a pose's
  ``(x, y)`` into a [`hybridkit.LiveParameters`][hybridkit.running.live_parameters.LiveParameters]
  (the obstacle eq. (9) avoids), which refuses a missing, stale or non-finite
  measurement with a [`MeasurementError`][hybridkit.errors.MeasurementError].

As with a robot package's motion-capture source, a message that cannot be used gives no
measurement and says why (a frame other than ``frame_id``, a stamp older than the
previous message's): the stale-pose error that follows names the reason. A pose's age
is measured from its arrival on the loop's clock, not from its header stamp (another
machine's clock).
"""

from __future__ import annotations

import math
import threading
import time
from collections.abc import Callable
from typing import Any

import numpy as np
from geometry_msgs.msg import PoseStamped

from hybridkit.errors import PoseError
from hybridkit.modes.space import Mode
from hybridkit.ros.node import RosNode
from hybridkit.running.live_parameters import LiveParameters
from hybridkit.running.pose_sources import PoseSample
from hybridkit.validation import FloatArray


def planar_pose(message: Any) -> FloatArray:
    """``(x, y, yaw)`` of a ``PoseStamped``: its position's ``x`` and ``y``, and its
    orientation's rotation about ``+z``."""
    p, o = message.pose.position, message.pose.orientation
    yaw = math.atan2(2.0 * (o.w * o.z + o.x * o.y), 1.0 - 2.0 * (o.y * o.y + o.z * o.z))
    return np.array([p.x, p.y, yaw], dtype=float)


def stamp_seconds(stamp: Any) -> float:
    """A ``builtin_interfaces/Time`` in seconds."""
    return float(stamp.sec) + 1e-9 * float(stamp.nanosec)


class TopicPose:
    """The latest usable pose of one topic, with its arrival time on ``clock``, and why
    the latest message was not used ("" if it was)."""

    def __init__(self, topic: str, frame_id: str, clock: Callable[[], float]) -> None:
        self.topic, self.frame_id, self.clock = topic, frame_id, clock
        self._lock = threading.Lock()
        self._latest: tuple[FloatArray, float] | None = None
        self._stamp = -math.inf
        self.problem = ""
        self.received = 0

    def __call__(self, message: Any) -> None:
        now = self.clock()
        frame = message.header.frame_id
        stamp = stamp_seconds(message.header.stamp)
        with self._lock:
            self.received += 1
            if frame and frame != self.frame_id:
                self.problem = f"a pose in frame {frame!r}, not {self.frame_id!r}, was ignored"
                return
            if stamp < self._stamp:
                self.problem = (
                    f"a pose stamped {self._stamp - stamp:.3f} s before the previous one "
                    "(out of order) was ignored"
                )
                return
            self._stamp = stamp
            self._latest = (planar_pose(message), now)
            self.problem = ""

    def latest(self) -> tuple[FloatArray, float] | None:
        """The latest pose and its arrival, or None before the first."""
        with self._lock:
            return self._latest


class PoseStampedSource:
    """``w`` from a ``PoseStamped`` topic (see the module doc).

    Args:
        node: The node to subscribe on.
        topic: The pose's topic.
        frame_id: The frame the pose must be in (``""`` accepts any).
        clock: The loop's clock [s].
    """

    def __init__(
        self,
        node: RosNode,
        topic: str,
        frame_id: str = "world",
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        self.pose = TopicPose(topic, frame_id, clock)
        node.subscribe(PoseStamped, topic, self.pose)

    def read(self, t: float, phi: FloatArray, mode: Mode) -> PoseSample:
        """The latest pose, stamped with its arrival.

        Raises:
            PoseError: if no usable pose has arrived yet (and why, if one was refused).
        """
        latest = self.pose.latest()
        if latest is None:
            why = f": {self.pose.problem}" if self.pose.problem else ""
            raise PoseError(f"no pose has arrived on {self.pose.topic}{why}")
        w, arrived = latest
        return PoseSample(w.copy(), arrived, self.pose.problem)


class PoseStampedParameters:
    """Feeds ``(x, y)`` of each usable pose on ``topic`` into ``target`` (see the module
    doc)."""

    def __init__(
        self, node: RosNode, topic: str, target: LiveParameters, frame_id: str = "world"
    ) -> None:
        self.target = target
        self.pose = TopicPose(topic, frame_id, target.clock)
        node.subscribe(PoseStamped, topic, self._received)

    def _received(self, message: Any) -> None:
        self.pose(message)
        latest = self.pose.latest()
        if self.pose.problem or latest is None:
            self.target.report(self.pose.problem)
            return
        position, arrived = latest
        self.target.push(position[:2], arrived)
