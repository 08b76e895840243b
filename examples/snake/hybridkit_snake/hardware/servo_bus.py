"""A Dynamixel bus behind a small interface, built on dynamixel-sdk.

[`ServoBus`][hybridkit_snake.hardware.servo_bus.ServoBus] opens a port with
dynamixel-sdk's ``PortHandler`` and talks through its ``PacketHandler`` and group
classes:

- [`ServoBus.read_state`][hybridkit_snake.hardware.servo_bus.ServoBus.read_state] reads
  every servo's present position, velocity, load, voltage and temperature in **one**
  transaction: ``GroupBulkRead`` on Protocol 1.0, ``GroupSyncRead`` on Protocol 2.0;
- [`ServoBus.write_all`][hybridkit_snake.hardware.servo_bus.ServoBus.write_all] writes
  one field of every servo in one ``GroupSyncWrite``;
- [`ServoBus.write_each`][hybridkit_snake.hardware.servo_bus.ServoBus.write_each] writes
  with a status reply per servo (set-up, torque);
- [`ServoBus.torque_off`][hybridkit_snake.hardware.servo_bus.ServoBus.torque_off]
  switches every servo off: a broadcast write, then one acknowledged write per servo,
  best effort, whatever state the port is in.

Timeouts and corrupt replies are retried ``retries`` times, then raise
[`ServoTimeoutError`][ServoTimeoutError]; a status packet with an error bit raises
[`ServoStatusError`][ServoStatusError] naming the fault (on Protocol 2.0 the alert bit is
decoded from the servo's hardware error status).

**dynamixel-sdk 4.1.0 work-around.** ``GroupBulkRead.txPacket`` passes a fourth argument
(``fast_option``) to ``bulkReadTx`` that ``Protocol1PacketHandler.bulkReadTx`` does not
take, so ``GroupBulkRead.txRxPacket()`` raises ``TypeError`` under Protocol 1.0.
``Protocol1BulkRead`` sends the request through the Protocol 1.0 signature. The stock
group classes also drop each servo's error byte; both read groups here keep it.
"""

from __future__ import annotations

import contextlib
import logging
import select
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass
from functools import lru_cache
from typing import Any, Protocol

from hybridkit.errors import HardwareError, ParameterError
from hybridkit_snake.hardware.errors import PortError, ServoStatusError, ServoTimeoutError
from hybridkit_snake.hardware.packets import BROADCAST_ID
from hybridkit_snake.hardware.servo_model import ServoModel

LOG = logging.getLogger("hybridkit_snake.hardware.servo_bus")

STATE_ROLES = (
    "present_position",
    "present_velocity",
    "present_load",
    "present_voltage",
    "present_temperature",
)

PROTOCOL_1_COMMUNICATION_ERRORS = 0x10 | 0x40  # checksum, instruction: retry
PROTOCOL_2_COMMUNICATION_ERRORS = {3}  # CRC error: retry
PROTOCOL_2_ERROR_NUMBERS = {
    1: "result fail",
    2: "instruction error",
    3: "CRC error",
    4: "data range error",
    5: "data length error",
    6: "data limit error",
    7: "access error",
}


@dataclass(frozen=True)
class ServoState:
    """One servo's present values, raw (control-table units)."""

    position: int
    velocity: int
    load: int
    voltage: int
    temperature: int


class Bus(Protocol):
    """What a control loop needs of a servo bus (a
    [`ServoBus`][hybridkit_snake.hardware.servo_bus.ServoBus], or a dry run)."""

    model: ServoModel

    def ping(self, servo_ids: Iterable[int]) -> dict[int, int]: ...

    def read_state(self, servo_ids: Iterable[int]) -> dict[int, ServoState]: ...

    def write_all(self, role: str, values: Mapping[int, int]) -> None: ...

    def write_each(self, role: str, values: Mapping[int, int]) -> None: ...

    def torque_off(self, servo_ids: Iterable[int]) -> list[str]: ...

    def close(self) -> None: ...


def _sdk() -> Any:
    try:
        import dynamixel_sdk
    except ImportError as error:  # the hardware extra left out
        raise HardwareError(
            "the servo bus needs dynamixel-sdk, which is not installed: "
            "pip install 'hybridkit-snake[hardware]'"
        ) from error
    return dynamixel_sdk


def state_block(model: ServoModel) -> tuple[int, int]:
    """``(start address, length)`` of the smallest block holding every state field."""
    fields = [model.field(role) for role in STATE_ROLES]
    start = min(f.address for f in fields)
    end = max(f.address + f.size for f in fields)
    return start, end - start


@lru_cache(maxsize=2)
def _read_group_class(protocol: int) -> type:
    sdk = _sdk()

    class Protocol1BulkRead(sdk.GroupBulkRead):  # type: ignore[misc, name-defined]
        """``GroupBulkRead`` that works under Protocol 1.0 and keeps error bytes."""

        errors: dict[int, int]

        def txPacket(self) -> int:
            if not self.data_dict:
                return int(sdk.COMM_NOT_AVAILABLE)
            if self.is_param_changed or not self.param:
                self.makeParam()
            # Protocol1PacketHandler.bulkReadTx(port, param, param_length): no fast_option
            sent: int = self.ph.bulkReadTx(self.port, self.param, len(self.data_dict) * 3)
            return sent

        def rxPacket(self) -> int:
            self.last_result = False
            self.errors = {}
            result = int(sdk.COMM_RX_FAIL)
            for servo_id, entry in self.data_dict.items():
                entry[0], result, self.errors[servo_id] = self.ph.readRx(
                    self.port, servo_id, entry[2]
                )
                if result != sdk.COMM_SUCCESS:
                    return int(result)
            self.last_result = True
            return int(result)

    class Protocol2SyncRead(sdk.GroupSyncRead):  # type: ignore[misc, name-defined]
        """``GroupSyncRead`` that keeps each servo's error byte."""

        errors: dict[int, int]

        def rxPacket(self) -> int:
            self.last_result = False
            self.errors = {}
            result = int(sdk.COMM_RX_FAIL)
            for servo_id in self.data_dict:
                self.data_dict[servo_id], result, self.errors[servo_id] = self.ph.readRx(
                    self.port, servo_id, self.data_length
                )
                if result != sdk.COMM_SUCCESS:
                    return int(result)
            self.last_result = True
            return int(result)

    return Protocol1BulkRead if protocol == 1 else Protocol2SyncRead


@lru_cache(maxsize=1)
def waiting_port_handler_class() -> type:
    """dynamixel-sdk's ``PortHandler`` whose reads wait for a reply in ``select``.

    The SDK opens the port non-blocking and its packet handlers call ``readPort`` in a
    loop until a packet's timeout: a core spins through every reply the loop waits
    for, the core a servo bus's other side or a decision worker needs. This handler
    first waits (up to the packet's remaining timeout) until the port has a byte, then
    reads as the SDK does: the same bytes and the same timeouts, without spinning. A
    port without a file descriptor reads as the SDK's does."""
    sdk = _sdk()

    class WaitingPortHandler(sdk.PortHandler):  # type: ignore[misc, name-defined]
        def readPort(self, length: int) -> Any:
            remaining_s = (self.packet_timeout - self.getTimeSinceStart()) / 1000.0
            if length > 0 and remaining_s > 0.0:
                # a port without a descriptor to wait on reads as the SDK's does
                with contextlib.suppress(AttributeError, OSError, ValueError):
                    select.select([self.ser.fileno()], [], [], remaining_s)
            return super().readPort(length)

    return WaitingPortHandler


def protocol1_bulk_read_class() -> type:
    """The Protocol 1.0 bulk-read group with the 4.1.0 work-around (for tests)."""
    return _read_group_class(1)


class ServoBus:
    """A Dynamixel bus on a serial port (see the module docstring).

    Args:
        port: The serial device (``/dev/ttyUSB0``, or an emulator's pty).
        model: The servo model (control table and units) of every servo.
        baudrate: Bits per second.
        retries: Attempts per read before a servo counts as lost.
        port_handler: Builds the port handler (dynamixel-sdk's ``PortHandler`` waiting
            for replies in ``select``,
            [`waiting_port_handler_class`][hybridkit_snake.hardware.servo_bus.waiting_port_handler_class],
            unless given); tests and dry runs pass their own.

    Raises:
        PortError: if the port cannot be opened at ``baudrate``.
    """

    def __init__(
        self,
        port: str,
        model: ServoModel,
        baudrate: int = 1_000_000,
        retries: int = 3,
        port_handler: Callable[[str], Any] | None = None,
    ) -> None:
        if retries < 1:
            raise ParameterError(f"retries must be >= 1, got {retries}")
        sdk = _sdk()
        self.model = model
        self.retries = retries
        self._sdk = sdk
        self.port = (port_handler or waiting_port_handler_class())(port)
        self.packets = sdk.PacketHandler(float(model.protocol))
        try:
            opened = self.port.openPort() and self.port.setBaudRate(baudrate)
        except Exception as error:  # pyserial raises SerialException (an OSError) and others
            raise PortError(f"cannot open {port}: {error}") from error
        if not opened:
            raise PortError(f"cannot open {port} at {baudrate} baud")
        self.port_name = port
        self._groups: dict[tuple[int, ...], Any] = {}

    # -- reading ---------------------------------------------------------------------

    def ping(self, servo_ids: Iterable[int]) -> dict[int, int]:
        """Each servo's model number.

        Raises:
            ServoTimeoutError: if a servo does not answer.
            ParameterError: if one answers with another model number than the model's.
        """
        found: dict[int, int] = {}
        for servo_id in servo_ids:
            for attempt in range(1, self.retries + 1):
                try:
                    number, result, error = self.packets.ping(self.port, servo_id)
                except IndexError:
                    # the SDK took a short reply for the model number's (a late reply
                    # to an earlier attempt, under load) and indexed past its end
                    self.port.clearPort()
                    number, result, error = 0, self._sdk.COMM_RX_CORRUPT, 0
                if result == self._sdk.COMM_SUCCESS:
                    self._check_error(servo_id, error)
                    found[servo_id] = int(number)
                    break
                if attempt == self.retries:
                    raise ServoTimeoutError(
                        servo_id, attempt, self.packets.getTxRxResult(result).strip()
                    )
            if found[servo_id] != self.model.model_number:
                raise ParameterError(
                    f"servo {servo_id} is model number {found[servo_id]}, expected "
                    f"{self.model.model_number} ({self.model.name}, protocol "
                    f"{self.model.protocol}.0)"
                )
        return found

    def read_state(self, servo_ids: Iterable[int]) -> dict[int, ServoState]:
        """Every servo's present values, in one bulk (P1) or sync (P2) read.

        When that read fails (a lost or corrupt reply), each servo is read on its own,
        with up to ``retries`` attempts each: a servo is lost only when ``retries`` of
        its own replies in a row are. With a per-reply loss probability ``p`` and ``N``
        servos, a cycle loses a servo with probability about
        ``(1 - (1 - p)^N) * N * p^retries``: for ``drop=0.05``, 3 retries and 10 servos,
        once in about 2000 cycles (20 s at 100 Hz), where retrying the whole group lost
        one in 16 (``0.40^3``).

        Raises:
            ServoTimeoutError: naming the first servo lost.
            ServoStatusError: for a fault bit (overload, overheating ...).
        """
        ids = list(servo_ids)
        start, length = state_block(self.model)
        group = self._groups.get(tuple(ids))
        if group is None:  # the same servos every cycle: build their group once
            group = self._groups[tuple(ids)] = self._read_group(ids, start, length)
        result = group.txRxPacket()
        if result == self._sdk.COMM_SUCCESS and not self._errors_to_retry(group.errors):
            blocks = {
                servo_id: bytes(
                    group.data_dict[servo_id][0]
                    if self.model.protocol == 1
                    else group.data_dict[servo_id]
                )
                for servo_id in ids
            }
        else:
            LOG.debug("group read failed (%s): servo by servo", self._result_text(result))
            blocks = {servo_id: self._read_one(servo_id, start, length) for servo_id in ids}
        states = {}
        for servo_id, data in blocks.items():
            values = {
                role: self.model.field(role).decode(data[self.model.field(role).address - start :])
                for role in STATE_ROLES
            }
            states[servo_id] = ServoState(
                values["present_position"],
                values["present_velocity"],
                values["present_load"],
                values["present_voltage"],
                values["present_temperature"],
            )
        return states

    def _read_one(self, servo_id: int, start: int, length: int) -> bytes:
        """One servo's state block, retried up to ``retries`` times."""
        for attempt in range(1, self.retries + 1):
            data, result, error = self.packets.readTxRx(self.port, servo_id, start, length)
            if result == self._sdk.COMM_SUCCESS:
                if not self._errors_to_retry({servo_id: error}):
                    return bytes(data)
                result = self._sdk.COMM_RX_CORRUPT
            if attempt == self.retries:
                raise ServoTimeoutError(servo_id, attempt, self._result_text(result))
        raise ServoTimeoutError(servo_id, self.retries, "no reply")  # pragma: no cover

    def _result_text(self, result: int) -> str:
        return str(self.packets.getTxRxResult(result)).strip() or "no reply"

    def _read_group(self, ids: list[int], start: int, length: int) -> Any:
        cls = _read_group_class(self.model.protocol)
        if self.model.protocol == 1:
            group = cls(self.port, self.packets)
            for servo_id in ids:
                group.addParam(servo_id, start, length)
        else:
            group = cls(self.port, self.packets, start, length)
            for servo_id in ids:
                group.addParam(servo_id)
        return group

    def _errors_to_retry(self, errors: Mapping[int, int]) -> bool:
        """Raise for a fault bit; return True if only communication errors were reported."""
        retry = False
        for servo_id, error in errors.items():
            if (self.model.protocol == 1 and error & ~PROTOCOL_1_COMMUNICATION_ERRORS) or (
                self.model.protocol == 2
                and error
                and (error & 0x80 or (error & 0x7F) not in PROTOCOL_2_COMMUNICATION_ERRORS)
            ):
                self._check_error(servo_id, error)
            retry = retry or bool(error)
        return retry

    def _check_error(self, servo_id: int, error: int) -> None:
        if not error:
            return
        if self.model.protocol == 1:
            raise ServoStatusError(servo_id, error, self.model.decode_errors(error))
        flags: list[str] = []
        if error & 0x80 and self.model.has("hardware_error"):
            status, result, _ = self.packets.read1ByteTxRx(
                self.port, servo_id, self.model.field("hardware_error").address
            )
            if result == self._sdk.COMM_SUCCESS:
                flags.extend(self.model.decode_errors(status))
            else:
                flags.append("hardware alert (status unreadable)")
        number = error & 0x7F
        if number:
            flags.append(PROTOCOL_2_ERROR_NUMBERS.get(number, f"error {number}"))
        raise ServoStatusError(servo_id, error, flags)

    # -- writing ---------------------------------------------------------------------

    def write_all(self, role: str, values: Mapping[int, int]) -> None:
        """One sync write of ``role`` for every servo in ``values`` (no replies)."""
        field = self.model.field(role)
        group = self._sdk.GroupSyncWrite(self.port, self.packets, field.address, field.size)
        for servo_id, value in values.items():
            group.addParam(servo_id, list(field.encode(value)))
        result = group.txPacket()
        if result != self._sdk.COMM_SUCCESS:
            raise PortError(
                f"sync write of {role} failed: {self.packets.getTxRxResult(result).strip()}"
            )

    def write_each(self, role: str, values: Mapping[int, int]) -> None:
        """Write ``role`` servo by servo, each acknowledged (retried, then an error)."""
        field = self.model.field(role)
        writers = {1: "write1ByteTxRx", 2: "write2ByteTxRx", 4: "write4ByteTxRx"}
        write = getattr(self.packets, writers[field.size])
        for servo_id, value in values.items():
            raw = int.from_bytes(field.encode(value), "little")
            for attempt in range(1, self.retries + 1):
                result, error = write(self.port, servo_id, field.address, raw)
                if result == self._sdk.COMM_SUCCESS:
                    self._check_error(servo_id, error)
                    break
                if attempt == self.retries:
                    raise ServoTimeoutError(
                        servo_id, attempt, self.packets.getTxRxResult(result).strip()
                    )

    def torque_off(self, servo_ids: Iterable[int]) -> list[str]:
        """Torque off on every servo, whatever happened before; return what failed.

        A broadcast write reaches every servo that still listens; then each servo is
        written again with a reply, so a lost one is reported. Never raises.
        """
        problems: list[str] = []
        address = self.model.field("torque_enable").address
        try:
            self.port.is_using = False  # an interrupted transaction leaves the port busy
            self.packets.write1ByteTxOnly(self.port, BROADCAST_ID, address, 0)
        except Exception as error:  # the port itself may be gone
            problems.append(f"broadcast torque off failed: {error}")
        for servo_id in servo_ids:
            try:
                self.port.is_using = False
                result, _ = self.packets.write1ByteTxRx(self.port, servo_id, address, 0)
            except Exception as error:
                problems.append(f"servo {servo_id}: {error}")
                continue
            if result != self._sdk.COMM_SUCCESS:
                problems.append(f"servo {servo_id}: {self.packets.getTxRxResult(result).strip()}")
        return problems

    def close(self) -> None:
        """Close the port."""
        try:
            self.port.closePort()
        except Exception:  # closing twice, or a vanished device
            LOG.debug("closing %s failed", self.port_name, exc_info=True)
