"""Send to one vehicle on a listening UDP link heard by several (shell helper).

With ``quadsitl up --vehicles N`` every vehicle sends its ground-station telemetry to
the same UDP 14550, each from its own socket (18570 + instance). pymavlink's listening
connection (``udpin:``) sends what it writes to every address it has heard from (older
releases: to the last one), so a command meant for vehicle 2 would reach vehicles 1
and 3 too, and so would the ground station's heartbeat: when the ground station goes
away, each of them would see a ground station lost. `SystemRouter` keeps the address
each system's messages come from, and sends only to the address of the vehicle the
link talks to; until that vehicle has been heard, nothing is sent.

It works on pymavlink's ``mavudp`` in listening mode (``udp_server``) by wrapping its
socket (to learn each datagram's sender) and its ``write`` (to choose the address);
any other connection (``udpout:``, TCP, serial) is left as it is.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

__all__ = ["SystemRouter"]

Address = tuple[str, int]


class _RecordingSocket:
    """A UDP socket that remembers where its last datagram came from."""

    def __init__(self, sock: Any) -> None:
        self._sock = sock
        self.last_from: Address | None = None

    def recvfrom(self, size: int, *flags: int) -> tuple[bytes, Address]:
        data, address = self._sock.recvfrom(size, *flags)
        self.last_from = address
        return data, address

    def __getattr__(self, name: str) -> Any:
        return getattr(self._sock, name)


class SystemRouter:
    """Per-system addresses of a listening UDP connection, and a ``write`` that sends
    to one system only.

    Parameters
    ----------
    conn : pymavlink connection
        Left alone unless it is a listening UDP one (``conn.udp_server`` true).
    target : callable
        ``target() -> int``: the system id the link talks to now (0: not chosen yet).
    """

    def __init__(self, conn: Any, target: Callable[[], int]) -> None:
        self.active = bool(getattr(conn, "udp_server", False)) and hasattr(conn, "port")
        self.addresses: dict[int, Address] = {}
        self._target = target
        self._socket: _RecordingSocket | None = None
        if self.active:
            self._socket = _RecordingSocket(conn.port)
            conn.port = self._socket
            conn.write = self.write  # MAVLink.send writes through conn.write

    def heard(self, msg: Any) -> None:
        """Note the address that ``msg`` (just received) came from, for its system."""
        if self._socket is None or self._socket.last_from is None:
            return
        system = msg.get_srcSystem()
        if system > 0:
            self.addresses[system] = self._socket.last_from

    def write(self, buf: bytes) -> None:
        """Send ``buf`` to the address of the target system; drop it while that system
        has not been heard (or no system is chosen)."""
        address = self.addresses.get(self._target())
        if address is None or self._socket is None:
            return
        try:
            self._socket.sendto(buf, address)
        except OSError:
            pass  # a vehicle that went away: UDP, nothing to do
