r"""A simulated switched robot behind ROS 2 topics, so that a node's whole loop runs with
no robot: [`EmulatedRobot`][hybridkit.ros.emulated_robot.EmulatedRobot].

It plays the robot's ros2_control side and its motion capture, on the same
[`RosTopics`][hybridkit.ros.topics.RosTopics] as the node:

- the joints' velocity commands are held until the next one and integrated exactly
  (the state is advanced to each command's arrival before it takes over);
- the contact joints' goals are reached at once (an ideal position controller: the
  paper's instantaneous lifting), and the rows they ground are ``grounded(goals)``;
- the controlled coordinates $w$ move by eq. (2) in the grounded rows
  ([`odometry_increment`][hybridkit.running.pose_sources.odometry_increment]), whether
  or not those rows form a mode;
- at ``rate`` it publishes ``sensor_msgs/JointState`` of every joint, the head's
  ``PoseStamped`` and, given a path, the obstacle's, which holds its start until the
  first non-zero command (when the controller's run has begun) and follows the path from
  then; ``obstacle_until`` stops it there, as a tracker losing the obstacle.
"""

from __future__ import annotations

import math
import threading
import time
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
from geometry_msgs.msg import PoseStamped
from numpy.typing import ArrayLike
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

from hybridkit.errors import DimensionError, ParameterError
from hybridkit.ros.node import MEASUREMENTS, RosNode
from hybridkit.ros.outputs import yaw_quaternion
from hybridkit.ros.topics import RosTopics
from hybridkit.running.pose_sources import odometry_increment
from hybridkit.symbolic.compiled_model import CompiledModel
from hybridkit.validation import FloatArray, positive_float

Grounded = Callable[[FloatArray], Sequence[int]]
"""The constraint rows the contact joints' positions ground."""


class EmulatedRobot:
    """The emulated body (see the module doc).

    Args:
        node: The node to publish and subscribe on.
        topics: The node's topics (velocity interface).
        model: The robot's compiled model.
        q0: The initial ``(w, phi)``.
        grounded: The rows grounded by the contact joints' positions.
        contact_start: The contact joints' initial positions.
        obstacle: The obstacle's ``(x, y)`` at a time since the run began, or None.
        obstacle_until: Stop publishing the obstacle this long after the run began [s].
        rate: Joint states and poses per second [Hz].
        base: The indices in ``q`` of the head pose's ``x``, ``y`` and heading.
        clock: Integration time [s].
    """

    def __init__(
        self,
        node: RosNode,
        topics: RosTopics,
        model: CompiledModel,
        q0: FloatArray,
        grounded: Grounded,
        contact_start: Sequence[float] = (),
        obstacle: Callable[[float], ArrayLike] | None = None,
        obstacle_until: float = math.inf,
        rate: float = 100.0,
        base: tuple[int, int, int] = (0, 1, 2),
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        if topics.command_interface != "velocity":
            raise ParameterError(
                f"the emulated robot takes velocity commands; topics.command_interface is "
                f"{topics.command_interface!r}"
            )
        q0 = np.asarray(q0, dtype=float)
        if q0.shape != (model.n_q,):
            raise DimensionError("q0", f"({model.n_q},)", q0.shape)
        if len(topics.joint_names) != model.n_phi:
            raise ParameterError(
                f"{len(topics.joint_names)} joint names for the {model.n_phi} actuated "
                f"coordinates of {model.name!r}"
            )
        self.node, self.topics, self.model = node, topics, model
        self.grounded, self.obstacle, self.base, self.clock = grounded, obstacle, base, clock
        self.obstacle_until = float(obstacle_until)
        self.w = q0[: model.n_w].copy()
        self.phi = q0[model.n_w :].copy()
        self.velocity: FloatArray = np.zeros(model.n_phi)
        self.contacts = np.array(contact_start, dtype=float)
        if self.contacts.size != len(topics.contact_joint_names):
            raise DimensionError(
                "contact_start", f"({len(topics.contact_joint_names)},)", self.contacts.shape
            )
        self.rows = tuple(grounded(self.contacts))
        self.rows_history: list[tuple[float, tuple[int, ...]]] = []
        self.refused: list[str] = []
        self.commands = 0
        self.started: float | None = None
        self._lock = threading.Lock()
        self._last = clock()
        node.subscribe(Float64MultiArray, topics.joint_commands, self._joint_command)
        if topics.contact_joint_names:
            node.subscribe(Float64MultiArray, topics.contact_commands, self._contact_command)
        self._states = node.publisher(JointState, topics.joint_states, MEASUREMENTS)
        self._head = node.publisher(PoseStamped, topics.head_pose, MEASUREMENTS)
        self._obstacle = (
            node.publisher(PoseStamped, topics.obstacle_pose, MEASUREMENTS)
            if obstacle is not None
            else None
        )
        self._timer = node.node.create_timer(1.0 / positive_float("rate", rate), self.publish)

    def _advance(self, now: float) -> None:
        dt = now - self._last
        self._last = now
        if dt <= 0.0 or not np.any(self.velocity):
            return
        after = self.phi + self.velocity * dt
        if self.rows:
            self.w = self.w + odometry_increment(self.model, self.w, self.phi, after, self.rows)
        self.phi = after

    def _refuse(self, what: str, data: Sequence[float], expected: int) -> bool:
        if len(data) == expected and all(math.isfinite(v) for v in data):
            return False
        self.refused.append(f"{what}: {list(data)} (expected {expected} finite values)")
        return True

    def _joint_command(self, message: Any) -> None:
        data = list(message.data)
        with self._lock:
            if self._refuse(self.topics.joint_commands, data, self.model.n_phi):
                return
            now = self.clock()
            self._advance(now)
            self.velocity = np.array(data, dtype=float)
            self.commands += 1
            if self.started is None and np.any(self.velocity):
                self.started = now

    def _contact_command(self, message: Any) -> None:
        data = list(message.data)
        with self._lock:
            if self._refuse(self.topics.contact_commands, data, self.contacts.size):
                return
            now = self.clock()
            self._advance(now)
            self.contacts = np.array(data, dtype=float)
            rows = tuple(self.grounded(self.contacts))
            if rows != self.rows:
                self.rows_history.append((now, rows))
            self.rows = rows

    def state(self) -> tuple[FloatArray, FloatArray]:
        """``(w, phi)`` now."""
        with self._lock:
            self._advance(self.clock())
            return self.w.copy(), self.phi.copy()

    def publish(self) -> None:
        """Publish the joint states and the poses (the timer's callback)."""
        with self._lock:
            now = self.clock()
            self._advance(now)
            w, phi, contacts, started = self.w.copy(), self.phi.copy(), self.contacts, self.started
        stamp = self.node.stamp()
        states = JointState(name=list(self.topics.all_joint_names))
        states.header.stamp = stamp
        states.position = [*phi.tolist(), *contacts.tolist()]
        self._states.publish(states)
        x, y, heading = (float(np.concatenate([w, phi])[i]) for i in self.base)
        self._head.publish(self._pose(stamp, x, y, heading))
        if self._obstacle is not None and self.obstacle is not None:
            elapsed = 0.0 if started is None else now - started
            if elapsed <= self.obstacle_until:
                ox, oy = (float(v) for v in np.asarray(self.obstacle(elapsed), dtype=float)[:2])
                self._obstacle.publish(self._pose(stamp, ox, oy, 0.0))

    def _pose(self, stamp: Any, x: float, y: float, yaw: float) -> Any:
        message = PoseStamped()
        message.header.stamp, message.header.frame_id = stamp, self.topics.frame_id
        message.pose.position.x, message.pose.position.y = x, y
        o = message.pose.orientation
        o.x, o.y, o.z, o.w = yaw_quaternion(yaw)
        return message
