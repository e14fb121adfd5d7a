"""``quad-gcs`` against the real stack: every core command and its failure paths.

One real-time stack (the plant and flight-controller processes, ``module_stack`` of
``conftest.py``) on free 127.0.0.1 ports for the module; each command runs as a user runs
it, ``python -m gcs --url udpin:127.0.0.1:PORT ...`` in a subprocess with a bounded
timeout (``stack.gcs``), and the test reads its exit code, stdout and stderr. The fixture
stops exactly the two processes it started.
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

pytestmark = pytest.mark.slow

CMD_TIMEOUT_S = 90.0
READY_S = 30.0  # the FC refuses to arm until its estimator converged (~6-8 s)
EXIT_OK, EXIT_FAILED, EXIT_USAGE, EXIT_NO_VEHICLE = 0, 1, 2, 3


@pytest.fixture(scope="module")
def stack(module_stack):
    """The module's stack, once the vehicle streams a 3D GPS fix."""
    _wait_for_gps_fix(module_stack)
    return module_stack


def _wait_for_gps_fix(stack) -> None:
    """Until the vehicle streams a 3D fix (its first seconds after start have none)."""
    end = time.monotonic() + READY_S
    while time.monotonic() < end:
        if "GPS 3D fix" in stack.gcs("status", "--wait", "0.5").stdout:
            return
        time.sleep(0.5)
    raise AssertionError(f"no 3D GPS fix within {READY_S:g} s of the stack's start")


def _one_line_error(proc: subprocess.CompletedProcess, code: int, *parts: str) -> str:
    assert proc.returncode == code, (proc.returncode, proc.stdout, proc.stderr)
    err = proc.stderr.strip()
    assert err.startswith("quad-gcs: ") and "\n" not in err, err
    for part in parts:
        assert part in err, err
    return err


def _arm_when_ready(stack, tlog: Path | None = None) -> None:
    out = stack.gcs.arm_when_ready(READY_S, tlog, refusals=("estimator not converged",
                                                             "no sensor data"))
    assert "Armed" in out


# ------------------------------------------------------------------ telemetry
def test_status_shows_a_disarmed_vehicle_on_the_ground(stack):
    out = stack.gcs.ok("status")
    first = out.splitlines()[0]
    assert first.startswith("vehicle 1: ALT_HOLD  disarmed  ON_GROUND"), out
    assert "GPS 3D fix" in out and "motors 1000 1000 1000 1000 us" in out, out


def test_watch_csv_prints_the_asked_number_of_rows(stack):
    out = stack.gcs.ok("watch", "--csv", "--count", "3", "--rate", "4")
    rows = list(csv.DictReader(io.StringIO(out)))
    assert len(rows) == 3
    assert {r["mode"] for r in rows} == {"ALT_HOLD"} and {r["armed"] for r in rows} == {"0"}
    assert all(abs(float(r["altitude_m"])) < 0.5 for r in rows)
    assert [float(r["time_s"]) for r in rows] == pytest.approx([0.25, 0.5, 0.75], abs=0.1)


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_watch_stops_cleanly_on_a_signal(stack, sig):
    proc = subprocess.Popen(stack.gcs.argv("watch", "--rate", "5"), stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True,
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
    assert "Mode STABILIZE" in stack.gcs.ok("mode", "STABILIZE")
    try:
        proc = stack.gcs("arm")
        _one_line_error(proc, EXIT_FAILED, "COMPONENT_ARM_DISARM: TEMPORARILY_REJECTED",
                        "Arming denied")
    finally:
        assert "Mode ALT_HOLD" in stack.gcs.ok("mode", "ALT_HOLD")
    assert "disarmed" in stack.gcs.ok("status").splitlines()[0]


@pytest.mark.parametrize("name", ["HOVER", "ACRO"])  # no mode at all; ArduCopter's only
def test_unknown_mode_name_is_a_usage_error_listing_the_modes(stack, name):
    _one_line_error(stack.gcs("mode", name), EXIT_USAGE, f"unknown mode '{name}' (this "
                    "vehicle flies: STABILIZE, ALT_HOLD, GUIDED, LAND, AUTO, LOITER, RTL, POSHOLD, "
                    "AUTOTUNE, SYSTEMID)")


def test_mode_the_vehicle_lacks_is_unsupported(stack):
    _one_line_error(stack.gcs("mode", "1"), EXIT_FAILED, "DO_SET_MODE: UNSUPPORTED")  # ACRO


def test_takeoff_while_disarmed_is_rejected(stack):
    _one_line_error(stack.gcs("takeoff", "5"), EXIT_FAILED,
                    "NAV_TAKEOFF: TEMPORARILY_REJECTED", "not armed")


def test_no_vehicle_on_the_port_exits_3(stack, offline_gcs):
    proc = offline_gcs("--timeout", "1", "arm", timeout_s=30)
    _one_line_error(proc, EXIT_NO_VEHICLE, "no heartbeat from a vehicle", "within 1 s")


def test_another_target_system_is_no_vehicle(stack):
    _one_line_error(stack.gcs("--target", "2", "--timeout", "1.5", "status"),
                    EXIT_NO_VEHICLE, "no heartbeat from vehicle 2", "(heard vehicle 1)")


def test_udpout_talks_first_to_the_vehicles_gcs_port(stack):
    proc = subprocess.run([sys.executable, "-m", "gcs", "--url",
                           f"udpout:127.0.0.1:{stack.cfg.gcs_bind_port}", "status"],
                          capture_output=True, text=True, timeout=CMD_TIMEOUT_S)
    assert proc.returncode == EXIT_OK, proc.stderr
    assert proc.stdout.startswith("vehicle 1: ALT_HOLD")


def test_wait_that_cannot_be_met_gives_up_with_what_is_missing(stack):
    _one_line_error(stack.gcs("wait", "--alt", "5", "--within", "0.2", "--max", "1.5"),
                    EXIT_FAILED, "gave up after 1.5 s", "want 5 +- 0.2 m")


# ------------------------------------------------------------------ parameters
def test_a_gain_set_is_read_back_and_restored(stack):
    before = stack.gcs.ok("param", "get", "ALT_P").split()
    assert before[0] == "ALT_P"
    old = float(before[1])
    new = old + 0.5
    try:
        out = stack.gcs.ok("param", "set", "alt_p", f"{new:g}")
        assert out.strip() == f"ALT_P {new:g} (was {old:g})"
        assert float(stack.gcs.ok("param", "get", "ALT_P").split()[1]) == pytest.approx(new)
    finally:
        stack.gcs.ok("param", "set", "ALT_P", f"{old:g}")


def test_out_of_range_value_is_refused_with_the_vehicles_reason(stack):
    _one_line_error(stack.gcs("param", "set", "ALT_P", "1e9"), EXIT_FAILED,
                    "ALT_P: 1e9 out of range")
    assert float(stack.gcs.ok("param", "get", "ALT_P").split()[1]) < 1e9


def test_unknown_parameter_is_refused_with_the_vehicles_reason(stack):
    err = _one_line_error(stack.gcs("param", "set", "NO_SUCH_PARAM", "1"), EXIT_FAILED)
    assert err == "quad-gcs: unknown parameter NO_SUCH_PARAM"  # nothing close to it


def test_a_misspelt_parameter_is_named_with_the_vehicles_closest(stack):
    err = _one_line_error(stack.gcs("param", "set", "ALT_PP", "6"), EXIT_FAILED)
    assert err.startswith("quad-gcs: unknown parameter ALT_PP; did you mean ALT_P"), err


def test_non_numeric_value_is_a_usage_error(stack):
    _one_line_error(stack.gcs("param", "set", "ALT_P", "fast"), EXIT_USAGE, "not a number")


def test_param_list_pattern_and_save_load_round_trip(stack, tmp_path):
    listed = stack.gcs.ok("param", "list", "--pattern", "ALT_*").splitlines()
    assert listed and all(line.startswith("ALT_") for line in listed)
    saved = tmp_path / "params.txt"
    assert "Saved" in stack.gcs.ok("param", "save", str(saved))
    lines = saved.read_text().splitlines()
    assert len([ln for ln in lines if not ln.startswith("#")]) >= 90
    old = float(next(ln for ln in lines if ln.startswith("ALT_P ")).split()[1])
    edited = tmp_path / "edited.txt"
    edited.write_text("\n".join(f"ALT_P {old + 1:g}" if ln.startswith("ALT_P ") else ln
                                for ln in lines) + "\n")
    try:
        assert "(1 changed)" in stack.gcs.ok("param", "load", str(edited))
        assert float(stack.gcs.ok("param", "get", "ALT_P").split()[1]) == old + 1
    finally:
        assert "(1 changed)" in stack.gcs.ok("param", "load", str(saved))
    bad = tmp_path / "bad.txt"
    bad.write_text("ALT_P 1\nNO_SUCH_PARAM 2\n")
    _one_line_error(stack.gcs("param", "load", str(bad)), EXIT_FAILED, "NO_SUCH_PARAM",
                    "nothing was changed")


# ------------------------------------------------------------------ a flight
def test_arm_take_off_hold_change_mode_land_and_disarm(stack, tmp_path):
    tlog = tmp_path / "session.tlog"
    _arm_when_ready(stack, tlog)
    # the take-off is flown in GUIDED, and the landed state says it is one
    assert "Taking off to 5 m (mode GUIDED, taking off)" in stack.gcs.ok(
        "takeoff", "5", tlog=tlog)
    reached = stack.gcs.ok("wait", "--alt", "5", "--within", "0.2", "--max", "40", tlog=tlog)
    assert "Reached" in reached
    status = stack.gcs.ok("status", tlog=tlog)
    alt = float(status.splitlines()[1].split()[1])
    assert abs(alt - 5.0) < 0.5 and "ARMED" in status.splitlines()[0]
    assert "Mode GUIDED" in stack.gcs.ok("mode", "GUIDED", tlog=tlog)
    _one_line_error(stack.gcs("disarm", tlog=tlog), EXIT_FAILED, "vehicle is flying")
    assert "Mode ALT_HOLD" in stack.gcs.ok("mode", "ALT_HOLD", tlog=tlog)
    assert "Landing" in stack.gcs.ok("land", tlog=tlog)
    stack.gcs.ok("wait", "--landed", "--disarmed", "--max", "60", tlog=tlog)
    first = stack.gcs.ok("status", tlog=tlog).splitlines()[0]
    assert "disarmed" in first and "ON_GROUND" in first
    alt = float(stack.gcs.ok("status").splitlines()[1].split()[1])
    assert abs(alt) < 0.3

    dump = subprocess.run([sys.executable, "-m", "pymavlink.tools.mavlogdump", "--types",
                           "HEARTBEAT,COMMAND_LONG,COMMAND_ACK", str(tlog)],
                          capture_output=True, text=True, timeout=60)
    assert dump.returncode == 0, dump.stderr
    assert "COMMAND_LONG {target_system : 1" in dump.stdout  # what we sent
    assert "COMMAND_ACK {command : 400, result : 0" in dump.stdout  # the vehicle's answer
    assert "HEARTBEAT {type : 6, autopilot : 8" in dump.stdout  # our GCS heartbeat
    assert "HEARTBEAT {type : 2, autopilot : 3" in dump.stdout  # the vehicle's
