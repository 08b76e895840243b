"""Section 5 on hardware: the snake's Dynamixel MX-64 servo bus and its lifting.

- [`packets`][hybridkit_snake.hardware.packets]: Dynamixel Protocol 1.0 and 2.0 framing
  and streaming parsers;
- [`servo_model`][hybridkit_snake.hardware.servo_model],
  [`mx64`][hybridkit_snake.hardware.mx64]: control tables by role, the MX-64's;
- [`servo_bus`][hybridkit_snake.hardware.servo_bus]:
  [`ServoBus`][hybridkit_snake.hardware.servo_bus.ServoBus] over dynamixel-sdk, with
  retries, fault decoding, safe torque off and the Protocol 1.0 bulk-read work-around;
- [`dry_run`][hybridkit_snake.hardware.dry_run]: a bus that prints the packets;
- [`emulator`][hybridkit_snake.hardware.emulator]: servos on a pty with fault injection,
  and [`emulated_body`][hybridkit_snake.hardware.emulated_body], the body they move;
- [`pitch`][hybridkit_snake.hardware.pitch]: Table 1 and eq. (14);
- [`actuators`][hybridkit_snake.hardware.actuators]: the servos as
  [`hybridkit.Actuators`][hybridkit.running.realtime.Actuators];
- [`motion_capture`][hybridkit_snake.hardware.motion_capture]: the head pose from
  OptiTrack NatNet;
- [`run`][hybridkit_snake.hardware.run], [`cli`][hybridkit_snake.hardware.cli]: the run,
  its outputs and the ``hardware`` and ``emulate`` commands;
- [`errors`][hybridkit_snake.hardware.errors]: the bus's faults.
"""

from hybridkit_snake.hardware.dry_run import DryRunBus
from hybridkit_snake.hardware.emulator import EmulatedServo, FaultPlan, ServoBusEmulator
from hybridkit_snake.hardware.servo_bus import Bus, ServoBus, ServoState
from hybridkit_snake.hardware.servo_model import Field, ServoModel

__all__ = [
    "Bus",
    "DryRunBus",
    "EmulatedServo",
    "FaultPlan",
    "Field",
    "ServoBus",
    "ServoBusEmulator",
    "ServoModel",
    "ServoState",
]
