"""A fake motion-capture system, so that section 5's whole loop runs without a robot.

[`MotionCaptureStreamServer`][hybridkit_snake.hardware.mocap_stream.MotionCaptureStreamServer]
plays Motive's part of NatNet on ``127.0.0.1:port`` (its command port): it answers a
client's connect request with its server info and streams frames of data
([`natnet_packets`][hybridkit_snake.hardware.natnet_packets], protocol 3.1) of rigid
bodies, each a callable giving its ground-plane pose, at a capture rate, to every client
that connected. ``hybridkit-snake emulate --mocap-stream PORT`` serves the emulated
body's head and the scenario's scripted obstacle; ``hardware --mocap-stream PORT`` reads
them through the ``natnet`` package's own client, so the parsing a real OptiTrack system
feeds is the parsing that runs.

[`StreamFaults`][hybridkit_snake.hardware.mocap_stream.StreamFaults] makes it misbehave
for tests, each fault from the moment its condition first holds (a condition on the
loop's own progress, such as its cycle count, never on the wall clock): the stream
stops, a body is sent as NaN, a body is not tracked, or frame numbers run backwards.
[`MotionCaptureStreamServer.send_raw`][hybridkit_snake.hardware.mocap_stream.MotionCaptureStreamServer.send_raw]
sends any bytes to the clients (a malformed datagram).
"""

from __future__ import annotations

import contextlib
import math
import socket
import struct
import threading
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np

from hybridkit.errors import HardwareError
from hybridkit_snake.hardware.natnet_packets import (
    NAT_CONNECT,
    NAT_KEEPALIVE,
    RigidBodyState,
    frame_of_data,
    server_info,
)

BodyPose = Callable[[], "tuple[float, float] | tuple[float, float, float] | np.ndarray"]
"""A rigid body's ground-plane pose now: ``(x, y)`` or ``(x, y, theta)``."""

Condition = Callable[[], bool]


def _spatial(planar: Any, up_axis: Literal["y", "z"]) -> tuple[list[float], list[float]]:
    """Position and quaternion ``(qx, qy, qz, qw)`` of a ground-plane pose (the inverse
    of [`planar_pose`][hybridkit_snake.hardware.motion_capture.planar_pose])."""
    values = [float(v) for v in planar]
    x, y = values[0], values[1]
    theta = values[2] if len(values) > 2 else 0.0
    half_sin, half_cos = math.sin(theta / 2), math.cos(theta / 2)
    if up_axis == "z":
        return [x, y, 0.0], [0.0, 0.0, half_sin, half_cos]
    return [x, 0.0, -y], [0.0, half_sin, 0.0, half_cos]


@dataclass(frozen=True)
class StreamFaults:
    """How the fake stream misbehaves; each condition is polled before every frame and a
    fault lasts from the first frame where it holds.

    Attributes:
        stop: The stream stops (the measurements go stale).
        nan: ``body`` is sent with a NaN position.
        untracked: ``body`` is sent with ``tracking_valid`` false.
        backwards: Frame numbers run backwards from then on (out of order).
        body: The streaming id ``nan`` and ``untracked`` apply to.
    """

    stop: Condition | None = None
    nan: Condition | None = None
    untracked: Condition | None = None
    backwards: Condition | None = None
    body: int | None = None


class _Latch:
    """A condition that, once true, stays true."""

    def __init__(self, condition: Condition | None) -> None:
        self.condition = condition
        self.fired = False

    def __call__(self) -> bool:
        if not self.fired and self.condition is not None:
            self.fired = bool(self.condition())
        return self.fired


class MotionCaptureStreamServer:
    """Streams rigid bodies as NatNet from ``127.0.0.1:port`` (see the module doc).

    Args:
        port: The command port clients connect to.
        bodies: Streaming id -> the body's pose now.
        rate: Frames per second (Motive's default is 120).
        up_axis: The capture volume's vertical axis.
        faults: How to misbehave (none by default).

    Raises:
        HardwareError: if the port cannot be bound.
    """

    def __init__(
        self,
        port: int,
        bodies: Mapping[int, BodyPose],
        rate: float = 120.0,
        up_axis: Literal["y", "z"] = "y",
        faults: StreamFaults | None = None,
    ) -> None:
        self.address = ("127.0.0.1", int(port))
        self.bodies = dict(bodies)
        self.period = 1.0 / rate
        self.up_axis = up_axis
        self.faults = faults or StreamFaults()
        self._stop_fault = _Latch(self.faults.stop)
        self._nan = _Latch(self.faults.nan)
        self._untracked = _Latch(self.faults.untracked)
        self._backwards = _Latch(self.faults.backwards)
        self.frames = 0
        self.clients: set[tuple[str, int]] = set()
        self._socket = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            self._socket.bind(self.address)
        except OSError as error:
            self._socket.close()
            raise HardwareError(
                f"cannot serve the motion-capture stream on UDP port {port}: {error}"
            ) from error
        self._socket.setblocking(False)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="mocap-stream", daemon=True)
        self._started = time.monotonic()

    def __enter__(self) -> MotionCaptureStreamServer:
        self._started = time.monotonic()
        self._thread.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self._stop.set()
        self._thread.join()
        self._socket.close()

    def send_raw(self, data: bytes) -> None:
        """Send ``data`` as one datagram to every connected client."""
        for client in list(self.clients):
            with contextlib.suppress(OSError):
                self._socket.sendto(data, client)

    def _answer_requests(self) -> None:
        while True:
            try:
                data, client = self._socket.recvfrom(65536)
            except (BlockingIOError, InterruptedError):
                return
            except OSError:
                return
            if len(data) < 4:
                continue
            request = struct.unpack_from("<H", data)[0]
            if request == NAT_CONNECT:
                self.clients.add(client)
                with contextlib.suppress(OSError):
                    self._socket.sendto(server_info(), client)
            elif request == NAT_KEEPALIVE:
                self.clients.add(client)

    def _frame(self) -> bytes:
        bodies = []
        for number, pose in self.bodies.items():
            planar: Any = pose()
            valid = True
            if number == self.faults.body:
                if self._nan():
                    planar = [math.nan, math.nan, 0.0]
                if self._untracked():
                    valid = False
            position, rotation = _spatial(planar, self.up_axis)
            bodies.append(RigidBodyState(number, tuple(position), tuple(rotation), valid))  # type: ignore[arg-type]
        number = self.frames if not self._backwards() else max(0, 1_000_000 - self.frames)
        return frame_of_data(number, bodies, time.monotonic() - self._started)

    def _run(self) -> None:
        next_frame = time.monotonic()
        while not self._stop.is_set():
            self._answer_requests()
            if self._stop_fault():
                self._stop.wait(self.period)
                continue
            if self.clients:
                self.send_raw(self._frame())
                self.frames += 1
            next_frame += self.period
            self._stop.wait(max(0.0, next_frame - time.monotonic()))
