"""A bus with no port: it prints the packets a
[`ServoBus`][hybridkit_snake.hardware.servo_bus.ServoBus] would send, and reports every
servo at its last goal (ideal servos).

The packets are encoded by
[`hybridkit_snake.hardware.packets.encode`][hybridkit_snake.hardware.packets.encode]
exactly as dynamixel-sdk frames them (the tests compare both on the emulator).
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Mapping

from hybridkit_snake.hardware.packets import (
    BROADCAST_ID,
    BULK_READ,
    PING,
    SYNC_READ,
    SYNC_WRITE,
    WRITE,
    InstructionPacket,
    describe,
    encode,
)
from hybridkit_snake.hardware.servo_bus import STATE_ROLES, ServoState, state_block
from hybridkit_snake.hardware.servo_model import ServoModel


class DryRunBus:
    """Prints instruction packets instead of sending them (see the module docstring).

    Args:
        model: The servo model.
        emit: Where each packet's line goes (``print`` by default).
        initial: Present positions before the first goal [steps] (centre if absent).
    """

    def __init__(
        self,
        model: ServoModel,
        emit: Callable[[str], None] = print,
        initial: Mapping[int, int] | None = None,
    ) -> None:
        self.model = model
        self.emit = emit
        self.sent: list[bytes] = []
        self._goals: dict[int, int] = dict(initial or {})

    def _send(self, packet: InstructionPacket) -> None:
        data = encode(self.model.protocol, packet)
        self.sent.append(data)
        self.emit(f"{describe(packet)}  <{data.hex(' ')}>")

    def ping(self, servo_ids: Iterable[int]) -> dict[int, int]:
        found = {}
        for servo_id in servo_ids:
            self._send(InstructionPacket(servo_id, PING))
            found[servo_id] = self.model.model_number
        return found

    def read_state(self, servo_ids: Iterable[int]) -> dict[int, ServoState]:
        ids = list(servo_ids)
        start, length = state_block(self.model)
        if self.model.protocol == 1:
            parameters = bytes([0]) + b"".join(bytes([length, i, start]) for i in ids)
            self._send(InstructionPacket(BROADCAST_ID, BULK_READ, parameters))
        else:
            head = start.to_bytes(2, "little") + length.to_bytes(2, "little")
            self._send(InstructionPacket(BROADCAST_ID, SYNC_READ, head + bytes(ids)))
        centre = self.model.center_step
        defaults = {role: self.model.defaults.get(role, 0) for role in STATE_ROLES}
        return {
            i: ServoState(
                self._goals.get(i, centre),
                0,
                0,
                defaults["present_voltage"],
                defaults["present_temperature"],
            )
            for i in ids
        }

    def write_all(self, role: str, values: Mapping[int, int]) -> None:
        field = self.model.field(role)
        if self.model.protocol == 1:
            head = bytes([field.address, field.size])
        else:
            head = field.address.to_bytes(2, "little") + field.size.to_bytes(2, "little")
        body = b"".join(bytes([i]) + field.encode(v) for i, v in values.items())
        self._send(InstructionPacket(BROADCAST_ID, SYNC_WRITE, head + body))
        if role == "goal_position":
            self._goals.update(values)

    def write_each(self, role: str, values: Mapping[int, int]) -> None:
        field = self.model.field(role)
        width = 2 if self.model.protocol == 2 else 1
        for servo_id, value in values.items():
            address = field.address.to_bytes(width, "little")
            self._send(InstructionPacket(servo_id, WRITE, address + field.encode(value)))

    def torque_off(self, servo_ids: Iterable[int]) -> list[str]:
        field = self.model.field("torque_enable")
        width = 2 if self.model.protocol == 2 else 1
        address = field.address.to_bytes(width, "little")
        self._send(InstructionPacket(BROADCAST_ID, WRITE, address + b"\x00"))
        return []

    def close(self) -> None:
        return None
