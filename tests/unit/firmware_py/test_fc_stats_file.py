"""``quad-fc --stats``: rewritten whole once a second while it runs, so a flight
controller killed without warning still leaves readable counters; the last write at a
clean stop is marked final."""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import time
from pathlib import Path

from quadsitl.hover_check import distinct_free_ports

ROOT = Path(__file__).resolve().parents[3]


def _start_fc(stats: Path) -> subprocess.Popen:
    sim, gcs, api = distinct_free_ports(3)
    return subprocess.Popen(
        [sys.executable, "-m", "firmware_py", "--sim", f"127.0.0.1:{sim}",
         "--gcs-bind", "127.0.0.1:0", "--api-bind", "127.0.0.1:0",
         "--gcs", f"127.0.0.1:{gcs}", "--api", f"127.0.0.1:{api}", "--stats", str(stats)],
        cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)


def _wait_for(stats: Path, timeout_s: float = 15.0) -> dict:
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        if stats.is_file():
            return json.loads(stats.read_text())
        time.sleep(0.05)
    raise AssertionError(f"no {stats.name} within {timeout_s} s")


def test_a_killed_fc_leaves_whole_stats_written_while_it_ran(tmp_path):
    stats = tmp_path / "fc_stats.json"
    proc = _start_fc(stats)
    try:
        running = _wait_for(stats)
        assert running["final"] is False
        assert "link" in running and "gcs" in running
        time.sleep(1.2)  # a second write replaces the first whole
        proc.kill()
        proc.wait(timeout=10)
        left = json.loads(stats.read_text())  # whole JSON, not a torn file
        assert left["final"] is False
        assert not (tmp_path / "fc_stats.json.tmp").exists()
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait(timeout=10)


def test_a_clean_stop_writes_the_final_stats(tmp_path):
    stats = tmp_path / "fc_stats.json"
    proc = _start_fc(stats)
    try:
        _wait_for(stats)
        proc.send_signal(signal.SIGTERM)
        assert proc.wait(timeout=10) == 0
        assert json.loads(stats.read_text())["final"] is True
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait(timeout=10)
