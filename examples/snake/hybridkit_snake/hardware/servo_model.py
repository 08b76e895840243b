"""What the bus adapter and the emulator know of a servo model under one protocol.

A [`ServoModel`][hybridkit_snake.hardware.servo_model.ServoModel] names the
control-table fields by *role* (``goal_position``, ``present_position`` ...) and
converts units exactly: positions in steps (``steps_per_turn`` per turn, ``center_step``
at zero angle), speeds in the protocol's velocity unit [rpm]. The MX-64 tables live in
the snake example ([`mx64`][hybridkit_snake.hardware.mx64]); any other Dynamixel-like
servo is a new [`ServoModel`][hybridkit_snake.hardware.servo_model.ServoModel].

Roles the adapter uses: ``torque_enable``, ``goal_position``, ``speed_limit`` (Protocol
1.0's moving speed, where 0 means *maximum* speed; Protocol 2.0's profile velocity, where
0 means no limit), ``present_position``, ``present_velocity``, ``present_load``,
``present_voltage``, ``present_temperature``; optional ``hardware_error`` (Protocol 2.0's
hardware error status) and ``operating_mode``. ``model_number`` is at address 0.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field

from hybridkit.errors import ParameterError
from hybridkit_snake.hardware.packets import ProtocolVersion


@dataclass(frozen=True)
class Field:
    """One control-table entry: its address, its size in bytes and whether it is signed."""

    address: int
    size: int
    signed: bool = False

    def __post_init__(self) -> None:
        if self.size not in (1, 2, 4):
            raise ParameterError(f"a field is 1, 2 or 4 bytes, got {self.size}")

    def encode(self, value: int) -> bytes:
        """Little-endian bytes of ``value``."""
        return int(value).to_bytes(self.size, "little", signed=self.signed)

    def decode(self, data: bytes | bytearray | list[int]) -> int:
        """The value of little-endian ``data``."""
        return int.from_bytes(bytes(data[: self.size]), "little", signed=self.signed)


@dataclass(frozen=True)
class ServoModel:
    """A servo model's control table and units under one protocol.

    Args:
        name: ``"MX-64"`` and the like.
        protocol: 1 or 2.
        model_number: The value at address 0.
        table_size: Bytes of control table.
        fields: Control-table fields by role (see the module docstring).
        velocity_unit_rpm: One unit of speed fields [rpm].
        no_load_speed_rpm: Fastest motion (the emulator's limit) [rpm].
        status_errors: Protocol 1.0 error-byte bits, or Protocol 2.0 hardware error
            status bits, with their names.
        sign_magnitude_velocity: Protocol 1.0 speeds and loads: bit 10 is the direction.
        defaults: Initial control-table values by role (the emulator's power-on state).
        steps_per_turn: Position resolution.
        center_step: The position of zero angle.
    """

    name: str
    protocol: ProtocolVersion
    model_number: int
    table_size: int
    fields: Mapping[str, Field]
    velocity_unit_rpm: float
    no_load_speed_rpm: float
    status_errors: Mapping[int, str]
    sign_magnitude_velocity: bool = False
    defaults: Mapping[str, int] = field(default_factory=dict)
    steps_per_turn: int = 4096
    center_step: int = 2048

    def field(self, role: str) -> Field:
        """The field playing ``role``.

        Raises:
            ParameterError: naming the model and the roles it has.
        """
        try:
            return self.fields[role]
        except KeyError:
            raise ParameterError(
                f"{self.name} (protocol {self.protocol}.0) has no {role!r} field; it has "
                f"{sorted(self.fields)}"
            ) from None

    def has(self, role: str) -> bool:
        """Whether the model has a field for ``role``."""
        return role in self.fields

    def radians_to_steps(self, angle: float) -> int:
        """The goal position of ``angle`` [rad] (zero at ``center_step``), rounded."""
        if not math.isfinite(angle):
            raise ParameterError(f"a joint angle must be finite, got {angle!r}")
        return self.center_step + round(angle * self.steps_per_turn / (2.0 * math.pi))

    def steps_to_radians(self, steps: int) -> float:
        """The angle [rad] of a position in steps."""
        return (steps - self.center_step) * 2.0 * math.pi / self.steps_per_turn

    def speed_units(self, rad_per_s: float) -> float:
        """``rad_per_s`` in velocity units (unrounded)."""
        return abs(rad_per_s) * 60.0 / (2.0 * math.pi) / self.velocity_unit_rpm

    def speed_limit_value(self, rad_per_s: float) -> int:
        """The ``speed_limit`` field value for a limit of ``rad_per_s`` > 0.

        Never 0: on Protocol 1.0 a moving speed of 0 means *maximum* speed, and on
        Protocol 2.0 a profile velocity of 0 means no limit; a limit rounds to at least 1.
        """
        if not rad_per_s > 0 or not math.isfinite(rad_per_s):
            raise ParameterError(f"a speed limit must be finite and > 0, got {rad_per_s!r}")
        maximum = (1 << (8 * self.field("speed_limit").size - 1)) - 1
        if self.sign_magnitude_velocity:
            maximum = 1023
        return max(1, min(maximum, round(self.speed_units(rad_per_s))))

    def decode_velocity(self, raw: int) -> float:
        """A present-velocity value in rad/s (signed: positive counter-clockwise)."""
        if self.sign_magnitude_velocity:
            magnitude, negative = raw & 0x3FF, bool(raw & 0x400)
            value = -magnitude if negative else magnitude
        else:
            value = raw
        return value * self.velocity_unit_rpm * 2.0 * math.pi / 60.0

    def encode_velocity(self, rad_per_s: float) -> int:
        """The present-velocity value of ``rad_per_s`` (the emulator's side)."""
        units = round(rad_per_s * 60.0 / (2.0 * math.pi) / self.velocity_unit_rpm)
        if self.sign_magnitude_velocity:
            return min(abs(units), 1023) | (0x400 if units < 0 else 0)
        return units

    def decode_errors(self, bits: int) -> tuple[str, ...]:
        """The names of the set bits of an error byte (or hardware error status)."""
        return tuple(name for bit, name in sorted(self.status_errors.items()) if bits & bit)
