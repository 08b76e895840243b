r"""A robot under ros2_control as [`hybridkit.Actuators`][hybridkit.running.realtime.Actuators]:
[`RosActuators`][hybridkit.ros.actuators.RosActuators].

Each control cycle the real-time loop calls

- [`read`][hybridkit.ros.actuators.RosActuators.read]: $\phi$ from the latest
  ``sensor_msgs/JointState`` of every joint of ``joint_names`` (several broadcasters'
  messages merge by name); a joint state older than ``max_state_age`` (the robot's
  driver stopped, the emulator was killed) or not finite raises a
  [`HardwareError`][hybridkit.errors.HardwareError], which stops the run;
- [`command`][hybridkit.ros.actuators.RosActuators.command]: eq. (5)'s $u$ to the joints'
  forward command controller (``"velocity"``: the rate of the loop's integrated goals,
  that is $u$ after the velocity limit; ``"position"``: the goals), and the contact
  joints' goals of the commanded mode to theirs;
- [`stop`][hybridkit.ros.actuators.RosActuators.stop]: zero velocities (or the measured
  positions held), waiting up to a second for the subscribers to acknowledge them; the
  contact joints keep their last goals (a robot is not dropped onto its wheels).
"""

from __future__ import annotations

import math
import threading
import time
from collections.abc import Callable, Mapping, Sequence
from typing import Any

import numpy as np
from rclpy.duration import Duration
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

from hybridkit.errors import HardwareError, ParameterError
from hybridkit.modes.space import Mode
from hybridkit.ros.node import RosNode
from hybridkit.ros.topics import RosTopics
from hybridkit.validation import FloatArray, positive_float

ContactGoals = Callable[[Mode], Sequence[float]]
"""The contact joints' goals in a mode (the snake: Table 1's pitch angles)."""


def contacts_as_flags(contacts: int) -> ContactGoals:
    """The default contact goals: per constraint row, 1.0 while active, 0.0 while not."""

    def goals(mode: Mode) -> list[float]:
        return [1.0 if row in mode.active else 0.0 for row in range(contacts)]

    return goals


class JointStateBuffer:
    """The latest position of each named joint, merged from ``JointState`` messages,
    with when each arrived (on ``clock``)."""

    def __init__(self, names: Sequence[str], clock: Callable[[], float]) -> None:
        self.names = tuple(names)
        self.clock = clock
        self._lock = threading.Lock()
        self._positions: dict[str, tuple[float, float]] = {}
        self.received = 0

    def __call__(self, message: Any) -> None:
        now = self.clock()
        with self._lock:
            for name, position in zip(message.name, message.position, strict=False):
                self._positions[name] = (float(position), now)
            self.received += 1

    def missing(self) -> list[str]:
        """The joints no message has named yet."""
        with self._lock:
            return [n for n in self.names if n not in self._positions]

    def latest(self) -> tuple[FloatArray, float]:
        """The positions in ``names`` order and the oldest arrival among them.

        Raises:
            HardwareError: if a joint has not been heard of.
        """
        with self._lock:
            found = [self._positions.get(n) for n in self.names]
        if any(f is None for f in found):
            raise HardwareError(f"no joint state of {self.missing()} has arrived")
        positions = np.array([f[0] for f in found if f is not None])
        return positions, min(f[1] for f in found if f is not None)


class RosActuators:
    """The joints of ``topics`` on ROS 2 (see the module doc).

    Args:
        node: The node to publish and subscribe on.
        topics: Topic and joint names, and the command interface.
        contact_goals: The contact joints' goals of a mode (one per
            ``topics.contact_joint_names``); None sends none.
        max_state_age: A joint state older than this stops the run [s].
        start_timeout: How long [`start`][hybridkit.ros.actuators.RosActuators.start]
            waits for the first joint state of every joint, and for ``start_requires``
            [s].
        start_requires: Other inputs ``start`` waits for: topic -> whether it has been
            heard (the head pose, a live obstacle), so the loop's first cycle has them.
        clock: The loop's clock [s].
        sleep: How ``start`` waits.
    """

    def __init__(
        self,
        node: RosNode,
        topics: RosTopics,
        contact_goals: ContactGoals | None = None,
        max_state_age: float = 0.1,
        start_timeout: float = 10.0,
        start_requires: Mapping[str, Callable[[], bool]] | None = None,
        clock: Callable[[], float] = time.monotonic,
        sleep: Callable[[float], None] = time.sleep,
    ) -> None:
        self.node, self.topics = node, topics
        self.start_requires = dict(start_requires or {})
        self.contact_goals = contact_goals
        if contact_goals is not None and not topics.contact_joint_names:
            raise ParameterError(
                "contact goals were given but topics.contact_joint_names is empty: name the "
                "joints they are sent to"
            )
        self.max_state_age = positive_float("max_state_age", max_state_age)
        self.start_timeout = positive_float("start_timeout", start_timeout)
        self.clock, self.sleep = clock, sleep
        self.states = JointStateBuffer(topics.joint_names, clock)
        node.subscribe(JointState, topics.joint_states, self.states)
        self._joints = node.publisher(Float64MultiArray, topics.joint_commands)
        self._contacts = (
            node.publisher(Float64MultiArray, topics.contact_commands)
            if contact_goals is not None
            else None
        )
        self._goals: FloatArray = np.zeros(len(topics.joint_names))
        self._phi: FloatArray = self._goals.copy()
        self._age = math.nan

    def start(self) -> FloatArray:
        """Wait for every joint's first state and ``start_requires``; return the
        measured ``phi``.

        Raises:
            HardwareError: naming the topics and the joints not heard of within
                ``start_timeout``.
        """
        deadline = self.clock() + self.start_timeout
        while True:
            silent = [topic for topic, heard in self.start_requires.items() if not heard()]
            if not self.states.missing() and not silent:
                break
            if self.clock() > deadline:
                problems = [f"nothing on {topic}" for topic in silent]
                if self.states.missing():
                    heard = "no message" if self.states.received == 0 else "messages without them"
                    problems.insert(
                        0,
                        f"no joint state of {self.states.missing()} on "
                        f"{self.topics.joint_states} ({heard})",
                    )
                raise HardwareError(
                    f"{'; '.join(problems)} within {self.start_timeout:g} s: is the robot's "
                    "driver (or the emulator) running, on this ROS_DOMAIN_ID?"
                )
            self.sleep(0.01)
        self._goals = self.read()
        return self._goals.copy()

    def read(self) -> FloatArray:
        """The latest ``phi``.

        Raises:
            HardwareError: if it is older than ``max_state_age`` or not finite.
        """
        phi, stamp = self.states.latest()
        self._age = self.clock() - stamp
        if self._age > self.max_state_age:
            raise HardwareError(
                f"the joint state on {self.topics.joint_states} is {self._age:.3f} s old (at "
                f"most {self.max_state_age:.3f} s allowed): the robot's driver stopped"
            )
        if not np.all(np.isfinite(phi)):
            raise HardwareError(
                f"the joint state on {self.topics.joint_states} is not finite: "
                f"{dict(zip(self.topics.joint_names, phi.tolist(), strict=True))}"
            )
        self._phi = phi
        return phi

    def command(self, goals: FloatArray, mode: Mode, period: float) -> FloatArray:
        """Send ``goals`` (their rate on a velocity interface) and ``mode``'s contact
        goals; return ``goals``."""
        goals = np.asarray(goals, dtype=float)
        sent: FloatArray = goals
        if self.topics.command_interface == "velocity":
            sent = (goals - self._goals) / period
        self._goals = goals.copy()
        self._joints.publish(Float64MultiArray(data=sent.tolist()))
        if self._contacts is not None and self.contact_goals is not None:
            contact = [float(g) for g in self.contact_goals(mode)]
            self._contacts.publish(Float64MultiArray(data=contact))
        return goals

    def telemetry(self) -> dict[str, float]:
        """``joint_state_age_s``: how old this cycle's joint state was [s]."""
        return {"joint_state_age_s": self._age}

    def stop(self) -> list[str]:
        """Zero velocities (or the measured positions held); never raises; return what
        could not be confirmed."""
        problems: list[str] = []
        try:
            held: FloatArray = np.zeros(self._goals.size)
            if self.topics.command_interface == "position":
                held = self._phi
            self._joints.publish(Float64MultiArray(data=held.tolist()))
            if self._joints.get_subscription_count() == 0:
                problems.append(
                    f"the stop command was published on {self.topics.joint_commands} but no "
                    "controller is subscribed to it"
                )
            elif not self._joints.wait_for_all_acked(Duration(seconds=1.0)):
                problems.append(
                    f"the stop command on {self.topics.joint_commands} was not acknowledged "
                    "within 1 s"
                )
        except Exception as error:  # a context already shut down: say so, never raise
            problems.append(f"the stop command could not be published: {error!r}")
        return problems
