"""MAVProxy driven as a user drives it: ``mavproxy.py`` in console mode on a pipe."""

from __future__ import annotations

import contextlib
import os
import re
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

ARM_TIMEOUT_S = 20.0  # the FC refuses to arm until its estimator converged (~6-8 s)
MAVPROXY_MODULES = "param,mode,arm,cmdlong"  # console mode, no GUI, no logs


class MavProxy:
    """``mavproxy.py`` in console mode on a pipe, in its own process group; with
    ``tlog``, recording its telemetry log there (else it saves no state at all)."""

    def __init__(self, gcs_port: int, workdir: Path, modules: str = MAVPROXY_MODULES,
                 tlog: Path | None = None) -> None:
        state = ["--no-state"] if tlog is None else [f"--logfile={tlog}"]
        cmd = [sys.executable, "-m", "MAVProxy.mavproxy",
               f"--master=udpin:127.0.0.1:{gcs_port}", *state,
               f"--default-modules={modules}", "--cmd=set param_ftp 0"]
        env = dict(os.environ, PYTHONUNBUFFERED="1")
        self.log_path = workdir / "mavproxy.log"
        self.proc = subprocess.Popen(cmd, cwd=workdir, env=env, stdin=subprocess.PIPE,
                                     stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                                     start_new_session=True)
        self._text = ""
        self._lock = threading.Lock()
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()

    def _read(self) -> None:
        with open(self.log_path, "wb") as log:
            fd = self.proc.stdout.fileno()
            while True:
                chunk = os.read(fd, 4096)  # prompts end without a newline: read raw
                if not chunk:
                    return
                log.write(chunk)
                log.flush()
                with self._lock:
                    self._text += chunk.decode(errors="replace")

    @property
    def mark(self) -> int:
        """Offset of the output so far: `expect` from here sees only what comes later."""
        with self._lock:
            return len(self._text)

    def output(self, start: int = 0) -> str:
        """What MAVProxy printed after the offset ``start``."""
        with self._lock:
            return self._text[start:]

    def send(self, line: str) -> int:
        """Type one command; the output offset before it."""
        mark = self.mark
        self.proc.stdin.write(line.encode() + b"\n")
        self.proc.stdin.flush()
        return mark

    def expect(self, pattern: str, timeout_s: float, start: int = 0) -> re.Match:
        """The first match of ``pattern`` in the output after ``start``, waiting for it."""
        rx = re.compile(pattern)
        deadline = time.monotonic() + timeout_s
        while True:
            with self._lock:
                m = rx.search(self._text, start)
            if m is not None:
                return m
            if time.monotonic() > deadline or self.proc.poll() is not None:
                raise AssertionError(f"MAVProxy did not print {pattern!r} within {timeout_s} s; "
                                     f"its output:\n{self._text[start:][-3000:]}")
            time.sleep(0.05)

    def command(self, line: str, pattern: str, timeout_s: float = 5.0) -> re.Match:
        return self.expect(pattern, timeout_s, self.send(line))

    def arm(self) -> float:
        """``arm throttle`` until accepted (refused while the estimator converges); the
        seconds it took."""
        t0 = time.monotonic()
        refusals = []
        while time.monotonic() - t0 < ARM_TIMEOUT_S:
            start = self.send("arm throttle")
            result = self.expect(r"COMPONENT_ARM_DISARM: (\w+)", 5.0, start).group(1)
            if result == "ACCEPTED":
                self.expect(r"(?<!DIS)ARMED", 5.0, start)
                return time.monotonic() - t0
            refusals.append(result)
            time.sleep(1.0)
        raise AssertionError(f"not armed within {ARM_TIMEOUT_S} s; acks {refusals}")

    def tail(self, n: int = 60) -> str:
        """The last ``n`` lines MAVProxy printed."""
        with self._lock:
            return "\n".join(self._text.splitlines()[-n:])

    def close(self) -> int | None:
        """``exit``, then SIGTERM and SIGKILL to its process group (ours only)."""
        with contextlib.suppress(OSError):
            self.send("exit")
            self.proc.stdin.close()
        for sig, wait_s in ((None, 5.0), (signal.SIGTERM, 3.0), (signal.SIGKILL, 3.0)):
            if sig is not None and self.proc.poll() is None:
                with contextlib.suppress(ProcessLookupError):
                    os.killpg(self.proc.pid, sig)
            try:
                self.proc.wait(timeout=wait_s)
                break
            except subprocess.TimeoutExpired:
                continue
        self._reader.join(timeout=2.0)
        return self.proc.returncode
