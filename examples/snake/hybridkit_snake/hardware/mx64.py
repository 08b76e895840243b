"""The Dynamixel MX-64 (the paper's MX-64R) under Protocol 1.0 and 2.0.

Control-table addresses after ROBOTIS' e-Manual:

- **Protocol 1.0** (MX-64 as shipped, model number 310): torque enable 24, goal
  position 30, moving speed 32 (0.114 rpm units; **0 means maximum speed**), present
  position 36, present speed 38 and present load 40 (bit 10 is the direction), present
  voltage 42 (0.1 V), present temperature 43 (deg C); angle limits 6 and 8.
- **Protocol 2.0** (MX-64 2.0 firmware, model number 311): operating mode 11, hardware
  error status 70, torque enable 64, profile velocity 112 (0.229 rpm units; 0 means no
  limit), goal position 116, present current 126, present velocity 128, present position
  132, present input voltage 144, present temperature 146.

Both: 4096 steps per turn, 2048 at the centre; no-load speed 63 rpm at 12 V.
"""

from __future__ import annotations

from hybridkit.errors import ParameterError
from hybridkit_snake.hardware.servo_model import Field, ServoModel

PROTOCOL_1_ERRORS = {
    0x01: "input voltage",
    0x02: "angle limit",
    0x04: "overheating",
    0x08: "range",
    0x10: "checksum",
    0x20: "overload",
    0x40: "instruction",
}
PROTOCOL_2_HARDWARE_ERRORS = {
    0x01: "input voltage",
    0x04: "overheating",
    0x08: "motor encoder",
    0x10: "electrical shock",
    0x20: "overload",
}

MX64_PROTOCOL_1 = ServoModel(
    name="MX-64",
    protocol=1,
    model_number=310,
    table_size=74,
    fields={
        "id": Field(3, 1),
        "cw_angle_limit": Field(6, 2),
        "ccw_angle_limit": Field(8, 2),
        "torque_enable": Field(24, 1),
        "goal_position": Field(30, 2),
        "speed_limit": Field(32, 2),
        "present_position": Field(36, 2),
        "present_velocity": Field(38, 2),
        "present_load": Field(40, 2),
        "present_voltage": Field(42, 1),
        "present_temperature": Field(43, 1),
    },
    velocity_unit_rpm=0.114,
    no_load_speed_rpm=63.0,
    status_errors=PROTOCOL_1_ERRORS,
    sign_magnitude_velocity=True,
    defaults={"ccw_angle_limit": 4095, "present_voltage": 120, "present_temperature": 32},
)

MX64_PROTOCOL_2 = ServoModel(
    name="MX-64",
    protocol=2,
    model_number=311,
    table_size=147,
    fields={
        "id": Field(7, 1),
        "operating_mode": Field(11, 1),
        "max_position_limit": Field(48, 4),
        "min_position_limit": Field(52, 4),
        "torque_enable": Field(64, 1),
        "hardware_error": Field(70, 1),
        "speed_limit": Field(112, 4),
        "goal_position": Field(116, 4),
        "present_load": Field(126, 2, signed=True),  # present current, 3.36 mA units
        "present_velocity": Field(128, 4, signed=True),
        "present_position": Field(132, 4, signed=True),
        "present_voltage": Field(144, 2),
        "present_temperature": Field(146, 1),
    },
    velocity_unit_rpm=0.229,
    no_load_speed_rpm=63.0,
    status_errors=PROTOCOL_2_HARDWARE_ERRORS,
    defaults={
        "operating_mode": 3,  # position control
        "max_position_limit": 4095,
        "present_voltage": 120,
        "present_temperature": 32,
    },
)


def mx64(protocol: float | int) -> ServoModel:
    """The MX-64 model for protocol 1.0 or 2.0."""
    if protocol in (1, 1.0):
        return MX64_PROTOCOL_1
    if protocol in (2, 2.0):
        return MX64_PROTOCOL_2
    raise ParameterError(f"protocol must be 1.0 or 2.0, got {protocol!r}")
