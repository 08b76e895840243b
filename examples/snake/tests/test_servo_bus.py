"""Dynamixel packets, the dynamixel-sdk adapter and the pty emulator, both protocols.

The reference for framing is ROBOTIS' e-Manual (its worked examples below) and the real
dynamixel-sdk client, which talks to the emulator over a pseudo-terminal.
"""

from __future__ import annotations

import inspect
import math
import os

import dynamixel_sdk as sdk
import pytest
from hybridkit_snake.hardware import (
    DryRunBus,
    EmulatedServo,
    FaultPlan,
    Field,
    ServoBus,
    ServoBusEmulator,
    ServoModel,
)
from hybridkit_snake.hardware.errors import PortError, ServoStatusError, ServoTimeoutError
from hybridkit_snake.hardware.packets import (
    InstructionPacket,
    PacketStream,
    StatusPacket,
    crc16,
    encode,
)
from hybridkit_snake.hardware.servo_bus import (
    protocol1_bulk_read_class,
    waiting_port_handler_class,
)
from hypothesis import given, settings
from hypothesis import strategies as st

from hybridkit.errors import ParameterError

# a small servo model of our own (the MX-64 tables are the snake example's)
FIELDS_1 = {
    "torque_enable": Field(24, 1),
    "goal_position": Field(30, 2),
    "speed_limit": Field(32, 2),
    "present_position": Field(36, 2),
    "present_velocity": Field(38, 2),
    "present_load": Field(40, 2),
    "present_voltage": Field(42, 1),
    "present_temperature": Field(43, 1),
}
MODEL_1 = ServoModel(
    "test servo",
    1,
    310,
    74,
    FIELDS_1,
    0.114,
    63.0,
    {0x01: "input voltage", 0x04: "overheating", 0x20: "overload", 0x02: "angle limit"},
    sign_magnitude_velocity=True,
    defaults={"present_voltage": 121, "present_temperature": 33},
)
FIELDS_2 = {
    "operating_mode": Field(11, 1),
    "torque_enable": Field(64, 1),
    "hardware_error": Field(70, 1),
    "speed_limit": Field(112, 4),
    "goal_position": Field(116, 4),
    "present_load": Field(126, 2, signed=True),
    "present_velocity": Field(128, 4, signed=True),
    "present_position": Field(132, 4, signed=True),
    "present_voltage": Field(144, 2),
    "present_temperature": Field(146, 1),
}
MODEL_2 = ServoModel(
    "test servo",
    2,
    311,
    147,
    FIELDS_2,
    0.229,
    63.0,
    {0x01: "input voltage", 0x04: "overheating", 0x20: "overload"},
    defaults={"present_voltage": 121, "present_temperature": 33},
)
MODELS = {1: MODEL_1, 2: MODEL_2}


def test_crc_and_e_manual_examples():
    assert crc16(b"123456789") == 0xFEE8  # CRC-16/BUYPASS check value
    # e-Manual, Protocol 2.0: ping id 1, and write 512 to address 116 of id 1
    assert encode(2, InstructionPacket(1, 0x01)).hex(" ") == "ff ff fd 00 01 03 00 01 19 4e"
    write = InstructionPacket(1, 0x03, bytes([0x74, 0, 0, 2, 0, 0]))
    assert encode(2, write).hex(" ") == "ff ff fd 00 01 09 00 03 74 00 00 02 00 00 ca 89"
    # Protocol 1.0: ping id 1
    assert encode(1, InstructionPacket(1, 0x01)).hex(" ") == "ff ff 01 02 01 fb"


@pytest.mark.parametrize("protocol", [1, 2])
@settings(max_examples=150, deadline=None)
@given(
    st.integers(0, 253),
    st.integers(0, 0x7F),
    st.binary(max_size=60),
)
def test_packets_round_trip(protocol, servo_id, code, parameters):
    for kind, packet in (
        ("instruction", InstructionPacket(servo_id, code, parameters)),
        ("status", StatusPacket(servo_id, code, parameters)),
    ):
        stream = PacketStream(protocol, kind)
        data = encode(protocol, packet)
        assert stream.feed(data[:3]) == []  # partial packets wait
        assert stream.feed(data[3:]) == [packet]
        assert stream.rejected == 0
        assert stream.pending == 0


def test_byte_stuffing_round_trips():
    packet = InstructionPacket(3, 0x03, b"\x10\x00\xff\xff\xfd\x07")
    data = encode(2, packet)
    assert b"\xff\xff\xfd\xfd" in data
    assert PacketStream(2, "instruction").feed(data) == [packet]


@pytest.mark.parametrize("protocol", [1, 2])
@pytest.mark.parametrize("kind", ["instruction", "status"])
@settings(max_examples=200, deadline=None)
@given(st.lists(st.binary(max_size=80), max_size=6))
def test_parsers_survive_random_bytes(protocol, kind, chunks):
    stream = PacketStream(protocol, kind)
    total = 0
    for chunk in chunks:
        total += len(chunk)
        for packet in stream.feed(chunk):  # never raises
            assert 0 <= packet.servo_id <= 0xFE
    assert stream.pending <= total
    assert stream.rejected <= total


@pytest.mark.parametrize("protocol", [1, 2])
def test_garbage_is_rejected_and_the_stream_resynchronises(protocol):
    good = encode(protocol, StatusPacket(4, 0, b"\x01\x02"))
    corrupt = bytearray(encode(protocol, StatusPacket(5, 0, b"\x09")))
    corrupt[-1] ^= 0x55
    stream = PacketStream(protocol, "status")
    found = stream.feed(b"\x00\x13\xff" + bytes(corrupt) + b"\xfe\xff" + good)
    assert found == [StatusPacket(4, 0, b"\x01\x02")]
    assert stream.rejected >= 3 + 1


def test_servo_model_units():
    assert MODEL_1.radians_to_steps(math.pi / 2) == 3072
    assert MODEL_1.radians_to_steps(-math.pi) == 0
    assert MODEL_1.steps_to_radians(1024) == pytest.approx(-math.pi / 2)
    # 2 rad/s = 19.099 rpm = 167.5 units of 0.114 rpm; a tiny limit never becomes 0 (maximum)
    assert MODEL_1.speed_limit_value(2.0) == 168
    assert MODEL_1.speed_limit_value(1e-6) == 1
    assert MODEL_1.speed_limit_value(1e6) == 1023
    assert MODEL_2.speed_limit_value(1e-6) == 1
    assert MODEL_1.decode_velocity(0x400 | 100) == pytest.approx(-100 * 0.114 * 2 * math.pi / 60)
    assert MODEL_1.encode_velocity(-100 * 0.114 * 2 * math.pi / 60) == 0x400 | 100
    assert MODEL_2.decode_velocity(-100) == pytest.approx(-100 * 0.229 * 2 * math.pi / 60)
    with pytest.raises(ParameterError, match="has no 'hardware_error' field"):
        MODEL_1.field("hardware_error")
    with pytest.raises(ParameterError, match="must be finite and > 0"):
        MODEL_1.speed_limit_value(0.0)


def test_emulated_servo_moves_at_its_speed_limit():
    servo = EmulatedServo(1, MODEL_1)
    servo.set("torque_enable", 1)
    servo.set("goal_position", 3048)
    servo.set("speed_limit", 100)  # 11.4 rpm = 778.24 steps/s
    servo.advance(0.5)
    assert servo.position == pytest.approx(2048 + 0.5 * 100 * 0.114 * 4096 / 60)
    servo.set("speed_limit", 0)  # 0 means maximum: the no-load 63 rpm
    start = servo.position
    servo.advance(0.1)
    assert servo.position - start == pytest.approx(0.1 * 63.0 * 4096 / 60)
    servo.set("torque_enable", 0)
    servo.advance(1.0)
    assert servo.position - start == pytest.approx(0.1 * 63.0 * 4096 / 60)


@pytest.fixture(params=[1, 2], ids=["protocol-1.0", "protocol-2.0"])
def emulated(request, patient_bus):
    """An emulated bus, with the SDK waiting for a late reply (``patient_bus``): these
    tests check the bytes, not the timing."""
    model = MODELS[request.param]
    with ServoBusEmulator(model, [1, 2, 7]) as emulator:
        yield model, emulator


@pytest.fixture(autouse=True)
def patient_sdk(monkeypatch):
    """dynamixel-sdk waits ``2 LATENCY_TIMER + 2`` ms (34 ms) for a reply; the emulator
    answers from a thread of this process, which a loaded machine can hold back longer (a
    clean-clone CI run's bulk read timed out): these tests wait up to half a second."""
    monkeypatch.setattr(sdk.port_handler, "LATENCY_TIMER", 250)


def sdk_port(emulator, model):
    port = sdk.PortHandler(emulator.port)
    assert port.openPort()
    assert port.setBaudRate(1_000_000)
    return port, sdk.PacketHandler(float(model.protocol))


def test_dynamixel_sdk_pings_reads_and_writes_the_emulator(emulated):
    model, emulator = emulated
    port, packets = sdk_port(emulator, model)
    try:
        number, result, error = packets.ping(port, 7)
        assert (number, result, error) == (model.model_number, sdk.COMM_SUCCESS, 0)
        _, result, _ = packets.ping(port, 9)  # not on the bus
        assert result == sdk.COMM_RX_TIMEOUT
        goal = model.field("goal_position").address
        result, error = (
            packets.write2ByteTxRx(port, 2, goal, 1500)
            if model.protocol == 1
            else packets.write4ByteTxRx(port, 2, goal, 1500)
        )
        assert (result, error) == (sdk.COMM_SUCCESS, 0)
        value, result, _ = (
            packets.read2ByteTxRx(port, 2, goal)
            if model.protocol == 1
            else packets.read4ByteTxRx(port, 2, goal)
        )
        assert (value, result) == (1500, sdk.COMM_SUCCESS)
        voltage = model.field("present_voltage")
        value, result, _ = packets.read1ByteTxRx(port, 1, voltage.address)
        assert (value, result) == (121, sdk.COMM_SUCCESS)
        # one sync write reaches every servo
        size = model.field("goal_position").size
        group = sdk.GroupSyncWrite(port, packets, goal, size)
        for servo_id, steps in ((1, 1000), (2, 2000), (7, 3000)):
            assert group.addParam(servo_id, list(steps.to_bytes(size, "little")))
        assert group.txPacket() == sdk.COMM_SUCCESS
        packets.ping(port, 1)  # a round trip: the emulator has handled the sync write
        assert [emulator.servos[i].get("goal_position") for i in (1, 2, 7)] == [1000, 2000, 3000]
    finally:
        port.closePort()


def test_stock_bulk_read_fails_under_protocol_1_and_the_work_around_reads():
    with ServoBusEmulator(MODEL_1, [1, 2]) as emulator:
        emulator.servos[2].position = 1234.0  # the emulator writes present values from it
        port, packets = sdk_port(emulator, MODEL_1)
        try:
            stock = sdk.GroupBulkRead(port, packets)
            stock.addParam(2, 36, 2)
            takes = inspect.signature(sdk.Protocol1PacketHandler.bulkReadTx).parameters
            if "fast_option" not in takes:  # dynamixel-sdk 4.1.0: the bug is still there
                with pytest.raises(TypeError):
                    stock.txRxPacket()
            fixed = protocol1_bulk_read_class()(port, packets)
            fixed.addParam(1, 36, 2)
            fixed.addParam(2, 36, 8)
            assert fixed.txRxPacket() == sdk.COMM_SUCCESS
            assert fixed.getData(2, 36, 2) == 1234
            assert fixed.getData(2, 42, 1) == 121  # present voltage from the same block
            assert fixed.errors == {1: 0, 2: 0}
        finally:
            port.closePort()


def test_protocol_2_sync_read_through_the_adapter():
    with ServoBusEmulator(MODEL_2, [3, 4]) as emulator:
        emulator.servos[4].position = -17.0  # signed on Protocol 2.0
        bus = ServoBus(emulator.port, MODEL_2)
        states = bus.read_state([3, 4])
        bus.close()
    assert states[4].position == -17
    assert states[4].velocity == 0
    assert (states[3].voltage, states[3].temperature) == (121, 33)


def test_adapter_moves_servos_and_switches_torque_off(emulated):
    model, emulator = emulated
    bus = ServoBus(emulator.port, model)
    assert bus.ping([1, 2, 7]) == dict.fromkeys((1, 2, 7), model.model_number)
    bus.write_each("torque_enable", dict.fromkeys((1, 2, 7), 1))
    bus.write_each("speed_limit", dict.fromkeys((1, 2, 7), 1))
    bus.write_all("goal_position", {1: 2100, 2: 2000, 7: 2048})
    bus.ping([1])  # a round trip: the emulator has handled the sync write
    assert {i: s.get("goal_position") for i, s in emulator.servos.items()} == {
        1: 2100,
        2: 2000,
        7: 2048,
    }
    assert bus.torque_off([1, 2, 7]) == []
    assert all(s.get("torque_enable") == 0 for s in emulator.servos.values())
    bus.close()


class ShortReplies:
    """The SDK's packet handler, its ``ping`` raising IndexError ``failures`` times
    first, as protocol1_packet_handler.py:258 does on a short reply (a clean-clone CI
    run's hardware child stopped on it under load)."""

    def __init__(self, packets, failures):
        self.packets, self.failures = packets, failures

    def ping(self, port, servo_id):
        if self.failures > 0:
            self.failures -= 1
            raise IndexError("list index out of range")
        return self.packets.ping(port, servo_id)

    def __getattr__(self, name):
        return getattr(self.packets, name)


def test_a_ping_the_sdk_misreads_is_retried_then_reported(emulated):
    model, emulator = emulated
    bus = ServoBus(emulator.port, model, retries=3)
    bus.packets = ShortReplies(bus.packets, 2)
    assert bus.ping([1]) == {1: model.model_number}  # the third attempt
    bus.packets = ShortReplies(bus.packets.packets, 3)
    with pytest.raises(ServoTimeoutError, match=r"servo 2 did not answer after 3 attempts"):
        bus.ping([2])
    bus.close()


@pytest.mark.parametrize("protocol", [1, 2])
@pytest.mark.parametrize("fault", ["drop=1.0", "corrupt=1.0"])
def test_lost_and_corrupt_replies_are_retried_then_reported(protocol, fault):
    model = MODELS[protocol]
    with ServoBusEmulator(model, [1, 2], FaultPlan.parse(fault)) as emulator:
        bus = ServoBus(emulator.port, model, retries=3)
        with pytest.raises(ServoTimeoutError, match=r"servo 1 did not answer after 3 attempts"):
            bus.read_state([1, 2])
        bus.close()


@pytest.mark.parametrize("protocol", [1, 2])
def test_a_single_dropped_reply_is_retried(protocol):
    model = MODELS[protocol]
    with ServoBusEmulator(model, [1, 2], FaultPlan(drop_probability=0.3, seed=4)) as emulator:
        bus = ServoBus(emulator.port, model, retries=8)
        for _ in range(5):
            assert set(bus.read_state([1, 2])) == {1, 2}
        bus.close()
        assert emulator.instructions > 5  # some reads needed a second attempt


@pytest.mark.parametrize("protocol", [1, 2])
def test_error_bits_name_the_fault(protocol):
    model = MODELS[protocol]
    plan = FaultPlan(error_bits={2: (0, "overload")})
    with ServoBusEmulator(model, [1, 2], plan) as emulator:
        bus = ServoBus(emulator.port, model)
        with pytest.raises(ServoStatusError, match="servo 2 reports overload") as raised:
            bus.read_state([1, 2])
        assert raised.value.servo_id == 2
        assert "overload" in raised.value.flags
        bus.close()
        assert emulator.servos[2].get("torque_enable") == 0


def test_silent_servo_is_reported_lost_by_torque_off():
    with ServoBusEmulator(MODEL_1, [1, 2], FaultPlan(silent={2: 0})) as emulator:
        bus = ServoBus(emulator.port, MODEL_1, retries=2)
        with pytest.raises(ServoTimeoutError, match="servo 2 did not answer after 2 attempts"):
            bus.read_state([1, 2])
        problems = bus.torque_off([1, 2])
        bus.close()
    assert len(problems) == 1
    assert problems[0].startswith("servo 2:")  # unconfirmed, but
    assert emulator.servos[2].get("torque_enable") == 0  # the broadcast reached it


def test_faults_are_parsed_and_checked():
    plan = FaultPlan.parse("drop=0.1, overload=3@200, silent=4@50", seed=2)
    assert plan.drop_probability == 0.1
    assert plan.error_bits == {3: (200, "overload")}
    assert plan.silent == {4: 50}
    with pytest.raises(ParameterError, match="fault 'overload=x'"):
        FaultPlan.parse("overload=x")
    with pytest.raises(ParameterError, match=r"drop_probability must be in \[0, 1\]"):
        FaultPlan(drop_probability=2.0)
    with pytest.raises(ParameterError, match="not on the bus"):
        ServoBusEmulator(MODEL_1, [1], FaultPlan(silent={5: 0}))
    with pytest.raises(ParameterError, match="has no fault 'melted'"):
        EmulatedServo(1, MODEL_1).raise_fault("melted")


def test_a_missing_port_is_a_port_error():
    with pytest.raises(PortError, match="cannot open /nonexistent/tty"):
        ServoBus("/nonexistent/tty", MODEL_1)


class RecordingPort(sdk.PortHandler):
    """A port handler that records what dynamixel-sdk writes and reads nothing."""

    def __init__(self, name):
        super().__init__(name)
        self.written: list[bytes] = []

    def openPort(self):
        return True

    def setBaudRate(self, baudrate):
        return True

    def clearPort(self):
        return None

    def writePort(self, packet):
        self.written.append(bytes(packet))
        return len(packet)


@pytest.mark.parametrize("protocol", [1, 2])
def test_dry_run_packets_are_the_bytes_dynamixel_sdk_sends(protocol):
    model = MODELS[protocol]
    bus = ServoBus("recorded", model, port_handler=RecordingPort)
    goals = {1: 2100, 5: 1900, 6: 2048}
    bus.write_all("goal_position", goals)
    lines: list[str] = []
    dry = DryRunBus(model, lines.append)
    dry.write_all("goal_position", goals)
    assert dry.sent == bus.port.written
    assert lines[0].startswith("SYNC_WRITE id=254")
    assert {i: s.position for i, s in dry.read_state([1, 5, 6]).items()} == goals


class PipePort:
    """A serial port's ``read`` on a pipe, non-blocking as dynamixel-sdk opens one;
    counts its reads."""

    def __init__(self) -> None:
        self.reader, self.writer = os.pipe()
        os.set_blocking(self.reader, False)
        self.reads = 0

    def fileno(self) -> int:
        return self.reader

    def read(self, length: int) -> bytes:
        self.reads += 1
        try:
            return os.read(self.reader, length)
        except BlockingIOError:
            return b""

    def close(self) -> None:
        os.close(self.reader)
        os.close(self.writer)


def test_the_default_port_handler_waits_for_a_reply_instead_of_spinning():
    """dynamixel-sdk's handler reads its non-blocking port in a loop until a packet's
    timeout; the default one waits in ``select``: a reply that never comes costs a
    handful of reads over the 30 ms timeout, not a spin. Bytes that are there are read
    as the SDK reads them."""
    handler = waiting_port_handler_class()("pipe")
    assert isinstance(handler, sdk.PortHandler)
    port = handler.ser = PipePort()
    try:
        handler.setPacketTimeoutMillis(30)
        result = sdk.PacketHandler(1.0).rxPacket(handler)[1]
        assert result == sdk.COMM_RX_TIMEOUT
        assert port.reads <= 3  # the SDK's own handler read 11 322 times here
        reply = bytes(encode(1, StatusPacket(1, 0, b"\x2a")))
        os.write(port.writer, reply)
        handler.setPacketTimeoutMillis(30)
        packet, result = sdk.PacketHandler(1.0).rxPacket(handler)
        assert result == sdk.COMM_SUCCESS
        assert bytes(packet) == reply
    finally:
        port.close()
