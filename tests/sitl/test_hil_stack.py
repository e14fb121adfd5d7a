"""The HIL link through the real plant and flight-controller processes: the plant's
battery reaches the FC's telemetry, and a long lockstep hover handles every sample once
without the processes' memory growing."""

from __future__ import annotations

import json
import re
import subprocess
import sys
import time
from pathlib import Path

import pytest
from pymavlink import mavutil
from pymavlink.dialects.v20 import common as mavlink

from firmware_py.scenario_driver import ProcedureParams, procedure_samples
from quadbase.scenario import load_scenario
from quadsitl.hover_check import distinct_free_ports
from quadsitl.stack_runner import FC_STATS, SIM_STATS

ROOT = Path(__file__).resolve().parents[2]
UNKNOWN_MV = 0xFFFF
pytestmark = pytest.mark.slow


class Telemetry:
    """What the FC's ground-station link sends to its first destination (we listen there)."""

    def __init__(self, port: int) -> None:
        self.conn = mavutil.mavlink_connection(f"udpin:127.0.0.1:{port}")

    def until(self, accept, timeout_s: float):
        """The first message for which ``accept(msg)`` is true, or None at the timeout."""
        deadline = time.monotonic() + timeout_s
        while (left := deadline - time.monotonic()) > 0:
            m = self.conn.recv_match(blocking=True, timeout=left)
            if m is not None and accept(m):
                return m
        return None

    def close(self) -> None:
        self.conn.close()


@pytest.fixture
def realtime_stack(make_stack, tmp_path):
    """``start(*sim_args)``: a real-time stack, listened to where its telemetry goes."""
    listening: list[Telemetry] = []

    def start(*sim_args: str) -> Telemetry:
        stack = make_stack(stats_dir=tmp_path, sim_args=list(sim_args))
        telemetry = Telemetry(stack.cfg.gcs_port)  # before the FC sends its first message
        listening.append(telemetry)
        stack.launch()
        return telemetry

    yield start
    for telemetry in listening:
        telemetry.close()


def _is(name: str):
    return lambda m: m.get_type() == name


def test_the_fc_reports_the_plants_battery(realtime_stack):
    telemetry = realtime_stack()
    known = telemetry.until(
        lambda m: m.get_type() == "BATTERY_STATUS" and m.voltages[0] != UNKNOWN_MV, 20.0)
    assert known is not None, "no BATTERY_STATUS with a voltage from the FC"
    # At rest (disarmed, no current) the report airframe's 3-cell pack reads its full
    # open-circuit voltage, 3 x 4.2 V; the plant sends 4200 mV a cell, the FC the sum.
    assert known.voltages[0] == 12600
    assert known.current_battery == 0 and known.battery_remaining == 100
    status = telemetry.until(_is("SYS_STATUS"), 5.0)
    assert (status.voltage_battery, status.battery_remaining) == (12600, 100)
    assert status.onboard_control_sensors_present & mavlink.MAV_SYS_STATUS_SENSOR_BATTERY


def test_a_plant_that_sends_no_battery_leaves_it_unknown(realtime_stack):
    telemetry = realtime_stack("--battery-rate", "0")  # like PX4's Gazebo plugin
    assert telemetry.until(_is("ATTITUDE"), 20.0) is not None  # the FC runs on samples
    battery = telemetry.until(_is("BATTERY_STATUS"), 6.0)
    status = telemetry.until(_is("SYS_STATUS"), 3.0)
    assert battery.voltages[0] == UNKNOWN_MV and battery.battery_remaining == -1
    assert status.voltage_battery == UNKNOWN_MV and status.battery_remaining == -1


def _rss_kib(pid: int) -> int | None:
    try:
        text = Path(f"/proc/{pid}/status").read_text()
    except OSError:
        return None
    match = re.search(r"^VmRSS:\s+(\d+)", text, re.M)
    return int(match.group(1)) if match else None


def test_a_long_lockstep_hover_handles_every_sample_once_without_memory_growth(make_stack,
                                                                               tmp_path):
    hover_s = 90.0
    text = (ROOT / "quadbase" / "scenarios" / "hover.toml").read_text()
    scenario_file = tmp_path / "long-hover.toml"
    scenario_file.write_text(re.sub(r"(?m)^duration_s = .*$", f"duration_s = {hover_s}", text))
    samples = procedure_samples(load_scenario(str(scenario_file)), ProcedureParams(),
                                1 / 250)
    stack = make_stack(realtime=False, stats_dir=tmp_path,
                       sim_args=["--duration", repr(samples / 250), "--progress", "10"],
                       fc_args=["--scenario", str(scenario_file), "--log-csv",
                                str(tmp_path / "log.csv"), "--log-every", "2500"])
    rss: list[tuple[float, int, int]] = []
    t0 = time.monotonic()
    stack.launch()
    pids = [stack.procs["sim"].pid, stack.procs["fc"].pid]
    while all(stack.alive().values()) and time.monotonic() - t0 < 150.0:
        sizes = [_rss_kib(p) for p in pids]
        if None not in sizes:
            rss.append((time.monotonic() - t0, *sizes))
        time.sleep(0.25)
    deadline = time.monotonic() + 5.0
    while any(stack.alive().values()) and time.monotonic() < deadline:
        time.sleep(0.05)
    codes = stack.close()
    assert codes == {"sim": 0, "fc": 0}, stack.log_tail()
    sim = json.loads((tmp_path / SIM_STATS).read_text())
    fc = json.loads((tmp_path / FC_STATS).read_text())
    assert sim["samples_sent"] == samples
    assert fc["sensor_received"] == fc["sensor_handled"] == fc["actuator_sent"] == samples
    assert sim["replies"] == samples  # the reply to the last one ends the run
    assert sim["resends"] == sim["late_samples"] == sim["stale_replies"] == 0
    assert sim["unmatched_replies"] == 0 and sim["latency_us"]["samples"] == samples
    assert fc["malformed"] == fc["bad_sensor"] == 0
    assert fc["battery_received"] == sim["battery_sent"] > 0
    ends = [round(p[0], 6) for p in sim["progress"]]  # every 10 s of simulated time
    assert ends == [10.0 * (i + 1) for i in range(int(samples / 250 / 10))]
    # Memory: from a third of the run to its end, neither process grows by 1 MiB.
    assert len(rss) >= 8, "too few memory samples (the run was too fast to watch)"
    start = rss[len(rss) // 3]
    end = rss[-1]
    assert end[1] - start[1] < 1024 and end[2] - start[2] < 1024, (start, end)


@pytest.mark.parametrize("host,note", [("127.0.0.1", "(loopback only)"),
                                       ("0.0.0.0", "(reachable from the network)")])
def test_the_fc_says_where_each_socket_is_bound_and_who_can_reach_it(tmp_path, host, note):
    gcs, api, sim, gcs_to, api_to = distinct_free_ports(5)
    log = tmp_path / "fc.log"
    with open(log, "w") as out:
        proc = subprocess.Popen(
            [sys.executable, "-m", "firmware_py", "--sim", f"127.0.0.1:{sim}",
             "--gcs-bind", f"{host}:{gcs}", "--api-bind", f"127.0.0.1:{api}",
             "--gcs", f"127.0.0.1:{gcs_to}", "--api", f"127.0.0.1:{api_to}"],
            cwd=ROOT, stdout=out, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL)
        try:
            deadline = time.monotonic() + 20
            while log.read_text().count("bound to") < 3 and time.monotonic() < deadline:
                time.sleep(0.05)
        finally:
            proc.terminate()
            proc.wait(timeout=10)
    # the socket lines, in the order the FC binds them (other start-up notes may come between)
    lines = [line for line in log.read_text().splitlines() if " link bound to " in line]
    assert len(lines) == 3, log.read_text()
    assert re.fullmatch(r"quad-fc: HIL link bound to 127\.0\.0\.1:\d+ \(loopback only\)",
                        lines[0])
    assert lines[1] == f"quad-fc: GCS link bound to {host}:{gcs} {note}"
    assert lines[2] == f"quad-fc: API link bound to 127.0.0.1:{api} (loopback only)"
