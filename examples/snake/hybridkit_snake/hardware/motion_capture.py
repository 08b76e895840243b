"""The head pose from OptiTrack motion capture (section 5), through the ``natnet`` client.

:class:`MotionCapturePoseSource` is a :class:`hybridkit.PoseSource`: the latest pose of one
rigid body of a NatNet stream (extra ``hybridkit-snake[mocap]``), projected to the
ground plane by :func:`planar_pose`.
"""

from __future__ import annotations

import math
import threading
import time
from collections.abc import Callable
from typing import Any, Literal

import numpy as np

from hybridkit import FloatArray, Mode, PoseSample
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


class MotionCapturePoseSource:
    """The latest pose of one rigid body from an OptiTrack NatNet stream.

    Args:
        rigid_body: The streaming id of the head's rigid body.
        server: Motive's address; ``local``: this machine's address on that network.
        up_axis: The capture volume's vertical axis (see :func:`planar_pose`).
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
            try:
                import natnet
            except ImportError as error:
                raise HardwareError(
                    "motion capture needs the natnet package: pip install 'hybridkit-snake[mocap]'"
                ) from error
            client = natnet.NatNetClient(
                server_ip_address=server, local_ip_address=local, use_multicast=False
            )
        self.rigid_body = rigid_body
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
        for body in frame.rigid_bodies:
            if body.id_num == self.rigid_body and body.tracking_valid is not False:
                pose = planar_pose(tuple(body.pos), tuple(body.rot), self.up_axis)
                with self._lock:
                    self._latest = PoseSample(pose, self._clock())

    def read(self, t: float, phi: FloatArray, mode: Mode) -> PoseSample:
        with self._lock:
            latest = self._latest
        if latest is None:
            raise PoseError(f"no motion-capture frame with rigid body {self.rigid_body} yet")
        return latest
