"""A stop signal that comes while `quadsitl.stack.Stack.stop` waits for a child (an
impatient user, or SIGTERM during the stop of a finished run) does not leave a child
running: the child that ignores the stop is moved on to the next signal at once, the
other is stopped as usual, and the interrupt is raised again only then."""

from __future__ import annotations

import signal
import subprocess
import sys
import time

import pytest

from quadsitl.runner import Interrupted
from quadsitl.stack import Stack, StackConfig

IGNORES_SIGINT = ("import signal, time; signal.signal(signal.SIGINT, signal.SIG_IGN); "
                  "print('ready', flush=True); time.sleep(60)")
STOPS_ON_SIGINT = "import time; print('ready', flush=True); time.sleep(60)"


def _child(code: str) -> subprocess.Popen[bytes]:
    p = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE,
                         stderr=subprocess.DEVNULL)
    assert p.stdout is not None and p.stdout.readline() == b"ready\n"
    return p


@pytest.mark.skipif(not hasattr(signal, "setitimer"), reason="needs POSIX timers")
def test_a_signal_during_the_stop_escalates_and_is_raised_after_both_are_stopped():
    stack = Stack(StackConfig())
    stack.procs = {"fc": _child(IGNORES_SIGINT), "sim": _child(STOPS_ON_SIGINT)}

    def interrupt(signum, frame):
        raise Interrupted("SIGTERM")

    previous = signal.signal(signal.SIGALRM, interrupt)
    start = time.monotonic()
    try:
        signal.setitimer(signal.ITIMER_REAL, 0.5)  # while it waits for the FC's exit
        with pytest.raises(Interrupted):
            stack.stop(timeout_s=30.0)
        took_s = time.monotonic() - start
        assert stack.procs["fc"].returncode == -signal.SIGTERM  # moved on to SIGTERM
        assert stack.procs["sim"].returncode == -signal.SIGINT  # stopped as usual
        assert took_s < 10.0  # it did not wait out the 30 s SIGINT wait
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0.0)
        signal.signal(signal.SIGALRM, previous)
        for p in stack.procs.values():
            if p.poll() is None:
                p.kill()
                p.wait(timeout=10)
            if p.stdout is not None:
                p.stdout.close()
