"""Section 5 on hardware: the snake's Dynamixel MX-64 servo bus and its lifting.

- :mod:`~hybridkit_snake.hardware.packets`: Dynamixel Protocol 1.0 and 2.0 framing and
  streaming parsers;
- :mod:`~hybridkit_snake.hardware.servo_model`, :mod:`~hybridkit_snake.hardware.mx64`:
  control tables by role, the MX-64's;
- :mod:`~hybridkit_snake.hardware.servo_bus`: :class:`ServoBus` over dynamixel-sdk, with
  retries, fault decoding, safe torque off and the Protocol 1.0 bulk-read work-around;
- :mod:`~hybridkit_snake.hardware.dry_run`: a bus that prints the packets;
- :mod:`~hybridkit_snake.hardware.emulator`: servos on a pty with fault injection, and
  :mod:`~hybridkit_snake.hardware.emulated_body`, the body they move;
- :mod:`~hybridkit_snake.hardware.pitch`: Table 1 and eq. (14);
- :mod:`~hybridkit_snake.hardware.actuators`: the servos as :class:`hybridkit.Actuators`;
- :mod:`~hybridkit_snake.hardware.motion_capture`: the head pose from OptiTrack NatNet;
- :mod:`~hybridkit_snake.hardware.run`, :mod:`~hybridkit_snake.hardware.cli`: the run,
  its outputs and the ``hardware`` and ``emulate`` commands;
- :mod:`~hybridkit_snake.hardware.errors`: the bus's faults.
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
