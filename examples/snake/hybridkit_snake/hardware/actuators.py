r"""The snake's servos as [`hybridkit.Actuators`][hybridkit.running.realtime.Actuators]:
yaw joints and Table 1 lifting.

Each control cycle the real-time loop of
[`hybridkit.running.realtime`][hybridkit.running.realtime] calls

-
  [`SnakeServoActuators.read`][hybridkit_snake.hardware.actuators.SnakeServoActuators.read]:
  every servo's present values in one bulk (P1) or sync (P2) read; the yaw angles $\phi$
  and pitch angles $\psi$, each ``sign * (servo angle - offset)``;
-
  [`SnakeServoActuators.command`][hybridkit_snake.hardware.actuators.SnakeServoActuators.command]:
  the yaw goals of eq. (5), and the pitch targets of Table 1 for the commanded mode
  ([`pitch`][hybridkit_snake.hardware.pitch]) driven by the PI law of eq. (14), in one
  sync write; goals beyond the joint limits are clamped, with one logged warning per
  joint and limit;
-
  [`SnakeServoActuators.stop`][hybridkit_snake.hardware.actuators.SnakeServoActuators.stop]:
  torque off on every servo.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable

import numpy as np

from hybridkit import FloatArray, Mode
from hybridkit_snake.hardware.homing import HomingReport, HomingSettings, check_reachable, home
from hybridkit_snake.hardware.pitch import PitchController, pitch_targets
from hybridkit_snake.hardware.servo_bus import Bus, ServoState
from hybridkit_snake.scenario import HardwareSection

LOG = logging.getLogger("hybridkit_snake.hardware")


def joint_angles(
    states: dict[int, ServoState],
    ids: tuple[int, ...],
    signs: tuple[float, ...],
    offsets: tuple[float, ...],
    bus: Bus,
) -> FloatArray:
    """``sign * (servo angle - offset)`` of each servo in ``ids`` [rad]."""
    model = bus.model
    return np.array(
        [
            sign * (model.steps_to_radians(states[i].position) - offset)
            for i, sign, offset in zip(ids, signs, offsets, strict=True)
        ]
    )


def goal_steps(
    angles: FloatArray,
    ids: tuple[int, ...],
    signs: tuple[float, ...],
    offsets: tuple[float, ...],
    bus: Bus,
) -> dict[int, int]:
    """The goal positions [steps] that put the joints at ``angles``."""
    return {
        i: bus.model.radians_to_steps(sign * a + offset)
        for i, a, sign, offset in zip(ids, angles, signs, offsets, strict=True)
    }


class JointClamp:
    """Clamp to ``[-limit, limit]``, warning once per joint and side."""

    def __init__(self, label: str, limit: float) -> None:
        self.label, self.limit = label, limit
        self.warned: set[tuple[int, int]] = set()

    def __call__(self, values: FloatArray) -> FloatArray:
        clamped = np.clip(values, -self.limit, self.limit)
        for found in np.flatnonzero(clamped != values):
            index, side = int(found), int(np.sign(values[found]))
            if (index, side) not in self.warned:
                self.warned.add((index, side))
                LOG.warning(
                    "%s %d: %.4f clamped to %.4f",
                    self.label,
                    index + 1,
                    values[index],
                    clamped[index],
                )
        return clamped


def prepare(bus: Bus, hardware: HardwareSection) -> None:
    """Check every servo answers as the expected model, set speed limits, torque on."""
    ids = hardware.servo_ids
    bus.ping(ids)
    model = bus.model
    if model.has("operating_mode"):
        bus.write_each("torque_enable", dict.fromkeys(ids, 0))
        bus.write_each("operating_mode", dict.fromkeys(ids, 3))  # position control
    # never 0: on Protocol 1.0 a moving speed of 0 means *maximum* speed
    limit = model.speed_limit_value(hardware.velocity_limit)
    bus.write_each("speed_limit", dict.fromkeys(ids, limit))
    bus.write_each("torque_enable", dict.fromkeys(ids, 1))


class SnakeServoActuators:
    """The yaw and pitch servos of ``hardware`` on ``bus`` (see the module docstring).

    Args:
        bus: The servo bus.
        hardware: Ids, signs, offsets, limits and gains.
        home_to: If given,
            [`start`][hybridkit_snake.hardware.actuators.SnakeServoActuators.start]
            first drives the yaw joints to this shape
            ([`homing`][hybridkit_snake.hardware.homing]) with ``home_mode``'s wheels
            down.
        home_mode: The mode whose Table 1 targets hold while homing.
        homing: Speed, tolerance and time allowance of homing.
        clock: Time for homing's cycles [s].
        sleep: How homing waits between its cycles.
    """

    def __init__(
        self,
        bus: Bus,
        hardware: HardwareSection,
        home_to: FloatArray | None = None,
        home_mode: Mode | None = None,
        homing: HomingSettings | None = None,
        clock: Callable[[], float] = time.monotonic,
        sleep: Callable[[float], None] = time.sleep,
    ) -> None:
        self.bus, self.hardware = bus, hardware
        self.home_to, self.home_mode = home_to, home_mode
        self.homing = homing or HomingSettings()
        self.clock, self.sleep = clock, sleep
        self.homing_report: HomingReport | None = None
        self.pitch = PitchController(hardware.K_P, hardware.K_I, len(hardware.pitch_ids))
        self.clamp_yaw = JointClamp("yaw joint", hardware.yaw_limit)
        self.clamp_pitch = JointClamp("pitch joint of link", hardware.pitch_limit)
        self._states: dict[int, ServoState] = {}
        self._psi: FloatArray = np.zeros(len(hardware.pitch_ids))
        self._psi_goal: FloatArray = self._psi.copy()
        self._telemetry: dict[str, float] = {}

    def _angles(self, states: dict[int, ServoState], pitch: bool) -> FloatArray:
        h = self.hardware
        if pitch:
            return joint_angles(states, h.pitch_ids, h.pitch_signs, h.pitch_offsets, self.bus)
        return joint_angles(states, h.yaw_ids, h.yaw_signs, h.yaw_offsets, self.bus)

    def start(self) -> FloatArray:
        """Ping, set speed limits and torque on, the pitch goals where they are; then
        home to ``home_to`` if given (an unreachable shape is refused first)."""
        if self.home_to is not None:
            check_reachable(self.home_to, self.hardware)
        prepare(self.bus, self.hardware)
        states = self.bus.read_state(self.hardware.servo_ids)
        self._psi_goal = self._angles(states, pitch=True)
        phi = self._angles(states, pitch=False)
        if self.home_to is None or self.home_mode is None:
            return phi
        self.homing_report = home(
            self.read,
            self.command,
            self.home_to,
            self.home_mode,
            1.0 / self.hardware.rate,
            self.homing,
            self.clock,
            self.sleep,
        )
        return self.read()

    def read(self) -> FloatArray:
        """One bulk or sync read: ``phi`` (``psi`` is kept for
        [`command`][hybridkit_snake.hardware.actuators.SnakeServoActuators.command])."""
        self._states = self.bus.read_state(self.hardware.servo_ids)
        self._psi = self._angles(self._states, pitch=True)
        return self._angles(self._states, pitch=False)

    def command(self, goals: FloatArray, mode: Mode, period: float) -> FloatArray:
        """Yaw goals clamped to ``yaw_limit``; pitch goals by Table 1 and eq. (14)."""
        h = self.hardware
        yaw = self.clamp_yaw(goals)
        grounded = [row in mode.active for row in range(len(h.pitch_ids))]
        targets = pitch_targets(grounded, h.alpha)
        psi_rate = self.pitch.rate(self._psi, targets, period)
        self._psi_goal = self.clamp_pitch(self._psi_goal + psi_rate * period)
        steps = goal_steps(yaw, h.yaw_ids, h.yaw_signs, h.yaw_offsets, self.bus)
        steps.update(
            goal_steps(self._psi_goal, h.pitch_ids, h.pitch_signs, h.pitch_offsets, self.bus)
        )
        self.bus.write_all("goal_position", steps)
        telemetry: dict[str, float] = {}
        for i, link in enumerate(range(2, len(self._psi) + 2)):
            telemetry[f"psi_{link}"] = float(self._psi[i])
            telemetry[f"psi_target_{link}"] = float(targets[i])
        for servo_id, state in self._states.items():
            telemetry[f"position_{servo_id}"] = state.position
            telemetry[f"load_{servo_id}"] = state.load
            telemetry[f"temperature_{servo_id}"] = state.temperature
            telemetry[f"voltage_{servo_id}"] = state.voltage
        self._telemetry = telemetry
        return yaw

    def telemetry(self) -> dict[str, float]:
        """Pitch angles and targets, and each servo's position, load, temperature, voltage."""
        return self._telemetry

    def stop(self) -> list[str]:
        """Torque off on every servo (never raises), then close the port."""
        problems = self.bus.torque_off(self.hardware.servo_ids)
        self.bus.close()
        return problems
