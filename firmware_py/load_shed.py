"""A cap on the share of wall time the flight controller spends on ground-station input.

The flight-controller process runs one thread: the control cycle and the ground-station
links share it. A flood of datagrams into a ground-station port (an attacker, a broken
tool) would keep that thread busy parsing, and a busy process is woken later by the
scheduler when its next sensor sample arrives than an idle one. :class:`ShareLimiter` is
a token bucket on processing time: time spent on ground-station input is taken from a
budget that refills at ``share`` seconds per second of wall time, up to ``burst_s``. When
the budget is spent, the process stops reading the ground-station sockets until it has
refilled (the kernel's socket buffers then drop what overflows, at no cost to this
process), so under any flood the thread stays idle at least ``1 - share`` of the time,
while ordinary traffic (a parameter download, 50 Hz sticks) never comes near the cap.

Pure: the times are passed in [s, any monotonic clock].
"""

from __future__ import annotations

import math

__all__ = ["ShareLimiter"]


class ShareLimiter:
    """Token bucket on processing time (see the module docstring).

    Parameters
    ----------
    share : float
        Largest long-run share of wall time for the limited work, in (0, 1].
    burst_s : float
        Processing time [s] that may be spent at once after a quiet spell (> 0).
    """

    def __init__(self, share: float = 0.1, burst_s: float = 0.02) -> None:
        if not (math.isfinite(share) and 0.0 < share <= 1.0):
            raise ValueError(f"share must be in (0, 1], got {share!r}")
        if not (math.isfinite(burst_s) and burst_s > 0.0):
            raise ValueError(f"burst_s must be a positive number of seconds, got {burst_s!r}")
        self.share = share
        self.burst_s = burst_s
        self._tokens_s = burst_s
        self._at: float | None = None
        self.paused_s = 0.0
        """Wall time [s] the limited work was held back, in total."""
        self.pauses = 0
        """How many times the budget ran out."""

    def _refill(self, now: float) -> None:
        if self._at is not None and now > self._at:
            self._tokens_s = min(self.burst_s, self._tokens_s + (now - self._at) * self.share)
        if self._at is None or now > self._at:
            self._at = now

    def allowed(self, now: float) -> bool:
        """Whether the limited work may run at ``now``."""
        self._refill(now)
        return self._tokens_s > 0.0

    def spend(self, start: float, end: float) -> None:
        """Work ran from ``start`` to ``end`` [s]; take it from the budget."""
        self._refill(start)
        was_open = self._tokens_s > 0.0
        self._tokens_s -= max(0.0, end - start)
        self._refill(end)
        if was_open and self._tokens_s <= 0.0:
            self.pauses += 1
            self.paused_s += -self._tokens_s / self.share

    def resume_at(self, now: float) -> float:
        """When the limited work may run again (``now`` when it may already)."""
        self._refill(now)
        if self._tokens_s > 0.0:
            return now
        return now + (-self._tokens_s + 1e-9) / self.share
