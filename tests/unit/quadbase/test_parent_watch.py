"""The ``--parent-pid`` watch (`quadbase.parent_watch`): a process started with it stops
once its parent is gone, looking at most once a period, and a parent that was gone
before the first look is seen at once (no start-up race)."""

from __future__ import annotations

import argparse
import subprocess
import sys
import time
from pathlib import Path

import pytest

from quadbase.parent_watch import ParentWatch, add_parent_pid
from quadsitl.stack import free_udp_port

ROOT = Path(__file__).resolve().parents[3]
NOT_OUR_CHILDS_PARENT = 2**22 + 12345
"""Above the largest pid Linux allows (2**22): the child's parent (this process) never
has it, as if the child's parent had died before the child looked."""


class Parent:
    """This process's parent as the watch sees it: ``pid``, changed by the test; counts
    the looks."""

    def __init__(self, pid: int) -> None:
        self.pid = pid
        self.looks = 0

    def __call__(self) -> int:
        self.looks += 1
        return self.pid


def test_a_living_parent_is_not_gone():
    parent = Parent(4242)
    watch = ParentWatch(4242, period_s=0.2, getppid=parent)
    assert not any(watch.gone(t) for t in (0.0, 0.2, 0.4, 10.0))
    assert watch.new_parent_pid is None


def test_a_dead_parent_is_seen_within_one_period_and_stays_gone():
    parent = Parent(4242)
    watch = ParentWatch(4242, period_s=0.2, getppid=parent)
    assert not watch.gone(0.0)
    parent.pid = 1  # the parent died: init adopted this process
    assert not watch.gone(0.1)  # not looked yet: less than a period since the last look
    assert watch.gone(0.2)
    assert watch.new_parent_pid == 1 and "4242" in watch.message and "1" in watch.message
    parent.pid = 4242  # (cannot happen) gone is for good: no more looks
    looks = parent.looks
    assert watch.gone(0.3) and watch.gone(5.0) and parent.looks == looks


def test_a_parent_gone_before_the_first_look_is_seen_at_the_first_look():
    watch = ParentWatch(4242, getppid=Parent(777))  # a sub-reaper adopted it already
    assert watch.gone(123.0) and watch.new_parent_pid == 777


def test_it_looks_at_most_once_a_period():
    parent = Parent(4242)
    watch = ParentWatch(4242, period_s=0.5, getppid=parent)
    for k in range(1000):  # 10 s of a 100 Hz loop
        watch.gone(k * 0.01)
    assert parent.looks == 20


def test_without_a_parent_pid_it_never_looks():
    parent = Parent(1)
    watch = ParentWatch(None, getppid=parent)
    assert not watch.gone(0.0) and not watch.gone(100.0) and parent.looks == 0


@pytest.mark.parametrize("kwargs, match", [
    ({"parent_pid": 0}, "parent_pid: must be a process id >= 1"),
    ({"parent_pid": -5}, "parent_pid"), ({"parent_pid": True}, "parent_pid"),
    ({"parent_pid": 10, "period_s": 0.0}, "period_s: must be a finite number > 0"),
    ({"parent_pid": 10, "period_s": float("nan")}, "period_s"),
])
def test_bad_arguments_are_refused(kwargs, match):
    with pytest.raises(ValueError, match=match):
        ParentWatch(**kwargs)


@pytest.mark.parametrize("value", ["0", "-1", "abc", "1.5"])
def test_the_option_refuses_what_is_not_a_pid(value, capsys):
    p = argparse.ArgumentParser(prog="quad-x")
    add_parent_pid(p)
    assert p.parse_args([]).parent_pid is None
    assert p.parse_args(["--parent-pid", "4242"]).parent_pid == 4242
    with pytest.raises(SystemExit):
        p.parse_args(["--parent-pid", value])
    assert "argument --parent-pid: must be an integer >= 1" in capsys.readouterr().err


def _run(*argv: str) -> tuple[subprocess.CompletedProcess, float]:
    start = time.monotonic()
    proc = subprocess.run([sys.executable, *argv, "--parent-pid", str(NOT_OUR_CHILDS_PARENT)],
                          capture_output=True, text=True, timeout=30, cwd=ROOT)
    return proc, time.monotonic() - start


def test_the_plant_stops_at_once_when_its_parent_is_gone_at_start():
    proc, took_s = _run("-m", "simulator", "--port", str(free_udp_port()), "--realtime")
    assert proc.returncode == 0, proc.stderr
    assert f"the parent process {NOT_OUR_CHILDS_PARENT} is gone" in proc.stderr
    assert "quad-sim: INFO: stopped:" in proc.stderr  # a clean stop: its summary came out
    assert took_s < 30


def test_the_flight_controller_stops_at_once_when_its_parent_is_gone_at_start(tmp_path):
    stats = tmp_path / "fc_stats.json"
    proc, took_s = _run("-m", "firmware_py", "--sim", f"127.0.0.1:{free_udp_port()}",
                        "--gcs-bind", "127.0.0.1:0", "--api-bind", "127.0.0.1:0",
                        "--gcs", f"127.0.0.1:{free_udp_port()}",
                        "--api", f"127.0.0.1:{free_udp_port()}", "--stats", str(stats))
    assert proc.returncode == 0, proc.stderr
    assert f"the parent process {NOT_OUR_CHILDS_PARENT} is gone" in proc.stderr
    assert stats.is_file()  # stopped as on SIGTERM: its stats were written
    assert took_s < 30
