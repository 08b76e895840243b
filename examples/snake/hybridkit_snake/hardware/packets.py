"""Dynamixel packets, Protocol 1.0 and 2.0: framing, checksums, streaming parsers.

The client side of a bus uses dynamixel-sdk's own packet handlers; this module is the
other side (the emulator's parser and encoder of
[`hybridkit_snake.hardware.emulator`][hybridkit_snake.hardware.emulator]) and the
decoder of ``--dry-run`` packet listings. Framing, after ROBOTIS' e-Manual:

- **Protocol 1.0**: ``FF FF ID LEN INST|ERR PARAM... CHK`` with ``LEN = params + 2`` and
  ``CHK = ~(ID + LEN + INST + sum(PARAM)) & 0xFF``.
- **Protocol 2.0**: ``FF FF FD 00 ID LEN_L LEN_H INST [ERR] PARAM... CRC_L CRC_H`` with
  ``LEN = stuffed bytes after LEN_H including the CRC``; status packets carry
  ``INST = 0x55`` and an error byte; ``FF FF FD`` inside the payload is sent as
  ``FF FF FD FD`` (byte stuffing); the CRC is CRC-16/BUYPASS (polynomial 0x8005, no
  reflection, initial value 0) over everything before it.

A [`PacketStream`][hybridkit_snake.hardware.packets.PacketStream] takes bytes as they
arrive and returns whole packets; it never raises on garbage: bytes that cannot start a
packet, impossible lengths and bad checksums are skipped and counted in
``PacketStream.rejected``, and the stream resynchronises on the next header.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

from hybridkit.errors import ParameterError

ProtocolVersion = Literal[1, 2]

BROADCAST_ID = 0xFE
PING = 0x01
READ = 0x02
WRITE = 0x03
SYNC_READ = 0x82
SYNC_WRITE = 0x83
BULK_READ = 0x92
STATUS = 0x55  # Protocol 2.0 status packets carry this instruction byte

HEADER_1 = b"\xff\xff"
HEADER_2 = b"\xff\xff\xfd\x00"
MAX_PARAMETERS = 1024
"""Longer packets are garbage here: an MX-64 control table is 147 bytes."""

_CRC_TABLE: list[int] = []


def _crc_table() -> list[int]:
    if not _CRC_TABLE:
        for byte in range(256):
            crc = byte << 8
            for _ in range(8):
                crc = ((crc << 1) ^ 0x8005) if crc & 0x8000 else crc << 1
            _CRC_TABLE.append(crc & 0xFFFF)
    return _CRC_TABLE


def crc16(data: bytes) -> int:
    """CRC-16/BUYPASS of ``data`` (Protocol 2.0's checksum)."""
    table = _crc_table()
    crc = 0
    for byte in data:
        crc = ((crc << 8) ^ table[((crc >> 8) ^ byte) & 0xFF]) & 0xFFFF
    return crc


def checksum1(body: bytes) -> int:
    """Protocol 1.0's checksum of the bytes between the header and the checksum."""
    return ~sum(body) & 0xFF


def stuff(payload: bytes) -> bytes:
    """Protocol 2.0 byte stuffing: ``FF FF FD`` becomes ``FF FF FD FD``."""
    return payload.replace(b"\xff\xff\xfd", b"\xff\xff\xfd\xfd")


def unstuff(payload: bytes) -> bytes:
    """Undo [`stuff`][hybridkit_snake.hardware.packets.stuff]."""
    return payload.replace(b"\xff\xff\xfd\xfd", b"\xff\xff\xfd")


@dataclass(frozen=True)
class InstructionPacket:
    """A request to one servo (or to all: ``servo_id = BROADCAST_ID``)."""

    servo_id: int
    instruction: int
    parameters: bytes = b""


@dataclass(frozen=True)
class StatusPacket:
    """A servo's reply: its id, its error byte and the data asked for."""

    servo_id: int
    error: int
    parameters: bytes = b""


Packet = InstructionPacket | StatusPacket


def encode(protocol: ProtocolVersion, packet: Packet) -> bytes:
    """The bytes on the wire for ``packet``."""
    if isinstance(packet, InstructionPacket):
        code, parameters = packet.instruction, packet.parameters
        payload = bytes([code]) + parameters
    else:
        payload = (bytes([STATUS]) if protocol == 2 else b"") + bytes([packet.error])
        payload += packet.parameters
    if protocol == 1:
        body = bytes([packet.servo_id, len(payload) + 1]) + payload
        return HEADER_1 + body + bytes([checksum1(body)])
    stuffed = stuff(payload)
    length = len(stuffed) + 2
    head = HEADER_2 + bytes([packet.servo_id, length & 0xFF, length >> 8]) + stuffed
    crc = crc16(head)
    return head + bytes([crc & 0xFF, crc >> 8])


def describe(packet: Packet) -> str:
    """One line for a packet listing (``--dry-run``)."""
    names = {
        PING: "PING",
        READ: "READ",
        WRITE: "WRITE",
        SYNC_READ: "SYNC_READ",
        SYNC_WRITE: "SYNC_WRITE",
        BULK_READ: "BULK_READ",
    }
    data = packet.parameters.hex(" ")
    if isinstance(packet, InstructionPacket):
        name = names.get(packet.instruction, f"0x{packet.instruction:02x}")
        return f"{name} id={packet.servo_id} [{data}]"
    return f"STATUS id={packet.servo_id} error=0x{packet.error:02x} [{data}]"


@dataclass
class PacketStream:
    """Whole packets out of a byte stream (see the module docstring).

    Args:
        protocol: 1 or 2.
        kind: ``"instruction"`` (a servo's side of the bus) or ``"status"`` (the host's).
    """

    protocol: ProtocolVersion
    kind: Literal["instruction", "status"]
    rejected: int = 0
    _buffer: bytearray = field(default_factory=bytearray, repr=False)

    def __post_init__(self) -> None:
        if self.protocol not in (1, 2):
            raise ParameterError(f"protocol must be 1 or 2, got {self.protocol!r}")
        if self.kind not in ("instruction", "status"):
            raise ParameterError(f"kind must be 'instruction' or 'status', got {self.kind!r}")

    @property
    def pending(self) -> int:
        """Bytes held while waiting for the rest of a packet."""
        return len(self._buffer)

    def feed(self, data: bytes) -> list[Packet]:
        """Add ``data``; return every packet completed by it, in order."""
        self._buffer.extend(data)
        found: list[Packet] = []
        while True:
            header = HEADER_1 if self.protocol == 1 else HEADER_2
            start = self._buffer.find(header)
            if start < 0:
                # keep a possible partial header at the end
                keep = len(header) - 1
                if len(self._buffer) > keep:
                    self.rejected += len(self._buffer) - keep
                    del self._buffer[: len(self._buffer) - keep]
                return found
            if start:
                self.rejected += start
                del self._buffer[:start]
            parsed = self._parse_one()
            if parsed is None:
                return found
            if parsed is not False:
                found.append(parsed)

    def _skip(self) -> Literal[False]:
        """Reject the header at the front and resynchronise."""
        self.rejected += 1
        del self._buffer[:1]
        return False

    def _parse_one(self) -> Packet | Literal[False] | None:
        """The packet at the front: a packet, False (garbage skipped) or None (need more)."""
        if self.protocol == 1:
            return self._parse_one_1()
        return self._parse_one_2()

    def _parse_one_1(self) -> Packet | Literal[False] | None:
        buffer = self._buffer
        if len(buffer) < 4:
            return None
        servo_id, length = buffer[2], buffer[3]
        if servo_id == 0xFF or length < 2 or length - 2 > MAX_PARAMETERS:
            return self._skip()
        total = length + 4
        if len(buffer) < total:
            return None
        body = bytes(buffer[2 : total - 1])
        if checksum1(body) != buffer[total - 1]:
            return self._skip()
        del buffer[:total]
        code, parameters = body[2], body[3:]
        if self.kind == "instruction":
            return InstructionPacket(servo_id, code, parameters)
        if code > 0x7F:
            self.rejected += total
            return False
        return StatusPacket(servo_id, code, parameters)

    def _parse_one_2(self) -> Packet | Literal[False] | None:
        buffer = self._buffer
        if len(buffer) < 7:
            return None
        servo_id = buffer[4]
        length = buffer[5] | buffer[6] << 8
        minimum = 3 if self.kind == "instruction" else 4
        if servo_id > BROADCAST_ID or length < minimum or length - minimum > 2 * MAX_PARAMETERS:
            return self._skip()
        total = length + 7
        if len(buffer) < total:
            return None
        crc = buffer[total - 2] | buffer[total - 1] << 8
        if crc16(bytes(buffer[: total - 2])) != crc:
            return self._skip()
        payload = unstuff(bytes(buffer[7 : total - 2]))
        del buffer[:total]
        if self.kind == "instruction":
            return InstructionPacket(servo_id, payload[0], payload[1:])
        if payload[0] != STATUS or len(payload) < 2:
            self.rejected += total
            return False
        return StatusPacket(servo_id, payload[1], payload[2:])
