"""Fixtures of the tests that run the real processes over loopback.

The real-time stack (the plant and flight-controller processes, `quadsitl.stack.Stack`)
comes up on distinct free 127.0.0.1 ports with both processes' output in one log file;
whatever happens, exactly the processes it started are stopped after (SIGINT, then
SIGTERM, then SIGKILL, each wait bounded) and the end of the log is printed, so a failing
test shows what the processes said.

* ``stack``: a running stack for one test; ``module_stack``: one for a test module. Both
  take an indirect parameter, a dict of `StackConfig` fields (``{"autopilot":
  "generic"}``), and check at the end that both processes are still alive.
* ``make_stack``: a factory of stacks the test starts (``launch()``) and may stop itself,
  to read the exit codes; those still running are stopped after the test
  (``module_make_stack``: after the module).
* ``offline_gcs``: ``quad-gcs`` on a port where no vehicle answers (for usage errors and
  for commands that need no vehicle, such as ``plot``).

A stack's ground station is ``stack.gcs``: ``python -m gcs`` run in a subprocess as a
user runs it, with a bounded timeout (see `QuadGcs`).
"""

from __future__ import annotations

import subprocess
import sys
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import IO, Any

import pytest
from helpers.waiting import TAIL_LINES, tail

from quadsitl.hover_check import distinct_free_ports
from quadsitl.stack import Stack, StackConfig, free_udp_port

ROOT = Path(__file__).resolve().parents[2]
CMD_TIMEOUT_S = 90.0  # one quad-gcs command, retries included
GCS_TIMEOUT_S = "10"  # quad-gcs --timeout: how long it waits for a vehicle or an answer


class QuadGcs:
    """``python -m gcs --url udpin:127.0.0.1:PORT ...`` run as a user runs it.

    Parameters
    ----------
    port : int
        The UDP port the ground station listens on (where the vehicle sends telemetry).
    """

    def __init__(self, port: int) -> None:
        self.port = port

    def argv(self, *args: str, tlog: Path | None = None) -> list[str]:
        """The command line of ``quad-gcs ARGS`` (recording ``tlog`` when given)."""
        cmd = [sys.executable, "-m", "gcs", "--url", f"udpin:127.0.0.1:{self.port}",
               "--timeout", GCS_TIMEOUT_S]
        if tlog is not None:
            cmd += ["--tlog", str(tlog)]
        return cmd + list(args)

    def __call__(self, *args: str, tlog: Path | None = None,
                 timeout_s: float = CMD_TIMEOUT_S) -> subprocess.CompletedProcess:
        """Run ``quad-gcs ARGS`` to its end (at most ``timeout_s``); what it did."""
        proc = subprocess.run(self.argv(*args, tlog=tlog), capture_output=True, text=True,
                              timeout=timeout_s, cwd=ROOT)
        print(f"$ quad-gcs {' '.join(args)}  -> {proc.returncode}\n{proc.stdout}{proc.stderr}")
        return proc

    def ok(self, *args: str, tlog: Path | None = None,
           timeout_s: float = CMD_TIMEOUT_S) -> str:
        """Run ``quad-gcs ARGS``, assert that it succeeded (exit 0); its stdout."""
        proc = self(*args, tlog=tlog, timeout_s=timeout_s)
        assert proc.returncode == 0, (proc.stdout, proc.stderr)
        return proc.stdout

    def arm_when_ready(self, ready_s: float, tlog: Path | None = None,
                       refusals: tuple[str, ...] = ()) -> str:
        """``quad-gcs arm`` once a second until accepted, at most ``ready_s`` [s].

        The flight controller refuses to arm until its estimator has converged (a few
        seconds after its start). With ``refusals``, each refusal must name one of them.
        Asserts that the vehicle armed; the accepting command's stdout.
        """
        end = time.monotonic() + ready_s
        while True:
            proc = self("arm", tlog=tlog)
            if proc.returncode == 0 or time.monotonic() > end:
                break
            assert not refusals or any(r in proc.stderr for r in refusals), proc.stderr
            time.sleep(1.0)
        assert proc.returncode == 0, proc.stderr
        return proc.stdout


class LiveStack(Stack):
    """A `Stack` whose two processes write to one log file, with a ground station.

    Parameters
    ----------
    cfg : StackConfig
        Ports and options.
    log_path : Path
        Where both processes' stdout and stderr go.
    """

    def __init__(self, cfg: StackConfig, log_path: Path) -> None:
        super().__init__(cfg)
        self.log_path = log_path
        self.gcs = QuadGcs(cfg.gcs_port)
        self._log: IO[str] | None = None

    def launch(self) -> LiveStack:
        """Start the plant and the flight controller, their output to the log."""
        self._log = open(self.log_path, "w")  # noqa: SIM115 - closed in close()
        self.start(stdout=self._log, stderr=subprocess.STDOUT)
        return self

    def log_tail(self, n: int = TAIL_LINES) -> str:
        """The last ``n`` lines the two processes wrote."""
        return tail(self.log_path, n)

    def close(self) -> dict[str, int]:
        """Stop whichever of the two processes still runs (bounded waits), close the
        log and print its end; the exit codes."""
        codes = self.stop()
        if self._log is not None:
            self._log.close()
            self._log = None
            print(f"stack exit codes {codes}; log:\n{self.log_tail()}")
        return codes


def stack_config(**fields: Any) -> StackConfig:
    """A real-time `StackConfig` on five distinct free ports; ``fields`` override."""
    sim, gcs_bind, gcs, api_bind, api = distinct_free_ports(5)
    ports = {"sim_port": sim, "gcs_bind_port": gcs_bind, "gcs_port": gcs,
             "api_bind_port": api_bind, "api_port": api}
    return StackConfig(**{"realtime": True, **ports, **fields})


def _running(request: pytest.FixtureRequest, log_dir: Path) -> Iterator[LiveStack]:
    """Launch a stack configured by the indirect parameter; check and stop it after."""
    fields = getattr(request, "param", {})
    if not isinstance(fields, dict):
        raise TypeError(f"a stack's indirect parameter is a dict of StackConfig fields, "
                        f"got {fields!r}")
    stack = LiveStack(stack_config(**fields), log_dir / "stack.log")
    try:
        stack.launch()
        yield stack
        assert stack.alive() == {"sim": True, "fc": True}, stack.log_tail()
    finally:
        stack.close()


@pytest.fixture
def stack(request: pytest.FixtureRequest, tmp_path: Path) -> Iterator[LiveStack]:
    """A fresh real-time stack for one test; both processes must survive it."""
    yield from _running(request, tmp_path)


@pytest.fixture(scope="module")
def module_stack(request: pytest.FixtureRequest,
                 tmp_path_factory: pytest.TempPathFactory) -> Iterator[LiveStack]:
    """One real-time stack for the tests of a module; both processes must survive them."""
    yield from _running(request, tmp_path_factory.mktemp("stack"))


def _factory(folder: Path) -> Iterator[Callable[..., LiveStack]]:
    """A factory of stacks (not started) on free ports, their logs in ``folder``; every
    one made is stopped after."""
    made: list[LiveStack] = []

    def make(**fields: Any) -> LiveStack:
        stack = LiveStack(stack_config(**fields), folder / f"stack{len(made)}.log")
        made.append(stack)
        return stack

    try:
        yield make
    finally:
        for stack in made:
            stack.close()


@pytest.fixture
def make_stack(tmp_path: Path) -> Iterator[Callable[..., LiveStack]]:
    """``make_stack(**fields)``: a stack (not started) on free ports, its log in the
    test's folder; every one made is stopped after the test."""
    yield from _factory(tmp_path)


@pytest.fixture(scope="module")
def module_make_stack(tmp_path_factory: pytest.TempPathFactory
                      ) -> Iterator[Callable[..., LiveStack]]:
    """``make_stack`` for a module's fixtures (a flight flown once for several tests);
    every stack made is stopped after the module."""
    yield from _factory(tmp_path_factory.mktemp("stacks"))


@pytest.fixture
def offline_gcs() -> QuadGcs:
    """``quad-gcs`` listening on a free port: no vehicle answers there."""
    return QuadGcs(free_udp_port())
