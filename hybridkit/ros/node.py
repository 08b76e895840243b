"""One ROS 2 node with a context of its own, spun on a background thread:
[`RosNode`][hybridkit.ros.node.RosNode].

The real-time loop of [`hybridkit.run_realtime`][hybridkit.running.realtime.run_realtime]
runs in the main thread, as it does on any robot; the node's subscriptions and timers
run on the executor's thread and hand their messages over under a lock. The context is
initialised without rclpy's signal handlers, so Ctrl-C, SIGTERM and SIGHUP reach the
loop's own [`stop_signals`][hybridkit.stop_signals] and end the run in zero commands.

Discovery follows the environment, as every ROS 2 process does: on a machine that
must keep its traffic on loopback, set ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``
(and a ``ROS_DOMAIN_ID`` of its own) before the process starts;
[`discovery_settings`][hybridkit.ros.node.discovery_settings] reports what is in force.
"""

from __future__ import annotations

import contextlib
import os
import threading
from typing import Any

import rclpy
from rclpy.context import Context
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import (
    QoSDurabilityPolicy,
    QoSProfile,
    QoSReliabilityPolicy,
    qos_profile_sensor_data,
)
from rclpy.signals import SignalHandlerOptions

from hybridkit.errors import ParameterError

COMMANDS = QoSProfile(depth=10, reliability=QoSReliabilityPolicy.RELIABLE)
"""Commands and outputs: reliable (a ros2_control forward command controller subscribes
with the system default, reliable)."""

DECISIONS = QoSProfile(
    depth=1000,
    reliability=QoSReliabilityPolicy.RELIABLE,
    durability=QoSDurabilityPolicy.TRANSIENT_LOCAL,
)
"""Decisions: reliable and latched (the last 1000 are kept for a subscriber that joins
late, with the same profile: a run's first decision is published before discovery has
matched a listener that was already waiting)."""

MEASUREMENTS = qos_profile_sensor_data
"""Joint states and poses: best effort, which also matches a reliable publisher."""


def discovery_settings() -> dict[str, str]:
    """The environment's ROS 2 discovery settings (``ROS_AUTOMATIC_DISCOVERY_RANGE``,
    ``ROS_DOMAIN_ID``, ``RMW_IMPLEMENTATION``), ``"(default)"`` where unset."""
    keys = ("ROS_AUTOMATIC_DISCOVERY_RANGE", "ROS_DOMAIN_ID", "RMW_IMPLEMENTATION")
    return {key: os.environ.get(key, "(default)") for key in keys}


class RosNode:
    """A node in a context of its own, spun on a daemon thread until
    [`close`][hybridkit.ros.node.RosNode.close].

    Args:
        name: The node's name (``"hybridkit"``).
        namespace: Its namespace (``""`` for none).

    Raises:
        ParameterError: for a name or namespace ROS refuses, naming it.
    """

    def __init__(self, name: str, namespace: str = "") -> None:
        self.context = Context()
        rclpy.init(context=self.context, signal_handler_options=SignalHandlerOptions.NO)
        try:
            self.node: Node = rclpy.create_node(name, namespace=namespace, context=self.context)
        except Exception as error:  # rclpy's InvalidNodeNameException and the like
            self.context.try_shutdown()
            raise ParameterError(
                f"ROS refused node {name!r} in namespace {namespace!r}: {error}"
            ) from error
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self._thread = threading.Thread(target=self._spin, name=f"ros-{name}", daemon=True)
        self._thread.start()
        self._closed = False

    def _spin(self) -> None:
        with contextlib.suppress(ExternalShutdownException):
            self.executor.spin()

    def publisher(self, message: type[Any], topic: str, qos: QoSProfile = COMMANDS) -> Any:
        """A publisher of ``message`` on ``topic``.

        Raises:
            ParameterError: for a topic name ROS refuses, naming it.
        """
        try:
            return self.node.create_publisher(message, topic, qos)
        except Exception as error:  # rclpy's InvalidTopicNameException
            raise ParameterError(f"ROS refused topic {topic!r}: {error}") from error

    def subscribe(
        self, message: type[Any], topic: str, callback: Any, qos: QoSProfile = MEASUREMENTS
    ) -> Any:
        """A subscription to ``topic`` whose ``callback`` runs on the node's thread.

        Raises:
            ParameterError: for a topic name ROS refuses, naming it.
        """
        try:
            return self.node.create_subscription(message, topic, callback, qos)
        except Exception as error:
            raise ParameterError(f"ROS refused topic {topic!r}: {error}") from error

    def stamp(self) -> Any:
        """The node clock's time now, as a ``builtin_interfaces/Time``."""
        return self.node.get_clock().now().to_msg()

    def close(self) -> None:
        """Stop spinning, destroy the node, shut the context down (idempotent)."""
        if self._closed:
            return
        self._closed = True
        self.executor.shutdown(timeout_sec=2.0)
        self.node.destroy_node()
        self.context.try_shutdown()
        self._thread.join(timeout=2.0)

    def __enter__(self) -> RosNode:
        return self

    def __exit__(self, *_: object) -> None:
        self.close()
