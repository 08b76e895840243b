"""NatNet packets as Motive sends them, for the fake capture stream.

A NatNet message is ``message id (uint16), payload size (uint16), payload``, little
endian. [`server_info`][hybridkit_snake.hardware.natnet_packets.server_info] is the
answer to a client's connect request (``NAT_SERVERINFO``: the application's name in 256
bytes, its version and the NatNet protocol version, four bytes each);
[`frame_of_data`][hybridkit_snake.hardware.natnet_packets.frame_of_data] is one
``NAT_FRAMEOFDATA`` of protocol
[`PROTOCOL`][hybridkit_snake.hardware.natnet_packets.PROTOCOL] (3.1) with rigid bodies
only: per body its id, position, quaternion ``(qx, qy, qz, qw)``, mean marker error and
    the parameter word whose bit 0 says the tracking is valid. The ``natnet`` package's
    client parses both, as it parses Motive's (``natnet.DataFrame.read_from_buffer``).
"""

from __future__ import annotations

import struct
from collections.abc import Sequence
from dataclasses import dataclass

NAT_CONNECT = 0
NAT_SERVERINFO = 1
NAT_FRAMEOFDATA = 7
NAT_KEEPALIVE = 10

PROTOCOL = (3, 1, 0, 0)
"""The NatNet version the fake stream speaks (Motive 2.x streams 3.x)."""

SERVER_VERSION = (2, 3, 0, 0)


@dataclass(frozen=True)
class RigidBodyState:
    """One rigid body of a frame.

    Attributes:
        id: Its streaming id.
        position: ``(x, y, z)`` [m].
        rotation: The quaternion ``(qx, qy, qz, qw)``.
        tracking_valid: Whether Motive tracks it in this frame.
    """

    id: int
    position: tuple[float, float, float]
    rotation: tuple[float, float, float, float]
    tracking_valid: bool = True


def message(message_id: int, payload: bytes) -> bytes:
    """``payload`` behind NatNet's four-byte header."""
    return struct.pack("<HH", message_id, len(payload)) + payload


def server_info(application: str = "hybridkit fake Motive") -> bytes:
    """``NAT_SERVERINFO``: who answers, in which protocol."""
    name = application.encode()[:255].ljust(256, b"\0")
    return message(NAT_SERVERINFO, name + bytes(SERVER_VERSION) + bytes(PROTOCOL))


def frame_of_data(frame: int, bodies: Sequence[RigidBodyState], timestamp: float) -> bytes:
    """``NAT_FRAMEOFDATA`` number ``frame`` with ``bodies``, stamped ``timestamp`` [s]."""
    parts = [struct.pack("<I", frame), struct.pack("<II", 0, 0)]  # no marker sets or markers
    parts.append(struct.pack("<I", len(bodies)))
    for body in bodies:
        parts.append(
            struct.pack(
                "<I3f4ffH",
                body.id,
                *body.position,
                *body.rotation,
                0.0,
                1 if body.tracking_valid else 0,
            )
        )
    parts.append(struct.pack("<III", 0, 0, 0))  # skeletons, labelled markers, force plates
    parts.append(struct.pack("<I", 0))  # devices
    stamp = int(timestamp * 1e7)  # hi-res stamps in 100 ns ticks
    parts.append(struct.pack("<IIdQQQH", 0, 0, timestamp, stamp, stamp, stamp, 0))
    return message(NAT_FRAMEOFDATA, b"".join(parts))
