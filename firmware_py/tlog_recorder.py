"""The flight-controller process's telemetry log (``--tlog``): a ``.tlog`` paced on sensor time.

A ``.tlog`` (MAVProxy's and QGroundControl's format, read by pymavlink's
``mavlogdump.py`` and ``mavutil.mavlink_connection``) is a sequence of records: an 8-byte
big-endian timestamp [us since the Unix epoch], then one MAVLink packet.

What goes in, and on which clock:

- The telemetry streams (:data:`~firmware_py.gcs_wire.DEFAULT_RATES_HZ`: ATTITUDE 20 Hz,
  LOCAL_POSITION_NED 5 Hz, the set-points ATTITUDE_TARGET and POSITION_TARGET_LOCAL_NED
  5 Hz, HEARTBEAT 1 Hz, ...) once, built from the ground-station link's state, scheduled
  on **sensor time** (HIL_SENSOR ``time_usec``) by :meth:`TlogRecorder.after_cycle`. So a
  lockstep run at 20x real time logs as many messages per simulated second as a real-time
  one (the links' own streams to live peers stay on the wall clock, which would give a
  lockstep log 1/20 of them), and the log does not hold the same telemetry once per link.
- The IMU (RAW_IMU) and the motor outputs (SERVO_OUTPUT_RAW) at ``imu_rate_hz`` (50 Hz
  by default, on sensor time): what identification from the log needs
  (`quadsitl.identify.tlog_reader`); the links stream RAW_IMU only when a peer asks.
- The commander's status texts, once, at the cycle they happened in.
- The traffic with peers that is not streamed (every datagram received from a ground
  station, every reply, every other broadcast: the links' ``tap``), from both links.

Timestamps are the wall clock at the first control cycle plus the sensor time since then,
so they increase with simulated time, never go backwards, and a lockstep run's log plots
against simulated time; in real time sensor time follows the wall clock (within the
plant's pacing). Records before the first cycle carry the wall clock.

Nothing lost: records go through :class:`quadbase.recording.RecordFile`, flushed to the
file at most :data:`~quadbase.recording.FLUSH_INTERVAL_S` (0.5 s of wall time) after they
are written and always as whole records, never one system call per record in the
lockstep loop. SIGINT and SIGTERM close the file (the process's ``close``); a killed
process leaves a log that pymavlink reads to the end and that covers the run up to at
most one flush interval before its last record. When the records pause because the
simulator went away, the flight controller's "Simulator lost" text (0.5 s later, on
every link's tap) is a record too and flushes what waited.

A shell module (file and wall clock); the messages come from
:class:`~firmware_py.gcs_link.GcsLink`'s builders.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from pymavlink.dialects.v20 import common as mavlink

from quadbase.recording import FLUSH_INTERVAL_S, RecordFile

from .gcs_wire import DEFAULT_RATES_HZ, MAX_RATE_HZ, Destination

__all__ = ["IDENTIFICATION_RATE_HZ", "TlogRecorder"]

_ADDRESS = ("tlog", 0)
IDENTIFICATION_RATE_HZ = 50.0
"""Default rate [Hz, sensor time] of RAW_IMU and SERVO_OUTPUT_RAW in the log."""
_IDENTIFICATION_STREAMS = (mavlink.MAVLINK_MSG_ID_RAW_IMU,
                           mavlink.MAVLINK_MSG_ID_SERVO_OUTPUT_RAW)


class TlogRecorder:
    """Write one ``.tlog`` (see the module docstring).

    Parameters
    ----------
    path : Path
        Appended to (created if missing).
    link : GcsLink
        Whose state the streamed messages are built from (its builders, home, GPS).
    wall_clock : callable, optional
        Wall time [s since the epoch] (default ``time.time``): read once, at the first
        cycle, and for records before it.
    flush_interval_s : float
        Longest time [s, wall] a record waits in memory (default 0.5 s).
    flush_clock : callable, optional
        Monotonic time [s] the flush interval is measured on (default
        ``time.monotonic``).
    imu_rate_hz : float
        Rate [Hz, sensor time] of RAW_IMU and SERVO_OUTPUT_RAW, in (0, 100] (default
        :data:`IDENTIFICATION_RATE_HZ`); 0: as the links stream them (RAW_IMU off,
        SERVO_OUTPUT_RAW at its default rate).
    """

    def __init__(self, path: Path | str, link: Any,
                 wall_clock: Callable[[], float] | None = None,
                 flush_interval_s: float = FLUSH_INTERVAL_S,
                 flush_clock: Callable[[], float] | None = None,
                 imu_rate_hz: float = IDENTIFICATION_RATE_HZ) -> None:
        if not (isinstance(imu_rate_hz, (int, float)) and 0.0 <= imu_rate_hz <= MAX_RATE_HZ):
            raise ValueError(f"imu_rate_hz: 0 (off) or a rate up to {MAX_RATE_HZ:g} Hz, "
                             f"got {imu_rate_hz!r}")
        self.link = link
        self._wall = wall_clock or time.time
        self._dest = Destination(_ADDRESS, link.sysid, link.compid, permanent=True)
        if imu_rate_hz > 0.0:
            for msg_id in _IDENTIFICATION_STREAMS:
                self._dest.intervals_s[msg_id] = 1.0 / max(
                    imu_rate_hz, DEFAULT_RATES_HZ.get(msg_id, 0.0))
        self._fh = RecordFile(path, interval_s=flush_interval_s, clock=flush_clock)
        self._epoch_us: int | None = None
        self._t0_us = 0
        self._now_us: int | None = None
        self._status: Any = None
        self.records = 0

    def _stamp_us(self) -> int:
        if self._now_us is None or self._epoch_us is None:  # (the epoch is set first)
            return int(self._wall() * 1e6)
        return self._epoch_us + self._now_us - self._t0_us

    def _write(self, data: bytes) -> None:
        self._fh.write(self._stamp_us().to_bytes(8, "big") + data)
        self.records += 1

    def record(self, data: bytes) -> None:
        """One packet of traffic with a peer, stamped with the current sensor time."""
        if not self._fh.closed:
            self._write(bytes(data))

    def after_cycle(self, time_us: int) -> None:
        """After the control cycle of the sample at ``time_us`` [us]: its status texts
        and the streams due at that sensor time."""
        if self._fh.closed:
            return
        if self._epoch_us is None:
            self._epoch_us, self._t0_us = int(self._wall() * 1e6), int(time_us)
        if self._now_us is not None and time_us < self._now_us:
            return  # a sample from the past (the intake drops it too): keep the log monotonic
        self._now_us = int(time_us)
        self._status_texts()
        built: dict[int, Any] = {}
        for msg_id in self._dest.due((time_us - self._t0_us) * 1e-6):
            if msg_id not in built:
                built[msg_id] = self.link.build(msg_id)
            if built[msg_id] is not None:
                self._write(self._dest.pack(built[msg_id]))

    def _status_texts(self) -> None:
        status = getattr(self.link.fc, "status", None)
        if status is None or status is self._status:
            return
        self._status = status
        for severity, text in status.events:
            for chunk in self.link.text_chunks(int(severity), text):
                self._write(self._dest.pack(chunk))

    def close(self) -> None:
        """Flush and close the file (idempotent)."""
        self._fh.close()
