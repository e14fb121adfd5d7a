"""``quad-gcs`` against the real stack: every core command and its failure paths.

One real-time stack (the plant and flight-controller processes, `quadsitl.stack.Stack`)
on free 127.0.0.1 ports for the module; each command runs as a user runs it,
``python -m gcs --url udpin:127.0.0.1:PORT ...`` in a subprocess with a bounded
timeout, and the test reads its exit code, stdout and stderr. The fixture stops exactly
the two processes it started.
"""

from __future__ import annotations

import csv
import io
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from quadsitl.stack import Stack, StackConfig, free_udp_port

pytestmark = pytest.mark.slow

CMD_TIMEOUT_S = 90.0
READY_S = 30.0  # the FC refuses to arm until its estimator converged (~6-8 s)
EXIT_OK, EXIT_FAILED, EXIT_USAGE, EXIT_NO_VEHICLE = 0, 1, 2, 3


def _tail(path: Path, n: int = 30) -> str:
    try:
        return "\n".join(path.read_text(errors="replace").splitlines()[-n:])
    except OSError:
        return "(no log)"


@pytest.fixture(scope="module")
def stack(tmp_path_factory):
    """The plant and the FC on five distinct free ports; stopped (those two only) after."""
    ports: list[int] = []
    while len(ports) < 5:
        port = free_udp_port()
        if port not in ports:
            ports.append(port)
    cfg = StackConfig(realtime=True, sim_port=ports[0], gcs_bind_port=ports[1],
                      gcs_port=ports[2], api_bind_port=ports[3], api_port=ports[4])
    s = Stack(cfg)
    out = tmp_path_factory.mktemp("gcs-stack") / "stack.log"
    with open(out, "w") as log:
        try:
            s.start(stdout=log, stderr=subprocess.STDOUT)
            _wait_for_gps_fix(s)
            yield s
            assert s.alive() == {"sim": True, "fc": True}, _tail(out)
        finally:
            codes = s.stop()
            print(f"stack exit codes {codes}; log:\n{_tail(out)}")


def _wait_for_gps_fix(stack: Stack) -> None:
    """Until the vehicle streams a 3D fix (its first seconds after start have none)."""
    end = time.monotonic() + READY_S
    while time.monotonic() < end:
        if "GPS 3D fix" in gcs(stack, "status", "--wait", "0.5").stdout:
            return
        time.sleep(0.5)
    raise AssertionError(f"no 3D GPS fix within {READY_S:g} s of the stack's start")


def gcs(stack: Stack, *argv: str, timeout_s: float = CMD_TIMEOUT_S,
        tlog: Path | None = None) -> subprocess.CompletedProcess:
    """Run ``python -m gcs`` against the stack's GCS port."""
    cmd = [sys.executable, "-m", "gcs", "--url", f"udpin:127.0.0.1:{stack.cfg.gcs_port}",
           "--timeout", "10"]
    if tlog is not None:
        cmd += ["--tlog", str(tlog)]
    proc = subprocess.run(cmd + list(argv), capture_output=True, text=True, timeout=timeout_s)
    print(f"$ quad-gcs {' '.join(argv)}  -> {proc.returncode}\n{proc.stdout}{proc.stderr}")
    return proc


def _ok(proc: subprocess.CompletedProcess) -> str:
    assert proc.returncode == EXIT_OK, proc.stderr
    return proc.stdout


def _one_line_error(proc: subprocess.CompletedProcess, code: int, *parts: str) -> str:
    assert proc.returncode == code, (proc.returncode, proc.stdout, proc.stderr)
    err = proc.stderr.strip()
    assert err.startswith("quad-gcs: ") and "\n" not in err, err
    for part in parts:
        assert part in err, err
    return err


def _arm_when_ready(stack: Stack, tlog: Path | None = None) -> None:
    end = time.monotonic() + READY_S
    while True:
        proc = gcs(stack, "arm", tlog=tlog)
        if proc.returncode == EXIT_OK or time.monotonic() > end:
            break
        assert "estimator not converged" in proc.stderr or "no sensor data" in proc.stderr
        time.sleep(1.0)
    assert "Armed" in _ok(proc)


# ------------------------------------------------------------------ telemetry
def test_status_shows_a_disarmed_vehicle_on_the_ground(stack):
    out = _ok(gcs(stack, "status"))
    first = out.splitlines()[0]
    assert first.startswith("vehicle 1: ALT_HOLD  disarmed  ON_GROUND"), out
    assert "GPS 3D fix" in out and "motors 1000 1000 1000 1000 us" in out, out


def test_watch_csv_prints_the_asked_number_of_rows(stack):
    out = _ok(gcs(stack, "watch", "--csv", "--count", "3", "--rate", "4"))
    rows = list(csv.DictReader(io.StringIO(out)))
    assert len(rows) == 3
    assert {r["mode"] for r in rows} == {"ALT_HOLD"} and {r["armed"] for r in rows} == {"0"}
    assert all(abs(float(r["altitude_m"])) < 0.5 for r in rows)
    assert [float(r["time_s"]) for r in rows] == pytest.approx([0.25, 0.5, 0.75], abs=0.1)


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_watch_stops_cleanly_on_a_signal(stack, sig):
    cmd = [sys.executable, "-m", "gcs", "--url", f"udpin:127.0.0.1:{stack.cfg.gcs_port}",
           "watch", "--rate", "5"]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            env=dict(os.environ, PYTHONUNBUFFERED="1"))
    try:
        first = proc.stdout.readline()  # a refresh came: the link is up
        assert first.startswith("vehicle 1: "), first
        proc.send_signal(sig)
        out, err = proc.communicate(timeout=10)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait(timeout=5)
    assert proc.returncode == EXIT_OK, err
    assert "Traceback" not in err


# ------------------------------------------------------------------ failure paths
def test_arming_in_stabilize_without_rc_is_denied_with_the_reason(stack):
    assert "Mode STABILIZE" in _ok(gcs(stack, "mode", "STABILIZE"))
    try:
        proc = gcs(stack, "arm")
        _one_line_error(proc, EXIT_FAILED, "COMPONENT_ARM_DISARM: TEMPORARILY_REJECTED",
                        "Arming denied")
    finally:
        assert "Mode ALT_HOLD" in _ok(gcs(stack, "mode", "ALT_HOLD"))
    assert "disarmed" in _ok(gcs(stack, "status")).splitlines()[0]


def test_unknown_mode_name_is_a_usage_error_listing_the_modes(stack):
    _one_line_error(gcs(stack, "mode", "HOVER"), EXIT_USAGE, "unknown mode 'HOVER'",
                    "ALT_HOLD")


def test_mode_the_vehicle_lacks_is_unsupported(stack):
    _one_line_error(gcs(stack, "mode", "ACRO"), EXIT_FAILED, "DO_SET_MODE: UNSUPPORTED")


def test_takeoff_while_disarmed_is_rejected(stack):
    _one_line_error(gcs(stack, "takeoff", "5"), EXIT_FAILED,
                    "NAV_TAKEOFF: TEMPORARILY_REJECTED", "not armed")


def test_no_vehicle_on_the_port_exits_3(stack):
    port = free_udp_port()
    proc = subprocess.run([sys.executable, "-m", "gcs", "--url", f"udpin:127.0.0.1:{port}",
                           "--timeout", "1", "arm"], capture_output=True, text=True, timeout=30)
    _one_line_error(proc, EXIT_NO_VEHICLE, "no heartbeat from a vehicle", "within 1 s")


def test_another_target_system_is_no_vehicle(stack):
    _one_line_error(gcs(stack, "--target", "2", "--timeout", "1.5", "status"),
                    EXIT_NO_VEHICLE, "no heartbeat from vehicle 2", "(heard vehicle 1)")


def test_udpout_talks_first_to_the_vehicles_gcs_port(stack):
    proc = subprocess.run([sys.executable, "-m", "gcs", "--url",
                           f"udpout:127.0.0.1:{stack.cfg.gcs_bind_port}", "status"],
                          capture_output=True, text=True, timeout=CMD_TIMEOUT_S)
    assert _ok(proc).startswith("vehicle 1: ALT_HOLD")


def test_wait_that_cannot_be_met_gives_up_with_what_is_missing(stack):
    _one_line_error(gcs(stack, "wait", "--alt", "5", "--within", "0.2", "--max", "1.5"),
                    EXIT_FAILED, "gave up after 1.5 s", "want 5 +- 0.2 m")


# ------------------------------------------------------------------ parameters
def test_a_gain_set_is_read_back_and_restored(stack):
    before = _ok(gcs(stack, "param", "get", "ALT_P")).split()
    assert before[0] == "ALT_P"
    old = float(before[1])
    new = old + 0.5
    try:
        out = _ok(gcs(stack, "param", "set", "alt_p", f"{new:g}"))
        assert out.strip() == f"ALT_P {new:g} (was {old:g})"
        assert float(_ok(gcs(stack, "param", "get", "ALT_P")).split()[1]) == pytest.approx(new)
    finally:
        _ok(gcs(stack, "param", "set", "ALT_P", f"{old:g}"))


def test_out_of_range_value_is_refused_with_the_vehicles_reason(stack):
    _one_line_error(gcs(stack, "param", "set", "ALT_P", "1e9"), EXIT_FAILED,
                    "ALT_P: 1e9 out of range")
    assert float(_ok(gcs(stack, "param", "get", "ALT_P")).split()[1]) < 1e9


def test_unknown_parameter_is_refused_with_the_vehicles_reason(stack):
    _one_line_error(gcs(stack, "param", "set", "NO_SUCH_PARAM", "1"), EXIT_FAILED,
                    "unknown parameter 'NO_SUCH_PARAM'")


def test_non_numeric_value_is_a_usage_error(stack):
    _one_line_error(gcs(stack, "param", "set", "ALT_P", "fast"), EXIT_USAGE, "not a number")


def test_param_list_pattern_and_save_load_round_trip(stack, tmp_path):
    listed = _ok(gcs(stack, "param", "list", "--pattern", "ALT_*")).splitlines()
    assert listed and all(line.startswith("ALT_") for line in listed)
    saved = tmp_path / "params.txt"
    assert "Saved" in _ok(gcs(stack, "param", "save", str(saved)))
    lines = saved.read_text().splitlines()
    assert len([ln for ln in lines if not ln.startswith("#")]) >= 90
    old = float(next(ln for ln in lines if ln.startswith("ALT_P ")).split()[1])
    edited = tmp_path / "edited.txt"
    edited.write_text("\n".join(f"ALT_P {old + 1:g}" if ln.startswith("ALT_P ") else ln
                                for ln in lines) + "\n")
    try:
        assert "(1 changed)" in _ok(gcs(stack, "param", "load", str(edited)))
        assert float(_ok(gcs(stack, "param", "get", "ALT_P")).split()[1]) == old + 1
    finally:
        assert "(1 changed)" in _ok(gcs(stack, "param", "load", str(saved)))
    bad = tmp_path / "bad.txt"
    bad.write_text("ALT_P 1\nNO_SUCH_PARAM 2\n")
    _one_line_error(gcs(stack, "param", "load", str(bad)), EXIT_FAILED, "NO_SUCH_PARAM",
                    "nothing was changed")


# ------------------------------------------------------------------ a flight
def test_arm_take_off_hold_change_mode_land_and_disarm(stack, tmp_path):
    tlog = tmp_path / "session.tlog"
    _arm_when_ready(stack, tlog)
    # the take-off is flown in GUIDED, and the landed state says it is one
    assert "Taking off to 5 m (mode GUIDED, taking off)" in _ok(
        gcs(stack, "takeoff", "5", tlog=tlog))
    reached = _ok(gcs(stack, "wait", "--alt", "5", "--within", "0.2", "--max", "40", tlog=tlog))
    assert "Reached" in reached
    status = _ok(gcs(stack, "status", tlog=tlog))
    alt = float(status.splitlines()[1].split()[1])
    assert abs(alt - 5.0) < 0.5 and "ARMED" in status.splitlines()[0]
    assert "Mode GUIDED" in _ok(gcs(stack, "mode", "GUIDED", tlog=tlog))
    _one_line_error(gcs(stack, "disarm", tlog=tlog), EXIT_FAILED, "vehicle is flying")
    assert "Mode ALT_HOLD" in _ok(gcs(stack, "mode", "ALT_HOLD", tlog=tlog))
    assert "Landing" in _ok(gcs(stack, "land", tlog=tlog))
    _ok(gcs(stack, "wait", "--landed", "--disarmed", "--max", "60", tlog=tlog))
    first = _ok(gcs(stack, "status", tlog=tlog)).splitlines()[0]
    assert "disarmed" in first and "ON_GROUND" in first
    alt = float(_ok(gcs(stack, "status")).splitlines()[1].split()[1])
    assert abs(alt) < 0.3

    dump = subprocess.run([sys.executable, "-m", "pymavlink.tools.mavlogdump", "--types",
                           "HEARTBEAT,COMMAND_LONG,COMMAND_ACK", str(tlog)],
                          capture_output=True, text=True, timeout=60)
    assert dump.returncode == 0, dump.stderr
    assert "COMMAND_LONG {target_system : 1" in dump.stdout  # what we sent
    assert "COMMAND_ACK {command : 400, result : 0" in dump.stdout  # the vehicle's answer
    assert "HEARTBEAT {type : 6, autopilot : 8" in dump.stdout  # our GCS heartbeat
    assert "HEARTBEAT {type : 2, autopilot : 3" in dump.stdout  # the vehicle's
