"""A scripted vehicle on loopback for the ground station's tests: a UDP socket in a
thread that sends heartbeats to the station's port and answers what it receives as the
test says; every wait is bounded and the thread stops when the ``with`` block ends."""

from __future__ import annotations

import socket
import threading
import time
from collections.abc import Callable

from pymavlink.dialects.v20 import common as mavlink

M = mavlink


class FakeVehicle:
    """A vehicle (by default sysid 1, component 1, ArduPilot quadrotor) that answers as
    ``respond`` says; ``delay_s`` holds back its first heartbeat."""

    def __init__(self, gcs_port: int, respond: Callable, custom_mode: int = 2, *,
                 sysid: int = 1, compid: int = 1, mav_type: int = M.MAV_TYPE_QUADROTOR,
                 autopilot: int = M.MAV_AUTOPILOT_ARDUPILOTMEGA, delay_s: float = 0.0) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.settimeout(0.05)
        self.gcs = ("127.0.0.1", gcs_port)
        self.mav = mavlink.MAVLink(None, srcSystem=sysid, srcComponent=compid)
        self.mav_type, self.autopilot, self.delay_s = mav_type, autopilot, delay_s
        self.parser = mavlink.MAVLink(None)
        self.respond = respond
        self.custom_mode = custom_mode
        self.armed = False
        self.received: list = []
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)

    def send(self, msg) -> None:
        self.sock.sendto(msg.pack(self.mav), self.gcs)

    def _heartbeat(self):
        base = M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | (
            M.MAV_MODE_FLAG_SAFETY_ARMED if self.armed else 0)
        return M.MAVLink_heartbeat_message(self.mav_type, self.autopilot,
                                           base, self.custom_mode, M.MAV_STATE_STANDBY, 3)

    def _run(self) -> None:
        next_hb = time.monotonic() + self.delay_s
        while not self._stop.is_set():
            if time.monotonic() >= next_hb:
                self.send(self._heartbeat())
                next_hb = time.monotonic() + 0.3
            try:
                data = self.sock.recv(4096)
            except TimeoutError:
                continue
            for msg in self.parser.parse_buffer(data) or []:
                self.received.append((time.monotonic(), msg))
                for reply in self.respond(self, msg) or []:
                    self.send(reply)

    def of_type(self, name: str) -> list:
        return [m for _, m in self.received if m.get_type() == name]

    def __enter__(self) -> FakeVehicle:
        self._thread.start()
        return self

    def __exit__(self, *exc) -> None:
        self._stop.set()
        self._thread.join(timeout=5)
        self.sock.close()
