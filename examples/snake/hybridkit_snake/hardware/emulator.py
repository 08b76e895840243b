"""An emulated Dynamixel bus on a Linux pseudo-terminal.

[`ServoBusEmulator`][hybridkit_snake.hardware.emulator.ServoBusEmulator] opens a pty
whose slave end a real client (dynamixel-sdk's ``PortHandler``, at any baud rate) opens
like a USB-RS485 adapter. A thread parses the instruction packets written to it
([`PacketStream`][hybridkit_snake.hardware.packets.PacketStream]) and answers as the
servos would: PING, READ, WRITE, SYNC_WRITE, BULK_READ (both protocols) and SYNC_READ
(Protocol 2.0), with checksums or CRC-16 and byte stuffing.

Each [`EmulatedServo`][hybridkit_snake.hardware.emulator.EmulatedServo] holds a control
table laid out by its [`ServoModel`][hybridkit_snake.hardware.servo_model.ServoModel]
and, with torque on, moves its present position toward the goal no faster than its speed
limit and the model's no-load speed. An optional ``observer`` is called with the elapsed
time after every motion update, so a simulated robot body can follow the servos (see the
snake example's emulated body).

Faults ([`FaultPlan`][hybridkit_snake.hardware.emulator.FaultPlan]) are injected
deterministically from a seed: dropped replies, corrupt checksums, error bits raised
after a number of instructions (the servo then switches its torque off, as an MX-64's
shutdown setting does) and a servo that stops answering (its replies are lost; it still
obeys what it hears, torque off included).
"""

from __future__ import annotations

import logging
import os
import select
import threading
import time
import tty
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass, field

import numpy as np

from hybridkit.errors import ParameterError
from hybridkit_snake.hardware.packets import (
    BROADCAST_ID,
    BULK_READ,
    PING,
    READ,
    SYNC_READ,
    SYNC_WRITE,
    WRITE,
    InstructionPacket,
    PacketStream,
    StatusPacket,
    encode,
)
from hybridkit_snake.hardware.servo_model import ServoModel

LOG = logging.getLogger("hybridkit_snake.hardware.emulator")

PROTOCOL_1_INSTRUCTION_ERROR = 0x40
PROTOCOL_1_RANGE_ERROR = 0x08
PROTOCOL_2_INSTRUCTION_ERROR = 2
PROTOCOL_2_ACCESS_ERROR = 7
PROTOCOL_2_ALERT = 0x80


@dataclass(frozen=True)
class FaultPlan:
    """Faults to inject, reproducibly.

    Args:
        drop_probability: Chance that a reply is not sent.
        corrupt_probability: Chance that a reply's checksum (or CRC) is wrong.
        error_bits: ``servo id -> (after this many instructions, fault name)``; the fault
            name is one of the model's ``status_errors`` ("overload", "overheating" ...).
        silent: ``servo id -> after this many instructions`` it answers nothing (it still
            receives: a broken reply line).
        seed: Seed of the drop and corruption draws.
    """

    drop_probability: float = 0.0
    corrupt_probability: float = 0.0
    error_bits: Mapping[int, tuple[int, str]] = field(default_factory=dict)
    silent: Mapping[int, int] = field(default_factory=dict)
    seed: int = 0

    def __post_init__(self) -> None:
        for name in ("drop_probability", "corrupt_probability"):
            value = getattr(self, name)
            if not 0.0 <= value <= 1.0:
                raise ParameterError(f"{name} must be in [0, 1], got {value!r}")

    @classmethod
    def parse(cls, text: str, seed: int = 0) -> FaultPlan:
        """A plan from ``"drop=0.05,corrupt=0.02,overload=3@200,silent=4@500"``.

        ``drop=P`` and ``corrupt=P`` are per-reply probabilities in [0, 1]. ``NAME=ID@N``
        raises fault ``NAME`` on servo ``ID`` after ``N >= 0`` instructions (``silent``
        makes it stop answering); the emulator checks ``NAME`` and ``ID`` against its
        model and servos.

        Raises:
            ParameterError: naming the item that cannot be read.
        """
        drop = corrupt = 0.0
        errors: dict[int, tuple[int, str]] = {}
        silent: dict[int, int] = {}
        expected = (
            "expected drop=P, corrupt=P or NAME=ID@N (a fault on servo ID after N >= 0 "
            "instructions)"
        )
        for item in filter(None, (part.strip() for part in text.split(","))):
            name, equals, value = item.partition("=")
            try:
                if not equals or not name:
                    raise ValueError
                if name == "drop":
                    drop = float(value)
                elif name == "corrupt":
                    corrupt = float(value)
                else:
                    servo, at, after = value.partition("@")
                    servo_id, count = int(servo), int(after)
                    if not at or servo_id < 0 or count < 0:
                        raise ValueError
                    if name == "silent":
                        silent[servo_id] = count
                    else:
                        errors[servo_id] = (count, name.replace("_", " "))
            except ValueError:
                raise ParameterError(f"fault {item!r}: {expected}") from None
        return cls(drop, corrupt, errors, silent, seed)


class EmulatedServo:
    """One servo: a control table and a position that follows the goal."""

    def __init__(self, servo_id: int, model: ServoModel) -> None:
        if not 0 <= servo_id < BROADCAST_ID:
            raise ParameterError(f"servo id must be in 0..253, got {servo_id}")
        self.servo_id = servo_id
        self.model = model
        self.table = bytearray(model.table_size)
        self.table[0:2] = model.model_number.to_bytes(2, "little")
        for role, value in model.defaults.items():
            self.set(role, value)
        self.position = float(model.center_step)
        self.set("present_position", model.center_step)
        self.set("goal_position", model.center_step)
        self.error = 0  # fault bits (P1 error byte or P2 hardware error status)

    def get(self, role: str) -> int:
        """A field's value, by role."""
        f = self.model.field(role)
        return f.decode(self.table[f.address : f.address + f.size])

    def set(self, role: str, value: int) -> None:
        """Set a field, by role."""
        f = self.model.field(role)
        self.table[f.address : f.address + f.size] = f.encode(value)

    @property
    def angle(self) -> float:
        """The present position [rad]."""
        return self.model.steps_to_radians(round(self.position))

    def raise_fault(self, name: str) -> None:
        """Set a fault bit by name and switch the torque off (MX-64 shutdown)."""
        bits = {n: b for b, n in self.model.status_errors.items()}
        if name not in bits:
            raise ParameterError(
                f"{self.model.name} has no fault {name!r}; expected one of {sorted(bits)}"
            )
        self.error |= bits[name]
        if self.model.has("hardware_error"):
            self.set("hardware_error", self.error)
        self.set("torque_enable", 0)

    def status_error(self) -> int:
        """The error byte of this servo's next status packet."""
        if self.model.protocol == 1:
            return self.error
        return PROTOCOL_2_ALERT if self.error else 0

    def advance(self, dt: float) -> float:
        """Move toward the goal for ``dt`` seconds; return the velocity [steps/s]."""
        model = self.model
        velocity = 0.0
        if self.get("torque_enable"):
            limit_units = self.get("speed_limit")
            maximum = model.no_load_speed_rpm / model.velocity_unit_rpm
            units = maximum if limit_units == 0 else min(limit_units, maximum)
            speed = units * model.velocity_unit_rpm * model.steps_per_turn / 60.0
            gap = self.get("goal_position") - self.position
            step = float(np.clip(gap, -speed * dt, speed * dt))
            self.position += step
            velocity = step / dt if dt > 0 else 0.0
        self.set("present_position", round(self.position))
        rad_per_s = velocity * 2.0 * np.pi / model.steps_per_turn
        self.set("present_velocity", model.encode_velocity(rad_per_s))
        return velocity


class ServoBusEmulator:
    """Servos on a pseudo-terminal (see the module docstring).

    Args:
        model: The servo model of every servo.
        servo_ids: The servos on the bus.
        faults: Faults to inject.
        observer: Called as ``observer(dt, servos)`` after every motion update.
        time_source: Seconds, monotonic (``time.monotonic``); tests may pass their own.

    Use as a context manager, or call
    [`start`][hybridkit_snake.hardware.emulator.ServoBusEmulator.start] and
    [`stop`][hybridkit_snake.hardware.emulator.ServoBusEmulator.stop]; ``port`` is the
    device path to open.
    """

    def __init__(
        self,
        model: ServoModel,
        servo_ids: Iterable[int],
        faults: FaultPlan | None = None,
        observer: Callable[[float, Mapping[int, EmulatedServo]], None] | None = None,
        time_source: Callable[[], float] = time.monotonic,
    ) -> None:
        self.model = model
        self.servos = {i: EmulatedServo(i, model) for i in servo_ids}
        self.faults = faults or FaultPlan()
        for servo_id in list(self.faults.error_bits) + list(self.faults.silent):
            if servo_id not in self.servos:
                raise ParameterError(
                    f"fault on servo {servo_id}, which is not on the bus {sorted(self.servos)}"
                )
        known = set(model.status_errors.values())
        for servo_id, (_, name) in self.faults.error_bits.items():
            if name not in known:
                raise ParameterError(
                    f"fault {name!r} on servo {servo_id}: {model.name} has no such fault; "
                    f"expected silent or one of {sorted(known)}"
                )
        self.observer = observer
        self.failure: Exception | None = None
        """What stopped the serving thread, if anything did (it then stops answering)."""
        self._time = time_source
        self._rng = np.random.default_rng(self.faults.seed)
        self._stream = PacketStream(model.protocol, "instruction")
        self.instructions = 0
        self.replies = 0
        self.dropped = 0
        self.lock = threading.Lock()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._master = -1
        self._slave = -1
        self.port = ""
        self._last = self._time()

    def __enter__(self) -> ServoBusEmulator:
        self.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop()

    def start(self) -> str:
        """Open the pty and start answering; return the port path."""
        self._master, self._slave = os.openpty()
        tty.setraw(self._slave)
        self.port = os.ttyname(self._slave)
        self._last = self._time()
        self._thread = threading.Thread(target=self._serve, name="servo-bus-emulator", daemon=True)
        self._thread.start()
        return self.port

    def stop(self) -> None:
        """Stop answering and close the pty."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=2.0)
        for fd in (self._master, self._slave):
            if fd >= 0:
                os.close(fd)
        self._master = self._slave = -1

    @property
    def rejected_bytes(self) -> int:
        """Bytes the instruction parser threw away as garbage."""
        return self._stream.rejected

    def update(self) -> None:
        """Advance every servo to the present time (and the observer with them)."""
        now = self._time()
        dt, self._last = max(0.0, now - self._last), now
        with self.lock:
            for servo in self.servos.values():
                servo.advance(dt)
            if self.observer is not None and dt > 0:
                self.observer(dt, self.servos)

    def _serve(self) -> None:
        while not self._stop.is_set():
            try:
                ready, _, _ = select.select([self._master], [], [], 0.005)
            except (OSError, ValueError):
                return
            if not ready:
                self.update()
                continue
            try:
                data = os.read(self._master, 4096)
            except OSError:  # no client has the port open
                time.sleep(0.005)
                continue
            try:
                for packet in self._stream.feed(data):
                    if not isinstance(packet, InstructionPacket):  # an instruction stream
                        continue
                    self.update()
                    for reply in self.handle(packet):
                        self._send(reply)
            except Exception as error:  # an emulator bug: fail loudly, never go silent
                LOG.exception("the emulated bus stopped serving")
                self.failure = error
                return

    def _send(self, reply: StatusPacket) -> None:
        data = bytearray(encode(self.model.protocol, reply))
        if self._rng.random() < self.faults.drop_probability:
            self.dropped += 1
            return
        if self._rng.random() < self.faults.corrupt_probability:
            data[-1] ^= 0xFF
        self.replies += 1
        try:
            os.write(self._master, bytes(data))
        except OSError:
            LOG.debug("reply lost: the client closed the port")

    # -- instructions ----------------------------------------------------------------

    def _silent(self, servo_id: int) -> bool:
        after = self.faults.silent.get(servo_id)
        return after is not None and self.instructions > after

    def _apply_faults(self) -> None:
        for servo_id, (after, name) in self.faults.error_bits.items():
            servo = self.servos[servo_id]
            if self.instructions > after and not servo.error:
                servo.raise_fault(name)

    def handle(self, packet: InstructionPacket) -> list[StatusPacket]:
        """The replies to one instruction (and its effect on the control tables)."""
        with self.lock:
            self.instructions += 1
            self._apply_faults()
            wide = self.model.protocol == 2
            p = packet.parameters
            code = packet.instruction
            if code in (SYNC_WRITE,):
                self._sync_write(p, wide)
                return []
            if code == BULK_READ:
                return self._bulk_read(p, wide)
            if code == SYNC_READ and wide:
                return self._sync_read(p)
            if packet.servo_id == BROADCAST_ID:
                if code == WRITE:
                    for each in self.servos.values():
                        self._write(each, p, wide)
                return []
            addressed = self.servos.get(packet.servo_id)
            if addressed is None:
                return []
            replies = self._execute(addressed, code, p, wide)
            return [] if self._silent(addressed.servo_id) else replies

    def _execute(self, servo: EmulatedServo, code: int, p: bytes, wide: bool) -> list[StatusPacket]:
        """Act on an instruction addressed to ``servo``; return its reply."""
        if code == PING:
            extra = (
                self.model.model_number.to_bytes(2, "little") + b"\x26"
                if servo.model.protocol == 2
                else b""
            )
            return [StatusPacket(servo.servo_id, servo.status_error(), extra)]
        if code == READ:
            return [self._read(servo, p, wide)]
        if code == WRITE:
            return [self._write(servo, p, wide)]
        error = PROTOCOL_2_INSTRUCTION_ERROR if wide else PROTOCOL_1_INSTRUCTION_ERROR
        return [StatusPacket(servo.servo_id, error | servo.status_error())]

    def _split(self, p: bytes, wide: bool) -> tuple[int, int, bytes]:
        """``(address, length, rest)`` of a READ/SYNC header."""
        if wide:
            return p[0] | p[1] << 8, p[2] | p[3] << 8, p[4:]
        return p[0], p[1], p[2:]

    def _range_error(self, servo: EmulatedServo) -> StatusPacket:
        wide = self.model.protocol == 2
        error = PROTOCOL_2_ACCESS_ERROR if wide else PROTOCOL_1_RANGE_ERROR
        return StatusPacket(servo.servo_id, error | servo.status_error())

    def _read(self, servo: EmulatedServo, p: bytes, wide: bool) -> StatusPacket:
        if len(p) < (4 if wide else 2):
            return self._range_error(servo)
        address, length, _ = self._split(p, wide)
        if address + length > len(servo.table):
            return self._range_error(servo)
        data = bytes(servo.table[address : address + length])
        return StatusPacket(servo.servo_id, servo.status_error(), data)

    def _write(self, servo: EmulatedServo, p: bytes, wide: bool) -> StatusPacket:
        head = 2 if wide else 1
        if len(p) <= head:
            return self._range_error(servo)
        address = p[0] | p[1] << 8 if wide else p[0]
        data = p[head:]
        if address + len(data) > len(servo.table):
            return self._range_error(servo)
        torque = self.model.field("torque_enable").address
        if servo.error and address <= torque < address + len(data) and data[torque - address]:
            edited = bytearray(data)
            edited[torque - address] = 0
            data = bytes(edited)  # a faulted servo refuses torque until rebooted
        servo.table[address : address + len(data)] = data
        return StatusPacket(servo.servo_id, servo.status_error())

    def _sync_write(self, p: bytes, wide: bool) -> None:
        if len(p) < (4 if wide else 2):
            return
        address, length, rest = self._split(p, wide)
        if length == 0:
            return
        for start in range(0, len(rest) - length, length + 1):
            servo = self.servos.get(rest[start])
            data = rest[start + 1 : start + 1 + length]
            if servo is not None and len(data) == length:
                header = address.to_bytes(2, "little") if wide else bytes([address])
                self._write(servo, header + data, wide)

    def _bulk_read(self, p: bytes, wide: bool) -> list[StatusPacket]:
        replies = []
        if wide:  # [id, address(2), length(2)] ...
            entries = [
                (p[i], p[i + 1] | p[i + 2] << 8, p[i + 3] | p[i + 4] << 8)
                for i in range(0, len(p) - 4, 5)
            ]
        else:  # 0x00, then [length, id, address] ...
            entries = [(p[i + 1], p[i + 2], p[i]) for i in range(1, len(p) - 2, 3)]
        for servo_id, address, length in entries:
            servo = self.servos.get(servo_id)
            if servo is None or self._silent(servo_id):
                break  # the servos after a silent one wait for it and stay silent too
            header = (
                address.to_bytes(2, "little") + length.to_bytes(2, "little")
                if wide
                else bytes([address, length])
            )
            replies.append(self._read(servo, header, wide))
        return replies

    def _sync_read(self, p: bytes) -> list[StatusPacket]:
        if len(p) < 4:
            return []
        address, length, ids = self._split(p, True)
        replies = []
        header = address.to_bytes(2, "little") + length.to_bytes(2, "little")
        for servo_id in ids:
            servo = self.servos.get(servo_id)
            if servo is None or self._silent(servo_id):
                break
            replies.append(self._read(servo, header, True))
        return replies
