"""Bounded waits and log tails for the tests that run processes."""

from __future__ import annotations

import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

TAIL_LINES = 40


def tail(path: Path, n: int = TAIL_LINES) -> str:
    """The last ``n`` lines of a log file ("(no log)" if it cannot be read)."""
    try:
        return "\n".join(path.read_text(errors="replace").splitlines()[-n:])
    except OSError:
        return "(no log)"


def wait_until(predicate: Callable[[], Any], timeout_s: float, period_s: float = 0.05) -> Any:
    """The first truthy ``predicate()`` within ``timeout_s`` [s], else None."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        value = predicate()
        if value:
            return value
        time.sleep(period_s)
    return None
