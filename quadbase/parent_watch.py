"""Children that stop with their parent: the ``--parent-pid`` watch of the process shells.

`quadsitl.stack.Stack` (behind ``quadsitl up``, ``quadsitl fly``, ``quadsitl demo``, the
tests and the benchmarks) starts the plant and the flight controller as children, each in
a session of its own, so that a Ctrl-C in the terminal reaches them once, through
``quadsitl``, which stops them in order. Were ``quadsitl`` itself killed (SIGKILL, the
out-of-memory killer, a crash), nobody would stop them: they would run on, holding their
UDP ports. So `Stack` starts each with ``--parent-pid PID`` (its own pid), and the child
checks, at most every :data:`PERIOD_S` of wall time in its loop's housekeeping, that
``os.getppid()`` is still PID. When a process dies, the kernel hands its children to
another parent (init, or the nearest sub-reaper), so their ``getppid()`` changes; the
child then stops as on SIGTERM: it closes its sockets and files and writes its stats.

The checks are bounded by the loops that make them: the flight controller looks every
cycle (at least every 20 ms), the plant at every wake-up (at least once a second), so
both are gone within about a second of their parent.

Why not ``prctl(PR_SET_PDEATHSIG)``: it is Linux only; set between fork and exec it
needs a ``preexec_fn``, which is unsafe in a parent that runs threads; and it fires when
the *thread* that forked the child ends, not the process, so a stack started from a
worker thread would be killed with that thread. The check here is the same on every
POSIX system and has no start-up race: a parent that died before the child's first
check is seen by that first check, made when the child's loop starts. (On Windows a
process keeps the id of its dead parent, so the watch cannot tell there.)

The other half of the contract is the start: `Stack` passes ``--ready-fd FD`` (a
pipe's write end) and waits for :data:`READY` there (`tell_ready`), which a child writes
once its sockets are bound and its stop signals are handled. Only then is the stack
"up"; a child that exits first closes the pipe unread, and a child still starting is
stopped with SIGTERM, which ends it silently until its own handler is in place.

Only the standard library is imported, so that both process shells can use this module
without loading each other's code.
"""

from __future__ import annotations

import argparse
import math
import os
from collections.abc import Callable

from .process_args import count

__all__ = ["PERIOD_S", "READY", "ParentWatch", "add_parent_pid", "add_ready_fd", "tell_ready"]

PERIOD_S = 0.2
"""Longest time [s, wall] between two looks at the parent, while the loop runs."""


class ParentWatch:
    """Whether the process that started this one has died.

    Parameters
    ----------
    parent_pid : int or None
        The pid this process's parent had at its start (``--parent-pid``); None: no
        watch (`gone` is always False).
    period_s : float
        Look at most this often [s], on the times passed to `gone`.
    getppid : callable() -> int
        This process's current parent pid (`os.getppid`; a test passes its own).

    Raises
    ------
    ValueError
        ``parent_pid`` is not a pid (>= 1), or ``period_s`` is not a finite number > 0.
    """

    def __init__(self, parent_pid: int | None, period_s: float = PERIOD_S,
                 getppid: Callable[[], int] = os.getppid) -> None:
        if parent_pid is not None and (isinstance(parent_pid, bool) or parent_pid < 1):
            raise ValueError(f"parent_pid: must be a process id >= 1, got {parent_pid!r}")
        if not (math.isfinite(period_s) and period_s > 0.0):
            raise ValueError(f"period_s: must be a finite number > 0, got {period_s!r}")
        self.parent_pid = parent_pid
        self.period_s = float(period_s)
        self._getppid = getppid
        self._next_s = -math.inf  # the first call looks at once
        self.new_parent_pid: int | None = None  # who adopted this process, once gone

    def gone(self, now_s: float) -> bool:
        """True once the parent has died (it stays True); ``now_s`` is the wall time
        [s, any monotonic clock]. Looks at the parent only when `period_s` has passed
        since the last look (the first call always looks)."""
        if self.new_parent_pid is not None:
            return True
        if self.parent_pid is None or now_s < self._next_s:
            return False
        self._next_s = now_s + self.period_s
        ppid = self._getppid()
        if ppid == self.parent_pid:
            return False
        self.new_parent_pid = ppid
        return True

    @property
    def message(self) -> str:
        """What to log when `gone` said True."""
        return (f"the parent process {self.parent_pid} is gone (now a child of "
                f"{self.new_parent_pid}): stopping")


def add_parent_pid(p: argparse.ArgumentParser) -> None:
    """``--parent-pid PID``: stop as on SIGTERM once process PID is no longer this
    process's parent (default None: no watch)."""
    p.add_argument("--parent-pid", type=count, default=None, metavar="PID",
                   help="stop (as on SIGTERM: files closed, stats written) when process "
                        "PID is no longer this process's parent, i.e. has died; checked "
                        f"every {PERIOD_S:g} s (quadsitl passes its own pid)")


READY = b"ready\n"
"""What a child writes to its ``--ready-fd`` once it serves."""


def add_ready_fd(p: argparse.ArgumentParser) -> None:
    """``--ready-fd FD`` (not in ``--help``: for the process that starts this one): write
    :data:`READY` to file descriptor FD, then close it, once serving (`tell_ready`)."""
    p.add_argument("--ready-fd", type=count, default=None, help=argparse.SUPPRESS)


def tell_ready(fd: int | None) -> None:
    """Tell the parent that this process serves: :data:`READY` to ``fd``, which is then
    closed (nothing when ``fd`` is None; a parent that stopped listening is no error)."""
    if fd is None:
        return
    try:
        os.write(fd, READY)
    except OSError:
        pass  # the parent is gone or closed its end: nobody to tell
    try:
        os.close(fd)
    except OSError:
        pass
