"""bench/closed_loop.py's control-law lines: one per law, the PID's measured on every
scenario cycle, a law this build lacks named with the reason."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

BENCH = Path(__file__).resolve().parents[3] / "bench"
sys.path.insert(0, str(BENCH))  # as when run: it imports bench/controllers.py
_spec = importlib.util.spec_from_file_location("closed_loop", BENCH / "closed_loop.py")
assert _spec is not None and _spec.loader is not None
closed_loop = importlib.util.module_from_spec(_spec)
sys.modules["closed_loop"] = closed_loop
_spec.loader.exec_module(closed_loop)


def test_the_pid_cycle_is_timed_on_every_scenario_cycle():
    median, p99, worst, cycles = closed_loop.law_cycle_cost("hover", "default", "pid", 1)
    assert cycles == 10 * 250  # hover: 10 s at 250 Hz
    assert 0.0 < median <= p99 <= worst


def test_every_law_gets_a_line(capsys, monkeypatch):
    monkeypatch.setattr(closed_loop, "law_cycle_cost", lambda *a: (50.0, 80.0, 900.0, 2500))
    closed_loop.print_law_costs("hover", "default", 1)
    lines = capsys.readouterr().out.splitlines()
    assert [line.split(":")[0] for line in lines] == [
        f"control law {name}" for name in closed_loop.LAW_NAMES]
    assert lines[0] == ("control law pid: cycle median 50.0 us, 99th percentile 80.0 us, "
                        "worst 900.0 us (2500 cycles, best of 1)")
