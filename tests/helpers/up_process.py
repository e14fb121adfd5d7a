"""``python -m quadsitl up ...`` run as a user runs it, with the children it starts
recorded from ``/proc`` so that a test can stop exactly those (Linux)."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Callable
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
START_S = 90.0  # [s, wall] bound on a stack's start on a loaded machine
EXIT_S = 30.0  # [s, wall] bound on up's exit once signalled (two bounded child stops)


def alive(pid: int) -> bool:
    """Whether process ``pid`` exists and is not a zombie."""
    try:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    except OSError:
        return False
    return fields[0] != "Z"


class Up:
    """One ``python -m quadsitl up`` with its output and the children it started."""

    def __init__(self, ports: list[str]) -> None:
        env = dict(os.environ, PYTHONPATH=str(ROOT))
        self.proc = subprocess.Popen([sys.executable, "-m", "quadsitl", "up", *ports],
                                     stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                                     text=True, cwd=ROOT, env=env)
        self.lines: list[str] = []
        self.children: set[int] = set()
        self._threads = [threading.Thread(target=self._read, daemon=True),
                         threading.Thread(target=self._watch, daemon=True)]
        for t in self._threads:
            t.start()

    def _read(self) -> None:
        assert self.proc.stdout is not None
        for line in self.proc.stdout:
            self.lines.append(line)

    def _watch(self) -> None:
        pid = self.proc.pid
        while self.proc.poll() is None:
            try:
                found = Path(f"/proc/{pid}/task/{pid}/children").read_text().split()
            except OSError:
                break
            self.children.update(int(c) for c in found)
            time.sleep(0.005)

    @property
    def output(self) -> str:
        return "".join(self.lines)

    def wait_for(self, what: Callable[[], bool], timeout_s: float = START_S) -> None:
        end = time.monotonic() + timeout_s
        while not what():
            assert self.proc.poll() is None, f"up exited early:\n{self.output}"
            assert time.monotonic() < end, f"timed out; output so far:\n{self.output}"
            time.sleep(0.005)

    def handles_sigterm(self) -> bool:
        """Whether ``up`` catches SIGTERM yet (Python does not by default: its own
        code is running and its handlers are in place)."""
        try:
            status = Path(f"/proc/{self.proc.pid}/status").read_text()
        except OSError:
            return False
        caught = next(line for line in status.splitlines() if line.startswith("SigCgt:"))
        return bool(int(caught.split()[1], 16) >> (signal.SIGTERM - 1) & 1)

    def banner(self) -> bool:
        return "quadsitl: stack up" in self.output

    def finish(self, timeout_s: float = EXIT_S) -> int:
        """Wait for ``up`` to exit and its output to be read; its exit status."""
        rc = self.proc.wait(timeout=timeout_s)
        for t in self._threads:
            t.join(timeout=5.0)
        return rc

    def kill_all(self) -> None:
        """SIGKILL ``up`` and the children it started, whichever still run."""
        if self.proc.poll() is None:
            self.proc.kill()
            self.proc.wait(timeout=10)
        for pid in self.children:
            cmdline = Path(f"/proc/{pid}/cmdline")
            try:
                mine = f"--parent-pid\0{self.proc.pid}\0".encode() in cmdline.read_bytes()
            except OSError:
                continue
            if mine:
                os.kill(pid, signal.SIGKILL)
        if self.proc.stdout is not None:
            self.proc.stdout.close()
