"""``quadsitl fly`` through the three-process stack (plant and FC processes, lockstep).

The same flight as in process: the plant steps the same physics with the same seeds,
the flight controller handles every HIL_SENSOR sample exactly once, in order, and flies
the scenario on board at the same sample times; the in-process runner rounds sensor
fields and motor commands to float32 as the wire does. So estimate, set-points and ESC
commands are bit-identical. The only difference is the logged truth: the FC process
sees it through HIL_STATE_QUATERNION (position ~1 cm via degE7, altitude 1 mm, velocity
1 cm/s, float32 attitude), the in-process runner reads the plant's float64 state. Logged
through the same message (``RunConfig(truth="hil")``) the whole time series and every
metric are identical; against the float64 truth the metrics agree within that
resolution (settling time within 0.1 s, overshoot within 1 %, estimator RMS within 20 %).

The processes run on free 127.0.0.1 ports; every wait is bounded; the stack stops the
two processes it started (by their ids) whatever happens.
"""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from helpers.airframes import CUSTOM_AIRFRAME_TOML
from pymavlink import mavutil

from firmware_py.onboard_scenario import read_log_csv
from firmware_py.scenario_driver import procedure_samples
from quadbase.metrics import run_metrics
from quadbase.scenario import load_scenario
from quadsitl import stack_runner
from quadsitl.cli import main as quadsitl_main
from quadsitl.runner import RunConfig, run_scenario

pytestmark = pytest.mark.slow

SCENARIO = "report-altitude-step"
CFG = RunConfig(gains="report")  # what `quadsitl fly report-altitude-step` uses
TIMEOUT_S = "120"
CONTROL = ("time_s", "est_altitude_m", "est_climb_m_s", "est_roll_deg", "est_pitch_deg",
           "est_yaw_deg", "esc_0", "esc_1", "esc_2", "esc_3", "armed", "sp_altitude_m",
           "sp_roll_deg", "sp_pitch_deg", "sp_yaw_deg")
TRUTH_RESOLUTION = {"north_m": 0.006, "east_m": 0.004, "down_m": 5e-4,
                    "true_altitude_m": 5e-4, "true_climb_m_s": 0.005, "true_roll_deg": 1e-5,
                    "true_pitch_deg": 1e-5, "true_yaw_deg": 1e-5}
DETERMINISTIC_KEYS = ("channels", "channels_true", "estimator", "cycles", "events",
                      "sim_time_s")


@pytest.fixture(scope="module")
def stack_folders(tmp_path_factory):
    """Two `quadsitl fly` runs through the stack, same seed."""
    base = tmp_path_factory.mktemp("fly-stack")
    folders = (base / "a", base / "b")
    for folder in folders:
        assert quadsitl_main(["fly", SCENARIO, "--out", str(folder),
                              "--timeout", TIMEOUT_S]) == 0
    return folders


@pytest.fixture(scope="module")
def in_process():
    return {truth: run_scenario(SCENARIO, replace(CFG, truth=truth))
            for truth in ("exact", "hil")}


def _metrics(folder: Path) -> dict:
    return json.loads((folder / "metrics.json").read_text())


def _fc_columns(folder: Path) -> dict:
    return read_log_csv(folder / "stack" / stack_runner.FC_LOG)


def _in_process_metrics(result) -> dict:
    m = run_metrics(result.columns, result.scenario.channels, sim_time_s=result.sim_time_s,
                    wall_time_s=result.wall_time_s)
    m["cycles"] = result.cycles
    m["events"] = [{"t_s": t, "event": e} for t, e in result.events]
    return m


def _without_timing(m: dict) -> dict:
    """The metrics that do not depend on the wall clock."""
    return {k: m[k] for k in DETERMINISTIC_KEYS}


def test_stack_flight_is_bit_identical_to_in_process_through_the_same_truth_message(
        stack_folders, in_process):
    stack = _fc_columns(stack_folders[0])
    local = in_process["hil"].columns
    assert set(stack) == set(local)
    for name, values in local.items():
        np.testing.assert_array_equal(stack[name], values, err_msg=name)
    assert _without_timing(_metrics(stack_folders[0])) == \
        _without_timing(_in_process_metrics(in_process["hil"]))


def test_stack_metrics_match_the_float64_truth_run_within_the_truth_resolution(
        stack_folders, in_process):
    stack = _fc_columns(stack_folders[0])
    local = in_process["exact"].columns
    for name in CONTROL:
        np.testing.assert_array_equal(stack[name], local[name], err_msg=name)
    for name, tol in TRUTH_RESOLUTION.items():
        assert np.max(np.abs(stack[name] - local[name])) <= tol, name
    ms, mi = _metrics(stack_folders[0]), _in_process_metrics(in_process["exact"])
    assert ms["channels"] == mi["channels"]  # on the estimate: identical
    st, it = ms["channels_true"]["altitude"], mi["channels_true"]["altitude"]
    assert abs(st["settling_time_s"] - it["settling_time_s"]) <= 0.1
    assert abs(st["overshoot_pct"] - it["overshoot_pct"]) <= 1.0
    for key in ("attitude_rms_deg", "altitude_rms_m"):
        assert ms["estimator"][key] == pytest.approx(mi["estimator"][key], rel=0.2)


def test_two_stack_runs_with_the_same_seed_write_identical_timeseries(stack_folders):
    a, b = stack_folders
    assert (a / "timeseries.csv").read_bytes() == (b / "timeseries.csv").read_bytes()
    assert _without_timing(_metrics(a)) == _without_timing(_metrics(b))


def test_every_sensor_sample_is_sent_handled_and_answered_exactly_once(stack_folders):
    n = procedure_samples(load_scenario(SCENARIO), CFG.procedure, 1.0 / CFG.control_rate_hz)
    for folder in stack_folders:
        m = _metrics(folder)
        assert m["samples"] == {"sent": n, "handled": n, "answered": n}
        assert m["stack"]["mode"] == "lockstep"
        assert m["stack"]["resends"] == 0 and m["stack"]["late_samples"] == 0
        assert m["stack"]["ground_truth"]["mismatched"] == 0


def test_run_folder_has_the_series_metrics_plots_and_tlog(stack_folders):
    folder = stack_folders[0]
    for name in ("timeseries.csv", "metrics.json", "altitude.png", "attitude.png",
                 "motors.png", "trajectory_3d.png", "flight.tlog"):
        assert (folder / name).stat().st_size > 0, name


def test_tlog_is_readable_by_pymavlink(stack_folders):
    conn = mavutil.mavlink_connection(str(stack_folders[0] / "flight.tlog"))
    types, stamps = {}, []
    for _ in range(1_000_000):
        msg = conn.recv_match(blocking=False)
        if msg is None:
            break
        types[msg.get_type()] = types.get(msg.get_type(), 0) + 1
        stamps.append(msg._timestamp)
    conn.close()
    assert "BAD_DATA" not in types
    assert {"HEARTBEAT", "ATTITUDE", "GLOBAL_POSITION_INT"} <= set(types)
    assert stamps == sorted(stamps)


def test_tlog_is_readable_by_the_mavlogdump_script(stack_folders):
    script = shutil.which("mavlogdump.py") or str(Path(sys.executable).parent / "mavlogdump.py")
    if not Path(script).is_file():
        pytest.skip("pymavlink's mavlogdump.py script is not installed")
    out = subprocess.run([sys.executable, script, "--types", "HEARTBEAT",
                          str(stack_folders[0] / "flight.tlog")],
                         capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    assert out.stdout.count("HEARTBEAT {") >= 1


def test_a_run_past_its_timeout_stops_both_processes(tmp_path, monkeypatch):
    started = []

    class RecordingStack(stack_runner.Stack):
        def start(self, *args, **kwargs):
            started.append(self)
            super().start(*args, **kwargs)

    monkeypatch.setattr(stack_runner, "Stack", RecordingStack)
    with pytest.raises(RuntimeError, match="did not finish"):
        stack_runner.run_scenario_stack(SCENARIO, CFG, tmp_path, timeout_s=0.5)
    assert len(started) == 1
    procs = started[0].procs
    assert set(procs) == {"sim", "fc"}
    assert all(p.poll() is not None for p in procs.values())


# Faults through the stack: the FC process sends each fault event to the plant process
# over the HIL link (COMMAND_LONG 420) before the reply that lets it step, so the plant
# applies it at the same simulated time as the in-process runner does.
FAULT_SCENARIOS = ("motor-failure", "gps-loss", "gust")


@pytest.fixture(scope="module", params=FAULT_SCENARIOS)
def fault_runs(request, tmp_path_factory):
    """One scenario with fault events through the stack and in process (HIL truth)."""
    name = request.param
    folder = tmp_path_factory.mktemp(f"fly-{name}") / "run"
    assert quadsitl_main(["fly", name, "--out", str(folder), "--timeout", TIMEOUT_S]) == 0
    return name, folder, run_scenario(name, RunConfig(truth="hil"))


def test_a_stack_flight_with_faults_is_bit_identical_to_in_process(fault_runs):
    name, folder, local = fault_runs
    stack = _fc_columns(folder)
    assert set(stack) == set(local.columns)
    for column, values in local.columns.items():
        np.testing.assert_array_equal(stack[column], values, err_msg=f"{name}: {column}")
    assert _without_timing(_metrics(folder)) == _without_timing(_in_process_metrics(local))


def test_the_plant_process_applies_every_fault_event_of_a_stack_flight(fault_runs):
    name, folder, local = fault_runs
    events = [e["event"] for e in _metrics(folder)["events"]]
    faults = [e for e in events if e.startswith("fault:")]
    assert faults and all(e.startswith("fault: injected ") for e in faults), events
    sent = json.loads((folder / "stack" / stack_runner.FC_STATS).read_text())["onboard"]
    assert [f["result"] for f in sent["faults"]] == [0] * len(faults)  # ACCEPTED
    assert all(f["text"].startswith("Fault injected: ") for f in sent["faults"])
    sim = json.loads((folder / "stack" / stack_runner.SIM_STATS).read_text())
    assert sim["faults_injected"] == len(faults) and sim["faults_refused"] == 0
    assert "not applied" not in (folder / "stack" / stack_runner.STACK_LOG).read_text()


def test_a_custom_airframe_file_flies_through_the_stack_as_in_process(tmp_path):
    """The FC process never reads the plant's airframe file: quadsitl hands it the
    vehicle configuration a user would enter (``--vehicle``), the same one the
    in-process runner uses, so the two runs agree bit for bit."""
    airframe = tmp_path / "custom.toml"
    airframe.write_text(CUSTOM_AIRFRAME_TOML)
    runs = {}
    for mode in ("stack", "in-process"):
        out = tmp_path / mode
        argv = ["fly", "hover", "--airframe", str(airframe), "--out", str(out),
                "--timeout", TIMEOUT_S] + (["--in-process"] if mode == "in-process" else [])
        assert quadsitl_main(argv) == 0
        runs[mode] = read_log_csv(out / "timeseries.csv")
    for col in CONTROL:
        np.testing.assert_array_equal(runs["stack"][col], runs["in-process"][col], err_msg=col)
    alt = runs["stack"]["true_altitude_m"]
    assert abs(alt[-1] - runs["stack"]["sp_altitude_m"][-1]) < 0.2  # it flies: holds hover


def test_plant_time_is_the_warm_up_plus_the_scenario(stack_folders):
    m = _metrics(stack_folders[0])
    assert m["warmup_sim_s"] == pytest.approx(CFG.warmup_s)
    assert m["sim_time_s"] == pytest.approx(load_scenario(SCENARIO).duration_s)
    assert m["stack"]["sim_time_s"] == pytest.approx(m["warmup_sim_s"] + m["sim_time_s"],
                                                     abs=1e-6)
