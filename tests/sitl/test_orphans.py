"""No orphans: the plant and flight-controller processes stop with ``quadsitl``.

Real processes on free 127.0.0.1 ports, as a user runs them:

* ``quadsitl up`` killed (SIGKILL: nothing of it runs any more): both children notice
  that their parent is gone (``--parent-pid``, `quadbase.parent_watch`), stop cleanly
  (they say why; the plant writes its summary) within a bounded time, and the ports they
  held can be bound again;
* ``quadsitl up`` stopped by SIGINT or SIGTERM: it stops both children (bounded waits)
  and exits 0 once their last log lines are out, naming the signal;
* ``quadsitl fly`` through the lockstep stack killed in flight: its children stop too,
  the flight controller writing its stats as on SIGTERM;
* ``quadsitl demo`` stopped by SIGTERM after its first flight: exit 130, the finished
  flight's folder complete, no later flight started, no process of its stacks left.

Exactly the processes a test starts are stopped after it, by pid, whatever happens: the
``quadsitl`` command, and each child it started that still runs (recognised by its pid
and start time, so a reused pid is never signalled).
"""

from __future__ import annotations

import json
import os
import re
import signal
import socket
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import pytest

from quadsitl.hover_check import distinct_free_ports

pytestmark = [pytest.mark.slow, pytest.mark.skipif(
    not Path("/proc/self/stat").is_file(), reason="finds and checks processes in /proc")]

ROOT = Path(__file__).resolve().parents[2]
START_TIMEOUT_S = 60.0  # until both children run and talk (a loaded two-core machine)
GONE_TIMEOUT_S = 10.0  # from quadsitl's death to both children's: the FC looks every
# cycle, the plant at least once a second (PERIOD_S 0.2 s between looks), then they stop
STOP_TIMEOUT_S = 30.0  # a stopped `quadsitl up`: the children's bounded waits and more
PIDS = re.compile(r"processes: plant pid (\d+), flight controller pid (\d+)")


def _stat(pid: int) -> list[str] | None:
    """The fields of /proc/PID/stat after the command name (state, ppid, ..., start
    time at index 19), None if there is no such process."""
    try:
        return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    except OSError:
        return None


Child = tuple[int, str]
"""A process as (pid, its start time in clock ticks since boot): a pid reused by a
later process is not the same child."""


def _child(pid: int) -> Child:
    fields = _stat(pid)
    assert fields is not None, f"process {pid} is not running"
    return pid, fields[19]


def _running(child: Child) -> bool:
    """Whether ``child`` has not exited (a zombie has: it released everything)."""
    fields = _stat(child[0])
    return fields is not None and fields[19] == child[1] and fields[0] != "Z"


def _wait_gone(children: dict[str, Child], timeout_s: float) -> dict[str, Child]:
    """Wait until none of ``children`` runs; the ones still running after ``timeout_s``."""
    end = time.monotonic() + timeout_s
    while True:
        left = {name: c for name, c in children.items() if _running(c)}
        if not left or time.monotonic() > end:
            return left
        time.sleep(0.05)


def _bindable(port: int) -> bool:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        try:
            s.bind(("127.0.0.1", port))
        except OSError:
            return False
    return True


class Launched:
    """A ``quadsitl`` command run in the background, its output and its children's in
    one file; `cleanup` kills what is left of it and of the children found."""

    def __init__(self, argv: list[str], log_path: Path) -> None:
        self.log_path = log_path
        self._log = log_path.open("wb")
        self.proc = subprocess.Popen([sys.executable, "-m", "quadsitl", *argv], cwd=ROOT,
                                     stdout=self._log, stderr=subprocess.STDOUT,
                                     start_new_session=True)
        self.children: dict[str, Child] = {}

    @property
    def log(self) -> str:
        return self.log_path.read_text(errors="replace")

    def wait_for(self, needle: str, timeout_s: float = START_TIMEOUT_S) -> None:
        """Until ``needle`` is in the output (fails if the command exits first)."""
        end = time.monotonic() + timeout_s
        while needle not in self.log:
            assert self.proc.poll() is None, f"exited {self.proc.returncode}:\n{self.log}"
            assert time.monotonic() < end, f"no {needle!r} within {timeout_s:g} s:\n{self.log}"
            time.sleep(0.05)

    def find_children(self, timeout_s: float = START_TIMEOUT_S) -> dict[str, Child]:
        """The plant ("sim") and flight controller ("fc") it started, found in /proc by
        their parent's pid."""
        end = time.monotonic() + timeout_s
        while set(self.children) != {"sim", "fc"}:
            assert self.proc.poll() is None, f"exited {self.proc.returncode}:\n{self.log}"
            assert time.monotonic() < end, f"no children within {timeout_s:g} s"
            for entry in Path("/proc").iterdir():
                fields = _stat(int(entry.name)) if entry.name.isdigit() else None
                if fields is None or fields[1] != str(self.proc.pid):
                    continue
                try:
                    argv = (entry / "cmdline").read_bytes().split(b"\0")
                except OSError:
                    continue
                for name, module in (("sim", b"simulator"), ("fc", b"firmware_py")):
                    if module in argv:
                        self.children[name] = (int(entry.name), fields[19])
            time.sleep(0.05)
        return dict(self.children)

    def cleanup(self) -> None:
        if self.proc.poll() is None:
            self.proc.kill()
            self.proc.wait(timeout=10)
        for child in self.children.values():
            if _running(child):
                os.kill(child[0], signal.SIGKILL)
        self._log.close()
        print(f"$ quadsitl {' '.join(self.proc.args[3:])} -> {self.proc.returncode}\n"
              f"{self.log[-4000:]}")


class Up(Launched):
    """``quadsitl up`` on five distinct free ports."""

    def __init__(self, log_path: Path) -> None:
        self.ports = dict(zip(("sim", "gcs_bind", "gcs", "api_bind", "api"),
                              distinct_free_ports(5)))
        p = self.ports
        super().__init__(["up", "--sim-port", str(p["sim"]), "--gcs-bind-port",
                          str(p["gcs_bind"]), "--gcs-port", str(p["gcs"]),
                          "--api-bind-port", str(p["api_bind"]), "--api-port", str(p["api"])],
                         log_path)

    def wait_up(self) -> dict[str, Child]:
        """Until both children run and the plant talks to the flight controller; the
        children, by the pids ``quadsitl up`` prints."""
        self.wait_for("Ctrl-C (or SIGTERM) stops both")
        match = PIDS.search(self.log)
        assert match, self.log
        self.children = {"sim": _child(int(match[1])), "fc": _child(int(match[2]))}
        self.wait_for("quad-fc: simulator heard from")
        return dict(self.children)

    def bound_ports(self) -> dict[str, int]:
        """The ports the children bind (the others are where telemetry goes)."""
        return {k: self.ports[k] for k in ("sim", "gcs_bind", "api_bind")}


@pytest.fixture
def up(tmp_path: Path) -> Iterator[Up]:
    cmd = Up(tmp_path / "up.log")
    try:
        yield cmd
    finally:
        cmd.cleanup()


def test_killed_quadsitl_up_leaves_no_process_and_frees_the_ports(up):
    children = up.wait_up()
    assert not any(_bindable(p) for p in up.bound_ports().values())  # held while up
    up.proc.kill()
    assert up.proc.wait(timeout=10) == -signal.SIGKILL
    start = time.monotonic()
    left = _wait_gone(children, GONE_TIMEOUT_S)
    took_s = time.monotonic() - start
    assert not left, f"still running {took_s:.1f} s after quadsitl was killed: {left}"
    print(f"both children gone {took_s:.2f} s after quadsitl's SIGKILL")
    assert {name: _bindable(p) for name, p in up.bound_ports().items()} == {
        name: True for name in up.bound_ports()}
    log = up.log
    for prog in ("quad-sim", "quad-fc"):  # each said why it stopped
        assert re.search(rf"{prog}: .*the parent process {up.proc.pid} is gone", log), log
    assert "quad-sim: INFO: stopped:" in log  # a clean stop: the plant's summary


@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
def test_a_stop_signal_stops_both_children_and_exits_0(up, signum):
    children = up.wait_up()
    up.proc.send_signal(signum)
    assert up.proc.wait(timeout=STOP_TIMEOUT_S) == 0, up.log
    assert not _wait_gone(children, 0.0)  # stopped before quadsitl exited
    log = up.log
    name = signal.Signals(signum).name
    assert f"quadsitl: stopped ({name}; exit codes: plant 0, flight controller 0)" in log
    assert log.index("quad-sim: INFO: stopped:") < log.index("quadsitl: stopped")
    assert "is gone" not in log  # stopped by quadsitl, not by their parent watch
    assert all(_bindable(p) for p in up.bound_ports().values())


SLOW_HOVER = """
name = "slow-hover"
description = "A 10 minute hover at 3 m: still flying when quadsitl is killed"
duration_s = 600.0
start = "hover"
initial_altitude_m = 3.0
input = "setpoint"

[channels.altitude]
points = [[0.0, 3.0]]

[[events]]
t_s = 0.0
action = "arm"
"""


def test_killed_quadsitl_fly_leaves_no_process(tmp_path):
    scenario = tmp_path / "slow-hover.toml"
    scenario.write_text(SLOW_HOVER)
    out = tmp_path / "run"
    fly = Launched(["fly", str(scenario), "--out", str(out)], tmp_path / "fly.log")
    try:
        children = fly.find_children()
        end = time.monotonic() + START_TIMEOUT_S
        while not (out / "stack" / "fc_log.csv").is_file():  # it flies the scenario
            assert time.monotonic() < end and fly.proc.poll() is None, fly.log
            time.sleep(0.05)
        fly.proc.kill()
        fly.proc.wait(timeout=10)
        left = _wait_gone(children, GONE_TIMEOUT_S)
        assert not left, f"still running {GONE_TIMEOUT_S:g} s after quadsitl was killed"
        assert (out / "stack" / "fc_stats.json").is_file()  # the FC stopped as on SIGTERM
        assert "the parent process" in (out / "stack" / "stack.log").read_text()
    finally:
        fly.cleanup()


def _processes_naming(path: Path) -> list[int]:
    """Running processes whose command line names ``path`` (the FC's --log-csv does)."""
    found = []
    for entry in Path("/proc").iterdir():
        fields = _stat(int(entry.name)) if entry.name.isdigit() else None
        try:
            if fields and fields[0] != "Z" and str(path).encode() in (
                    entry / "cmdline").read_bytes():
                found.append(int(entry.name))
        except OSError:
            continue
    return found


def test_a_stopped_demo_keeps_its_finished_flights_and_exits_130(tmp_path):
    out = tmp_path / "demo"
    demo = Launched(["demo", "--out", str(out)], tmp_path / "demo.log")
    try:
        demo.wait_for(f"-> {out / 'demo-mission-default'}")  # the first flight is done
        demo.proc.send_signal(signal.SIGTERM)
        assert demo.proc.wait(timeout=STOP_TIMEOUT_S) == 130, demo.log
        log = demo.log
        assert "quadsitl: interrupted (SIGTERM)" in log
        assert json.loads((out / "demo-mission-default" / "metrics.json").read_text())[
            "complete"] is True
        assert not (out / "report-trajectory-default").exists()  # the last never started
        assert _processes_naming(out) == []  # its stack went with it
    finally:
        demo.cleanup()
        for pid in _processes_naming(out):  # only a failed test leaves any
            os.kill(pid, signal.SIGKILL)
