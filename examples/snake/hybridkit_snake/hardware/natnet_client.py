"""The ``natnet`` package's client, made to outlive what a network can deliver.

``natnet.NatNetClient`` parses every datagram in its receiving threads, and one it cannot
parse (truncated, garbage, a count larger than the datagram) raises there and ends the
thread: the head pose and the obstacle then go stale and the robot stops, blaming the
    age of a measurement.
    [`CheckedNatNetClient`][hybridkit_snake.hardware.natnet_client.CheckedNatNetClient]
    drops such a datagram, counts it (``dropped``, with the last reason) and goes on
    receiving; a handler that raises is treated the same way. Its
    [`connect`][hybridkit_snake.hardware.natnet_client.CheckedNatNetClient.connect] says
    which server did not answer, as a [`HardwareError`][hybridkit.errors.HardwareError].

Importing this module needs ``natnet`` (extra ``hybridkit-snake[mocap]``).
"""

from __future__ import annotations

import threading
from typing import Any

import natnet

from hybridkit.errors import HardwareError


class CheckedNatNetClient(natnet.NatNetClient):  # type: ignore[misc]
    """``natnet.NatNetClient`` in unicast, dropping and counting malformed datagrams.

    Args:
        server: Motive's address.
        local: This machine's address on the capture network.
        command_port: Motive's command port (1510; the fake stream's port).
    """

    def __init__(self, server: str, local: str, command_port: int = 1510) -> None:
        super().__init__(
            server_ip_address=server,
            local_ip_address=local,
            command_port=int(command_port),
            use_multicast=False,
        )
        self.dropped = 0
        self.last_drop = ""
        self._drop_lock = threading.Lock()

    def _NatNetClient__process_message(self, buffer: Any) -> None:
        # natnet calls self.__process_message for each datagram of both its sockets
        try:
            super()._NatNetClient__process_message(buffer)
        except Exception as error:  # struct.error, UnicodeDecodeError, a handler's error
            with self._drop_lock:
                self.dropped += 1
                self.last_drop = f"{type(error).__name__}: {error}"

    def connect(self, timeout: float = 5.0) -> None:
        """Ask the server for its info, as NatNet's client does.

        Raises:
            HardwareError: if no server answers within ``timeout`` seconds, or the
                sockets cannot be opened.
        """
        try:
            super().connect(timeout)
        except TimeoutError:
            raise HardwareError(
                f"no NatNet server answered at {self.server_ip_address}:{self.command_port} "
                f"within {timeout:.1f} s: is Motive (or `emulate --mocap-stream`) streaming?"
            ) from None
        except natnet.NatNetError as error:
            raise HardwareError(f"cannot open the NatNet client's sockets: {error}") from error
