"""A real Dask cluster of processes on 127.0.0.1 for the sweep tests: a ``dask scheduler``
and ``dask worker`` processes, started with the installed distributed's command line on
free ports, each stopped (and only those) when the test is done."""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
from pathlib import Path

from helpers.waiting import tail, wait_until

TESTS = Path(__file__).resolve().parents[1]
START_TIMEOUT_S = 60.0
STOP_TIMEOUT_S = 10.0


def free_tcp_port() -> int:
    """A TCP port of 127.0.0.1 free now."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def dask_command() -> str:
    """The ``dask`` command of the interpreter running the tests."""
    return str(Path(sys.executable).with_name("dask"))


def worker_env() -> dict[str, str]:
    """The environment of the workers: the tests' helpers importable (the stand-in case
    functions live there)."""
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join(filter(None, [str(TESTS), env.get("PYTHONPATH")]))
    return env


class DaskProcesses:
    """A scheduler and its workers, each a process of this test.

    Parameters
    ----------
    folder : Path
        Where their logs go.
    """

    def __init__(self, folder: Path) -> None:
        self.folder = folder
        self.port = free_tcp_port()
        self.address = f"tcp://127.0.0.1:{self.port}"
        self.procs: list[subprocess.Popen] = []
        self.scheduler = self._start("scheduler", ["scheduler", "--host", "127.0.0.1",
                                                   "--port", str(self.port),
                                                   "--no-dashboard"])

    def _start(self, name: str, args: list[str]) -> subprocess.Popen:
        log = (self.folder / f"{name}-{len(self.procs)}.log").open("wb")
        proc = subprocess.Popen([dask_command(), *args], stdout=log, stderr=subprocess.STDOUT,
                                env=worker_env(), cwd=self.folder)
        log.close()
        self.procs.append(proc)
        return proc

    def add_worker(self, *, nanny: bool = True) -> subprocess.Popen:
        """Start one single-threaded worker (``--no-nanny``: its own process is the one a
        kill ends for good)."""
        args = ["worker", self.address, "--nthreads", "1", "--nworkers", "1",
                "--no-dashboard", "--host", "127.0.0.1"]
        return self._start("worker", args + ([] if nanny else ["--no-nanny"]))

    def wait_for_workers(self, n: int) -> None:
        """Until the scheduler knows ``n`` workers (or fail with their logs)."""
        from distributed import Client

        with Client(self.address, timeout=START_TIMEOUT_S, set_as_default=False) as client:
            if not wait_until(lambda: len(client.scheduler_info(n_workers=-1)["workers"])
                              >= n, START_TIMEOUT_S, 0.2):
                raise AssertionError(f"{n} workers did not register:\n" + self.logs())

    def logs(self) -> str:
        return "\n".join(f"--- {p.name}\n{tail(p)}" for p in sorted(self.folder.glob("*.log")))

    def stop(self) -> None:
        """SIGTERM each process started here, SIGKILL what is left after a bounded wait."""
        for proc in reversed(self.procs):
            if proc.poll() is None:
                proc.send_signal(signal.SIGTERM)
        for proc in self.procs:
            try:
                proc.wait(timeout=STOP_TIMEOUT_S)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait(timeout=STOP_TIMEOUT_S)
