r"""What a switched robot's node publishes as it runs:
[`RosOutputs`][hybridkit.ros.outputs.RosOutputs], a
[`RecordSink`][hybridkit.running.hybrid_loop.RecordSink] of the loop's samples and
decisions.

| topic | type | when |
| --- | --- | --- |
| ``~/decision`` | ``std_msgs/String``, JSON | at each switching instant |
| ``~/margins`` | ``std_msgs/Float64MultiArray`` | every cycle |
| ``~/markers`` | ``visualization_msgs/MarkerArray`` | at most ``marker_rate`` |
| ``/diagnostics`` | ``diagnostic_msgs/DiagnosticArray`` | once a second |

``~/decision`` carries ``time``, ``from_mode``, ``to_mode``, ``cost``, ``candidates``,
``feasible``, ``fallback``, ``late`` and ``elapsed_ms``. ``~/margins`` carries ``det``
($\det \tilde A^T \tilde A$), ``sigma_min``, ``cost`` and every flow guard's margin, in
the order its one dimension's label lists them (the guards' plain field names,
``eq_12_det_a_t_a_c_s``). ``~/markers`` draws every collision body as a cube (a body
with a contact green while touching, grey while lifted) and every
[`Disc`][hybridkit.records.scene.Disc] of the scene (the obstacle) as a cylinder, in
``frame_id``. ``/diagnostics`` reports the cycle time's median, 99th percentile and
maximum over the last 1000 cycles, the cycles over the period, the late decisions and
the mode, at level WARN once a cycle or a decision has been late.
"""

from __future__ import annotations

import json
import math
from collections import deque
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from std_msgs.msg import Float64MultiArray, MultiArrayDimension, String
from visualization_msgs.msg import Marker, MarkerArray

from hybridkit.records.decision_record import DecisionRecord
from hybridkit.records.mcap_log import plain_fields
from hybridkit.records.scene import RobotScene
from hybridkit.ros.node import DECISIONS, RosNode
from hybridkit.ros.topics import DECISION, DIAGNOSTICS, MARGINS, MARKERS
from hybridkit.validation import FloatArray, positive_float

CYCLE_WINDOW = 1000
"""Cycles the diagnostics' percentiles are taken over."""


def yaw_quaternion(yaw: float) -> tuple[float, float, float, float]:
    """``(x, y, z, w)`` of a rotation by ``yaw`` about ``+z``."""
    return 0.0, 0.0, math.sin(yaw / 2.0), math.cos(yaw / 2.0)


class RosOutputs:
    """Publishes a run's decisions, margins, markers and diagnostics (see the module doc).

    Args:
        node: The node to publish on.
        guard_names: The system's flow guards, in the order the loop records them.
        period: The control period [s] (a longer cycle counts as over it).
        scene: What to draw; None publishes no markers.
        frame_id: The fixed frame of the markers.
        marker_rate: At most this many marker arrays per second [Hz].
    """

    def __init__(
        self,
        node: RosNode,
        guard_names: Sequence[str],
        period: float,
        scene: RobotScene | None = None,
        frame_id: str = "world",
        marker_rate: float = 10.0,
    ) -> None:
        self.node, self.scene, self.frame_id = node, scene, frame_id
        self.period = positive_float("period", period)
        self.marker_interval = 1.0 / positive_float("marker_rate", marker_rate)
        self.labels = ["det", "sigma_min", "cost", *plain_fields(guard_names)]
        self._decisions = node.publisher(String, DECISION, DECISIONS)
        self._margins = node.publisher(Float64MultiArray, MARGINS)
        self._markers = node.publisher(MarkerArray, MARKERS)
        self._diagnostics = node.publisher(DiagnosticArray, DIAGNOSTICS)
        self._dimension = MultiArrayDimension(
            label=",".join(self.labels), size=len(self.labels), stride=len(self.labels)
        )
        self._cycles: deque[float] = deque(maxlen=CYCLE_WINDOW)
        self.cycles = 0
        self.over_period = 0
        self.late_decisions = 0
        self._next_markers = -math.inf
        self._next_diagnostics = -math.inf
        self._mode = 0

    def sample(
        self,
        t: float,
        q: FloatArray,
        u: FloatArray,
        mode: int,
        det: float,
        sigma_min: float,
        cost: float,
        margins: Mapping[str, float],
        channels: Mapping[str, float],
    ) -> None:
        """Publish this cycle's margins; the markers and diagnostics when they are due."""
        self._mode = int(mode)
        values = [float(det), float(sigma_min), float(cost), *map(float, margins.values())]
        message = Float64MultiArray(data=values)
        message.layout.dim = [self._dimension]
        self._margins.publish(message)
        cycle = channels.get("cycle_s", math.nan)
        if math.isfinite(cycle):
            self._cycles.append(cycle)
            self.cycles += 1
            self.over_period += cycle > self.period
        if self.scene is not None and t >= self._next_markers:
            self._next_markers = t + self.marker_interval
            self._markers.publish(self.markers(q, mode, channels))
        if t >= self._next_diagnostics:
            self._next_diagnostics = t + 1.0
            self._diagnostics.publish(self.diagnostics())

    def decision(self, record: DecisionRecord) -> None:
        """Publish the decision on ``~/decision``."""
        self.late_decisions += bool(record.late)
        payload = {
            "time": record.time,
            "from_mode": record.from_mode,
            "to_mode": record.to_mode,
            "cost": record.cost if math.isfinite(record.cost) else None,
            "candidates": record.candidates,
            "feasible": record.feasible,
            "fallback": record.fallback,
            "late": record.late,
            "elapsed_ms": 1e3 * record.elapsed_s,
        }
        self._decisions.publish(String(data=json.dumps(payload)))

    def markers(self, q: FloatArray, mode: int, channels: Mapping[str, float]) -> Any:
        """The ``MarkerArray`` of the bodies in ``mode`` and the discs in ``channels``."""
        scene = self.scene
        array = MarkerArray()
        if scene is None:
            return array
        stamp = self.node.stamp()
        for index, box in enumerate(scene.body_boxes(q, mode)):
            marker = self._marker(stamp, "bodies", index, Marker.CUBE, box.x, box.y, box.yaw)
            marker.scale.x, marker.scale.y = box.length, box.width
            marker.scale.z = scene.body_height
            marker.color.r, marker.color.g, marker.color.b, marker.color.a = box.rgba
            array.markers.append(marker)
        for index, disc in enumerate(scene.discs):
            x = channels.get(disc.x_channel, math.nan)
            y = channels.get(disc.y_channel, math.nan)
            if not (math.isfinite(x) and math.isfinite(y)):
                continue
            marker = self._marker(stamp, disc.name, index, Marker.CYLINDER, x, y, 0.0)
            marker.scale.x = marker.scale.y = 2.0 * disc.radius
            marker.scale.z = disc.height
            marker.color.r, marker.color.g, marker.color.b, marker.color.a = disc.rgba
            array.markers.append(marker)
        return array

    def _marker(
        self, stamp: Any, namespace: str, index: int, shape: int, x: float, y: float, yaw: float
    ) -> Any:
        marker = Marker()
        marker.header.frame_id = self.frame_id
        marker.header.stamp = stamp
        marker.ns, marker.id, marker.type, marker.action = namespace, index, shape, Marker.ADD
        marker.pose.position.x, marker.pose.position.y = float(x), float(y)
        o = marker.pose.orientation
        o.x, o.y, o.z, o.w = yaw_quaternion(float(yaw))
        return marker

    def diagnostics(self) -> Any:
        """The ``DiagnosticArray`` of the run so far (see the module doc)."""
        status = DiagnosticStatus(name=f"{self.node.node.get_name()}: control loop")
        status.hardware_id = self.node.node.get_fully_qualified_name()
        late = self.over_period > 0 or self.late_decisions > 0
        status.level = DiagnosticStatus.WARN if late else DiagnosticStatus.OK
        status.message = (
            f"{self.over_period} cycles over {1e3 * self.period:g} ms, {self.late_decisions} "
            "late decisions"
            if late
            else "on time"
        )
        cycles = np.array(self._cycles) * 1e3
        values = {
            "cycles": str(self.cycles),
            "cycles_over_period": str(self.over_period),
            "late_decisions": str(self.late_decisions),
            "mode": str(self._mode),
        }
        if cycles.size:
            values.update(
                cycle_ms_p50=f"{np.percentile(cycles, 50):.3f}",
                cycle_ms_p99=f"{np.percentile(cycles, 99):.3f}",
                cycle_ms_max=f"{cycles.max():.3f}",
            )
        status.values = [KeyValue(key=k, value=v) for k, v in values.items()]
        array = DiagnosticArray(status=[status])
        array.header.stamp = self.node.stamp()
        return array
