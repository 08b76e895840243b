"""The head pose and the obstacle from OptiTrack motion capture (section 5), through the
``natnet`` client.

[`MotionCapturePoseSource`][hybridkit_snake.hardware.motion_capture.MotionCapturePoseSource]
is a [`hybridkit.PoseSource`][hybridkit.running.pose_sources.PoseSource]: the latest
pose of one rigid body of a NatNet stream (extra ``hybridkit-snake[mocap]``), projected
to the ground plane by
[`planar_pose`][hybridkit_snake.hardware.motion_capture.planar_pose].
[`MotionCaptureObstacle`][hybridkit_snake.hardware.motion_capture.MotionCaptureObstacle]
feeds another rigid body's position into a
[`hybridkit.LiveParameters`][hybridkit.running.live_parameters.LiveParameters], the
obstacle the controller avoids. Both take a client with NatNet's interface (``connect``,
``run_async``, ``shutdown``, ``on_data_frame_received_event.handlers``):
[`natnet_client`][hybridkit_snake.hardware.motion_capture.natnet_client] makes one that
survives malformed datagrams
([`natnet_client`][hybridkit_snake.hardware.natnet_client]), for Motive or for the
emulator's stream ([`mocap_stream`][hybridkit_snake.hardware.mocap_stream]).

Each follows its body through the frames
([`TrackedBody`][hybridkit_snake.hardware.motion_capture.TrackedBody]): a frame that
does not carry it, that says it is not tracked, or that arrives after a later frame (out
of order) gives no measurement, and the reason is kept, so that the stale measurement
which stops the robot says why it is stale.
"""

from __future__ import annotations

import math
import threading
import time
from collections.abc import Callable
from typing import Any, Literal

import numpy as np

from hybridkit import FloatArray, LiveParameters, Mode, PoseSample
from hybridkit.errors import HardwareError, PoseError


def planar_pose(
    position: tuple[float, float, float],
    quaternion: tuple[float, float, float, float],
    up_axis: Literal["y", "z"] = "y",
) -> FloatArray:
    """``(x, y, theta)`` in the ground plane of a motion-capture pose.

    ``quaternion`` is ``(qx, qy, qz, qw)``. With ``up_axis = "y"`` (Motive's default)
    the plane coordinates are ``(x, -z)`` and ``theta`` is the rotation about ``+y``;
    with ``"z"`` they are ``(x, y)`` and the rotation about ``+z``.
    """
    qx, qy, qz, qw = quaternion
    x, y, z = position
    if up_axis == "z":
        return np.array([x, y, math.atan2(2 * (qw * qz + qx * qy), 1 - 2 * (qy * qy + qz * qz))])
    return np.array([x, -z, math.atan2(2 * (qw * qy + qx * qz), 1 - 2 * (qx * qx + qy * qy))])


def natnet_client(server: str, local: str, command_port: int = 1510) -> Any:
    """A
    [`CheckedNatNetClient`][hybridkit_snake.hardware.natnet_client.CheckedNatNetClient].

    Raises:
        HardwareError: if the ``natnet`` package is missing.
    """
    try:
        from hybridkit_snake.hardware.natnet_client import CheckedNatNetClient
    except ImportError as error:
        raise HardwareError(
            "motion capture needs the natnet package: pip install 'hybridkit-snake[mocap]'"
        ) from error
    return CheckedNatNetClient(server, local, command_port)


class TrackedBody:
    """One rigid body followed through a stream's frames (see the module doc).

    Attributes:
        rigid_body: Its streaming id.
        problem: Why the latest frame gave no pose ("" if it gave one).
        out_of_order: Frames dropped for arriving after a later one.
    """

    def __init__(self, rigid_body: int) -> None:
        self.rigid_body = rigid_body
        self.problem = ""
        self.out_of_order = 0
        self._last_frame: int | None = None

    def find(self, frame: Any) -> Any:
        """The body in ``frame`` (a NatNet data frame) if it is tracked there, else None
        (and ``problem`` says why)."""
        number = int(frame.prefix.frame_number)
        if self._last_frame is not None and number <= self._last_frame:
            self.out_of_order += 1
            self.problem = (
                f"frame {number} arrived after frame {self._last_frame} (out of order, "
                f"{self.out_of_order} dropped)"
            )
            return None
        self._last_frame = number
        for body in frame.rigid_bodies:
            if body.id_num == self.rigid_body:
                if body.tracking_valid is False:
                    self.problem = f"rigid body {self.rigid_body} not tracked in frame {number}"
                    return None
                self.problem = ""
                return body
        self.problem = f"rigid body {self.rigid_body} missing from frame {number}"
        return None


class MotionCapturePoseSource:
    """The latest pose of one rigid body from an OptiTrack NatNet stream.

    Args:
        rigid_body: The streaming id of the head's rigid body.
        server: Motive's address; ``local``: this machine's address on that network.
        up_axis: The capture volume's vertical axis (see
            [`planar_pose`][hybridkit_snake.hardware.motion_capture.planar_pose]).
        clock: The loop's clock (``time.monotonic``); a frame is stamped on arrival.
        client: A ``natnet.NatNetClient``-like object (built from ``server`` and
            ``local`` if None).

    Raises:
        HardwareError: if the ``natnet`` package is missing.
    """

    def __init__(
        self,
        rigid_body: int,
        server: str = "127.0.0.1",
        local: str = "127.0.0.1",
        up_axis: Literal["y", "z"] = "y",
        clock: Callable[[], float] = time.monotonic,
        client: Any = None,
    ) -> None:
        if client is None:
            client = natnet_client(server, local)
        self.rigid_body = rigid_body
        self.tracked = TrackedBody(rigid_body)
        self.up_axis = up_axis
        self._clock = clock
        self._client = client
        self._lock = threading.Lock()
        self._latest: PoseSample | None = None
        client.on_data_frame_received_event.handlers.append(self._on_frame)

    def start(self) -> None:
        """Connect and receive frames in the client's thread."""
        self._client.connect()
        self._client.run_async()

    def stop(self) -> None:
        """Stop receiving."""
        self._client.shutdown()

    def _on_frame(self, frame: Any) -> None:
        body = self.tracked.find(frame)
        if body is not None:
            pose = planar_pose(tuple(body.pos), tuple(body.rot), self.up_axis)
            with self._lock:
                self._latest = PoseSample(pose, self._clock())

    def read(self, t: float, phi: FloatArray, mode: Mode) -> PoseSample:
        with self._lock:
            latest = self._latest
        problem = self.tracked.problem
        if latest is None:
            detail = f": {problem}" if problem else ""
            raise PoseError(
                f"no motion-capture frame with rigid body {self.rigid_body} yet{detail}"
            )
        return PoseSample(latest.w, latest.time, problem)


def planar_position(
    position: tuple[float, float, float], up_axis: Literal["y", "z"] = "y"
) -> FloatArray:
    """``(x, y)`` in the ground plane of a motion-capture position (see
    [`planar_pose`][hybridkit_snake.hardware.motion_capture.planar_pose])."""
    x, y, z = position
    return np.array([x, y] if up_axis == "z" else [x, -z])


class MotionCaptureObstacle:
    """The obstacle's centre from one rigid body of a NatNet stream (section 5).

    Each frame that tracks the body pushes its ground-plane position into ``live`` (a
    [`hybridkit.LiveParameters`][hybridkit.running.live_parameters.LiveParameters],
    which the cost, the predictions and the collision stop read); a frame that does not
    track it pushes nothing, so a lost body becomes a stale measurement and stops the
    robot.

    Args:
        live: Where the measurements go.
        rigid_body: The obstacle's streaming id.
        up_axis: The capture volume's vertical axis.
        client: The NatNet client (shared with the head's
            [`MotionCapturePoseSource`][hybridkit_snake.hardware.motion_capture.MotionCapturePoseSource]).
    """

    def __init__(
        self,
        live: LiveParameters,
        rigid_body: int,
        client: Any,
        up_axis: Literal["y", "z"] = "y",
    ) -> None:
        self.live = live
        self.rigid_body = rigid_body
        self.up_axis = up_axis
        self.tracked = TrackedBody(rigid_body)
        client.on_data_frame_received_event.handlers.append(self._on_frame)

    def _on_frame(self, frame: Any) -> None:
        body = self.tracked.find(frame)
        if body is None:
            self.live.report(self.tracked.problem)
        else:
            self.live.push(planar_position(tuple(body.pos), self.up_axis))
