"""How ``quadsitl``'s commands stop on SIGINT and SIGTERM (shared by the command modules,
which ``quadsitl.cli`` imports: they cannot import it back)."""

from __future__ import annotations

import contextlib
import signal
from collections.abc import Iterator
from typing import Any

__all__ = ["stop_signals"]


@contextlib.contextmanager
def stop_signals() -> Iterator[None]:
    """SIGINT and SIGTERM raise :class:`quadsitl.runner.Interrupted` (a KeyboardInterrupt
    naming the signal) the first time; later ones are ignored, so that stopping the
    stack and writing the partial run folder, which take a few seconds at most, are not
    cut short. The previous handlers come back afterwards."""
    from .runner import Interrupted

    seen: list[int] = []

    def on_signal(signum: int, frame: Any) -> None:
        if not seen:
            seen.append(signum)
            raise Interrupted(signal.Signals(signum).name)

    try:
        previous = {s: signal.signal(s, on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
    except ValueError:  # not the main thread: leave the signals alone
        yield
        return
    try:
        yield
    finally:
        for s, handler in previous.items():
            signal.signal(s, handler)
