"""``quadsitl up`` stopped at any moment of its start or shutdown, and started a second
time on ports that are taken: one line says what happened, never a traceback, and
no process is left behind.

Each ``quadsitl up`` runs on free ports as a user runs it; a watcher thread records the
children it starts (from ``/proc``), so that the test can stop exactly those, and check
that they are gone when ``up`` returns.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path

import pytest
from helpers.up_process import EXIT_S, START_S, Up, alive

from quadsitl.hover_check import distinct_free_ports
from quadsitl.stack import StackConfig

ROOT = Path(__file__).resolve().parents[2]

pytestmark = [pytest.mark.slow,
              pytest.mark.skipif(not Path("/proc/self/status").exists(),
                                 reason="watches the processes through /proc (Linux)")]



def stack_config() -> StackConfig:
    """The ports of a stack: five distinct free ones."""
    sim, gcs_bind, gcs, api_bind, api = distinct_free_ports(5)
    return StackConfig(sim_port=sim, gcs_bind_port=gcs_bind, gcs_port=gcs,
                       api_bind_port=api_bind, api_port=api)


def _ports(cfg: StackConfig) -> list[str]:
    return ["--sim-port", str(cfg.sim_port), "--gcs-port", str(cfg.gcs_port),
            "--gcs-bind-port", str(cfg.gcs_bind_port), "--api-port", str(cfg.api_port),
            "--api-bind-port", str(cfg.api_bind_port)]


def _after(delay_s: float) -> Callable[[Up], None]:
    def wait(up: Up) -> None:
        up.wait_for(up.handles_sigterm)
        time.sleep(delay_s)
    return wait


MOMENTS: dict[str, Callable[[Up], None]] = {
    "immediately": lambda up: None,
    "as soon as up handles signals": _after(0.0),
    "0.2 s later": _after(0.2),
    "0.5 s later": _after(0.5),
    "while the plant starts": lambda up: up.wait_for(lambda: len(up.children) >= 1),
    "while the flight controller starts": lambda up: up.wait_for(lambda: len(up.children) >= 2),
    "after the banner": lambda up: up.wait_for(up.banner),
}


@pytest.mark.parametrize("moment", list(MOMENTS))
def test_sigint_at_any_moment_of_the_start_is_one_line_and_a_clean_exit(moment):
    up = Up(_ports(stack_config()))
    try:
        MOMENTS[moment](up)
        up.proc.send_signal(signal.SIGINT)
        rc = up.finish()
        out = up.output
        assert "Traceback" not in out, out
        if up.banner():  # the stack was up: the normal end of up
            assert rc == 0, out
            said = [line for line in out.splitlines() if line.startswith("quadsitl: ")]
            assert said[1:] == [next(s for s in said if s.startswith("quadsitl: stopped "))]
        elif rc == -signal.SIGINT:  # before Python took SIGINT over: the kernel ended it
            assert moment == "immediately" and out == ""
        else:
            assert rc == 130, out
            assert out.splitlines()[-1].startswith("quadsitl: interrupted (SIGINT)"), out
            assert [line for line in out.splitlines() if line.startswith("quadsitl: ")] == [
                out.splitlines()[-1]]
        assert not [pid for pid in up.children if alive(pid)], "a child outlived up"
    finally:
        up.kill_all()


def test_a_second_sigint_during_the_shutdown_changes_nothing():
    up = Up(_ports(stack_config()))
    try:
        up.wait_for(up.banner)
        up.proc.send_signal(signal.SIGINT)
        time.sleep(0.1)  # the flight controller is being stopped
        up.proc.send_signal(signal.SIGINT)
        up.proc.send_signal(signal.SIGTERM)
        assert up.finish() == 0, up.output
        assert "Traceback" not in up.output
        assert "quadsitl: stopped (SIGINT; exit codes: plant 0, flight controller 0)" in (
            up.output), up.output
    finally:
        up.kill_all()


def _second_up(ports: list[str]) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "quadsitl", "up", *ports], cwd=ROOT,
                          env=dict(os.environ, PYTHONPATH=str(ROOT)), capture_output=True,
                          text=True, timeout=START_S)


def test_a_second_up_on_the_same_ports_says_so_in_one_line_and_leaves_the_first_alone():
    cfg = stack_config()
    first = Up(_ports(cfg))
    try:
        first.wait_for(first.banner)
        second = _second_up(_ports(cfg))
        assert second.returncode == 1
        assert second.stdout == ""  # no banner
        assert second.stderr.splitlines() == [
            f"quad-sim: error: UDP port {cfg.sim_port} on 127.0.0.1 is in use "
            "(another stack running?)"]
        # the plant's port free, the flight controller's taken: the FC says which
        other = stack_config()
        second = _second_up(_ports(cfg) + ["--sim-port", str(other.sim_port)])
        assert second.returncode == 1
        assert "Traceback" not in second.stdout + second.stderr
        assert "stack up" not in second.stdout + second.stderr
        assert (f"quad-fc: error: GCS link: UDP port {cfg.gcs_bind_port} on 127.0.0.1 is "
                "in use (another stack running?)") in second.stderr.splitlines()
        assert first.proc.poll() is None and len(first.children) == 2
        assert all(alive(pid) for pid in first.children)
        first.proc.send_signal(signal.SIGINT)
        assert first.finish() == 0, first.output
        assert "Traceback" not in first.output
    finally:
        first.kill_all()


@pytest.mark.parametrize("delay_s", [0.5, 1.0])
@pytest.mark.parametrize("prog", ["simulator", "firmware_py"])
def test_quad_sim_and_quad_fc_alone_take_a_sigint_while_starting_without_a_traceback(
        prog, delay_s):
    cfg = stack_config()
    args = {"simulator": ["--port", str(cfg.sim_port)],
            "firmware_py": ["--sim", f"127.0.0.1:{cfg.sim_port}", "--gcs-bind",
                            f"127.0.0.1:{cfg.gcs_bind_port}", "--no-api"]}[prog]
    proc = subprocess.Popen([sys.executable, "-m", prog, *args], cwd=ROOT,
                            env=dict(os.environ, PYTHONPATH=str(ROOT)),
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        time.sleep(delay_s)
        proc.send_signal(signal.SIGINT)
        out, err = proc.communicate(timeout=EXIT_S)
        assert "Traceback" not in out + err, err
        name = {"simulator": "quad-sim", "firmware_py": "quad-fc"}[prog]
        if err.endswith(f"{name}: interrupted (SIGINT) while starting\n"):
            # 130; or the kernel's SIGINT status, which CPython uses instead when the
            # interrupt went through an extension module's import (numpy's) before it
            # was caught: either is what a shell shows as 130
            assert proc.returncode in (130, -signal.SIGINT), (proc.returncode, err)
        else:  # it was serving: the normal stop
            assert proc.returncode == 0, (proc.returncode, err)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait(timeout=10)
