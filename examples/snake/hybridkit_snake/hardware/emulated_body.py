r"""A simulated snake body behind the servo-bus emulator, for closed loops with no robot.

[`EmulatedBody`][hybridkit_snake.hardware.emulated_body.EmulatedBody] is the emulator's
observer: after every motion update it reads the yaw servos' angles $\phi$, decides from
the pitch servos' angles which wheels are down
([`grounded_from_pitch`][hybridkit_snake.hardware.pitch.grounded_from_pitch], Table 1
inverted) and moves the head by eq. (2), $\tilde A \Delta w = \tilde B \Delta\phi$, in
that grounded set
([`hybridkit.odometry_increment`][hybridkit.running.pose_sources.odometry_increment]).
So the body moves according to the wheels its pitch angles actually put down, and a lift
takes the pitch servos' time, not the controller's instant.
[`pose`][hybridkit_snake.hardware.emulated_body.EmulatedBody.pose] is the provider of a
[`hybridkit.SimulatedPoseSource`][hybridkit.running.pose_sources.SimulatedPoseSource].
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable, Mapping

import numpy as np

from hybridkit import FloatArray, odometry_increment
from hybridkit_snake.hardware.emulator import EmulatedServo
from hybridkit_snake.hardware.pitch import grounded_from_pitch
from hybridkit_snake.robot import SnakeRobot
from hybridkit_snake.scenario import HardwareSection


class EmulatedBody:
    """The planar body the emulated servos move (see the module docstring).

    Args:
        robot: The snake model.
        hardware: Servo ids, signs and offsets (as the controller uses them).
        w0: The initial head pose.
        clock: Stamps poses (``time.monotonic``, the controller's clock).
    """

    def __init__(
        self,
        robot: SnakeRobot,
        hardware: HardwareSection,
        w0: FloatArray,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        self.robot = robot
        self.hardware = hardware
        self.w = np.array(w0, dtype=float)
        self.clock = clock
        self.stamp = clock()
        self.grounded: tuple[bool, ...] = (True,) * len(hardware.pitch_ids)
        self.grounded_history: list[tuple[float, tuple[bool, ...]]] = []
        self._phi: FloatArray | None = None
        self._lock = threading.Lock()

    def _angles(
        self,
        servos: Mapping[int, EmulatedServo],
        ids: tuple[int, ...],
        signs: tuple[float, ...],
        offsets: tuple[float, ...],
    ) -> FloatArray:
        return np.array(
            [s * (servos[i].angle - o) for i, s, o in zip(ids, signs, offsets, strict=True)]
        )

    def __call__(self, dt: float, servos: Mapping[int, EmulatedServo]) -> None:
        h = self.hardware
        phi = self._angles(servos, h.yaw_ids, h.yaw_signs, h.yaw_offsets)
        psi = self._angles(servos, h.pitch_ids, h.pitch_signs, h.pitch_offsets)
        grounded = grounded_from_pitch(psi.tolist(), h.alpha, self.grounded)
        with self._lock:
            if grounded != self.grounded:
                self.grounded_history.append((self.clock(), grounded))
            self.grounded = grounded
            rows = [r for r, down in enumerate(grounded) if down]
            if self._phi is not None and rows and np.any(phi != self._phi):
                # eq. (2) in the rows of the wheels down, whether or not they form a mode
                self.w = self.w + odometry_increment(self.robot.model, self.w, self._phi, phi, rows)
            self._phi = phi
            self.stamp = self.clock()

    def pose(self) -> tuple[FloatArray, float]:
        """The head pose and when it was last updated."""
        with self._lock:
            return self.w.copy(), self.stamp
