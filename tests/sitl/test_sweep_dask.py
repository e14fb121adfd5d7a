"""Sweeps on real Dask processes: the rows are the serial flights', nothing is lost.

* A ``dask scheduler`` and two ``dask worker`` processes (the installed distributed's
  command line) on free 127.0.0.1 ports: ``quadsitl sweep --scheduler`` of 20 real
  flights gives, case by case, the rows of the same sweep flown serially (inputs, status,
  metrics; not the wall time nor the worker).
* A third worker SIGKILLed in the middle of a sweep: every case has its row, exactly
  once, and it is the case's row (its cases were flown again by the others).
* A case that kills every worker that flies it is a "crashed" row; the sweep goes on.
* ``quadsitl sweep`` of 500 cases stopped with SIGINT sent to its process group (a
  terminal's Ctrl-C, which reaches the embedded cluster's workers too), then with SIGTERM,
  and restarted: exit 130 twice, no process of it left, then exactly 500 rows with
  unique case_ids. Its cases are `helpers.sweep_cases.paced_fly` (`helpers.sweep_cli`):
  500 real flights would cost minutes of CPU and say nothing more about the journal.
* A scheduler address where nothing answers: one line on stderr, exit 2, no flight.
"""

from __future__ import annotations

import math
import os
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from pathlib import Path

import pytest
from helpers.dask_processes import DaskProcesses, free_tcp_port, worker_env
from helpers.sweep_cases import StandInSpec, dying_fly, square_fly
from helpers.waiting import wait_until

from quadsitl.cli import main
from quadsitl.sweep.engine import run_sweep
from quadsitl.sweep.journal import JOURNAL_FILE, read_journal

pytestmark = pytest.mark.slow

ROOT = Path(__file__).resolve().parents[2]
SWEEP_TIMEOUT_S = 120.0
IGNORED = ("wall_time_s", "worker")
"""Row keys that are not a function of the inputs."""

TINY_SCENARIO = """\
name = "tiny-hop"
description = "A 1 m altitude step from the ground, 1.5 s (a cheap real flight)"
duration_s = 1.5
start = "ground"
input = "setpoint"

[channels.altitude]
interp = "step"
points = [[0.0, 1.0]]

[[events]]
t_s = 0.0
action = "arm"
"""


def write_spec(folder: Path, name: str, parameters: str) -> Path:
    """A grid sweep spec over ``parameters`` (TOML lines) of the tiny scenario."""
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "tiny-hop.toml").write_text(TINY_SCENARIO)
    path = folder / f"{name}.toml"
    path.write_text(f'name = "{name}"\nsampling = "grid"\n\n[fixed]\n'
                    f'scenario = "tiny-hop.toml"\n\n[parameters]\n{parameters}\n')
    return path


def comparable(row: dict) -> dict:
    """A row without its non-deterministic keys, NaN made comparable."""
    return {k: ("NaN" if isinstance(v, float) and math.isnan(v) else v)
            for k, v in row.items() if k not in IGNORED}


@pytest.fixture(scope="module")
def dask_cluster(tmp_path_factory) -> Iterator[DaskProcesses]:
    cluster = DaskProcesses(tmp_path_factory.mktemp("dask"))
    try:
        cluster.add_worker()
        cluster.add_worker()
        cluster.wait_for_workers(2)
        yield cluster
    finally:
        cluster.stop()


def test_a_sweep_through_a_scheduler_gives_the_serial_rows(dask_cluster, tmp_path, capsys):
    from quadsitl.sweep.spec import load_spec

    spec_path = write_spec(tmp_path / "spec", "twenty",
                           "mass_scale = [1.0, 1.25]\nseed = { start = 1, count = 10 }")
    out = tmp_path / "dask"
    code = main(["sweep", str(spec_path), "--scheduler", dask_cluster.address,
                 "--out", str(out), "--no-progress"])
    assert code == 0, capsys.readouterr().err
    import pyarrow.parquet as pq

    table = pq.read_table(out / "results.parquet").to_pylist()
    serial = run_sweep(load_spec(str(spec_path)), tmp_path / "serial", workers=0,
                       progress=False)
    assert len(table) == len(serial.rows) == 20
    assert [comparable(r) for r in table] == [comparable(r) for r in serial.rows]
    assert {r["status"] for r in table} == {"ok"}
    assert len({r["worker"] for r in table}) == 2  # both workers flew


def test_a_killed_worker_loses_no_case_and_writes_none_twice(dask_cluster, tmp_path):
    victim = dask_cluster.add_worker(nanny=False)
    dask_cluster.wait_for_workers(3)
    spec = StandInSpec(60, extra={"sleep_s": 0.1})
    journal = tmp_path / JOURNAL_FILE
    rows_at_kill: list[int] = []

    def kill_when_under_way() -> None:
        wait_until(lambda: len(read_journal(journal, repair=False)) >= 10, 60.0)
        victim.send_signal(signal.SIGKILL)
        rows_at_kill.append(len(read_journal(journal, repair=False)))

    killer = threading.Thread(target=kill_when_under_way, daemon=True)
    killer.start()
    result = run_sweep(spec, tmp_path, scheduler=dask_cluster.address, fly=square_fly,
                       progress=False)
    killer.join(timeout=10.0)
    assert victim.wait(timeout=10.0) == -signal.SIGKILL
    assert rows_at_kill[0] < 45  # the kill came in the middle of the sweep
    lines = journal.read_text().splitlines()
    assert len(lines) == 60
    expected = [comparable({**square_fly(c.inputs), "index": c.index, "case_id": c.case_id})
                for c in spec.cases()]
    assert [comparable(r) for r in result.rows] == expected
    assert {r["status"] for r in result.rows} == {"ok"}


def test_a_case_that_kills_its_workers_is_a_crashed_row(tmp_path):
    import dask

    with dask.config.set({"distributed.scheduler.allowed-failures": 1}):
        result = run_sweep(StandInSpec(6), tmp_path, workers=2, fly=dying_fly,
                           progress=False)
    statuses = [(r["seed"], r["status"]) for r in result.rows]
    assert statuses == [(1, "ok"), (2, "crashed"), (3, "ok"), (4, "ok"), (5, "ok"),
                        (6, "ok")]
    assert "worker process died" in result.rows[1]["error"]
    assert [r["metric.test.square"] for r in result.rows if r["status"] == "ok"] == [
        1.0, 9.0, 16.0, 25.0, 36.0]


def _start_cli(spec_path: Path, out: Path) -> subprocess.Popen:
    return subprocess.Popen(
        [sys.executable, "-m", "helpers.sweep_cli", "sweep", str(spec_path), "--out",
         str(out), "--workers", "2"],
        cwd=ROOT, env=worker_env(), stdout=subprocess.PIPE, stderr=subprocess.PIPE,
        text=True, start_new_session=True)


def _stop_cli(proc: subprocess.Popen, out: Path, rows: int, signum: int) -> str:
    """Signal ``proc``'s process group once the journal holds ``rows`` more rows than
    now; its stderr after it exited 130 with no process of it left."""
    import psutil

    before = len(read_journal(out / JOURNAL_FILE, repair=False))
    try:
        under_way = wait_until(lambda: len(read_journal(out / JOURNAL_FILE, repair=False))
                               >= before + rows or proc.poll() is not None, SWEEP_TIMEOUT_S)
        assert under_way and proc.poll() is None, proc.communicate(timeout=5)[1]
        children = psutil.Process(proc.pid).children(recursive=True)
        assert len(children) >= 2  # the embedded cluster's workers
        os.killpg(proc.pid, signum)
        _, err = proc.communicate(timeout=SWEEP_TIMEOUT_S)
        assert proc.returncode == 130, err
        gone, alive = psutil.wait_procs(children, timeout=5.0)
        assert not alive, f"left running: {alive}"
        return err
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait(timeout=10.0)


def test_a_stopped_500_case_sweep_restarts_to_exactly_500_rows(tmp_path):
    spec_path = write_spec(tmp_path / "spec", "five-hundred",
                           "seed = { start = 1, count = 500 }")
    out = tmp_path / "out"
    err = _stop_cli(_start_cli(spec_path, out), out, 100, signal.SIGINT)
    assert "interrupted (SIGINT)" in err and "resume with" in err
    assert f"quadsitl sweep {spec_path} --out {out} --workers 2" in err
    err = _stop_cli(_start_cli(spec_path, out), out, 100, signal.SIGTERM)
    assert "interrupted (SIGTERM)" in err
    stopped = read_journal(out / JOURNAL_FILE)
    assert 200 <= len(stopped) < 500
    proc = _start_cli(spec_path, out)
    _, err = proc.communicate(timeout=SWEEP_TIMEOUT_S)
    assert proc.returncode == 0, err
    lines = (out / JOURNAL_FILE).read_text().splitlines()
    rows = read_journal(out / JOURNAL_FILE)
    assert len(lines) == len(rows) == 500
    assert len({r["case_id"] for r in rows}) == 500
    assert sorted(r["seed"] for r in rows) == list(range(1, 501))
    import pyarrow.parquet as pq

    assert pq.read_table(out / "results.parquet").num_rows == 500


def test_a_scheduler_that_does_not_answer_is_a_one_line_error(tmp_path, capsys):
    spec_path = write_spec(tmp_path / "spec", "nowhere", "seed = { start = 1, count = 3 }")
    address = f"tcp://127.0.0.1:{free_tcp_port()}"
    start = time.monotonic()
    code = main(["sweep", str(spec_path), "--scheduler", address,
                 "--out", str(tmp_path / "out")])
    err = capsys.readouterr().err
    assert code == 2
    assert time.monotonic() - start < 30.0
    assert len(err.strip().splitlines()) == 1, err
    assert err.startswith(f"quadsitl: error: the Dask scheduler at {address} does not "
                          "answer within 5 s")
    assert not (tmp_path / "out").exists()
