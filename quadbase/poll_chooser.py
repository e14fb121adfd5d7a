"""Busy-poll or block: the lockstep receive mode that lately gave the shorter cycle."""

from __future__ import annotations

__all__ = ["PollChooser"]


class PollChooser:
    """Whether a lockstep process busy-polls for its next datagram or blocks: the mode
    that gave the shorter lockstep cycle lately (the two modes as a two-armed bandit).

    Busy-polling saves the wake-up of a blocking receive (50-200 us on two virtual
    cores) when a core is free for it, and costs more than it saves when other work
    needs that core (on the 2-core test machine, both processes spinning ran the stack
    at half the speed of both blocking while other jobs were running, and faster when
    the machine was quiet). So each process measures: it runs epochs of
    ``epoch_cycles`` lockstep cycles, keeps a smoothed mean cycle time per mode, uses
    the better mode and tries the other one every ``explore_every`` epochs (and at the
    start, once each).

    Parameters
    ----------
    epoch_cycles : int
        Cycles per measurement epoch.
    explore_every : int
        Every this many epochs, run one in the other mode.
    """

    def __init__(self, epoch_cycles: int = 250, explore_every: int = 10) -> None:
        if epoch_cycles < 1 or explore_every < 2:
            raise ValueError(f"epoch_cycles must be >= 1 and explore_every >= 2, got "
                             f"{epoch_cycles!r}, {explore_every!r}")
        self.epoch_cycles = epoch_cycles
        self.explore_every = explore_every
        self.reset()

    def reset(self) -> None:
        """Forget the measurements; start spinning."""
        self.spin = True
        self.mean_cycle_s: list[float | None] = [None, None]  # blocking, spinning
        self.epochs = [0, 0]  # epochs run blocking, spinning
        self._start: float | None = None
        self._n = 0

    def cycle(self, now_s: float) -> bool:
        """One lockstep cycle ended at ``now_s`` [s, any monotonic clock]; whether to
        busy-poll from now on."""
        if self._start is None:
            self._start = now_s
            return self.spin
        self._n += 1
        if self._n < self.epoch_cycles:
            return self.spin
        arm = int(self.spin)
        per = (now_s - self._start) / self._n
        m = self.mean_cycle_s[arm]
        self.mean_cycle_s[arm] = per if m is None else m + 0.5 * (per - m)
        self.epochs[arm] += 1
        self._start, self._n = now_s, 0
        blocking_s, spinning_s = self.mean_cycle_s
        if (blocking_s is None or spinning_s is None
                or sum(self.epochs) % self.explore_every == 0):
            self.spin = not self.spin  # the other mode is unmeasured, or its turn
        else:
            self.spin = spinning_s < blocking_s
        return self.spin
