"""The servo bus's faults, each a
[`hybridkit.errors.HardwareError`][hybridkit.errors.HardwareError] (the robot stops)."""

from __future__ import annotations

from collections.abc import Sequence

from hybridkit.errors import HardwareError


class PortError(HardwareError):
    """The serial port cannot be opened or configured."""


class ServoTimeoutError(HardwareError):
    """A servo did not answer (or answered garbage) within the retries allowed.

    Attributes:
        servo_id: The servo that stayed silent.
        attempts: How many times it was asked.
    """

    def __init__(self, servo_id: int, attempts: int, detail: str) -> None:
        self.servo_id = servo_id
        self.attempts = attempts
        super().__init__(f"servo {servo_id} did not answer after {attempts} attempts ({detail})")


class ServoStatusError(HardwareError):
    """A servo's status packet reports an error (overload, overheating, voltage ...).

    Attributes:
        servo_id: The servo reporting it.
        error: The raw error byte.
        flags: The decoded error names.
    """

    def __init__(self, servo_id: int, error: int, flags: Sequence[str]) -> None:
        self.servo_id = servo_id
        self.error = error
        self.flags = tuple(flags)
        super().__init__(
            f"servo {servo_id} reports {', '.join(flags) or 'an error'} (error byte 0x{error:02x})"
        )
