r"""Where a robot's controlled coordinates :math:`w` come from on hardware.

Eq. (5) needs :math:`w` (the snake's head pose) at every control cycle. A
:class:`PoseSource` gives it from the measured joint angles :math:`\phi`, the mode in
force and the time:

- :class:`OdometryPoseSource` integrates eq. (2), :math:`\tilde A \dot w = \tilde B
  \dot\phi`, over the measured joint increments (the default without motion capture;
  it drifts with wheel slip, as odometry does);
- :class:`MotionCapturePoseSource` takes a rigid body's pose from an OptiTrack NatNet
  stream through the ``natnet`` client package (extra ``hybridkit[mocap]``);
- :class:`SimulatedPoseSource` reads a simulated body (tests, the emulator).

Every source is wrapped by :func:`checked_pose`: a non-finite pose, or one older than
``max_age``, raises :class:`~hybridkit.errors.PoseError`, which stops the robot.
"""

from __future__ import annotations

import math
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, Literal, Protocol

import numpy as np

from hybridkit.errors import HardwareError, PoseError
from hybridkit.kinematics import evaluate_mode
from hybridkit.modes import Mode
from hybridkit.symbolic.compiled_model import CompiledModel
from hybridkit.validation import FloatArray


@dataclass(frozen=True)
class PoseSample:
    """A pose and the time it was taken (on the caller's clock) [s]."""

    w: FloatArray
    time: float


class PoseSource(Protocol):
    """Gives :math:`w` at time ``t`` from the measured joints and the mode in force."""

    def read(self, t: float, phi: FloatArray, mode: Mode) -> PoseSample: ...


def checked_pose(
    source: PoseSource, t: float, phi: FloatArray, mode: Mode, max_age: float
) -> FloatArray:
    """``source.read(...)``'s pose, refused if not finite or older than ``max_age`` [s].

    Raises:
        PoseError: naming the source, the value or the age.
    """
    sample = source.read(t, phi, mode)
    w = np.asarray(sample.w, dtype=float)
    name = type(source).__name__
    if not np.all(np.isfinite(w)):
        raise PoseError(f"{name} gave a non-finite pose {w.tolist()} at t = {t:.3f} s")
    age = t - sample.time
    if age > max_age:
        raise PoseError(
            f"{name}'s pose is {age:.3f} s old at t = {t:.3f} s (at most {max_age:.3f} s allowed)"
        )
    return w


@dataclass
class OdometryPoseSource:
    r"""Dead reckoning: :math:`\Delta w` from :math:`\tilde A \Delta w = \tilde B \Delta\phi`.

    Evaluated at the midpoint of each increment, in the least-squares sense (exact when
    the measured joint motion satisfies the active constraints).

    Args:
        model: The compiled kinematic model.
        w0: The pose at the first reading.
    """

    model: CompiledModel
    w0: FloatArray
    _w: FloatArray = field(init=False, repr=False)
    _phi: FloatArray | None = field(default=None, init=False, repr=False)

    def __post_init__(self) -> None:
        self._w = np.array(self.w0, dtype=float)

    def read(self, t: float, phi: FloatArray, mode: Mode) -> PoseSample:
        phi = np.asarray(phi, dtype=float)
        if self._phi is not None:
            step = phi - self._phi
            # two half steps: the pose changes with the joints, so re-evaluate at the middle
            middle = np.concatenate([self._w, self._phi + step / 2])
            kinematics = evaluate_mode(self.model, middle, mode)
            increment, *_ = np.linalg.lstsq(
                kinematics.A_tilde, kinematics.B_tilde @ step, rcond=None
            )
            self._w = self._w + increment
        self._phi = phi
        return PoseSample(self._w.copy(), t)


@dataclass
class SimulatedPoseSource:
    """A pose read from a simulation: ``provider()`` returns ``(w, time)``."""

    provider: Callable[[], tuple[FloatArray, float]]

    def read(self, t: float, phi: FloatArray, mode: Mode) -> PoseSample:
        w, stamp = self.provider()
        return PoseSample(np.asarray(w, dtype=float), stamp)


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
                    "motion capture needs the natnet package: pip install 'hybridkit[mocap]'"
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
