"""Run data that survives an interrupt or a crash: files flushed at a bounded interval.

Every writer of run data (the flight controller's ``--tlog`` and ``--log-csv``, the
ground station's ``--tlog`` and the ``flight.tlog`` of ``quad-gcs fly``) appends through
a :class:`RecordFile`: what it writes stays in this process's memory for at most
:data:`FLUSH_INTERVAL_S` of wall time (or :data:`FLUSH_BYTES`), then goes to the
operating system in one write of whole records. What that buys:

- SIGINT, SIGTERM: the process closes its files, which flushes them: nothing is lost.
- The process is killed (SIGKILL, a crash): the file holds every record written up to
  at most :data:`FLUSH_INTERVAL_S` before the last one, and it ends on a record boundary
  (the operating system has the bytes once a write returns, whatever becomes of the
  process). Should a write still be cut (a full disk), the readers skip a torn last
  record: pymavlink's ``mavutil``/``mavlogdump.py`` and :mod:`gcs.plot` stop cleanly
  before it, :func:`firmware_py.onboard_scenario.read_log_csv` drops an unfinished last row.
- The machine loses power: not covered (no ``fsync``; a run's data is worth less than
  the lockstep loop's time).

The check costs one clock read per record (a few tens of nanoseconds); a record is
copied into a buffer, not written, so the lockstep loop does one system call per
interval instead of one per record.
"""

from __future__ import annotations

import math
import os
import time
from collections.abc import Callable
from pathlib import Path

__all__ = ["FLUSH_BYTES", "FLUSH_INTERVAL_S", "RecordFile"]

FLUSH_INTERVAL_S = 0.5
"""Longest time [s, wall] a written record stays in memory before it is flushed to the
file (while records keep coming; :meth:`RecordFile.close` flushes the rest)."""

FLUSH_BYTES = 1 << 16
"""A buffer this large [bytes] is flushed at once, whatever the interval."""


class RecordFile:
    """Append whole records to a file, flushed at a bounded interval (module docstring).

    Parameters
    ----------
    path : path
        Appended to (created if missing; its folder must exist).
    interval_s : float
        Flush when a record comes this long [s] after the last flush (> 0, finite).
    max_bytes : int
        Flush when this many bytes are buffered (>= 1).
    clock : callable, optional
        Monotonic time [s] (default ``time.monotonic``).
    truncate : bool
        Start the file empty instead of appending.

    Raises
    ------
    ValueError
        A bad ``interval_s`` or ``max_bytes``.
    OSError
        The file cannot be opened.
    """

    def __init__(self, path: str | Path, *, interval_s: float = FLUSH_INTERVAL_S,
                 max_bytes: int = FLUSH_BYTES, clock: Callable[[], float] | None = None,
                 truncate: bool = False) -> None:
        if isinstance(interval_s, bool) or not (
                isinstance(interval_s, (int, float)) and math.isfinite(interval_s)
                and interval_s > 0):
            raise ValueError(f"interval_s: must be a finite number > 0, got {interval_s!r}")
        if isinstance(max_bytes, bool) or not isinstance(max_bytes, int) or max_bytes < 1:
            raise ValueError(f"max_bytes: must be an integer >= 1, got {max_bytes!r}")
        self.path = Path(path)
        self.interval_s = float(interval_s)
        self.max_bytes = max_bytes
        self._clock = clock or time.monotonic
        flags = os.O_WRONLY | os.O_CREAT | (os.O_TRUNC if truncate else os.O_APPEND)
        self._fd: int | None = os.open(self.path, flags, 0o644)
        self._buf = bytearray()
        self._due_s = self._clock() + self.interval_s
        self.flushes = 0

    @property
    def closed(self) -> bool:
        return self._fd is None

    @property
    def pending_bytes(self) -> int:
        """Bytes written but not yet flushed to the file."""
        return len(self._buf)

    def write(self, record: bytes) -> None:
        """Append one whole record (flushed with the others when due). Ignored once
        closed (a late record of a process that is stopping)."""
        if self._fd is None:
            return
        self._buf += record
        if len(self._buf) >= self.max_bytes or self._clock() >= self._due_s:
            self.flush()

    def flush_if_due(self) -> None:
        """Flush if the interval has passed (for a writer whose records have paused)."""
        if self._buf and self._clock() >= self._due_s:
            self.flush()

    def flush(self) -> None:
        """Hand the buffered records to the operating system now."""
        fd = self._fd
        self._due_s = self._clock() + self.interval_s
        if fd is None or not self._buf:
            return
        view = memoryview(self._buf)
        try:
            while view:
                view = view[os.write(fd, view):]
        finally:
            view.release()
            self._buf.clear()
        self.flushes += 1

    def close(self) -> None:
        """Flush and close (idempotent)."""
        if self._fd is None:
            return
        try:
            self.flush()
        finally:
            fd, self._fd = self._fd, None
            os.close(fd)

    def __enter__(self) -> RecordFile:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
