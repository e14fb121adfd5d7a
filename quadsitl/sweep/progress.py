"""The sweep's progress line on stderr: done/total, failed, cases per second, ETA.

On a terminal the line is redrawn in place (at most :data:`TTY_INTERVAL_S` apart); in a
log (not a terminal) a plain line is printed every :data:`LOG_INTERVAL_S`, and the last
state always once at the end. The rate counts the cases flown since this run started
(those a resumed sweep found in its journal are in ``done`` but not in the rate).

Why not a progress-bar package: one line with five numbers needs none, and this way a
sweep's dependencies stay what its workers need.
"""

from __future__ import annotations

import sys
import time
from typing import TextIO

__all__ = ["LOG_INTERVAL_S", "TTY_INTERVAL_S", "Progress", "format_duration"]

TTY_INTERVAL_S = 0.2
"""Shortest wall time between two redraws on a terminal [s]."""
LOG_INTERVAL_S = 10.0
"""Wall time between two lines when stderr is not a terminal [s]."""


def format_duration(seconds: float) -> str:
    """``"42 s"``, ``"3 min 20 s"``, ``"5 h 07 min"``, ``"3.2 days"`` (rounded)."""
    if seconds != seconds or seconds == float("inf"):
        return "?"
    s = round(seconds)
    if s < 60:
        return f"{s} s"
    if s < 3600:
        return f"{s // 60} min {s % 60:02d} s"
    if s < 2 * 86400:
        return f"{s // 3600} h {s % 3600 // 60:02d} min"
    return f"{seconds / 86400:.1f} days"


class Progress:
    """Counts the finished cases and shows them.

    Parameters
    ----------
    total : int
        The sweep's cases.
    done, failed : int
        Cases already finished (in the journal) and how many of those did not end "ok".
    stream : TextIO or None
        Where the line goes (default stderr); ``enabled=False`` shows nothing.
    """

    def __init__(self, total: int, done: int = 0, failed: int = 0, *,
                 stream: TextIO | None = None, enabled: bool = True) -> None:
        self.total, self.done, self.failed = total, done, failed
        self.flown = 0
        self._stream = stream if stream is not None else sys.stderr
        self._enabled = enabled
        self._tty = enabled and bool(getattr(self._stream, "isatty", lambda: False)())
        self._start_s = time.monotonic()
        self._shown_s = -float("inf")
        self._width = 0

    def add(self, status: str) -> None:
        """One case finished with ``status`` ("ok", "failed" or "crashed")."""
        self.done += 1
        self.flown += 1
        self.failed += status != "ok"
        now = time.monotonic()
        if now - self._shown_s >= (TTY_INTERVAL_S if self._tty else LOG_INTERVAL_S):
            self._show(now)

    def line(self, now_s: float | None = None) -> str:
        """The progress text: ``"120/500 cases, 3 failed, 4.1 cases/s, ETA 1 min 33 s"``."""
        elapsed_s = (time.monotonic() if now_s is None else now_s) - self._start_s
        rate = self.flown / elapsed_s if elapsed_s > 0 and self.flown else float("nan")
        left = self.total - self.done
        eta = format_duration(left / rate) if rate == rate else "?"
        speed = f"{rate:.2f}" if rate == rate else "-"
        return (f"{self.done}/{self.total} cases, {self.failed} failed, "
                f"{speed} cases/s, ETA {eta}")

    def close(self) -> None:
        """Show the last state (and end the terminal line)."""
        if self._enabled:
            self._show(time.monotonic())
            if self._tty:
                self._stream.write("\n")
                self._stream.flush()

    def _show(self, now_s: float) -> None:
        if not self._enabled:
            return
        self._shown_s = now_s
        text = "sweep: " + self.line(now_s)
        if self._tty:
            pad = max(0, self._width - len(text))
            self._width = len(text)
            self._stream.write("\r" + text + " " * pad)
        else:
            self._stream.write(text + "\n")
        self._stream.flush()
