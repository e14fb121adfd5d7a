"""Nothing lost: the run data of real processes stopped by SIGINT and SIGTERM or killed.

Every writer flushes at most ``FLUSH_INTERVAL_S`` (0.5 s of wall time) after it wrote
(`quadbase.recording`). Checked here with the real processes on free 127.0.0.1 ports, as
a user runs them, stopped in the middle of a long hover:

* ``quadsitl fly`` (through the lockstep stack) and ``quad-gcs fly`` (against a real-time
  stack) interrupted by SIGINT or SIGTERM: exit 130, and the run folder is complete and
  readable (the tlog parses to its end with pymavlink, the CSV has its header and whole
  rows up to the interrupt, ``metrics.json`` says ``complete`` false and the signal);
* the plant or the flight controller killed (SIGKILL) under either: the survivor notices
  within a bounded time, writes the partial folder and exits 1 naming what died;
* the flight controller killed while it records ``--tlog``: the log on disk parses to
  its end and reaches to within the flush interval of the kill; with the plant killed
  instead, the running FC's log on disk reaches the plant's death;
* ``quad-gcs watch --csv`` stopped by SIGTERM or killed: its header and whole rows.

Exactly the processes a test starts are stopped after it (the stack's two through
``Stack.stop``; for a ``quadsitl fly``, the command and the two children it started,
found by their parent's process id).
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import IO, Any

import pytest
from helpers.waiting import wait_until
from pymavlink import mavutil

from firmware_py.onboard_scenario import read_log_csv
from firmware_py.scenario_driver import ProcedureParams
from gcs.fly import CLOCK_STALLED_S, VEHICLE_SILENT_S
from quadbase.plots import read_timeseries_csv
from quadbase.recording import FLUSH_INTERVAL_S
from quadsitl.stack import Stack

pytestmark = pytest.mark.slow

ROOT = Path(__file__).resolve().parents[2]
EXIT_INTERRUPTED, EXIT_FAILED = 130, 1
START_TIMEOUT_S = 90.0  # until the scenario flies (warm-up and take-off included)
EXIT_TIMEOUT_S = 60.0  # from the signal to the end of the process (folder written)
PERIOD_S = 0.004  # 250 Hz sensor samples
# How long a lockstep survivor takes to notice: it polls its children every 20 ms; a
# real-time ground station sees a dead FC after VEHICLE_SILENT_S and a dead plant after
# CLOCK_STALLED_S; the margin covers a loaded two-core machine.
NOTICE_MARGIN_S = 4.0

LONG_HOVER = """
name = "long-hover"
description = "Hover at 2 m, step to 3 m, hold: long enough to be stopped in the middle"
duration_s = 300.0
start = "hover"
initial_altitude_m = 2.0
input = "setpoint"

[channels.altitude]
points = [[0.0, 2.0], [2.0, 3.0]]

[[events]]
t_s = 0.0
action = "arm"
"""


# ------------------------------------------------------------------ helpers
class Command:
    """One command line run in the background, its output in two files."""

    def __init__(self, argv: list[str], folder: Path, name: str) -> None:
        self.out_path, self.err_path = folder / f"{name}.out", folder / f"{name}.err"
        self._files: list[IO[bytes]] = [self.out_path.open("wb"), self.err_path.open("wb")]
        self.proc = subprocess.Popen(argv, stdout=self._files[0], stderr=self._files[1],
                                     cwd=ROOT, start_new_session=True)
        self.children: dict[str, int] = {}

    @property
    def stdout(self) -> str:
        return self.out_path.read_text(errors="replace")

    @property
    def stderr(self) -> str:
        return self.err_path.read_text(errors="replace")

    def find_children(self) -> dict[str, int]:
        """The plant ("sim") and flight controller ("fc") this process started, by pid."""
        task_dir = Path(f"/proc/{self.proc.pid}/task")
        if not task_dir.is_dir():
            pytest.skip("needs /proc to find the children of quadsitl")
        for task in task_dir.iterdir():
            try:
                pids = (task / "children").read_text().split()
            except OSError:
                continue
            for pid in pids:
                try:
                    argv = Path(f"/proc/{pid}/cmdline").read_bytes().split(b"\0")
                except OSError:
                    continue
                for name, module in (("sim", b"simulator"), ("fc", b"firmware_py")):
                    if b"-m" in argv and module in argv:
                        self.children[name] = int(pid)
        return dict(self.children)

    def signal(self, signum: int) -> float:
        """Send ``signum`` to the process; the wall time [s, epoch] it was sent."""
        t = time.time()
        self.proc.send_signal(signum)
        return t

    def wait(self, timeout_s: float = EXIT_TIMEOUT_S) -> int:
        code = self.proc.wait(timeout=timeout_s)
        print(f"$ {' '.join(self.proc.args)} -> {code}\n{self.stdout}\n{self.stderr}")
        return code

    def cleanup(self) -> None:
        """SIGKILL the process and the children it started, if still running."""
        if self.proc.poll() is None:
            self.proc.kill()
            self.proc.wait(timeout=10)
        for pid in self.children.values():
            try:
                os.kill(pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
        for f in self._files:
            f.close()


@pytest.fixture
def commands(tmp_path) -> Iterator[Callable[[list[str], str], Command]]:
    """Start commands in the background; whatever is left of them is killed after."""
    started: list[Command] = []

    def start(argv: list[str], name: str) -> Command:
        cmd = Command(argv, tmp_path, name)
        started.append(cmd)
        return cmd

    yield start
    for cmd in started:
        cmd.cleanup()


@pytest.fixture
def scenario(tmp_path) -> Path:
    path = tmp_path / "long-hover.toml"
    path.write_text(LONG_HOVER)
    return path


@pytest.fixture
def stack(make_stack) -> Stack:
    """A real-time plant and FC on distinct free ports; stopped (those two only) after,
    whether the test killed one of them or not."""
    return make_stack().launch()


def _tlog_messages(path: Path) -> list[Any]:
    """Every message of a tlog as pymavlink reads it (to its end, or an exception)."""
    conn = mavutil.mavlink_connection(str(path))
    msgs = []
    while (msg := conn.recv_match()) is not None:
        msgs.append(msg)
    return msgs


def _csv_rows_complete(path: Path) -> list[list[str]]:
    """The rows of a CSV; asserts the header and that every row has all its fields."""
    lines = path.read_text().splitlines()
    header = lines[0].split(",")
    assert "time_s" in header
    rows = [line.split(",") for line in lines[1:]]
    assert all(len(r) == len(header) for r in rows), "a row is cut short"
    return rows


def _metrics(folder: Path) -> dict[str, Any]:
    return json.loads((folder / "metrics.json").read_text())


# ------------------------------------------------------------------ quadsitl fly
def _quadsitl_fly(commands, scenario: Path, out: Path) -> Command:
    """``quadsitl fly`` of the long hover, started and flying (past 4 s of scenario: the
    step to 3 m at 2 s has been flown)."""
    cmd = commands([sys.executable, "-m", "quadsitl", "fly", str(scenario), "--out", str(out),
                    "--timeout", "600"], "quadsitl")
    fc_log = out / "stack" / "fc_log.csv"

    def flying() -> bool:
        try:
            return len(read_log_csv(fc_log)["time_s"]) > 4.0 / PERIOD_S
        except (OSError, ValueError):
            return False

    assert wait_until(flying, START_TIMEOUT_S, period_s=0.1), cmd.stderr
    assert set(cmd.find_children()) == {"sim", "fc"}
    return cmd


def _check_stack_folder(out: Path, min_rows: int) -> tuple[dict[str, Any], dict]:
    """The folder of a stopped ``quadsitl fly``: readable, consistent; metrics and CSV."""
    metrics = _metrics(out)
    assert metrics["complete"] is False
    cols = read_timeseries_csv(out / "timeseries.csv")
    rows = _csv_rows_complete(out / "timeseries.csv")
    assert len(rows) >= min_rows
    assert cols["time_s"][-1] == pytest.approx((len(rows) - 1) * PERIOD_S, abs=1e-6)
    assert metrics["sim_time_s"] == pytest.approx(len(rows) * PERIOD_S, abs=0.01)
    # the vehicle flew the step to 3 m, as the rows show
    assert abs(cols["true_altitude_m"][-1] - 3.0) < 0.3
    for name in ("altitude.png", "attitude.png", "motors.png", "trajectory_3d.png"):
        assert (out / name).stat().st_size > 1000, name
    msgs = _tlog_messages(out / "flight.tlog")
    assert sum(m.get_type() == "ATTITUDE" for m in msgs) > 100
    return metrics, cols


@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM])
def test_quadsitl_fly_interrupted_writes_the_run_so_far(commands, scenario, tmp_path,
                                                        signum):
    out = tmp_path / "run"
    cmd = _quadsitl_fly(commands, scenario, out)
    rows_before = len(read_log_csv(out / "stack" / "fc_log.csv")["time_s"])
    cmd.signal(signum)
    assert cmd.wait() == EXIT_INTERRUPTED
    name = signal.Signals(signum).name
    assert f"run cut short (interrupted ({name}))" in cmd.stdout
    assert "Traceback" not in cmd.stderr
    metrics, cols = _check_stack_folder(out, rows_before)
    assert metrics["interrupted"] == name and metrics["error"] == f"interrupted ({name})"
    # stopped, not killed: the FC wrote every row it logged and its own figures
    assert metrics["timing"].startswith("scenario, as the flight controller")
    assert metrics["exit_codes"] == {"sim": 0, "fc": 0}
    assert len(read_log_csv(out / "stack" / "fc_log.csv")["time_s"]) == len(cols["time_s"])


def test_quadsitl_fly_with_its_plant_killed_stops_with_the_run_so_far(commands, scenario,
                                                                      tmp_path):
    out = tmp_path / "run"
    cmd = _quadsitl_fly(commands, scenario, out)
    rows_before = len(read_log_csv(out / "stack" / "fc_log.csv")["time_s"])
    t_kill = time.monotonic()
    os.kill(cmd.children["sim"], signal.SIGKILL)
    assert cmd.wait() == EXIT_FAILED
    # noticed at once; the FC is stopped (SIGINT) and writes its log; then the folder
    assert time.monotonic() - t_kill < 20.0
    assert "quadsitl: error: the plant process was killed (SIGKILL)" in cmd.stderr
    assert "run cut short (the plant process was killed (SIGKILL))" in cmd.stdout
    metrics, _ = _check_stack_folder(out, rows_before)
    assert metrics["interrupted"] is None and metrics["exit_codes"]["sim"] == -signal.SIGKILL
    assert metrics["exit_codes"]["fc"] == 0


def test_quadsitl_fly_with_its_fc_killed_keeps_the_rows_up_to_one_flush_interval(
        commands, scenario, tmp_path):
    out = tmp_path / "run"
    cmd = _quadsitl_fly(commands, scenario, out)
    rows_before = len(read_log_csv(out / "stack" / "fc_log.csv")["time_s"])
    os.kill(cmd.children["fc"], signal.SIGKILL)
    assert cmd.wait() == EXIT_FAILED
    assert "quadsitl: error: the flight controller process was killed (SIGKILL)" in cmd.stderr
    metrics, cols = _check_stack_folder(out, rows_before)
    assert metrics["exit_codes"]["fc"] == -signal.SIGKILL
    # The plant (stopped by quadsitl after the kill, so its stats are final) had stepped
    # to the sample the dead FC last answered; the rows reach to within one flush
    # interval of that, in wall time at the run's speed.
    sim = json.loads((out / "stack" / "sim_stats.json").read_text())
    procedure = ProcedureParams()
    flown_s = sim["sim_time_s"] - procedure.warmup_s - procedure.hover_settle_s
    lost_wall_s = (flown_s - cols["time_s"][-1]) / sim["realtime_factor"]
    print(f"flown {flown_s:.3f} s, last row {cols['time_s'][-1]:.3f} s, lost "
          f"{lost_wall_s * 1e3:.0f} ms of wall time")
    assert -0.05 < lost_wall_s <= FLUSH_INTERVAL_S + 0.1
    # the FC's tlog, cut by the kill: pymavlink reads it to its end, on the same clock
    attitude = [m for m in _tlog_messages(out / "flight.tlog") if m.get_type() == "ATTITUDE"]
    tlog_flown_s = attitude[-1].time_boot_ms / 1e3 - procedure.warmup_s - procedure.hover_settle_s
    assert (flown_s - tlog_flown_s) / sim["realtime_factor"] <= FLUSH_INTERVAL_S + 0.1
    dump = subprocess.run([sys.executable, "-m", "pymavlink.tools.mavlogdump", "--types",
                           "ATTITUDE", str(out / "flight.tlog")], capture_output=True, text=True,
                          timeout=120)
    assert dump.returncode == 0 and "Traceback" not in dump.stderr
    assert dump.stdout.count("ATTITUDE {") == len(attitude)


# ------------------------------------------------------------------ quad-gcs fly
def _gcs_fly(commands, stack: Stack, scenario: Path, out: Path) -> Command:
    """``quad-gcs fly`` of the long hover against the stack, flying (2 s past its start)."""
    cmd = commands([sys.executable, "-m", "gcs", "--url",
                    f"udpin:127.0.0.1:{stack.cfg.gcs_port}", "--timeout", "20", "fly",
                    str(scenario), "--out", str(out), "--settle", "3"], "gcs")
    assert wait_until(lambda: "arm: already armed" in cmd.stderr, START_TIMEOUT_S), cmd.stderr
    time.sleep(3.0)
    assert cmd.proc.poll() is None, cmd.stderr
    return cmd


def _check_gcs_folder(out: Path, t_stop: float, flown_min_s: float) -> dict[str, Any]:
    """The folder of a stopped ``quad-gcs fly``; the tlog reaches ``t_stop`` [s, epoch]."""
    metrics = _metrics(out)
    assert metrics["complete"] is False
    rows = _csv_rows_complete(out / "timeseries.csv")
    cols = read_timeseries_csv(out / "timeseries.csv")
    assert len(rows) > 20 * flown_min_s * 0.8  # 20 Hz ATTITUDE rows
    assert cols["time_s"][-1] > flown_min_s
    msgs = _tlog_messages(out / "flight.tlog")
    assert msgs, "an empty tlog"
    last = max(m._timestamp for m in msgs)
    assert t_stop - last < FLUSH_INTERVAL_S + NOTICE_MARGIN_S
    return metrics


@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM])
def test_quad_gcs_fly_interrupted_writes_the_run_so_far(commands, stack, scenario, tmp_path,
                                                        signum):
    out = tmp_path / "run"
    cmd = _gcs_fly(commands, stack, scenario, out)
    t_stop = cmd.signal(signum)
    assert cmd.wait() == EXIT_INTERRUPTED
    name = signal.Signals(signum).name
    assert f"run cut short: interrupted ({name})" in cmd.stdout
    assert "Traceback" not in cmd.stderr
    metrics = _check_gcs_folder(out, t_stop, 2.5)
    assert metrics["interrupted"] == name
    # the tlog was closed, not cut: it reaches the interrupt itself
    last = max(m._timestamp for m in _tlog_messages(out / "flight.tlog"))
    assert abs(t_stop - last) < 0.5


@pytest.mark.parametrize(("victim", "words", "bound_s"), [
    ("sim", "stopped in time: its clock", CLOCK_STALLED_S),
    ("fc", "is gone: no heartbeat", VEHICLE_SILENT_S),
])
def test_quad_gcs_fly_notices_a_killed_plant_or_fc(commands, stack, scenario, tmp_path,
                                                   victim, words, bound_s):
    out = tmp_path / "run"
    cmd = _gcs_fly(commands, stack, scenario, out)
    t_kill = time.time()
    stack.kill(victim)
    assert cmd.wait() == EXIT_FAILED
    assert words in cmd.stderr and "run cut short" in cmd.stdout
    metrics = _check_gcs_folder(out, t_kill, 2.5)
    assert metrics["interrupted"] is None and words in metrics["error"]
    # it kept logging what it sent until it stopped: the tlog's end is when it noticed
    stopped = max(m._timestamp for m in _tlog_messages(out / "flight.tlog"))
    noticed_s = stopped - t_kill
    print(f"noticed {noticed_s:.2f} s after the kill")
    # a heartbeat is 1 s apart: the last one may be up to 1 s older than the kill
    assert bound_s - 1.1 < noticed_s < bound_s + NOTICE_MARGIN_S


# ------------------------------------------------------------------ quad-fc --tlog
def test_a_killed_fc_leaves_its_tlog_up_to_one_flush_interval_before_the_kill(tmp_path,
                                                                               make_stack):
    tlog = tmp_path / "fc.tlog"
    s = make_stack(tlog=tlog).launch()
    assert wait_until(lambda: tlog.exists() and tlog.stat().st_size > 20_000, 30.0)
    time.sleep(2.0)
    t_kill = time.time()
    assert s.kill("fc") == -signal.SIGKILL
    msgs = _tlog_messages(tlog)
    stamps = [m._timestamp for m in msgs]
    assert stamps == sorted(stamps)
    # real time: the FC stamps records on sensor time, which follows the wall clock
    lag_s = t_kill - stamps[-1]
    print(f"{len(msgs)} messages, the last {lag_s * 1e3:.0f} ms before the kill")
    assert -0.1 < lag_s <= FLUSH_INTERVAL_S + 0.25
    assert sum(m.get_type() == "ATTITUDE" for m in msgs) > 20 * 2


# ------------------------------------------------------------------ quad-gcs watch --csv
@pytest.mark.parametrize(("signum", "code"), [(signal.SIGTERM, 0), (signal.SIGKILL, -9)])
def test_watch_csv_keeps_every_row_up_to_the_stop(commands, stack, signum, code):
    cmd = commands([sys.executable, "-m", "gcs", "--url",
                    f"udpin:127.0.0.1:{stack.cfg.gcs_port}", "--timeout", "20", "watch",
                    "--csv", "--rate", "20"], "watch")
    assert wait_until(lambda: cmd.stdout.count("\n") > 2, 30.0), cmd.stderr
    time.sleep(2.0)
    cmd.signal(signum)
    assert cmd.wait() == code
    rows = _csv_rows_complete(cmd.out_path)
    assert cmd.out_path.read_text().endswith("\n")
    assert len(rows) > 20 * 2 * 0.7


def test_the_fcs_tlog_reaches_a_dead_plant_while_the_fc_runs_on(tmp_path, make_stack):
    """Records pause when the plant dies; the FC's "Simulator lost" text (0.5 s later)
    flushes what waited, so the log on disk reaches the death without a close."""
    tlog = tmp_path / "fc.tlog"
    s = make_stack(tlog=tlog).launch()
    assert wait_until(lambda: tlog.exists() and tlog.stat().st_size > 20_000, 30.0)
    time.sleep(1.0)
    t_kill = time.time()
    s.kill("sim")
    lost = wait_until(lambda: [m for m in _tlog_messages(tlog)
                               if m.get_type() == "STATUSTEXT"
                               and m.text.startswith("Simulator lost")], 5.0)
    assert lost, "the text did not reach the file"
    attitude = [m for m in _tlog_messages(tlog) if m.get_type() == "ATTITUDE"]
    assert s.alive()["fc"]
    # the last one before the kill (records are stamped on sensor time, which stopped)
    assert t_kill - attitude[-1]._timestamp < 0.25
