"""A fake motion-capture stream, so that section 5's whole loop runs without a robot.

:class:`MotionCaptureStreamServer` sends frames of rigid bodies (each a callable giving
its ground-plane pose) as JSON datagrams over UDP at a capture rate, as Motive streams
NatNet frames; ``hybridkit-snake emulate --mocap-stream PORT`` serves the emulated
body's head and the scenario's scripted obstacle. :class:`MotionCaptureStreamClient`
receives them with the interface of ``natnet.NatNetClient`` that
:class:`~hybridkit_snake.hardware.motion_capture.MotionCapturePoseSource` and
:class:`~hybridkit_snake.hardware.motion_capture.MotionCaptureObstacle` use
(``connect``, ``run_async``, ``shutdown``, ``on_data_frame_received_event.handlers``),
so ``hardware --mocap-stream PORT`` runs the same code as on the real capture system.

Faults for tests: the stream stops after ``stop_after`` seconds (the measurements go
stale), or a body is sent as NaN from ``nan_after`` seconds on.
"""

from __future__ import annotations

import contextlib
import json
import math
import socket
import threading
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np

from hybridkit.errors import HardwareError

BodyPose = Callable[[], "tuple[float, float] | tuple[float, float, float] | np.ndarray"]
"""A rigid body's ground-plane pose now: ``(x, y)`` or ``(x, y, theta)``."""


def _spatial(planar: Any, up_axis: Literal["y", "z"]) -> tuple[list[float], list[float]]:
    """Position and quaternion ``(qx, qy, qz, qw)`` of a ground-plane pose (the inverse of
    :func:`~hybridkit_snake.hardware.motion_capture.planar_pose`)."""
    values = [float(v) for v in planar]
    x, y = values[0], values[1]
    theta = values[2] if len(values) > 2 else 0.0
    half_sin, half_cos = math.sin(theta / 2), math.cos(theta / 2)
    if up_axis == "z":
        return [x, y, 0.0], [0.0, 0.0, half_sin, half_cos]
    return [x, 0.0, -y], [0.0, half_sin, 0.0, half_cos]


class MotionCaptureStreamServer:
    """Streams rigid bodies to ``127.0.0.1:port`` (see the module doc).

    Args:
        port: The receiver's UDP port.
        bodies: Streaming id -> the body's pose now.
        rate: Frames per second (Motive's default is 120).
        up_axis: The capture volume's vertical axis.
        stop_after: Stop sending after this many seconds (None: never).
        nan_after: Send body ``nan_body`` as NaN from this many seconds on (None: never).
        nan_body: The id ``nan_after`` applies to.
    """

    def __init__(
        self,
        port: int,
        bodies: Mapping[int, BodyPose],
        rate: float = 120.0,
        up_axis: Literal["y", "z"] = "y",
        stop_after: float | None = None,
        nan_after: float | None = None,
        nan_body: int | None = None,
    ) -> None:
        self.address = ("127.0.0.1", int(port))
        self.bodies = dict(bodies)
        self.period = 1.0 / rate
        self.up_axis = up_axis
        self.stop_after, self.nan_after, self.nan_body = stop_after, nan_after, nan_body
        self.frames = 0
        self._socket = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="mocap-stream", daemon=True)

    def __enter__(self) -> MotionCaptureStreamServer:
        self._thread.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self._stop.set()
        self._thread.join()
        self._socket.close()

    def _frame(self, elapsed: float) -> bytes:
        bodies = []
        for number, pose in self.bodies.items():
            planar: Any = pose()
            if self.nan_after is not None and elapsed >= self.nan_after and number == self.nan_body:
                planar = [math.nan, math.nan, 0.0]
            position, rotation = _spatial(planar, self.up_axis)
            bodies.append({"id": number, "pos": position, "rot": rotation, "valid": True})
        return json.dumps({"frame": self.frames, "bodies": bodies}).encode()

    def _run(self) -> None:
        started = time.monotonic()
        next_frame = started
        while not self._stop.is_set():
            elapsed = time.monotonic() - started
            if self.stop_after is not None and elapsed >= self.stop_after:
                return
            with contextlib.suppress(OSError):  # nobody listening: a capture system streams on
                self._socket.sendto(self._frame(elapsed), self.address)
            self.frames += 1
            next_frame += self.period
            self._stop.wait(max(0.0, next_frame - time.monotonic()))


@dataclass(frozen=True)
class StreamedRigidBody:
    """One rigid body of a frame, with NatNet's attribute names."""

    id_num: int
    pos: tuple[float, float, float]
    rot: tuple[float, float, float, float]
    tracking_valid: bool


@dataclass(frozen=True)
class StreamedFrame:
    """One frame: its number and rigid bodies."""

    frame_number: int
    rigid_bodies: tuple[StreamedRigidBody, ...]


@dataclass
class _Event:
    handlers: list[Callable[[StreamedFrame], None]] = field(default_factory=list)


class MotionCaptureStreamClient:
    """Receives a :class:`MotionCaptureStreamServer`'s frames on ``127.0.0.1:port`` with
    the interface of ``natnet.NatNetClient`` (see the module doc)."""

    def __init__(self, port: int) -> None:
        self.port = int(port)
        self.on_data_frame_received_event = _Event()
        self._socket: socket.socket | None = None
        self._thread: threading.Thread | None = None
        self._stop = threading.Event()
        self.received = 0

    def connect(self) -> None:
        """Bind the port.

        Raises:
            HardwareError: if the port cannot be bound (in use, not allowed).
        """
        if self._socket is not None:
            return
        receiver = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            receiver.bind(("127.0.0.1", self.port))
        except OSError as error:
            receiver.close()
            raise HardwareError(
                f"cannot receive the motion-capture stream on UDP port {self.port}: {error}"
            ) from error
        receiver.settimeout(0.05)
        self._socket = receiver

    def run_async(self) -> None:
        """Receive frames in a thread, calling every handler for each."""
        self.connect()
        if self._thread is None:
            self._thread = threading.Thread(target=self._run, name="mocap-client", daemon=True)
            self._thread.start()

    def shutdown(self) -> None:
        """Stop receiving and release the port."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join()
            self._thread = None
        if self._socket is not None:
            self._socket.close()
            self._socket = None

    def _run(self) -> None:
        receiver = self._socket
        while receiver is not None and not self._stop.is_set():
            try:
                data = receiver.recv(65536)
            except TimeoutError:
                continue
            except OSError:
                return
            try:
                message = json.loads(data)
                frame = StreamedFrame(
                    int(message["frame"]),
                    tuple(
                        StreamedRigidBody(
                            int(body["id"]),
                            tuple(float(v) for v in body["pos"]),  # type: ignore[arg-type]
                            tuple(float(v) for v in body["rot"]),  # type: ignore[arg-type]
                            bool(body["valid"]),
                        )
                        for body in message["bodies"]
                    ),
                )
            except (ValueError, KeyError, TypeError):
                continue  # a damaged datagram is dropped, as a lost one would be
            self.received += 1
            for handler in list(self.on_data_frame_received_event.handlers):
                handler(frame)
