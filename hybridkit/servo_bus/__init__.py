"""Servo buses: Dynamixel packets, a dynamixel-sdk adapter and a pty emulator.

- :mod:`~hybridkit.servo_bus.packets`: Protocol 1.0 and 2.0 framing and parsers;
- :mod:`~hybridkit.servo_bus.servo_model`: control tables and units by role;
- :mod:`~hybridkit.servo_bus.client`: :class:`ServoBus` over dynamixel-sdk, with retries,
  fault decoding, safe torque off and the Protocol 1.0 bulk-read work-around;
- :mod:`~hybridkit.servo_bus.dry_run`: :class:`DryRunBus`, which prints the packets;
- :mod:`~hybridkit.servo_bus.emulator`: :class:`ServoBusEmulator`, servos on a pty with
  fault injection.
"""

from hybridkit.servo_bus.client import Bus, ServoBus, ServoState
from hybridkit.servo_bus.dry_run import DryRunBus
from hybridkit.servo_bus.emulator import EmulatedServo, FaultPlan, ServoBusEmulator
from hybridkit.servo_bus.packets import (
    InstructionPacket,
    PacketStream,
    StatusPacket,
    crc16,
    encode,
)
from hybridkit.servo_bus.servo_model import Field, ServoModel

__all__ = [
    "Bus",
    "DryRunBus",
    "EmulatedServo",
    "FaultPlan",
    "Field",
    "InstructionPacket",
    "PacketStream",
    "ServoBus",
    "ServoBusEmulator",
    "ServoModel",
    "ServoState",
    "StatusPacket",
    "crc16",
    "encode",
]
