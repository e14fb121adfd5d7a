"""``quadsitl identify LOG``: its files, its exit codes and its messages (the fit is a
stand-in with chosen values here: the estimator has its own tests)."""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

import numpy as np
import pytest
from helpers.identify_logs import fake_identify, hover_columns, write_csv

from firmware_py.config import STANDARD_GRAVITY_M_S2, VehicleConfig
from firmware_py.fc_setup import vehicle_config
from quadsitl.cli import main
from quadsitl.identify import command
from quadsitl.identify.outputs import AIRFRAME_FILE, MODEL_FILES, PARAM_FILE, VEHICLE_FILE
from simulator.airframe import get_airframe, load_airframe


@pytest.fixture
def estimator(monkeypatch):
    """Install an ``identify`` stand-in; returns a setter for its behaviour."""
    calls: list = []

    def use(**kw):
        fn = fake_identify(**kw)

        def wrapped(*a, **k):
            result = fn(*a, **k)
            calls.append(result)
            return result
        monkeypatch.setattr(command, "_estimator", lambda: wrapped)
        return calls
    use()
    return use


@pytest.fixture
def hover_csv(tmp_path):
    return write_csv(tmp_path / "fc.csv", hover_columns())


def _run(capsys, *argv):
    code = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return code, out, err


def test_validated_fit_writes_airframe_vehicle_params_and_report(capsys, tmp_path,
                                                                 hover_csv, estimator):
    calls = estimator(mass_scale=1.4)
    out_dir = tmp_path / "ident"
    code, out, err = _run(capsys, "identify", hover_csv, "--airframe", "report",
                          "--mass-kg", 0.91, "--out", out_dir)
    assert code == command.EXIT_OK, err
    assert sorted(p.name for p in out_dir.iterdir()) == sorted(
        [*MODEL_FILES, "identification.md", "identification.json", "rates.png",
         "climb_rate.png"])
    airframe = load_airframe(out_dir / AIRFRAME_FILE)
    assert airframe.name == "report-identified"
    assert airframe.mass_kg == pytest.approx(0.65 * 1.4)
    assert airframe == calls[0].airframe("report-identified")  # every field, exactly
    vehicle = VehicleConfig.from_toml((out_dir / VEHICLE_FILE).read_text())
    assert vehicle == calls[0].vehicle()
    # what quad-fc --vehicle FILE loads
    fc_args = argparse.Namespace(vehicle=out_dir / VEHICLE_FILE, airframe="report")
    assert vehicle_config(fc_args) == vehicle
    assert "mass_kg" in out and "validation" in out  # the table on the terminal


def test_parameter_file_carries_the_hover_thrust_that_carries_the_weight(
        capsys, tmp_path, hover_csv, estimator):
    from gcs.commands import parse_param_file

    estimator(mass_scale=1.4)
    _run(capsys, "identify", hover_csv, "--airframe", "report", "--mass-kg", 0.91,
         "--out", tmp_path / "ident")
    params = dict(parse_param_file((tmp_path / "ident" / PARAM_FILE).read_text()))
    # the report airframe has thrust-to-weight 2: 1.4 times the mass hovers at 0.7
    assert params == {"COM_HOVER_THR": pytest.approx(0.7)}


def test_parameter_file_loads_into_the_flight_controllers_table(capsys, tmp_path,
                                                                hover_csv, estimator):
    from firmware_py.build import build_flight_controller
    from firmware_py.params import ParamTable
    from gcs.commands import parse_param_file
    from quadsitl.vehicles import vehicle_config_for

    _run(capsys, "identify", hover_csv, "--airframe", "report", "--mass-kg", 0.65,
         "--out", tmp_path / "ident")
    fc = build_flight_controller(vehicle_config_for(get_airframe("report")), "default")
    table = ParamTable.from_flight_controller(fc)
    for name, value in parse_param_file((tmp_path / "ident" / PARAM_FILE).read_text()):
        table.set(name, value)  # what quad-gcs param load asks the vehicle to do
        assert table.get(name) == pytest.approx(value, rel=1e-6)


def test_identified_airframe_file_flies(capsys, tmp_path, hover_csv, estimator):
    estimator(mass_scale=1.2)
    _run(capsys, "identify", hover_csv, "--airframe", "quad250", "--mass-kg", 0.66,
         "--out", tmp_path / "ident")
    code, out, err = _run(capsys, "fly", "hover", "--in-process", "--airframe",
                          tmp_path / "ident" / AIRFRAME_FILE, "--out", tmp_path / "fly")
    assert code == 0, err
    metrics = json.loads((tmp_path / "fly" / "metrics.json").read_text())
    assert abs(metrics["channels"]["altitude"]["steady_state_error"]) < 0.1


def test_report_tells_estimates_residuals_validation_and_files(capsys, tmp_path, hover_csv,
                                                               estimator):
    _run(capsys, "identify", hover_csv, "--airframe", "report", "--rotor-thrust-n", 3.19,
         "--out", tmp_path / "ident")
    text = (tmp_path / "ident" / "identification.md").read_text()
    assert "| mass_kg | 0.65 | 0.002 | kg |" in text
    assert "| rotor_drag_n_s2_m | n/a | n/a |" in text
    assert "| p_dot_rad_s2 | 0.5 |" in text
    assert "the rotor thrust at full command, 3.19 N" in text
    assert "| p [rad/s] | 0.004 | 0.003 | 1.33 |" in text
    assert "![rates](rates.png)" in text and "`airframe.toml`" in text
    data = json.loads((tmp_path / "ident" / "identification.json").read_text())
    assert data["validation"]["passed"] is True
    assert data["estimates"][3] == {"parameter": "rotor_drag_n_s2_m", "estimate": None,
                                    "std_error": None, "unit": "N s^2/m", "truth": None,
                                    "error_pct": None}


def test_simulated_run_folder_reports_the_truth_beside_the_estimate(capsys, tmp_path,
                                                                    estimator):
    run = tmp_path / "run"
    run.mkdir()
    cols = hover_columns()
    cols["true_p_rad_s"] = cols["gyro_x_rad_s"] - 0.002  # the gyro reads 2 mrad/s high
    cols["true_q_rad_s"] = cols["gyro_y_rad_s"].copy()
    cols["true_r_rad_s"] = cols["gyro_z_rad_s"].copy()
    write_csv(run / "timeseries.csv", cols)
    (run / "metrics.json").write_text(json.dumps({"airframe": "iris", "scenario": "x"}))
    estimator(mass_scale=1.01)
    code, out, _ = _run(capsys, "identify", run, "--mass-kg", 1.5)
    assert code == 0
    data = json.loads((run / "identification" / "identification.json").read_text())
    mass = data["estimates"][0]
    assert mass["truth"] == 1.5 and mass["error_pct"] == pytest.approx(1.0)
    assert "truth" in out and "+1.00" in out


def test_truth_values_of_an_airframe_are_its_constants():
    from quadsitl.identify.report import truth_values

    a = get_airframe("report")
    truth = truth_values(a)
    # thrust-to-weight 2 at full command over 4 rotors
    assert 4 * truth["max_thrust_per_rotor_n"] == pytest.approx(2 * 0.65 * 9.80665)
    assert truth["yaw_moment_per_thrust_m"] == pytest.approx(7.5e-7 / 3.13e-5)
    assert truth["inertia_zz_kg_m2"] == 0.013
    assert truth["drag_x_1_s"] == pytest.approx(0.25 / 0.65)
    assert truth["thrust_model_factor"] == 1.0


def test_failed_validation_writes_the_report_and_no_model_file(capsys, tmp_path, hover_csv,
                                                                 estimator):
    out_dir = tmp_path / "ident"
    out_dir.mkdir()
    (out_dir / AIRFRAME_FILE).write_text("# an earlier run's\n")
    estimator(passed=False, message="p RMS 3.1x its floor (1.5x allowed)")
    code, out, err = _run(capsys, "identify", hover_csv, "--airframe", "report",
                          "--mass-kg", 0.65, "--out", out_dir)
    assert code == command.EXIT_NOT_VALIDATED
    assert not any((out_dir / name).exists() for name in MODEL_FILES)
    text = (out_dir / "identification.md").read_text()
    assert "validation failed: no airframe, vehicle or parameter file" in text
    assert "p RMS 3.1x its floor" in text
    assert "removed airframe.toml, written by an earlier run" in text
    assert "failed its held-out validation" in err and "Traceback" not in err
    assert "FAILED: p RMS 3.1x" in out


def test_result_without_prediction_series_says_so_and_has_no_plots(capsys, tmp_path,
                                                                   hover_csv, estimator):
    estimator(with_series=False)
    code, _, _ = _run(capsys, "identify", hover_csv, "--airframe", "report", "--mass-kg",
                      0.65, "--out", tmp_path / "ident")
    assert code == 0
    assert not list((tmp_path / "ident").glob("*.png"))
    assert "no prediction series" in (tmp_path / "ident" / "identification.md").read_text()


def test_estimator_gets_the_checked_record_the_scale_and_the_holdout(capsys, tmp_path,
                                                                     estimator):
    cols = hover_columns()
    cols["gyro_x_rad_s"][10] = math.nan
    calls = estimator()
    _run(capsys, "identify", write_csv(tmp_path / "fc.csv", cols), "--airframe", "iris",
         "--rotor-thrust-n", 8.0, "--holdout", 0.3, "--out", tmp_path / "ident")
    seen = calls[0].seen
    assert len(seen["record"]) == len(cols["time_s"]) - 1
    assert np.isfinite(seen["record"].gyro_frd_rad_s).all()
    assert seen["reference"].max_thrust_per_rotor_n == 8.0
    assert seen["reference"].mass_kg is None
    assert seen["reference"].vehicle.mass_kg == 1.5  # iris's vehicle file
    assert seen["holdout"] == 0.3
    assert calls[0].base_airframe.name == "iris"
    assert "dropped 1 row(s) with NaN" in (tmp_path / "ident" /
                                           "identification.md").read_text()


def test_vehicle_option_sets_the_vehicle_the_log_was_flown_with(capsys, tmp_path, hover_csv,
                                                                estimator):
    from quadsitl.vehicles import vehicle_config_for

    believed = vehicle_config_for(get_airframe("report"), mass_kg=0.5)
    path = tmp_path / "believed.toml"
    path.write_text(believed.to_toml())
    calls = estimator()
    code, _, err = _run(capsys, "identify", hover_csv, "--airframe", "report", "--vehicle",
                        path, "--mass-kg", 0.65, "--out", tmp_path / "ident")
    assert code == 0, err
    assert calls[0].seen["reference"].vehicle == believed


def test_default_out_dir_is_beside_the_log():
    assert command.default_out_dir(Path("logs/fc.csv")) == Path("logs/fc-identification")


def _bad_csv(tmp_path, what: str) -> Path:
    cols = hover_columns()
    if what == "no actuator data":
        for k in range(4):
            cols[f"esc_{k}"][:] = 0.0
    elif what == "too short":
        cols = hover_columns(duration_s=8.0)
    elif what == "gap":
        cols = {k: np.delete(v, np.s_[100:200]) for k, v in cols.items()}
    elif what == "nan rows":
        cols["accel_x_m_s2"][::10] = math.nan
    elif what == "rotor count":
        cols = hover_columns(n_motors=6)
    elif what == "never armed":
        cols["armed"][:] = 0.0
    elif what == "never airborne":
        cols["est_altitude_m"][:] = 0.0
    elif what == "no sensors":
        cols = {k: v for k, v in cols.items() if not k.startswith(("gyro", "accel"))}
    return write_csv(tmp_path / "bad.csv", cols)


@pytest.mark.parametrize("what, message", [
    ("no actuator data", "no actuator data"),
    ("too short", "only 8.0 s of armed flight"),
    ("gap", "1 gap(s) in the flight (0.404 s after t = 0.396 s"),
    ("nan rows", "750 of 7500 rows (10.0 %) have NaN"),
    ("rotor count", "the log drives 6 motors, the reference vehicle has 4 rotors"),
    ("never armed", "never armed"),
    ("never airborne", "never leaves the ground"),
    ("no sensors", "`quadsitl fly sysid`"),
])
def test_bad_log_exits_1_with_its_message_and_writes_nothing(capsys, tmp_path, estimator,
                                                             what, message):
    calls = estimator()
    out_dir = tmp_path / "ident"
    code, out, err = _run(capsys, "identify", _bad_csv(tmp_path, what), "--airframe",
                          "report", "--mass-kg", 0.65, "--out", out_dir)
    assert code == command.EXIT_BAD_LOG
    assert message in err
    assert err.startswith("quadsitl identify: error: ") and "Traceback" not in err
    assert "nothing written" in err
    assert not out_dir.exists() and calls == []


def test_fit_the_estimator_refuses_exits_1_and_writes_nothing(capsys, tmp_path, hover_csv,
                                                              monkeypatch):
    from quadsitl.identify.record import IdentificationError

    def refuse(*a, **k):
        raise IdentificationError("the log does not excite yaw: fly `quadsitl fly sysid`")
    monkeypatch.setattr(command, "_estimator", lambda: refuse)
    code, _, err = _run(capsys, "identify", hover_csv, "--airframe", "report", "--mass-kg",
                        0.65, "--out", tmp_path / "ident")
    assert code == command.EXIT_BAD_LOG
    assert "does not excite yaw" in err
    assert not (tmp_path / "ident").exists()


@pytest.mark.parametrize("argv, message", [
    (["--airframe", "report"], "one of the arguments --mass-kg --rotor-thrust-n is required"),
    (["--airframe", "report", "--mass-kg", "1", "--rotor-thrust-n", "3"], "not allowed with"),
    (["--airframe", "report", "--mass-kg", "-1"], "must be a positive number"),
    (["--airframe", "report", "--mass-kg", "1", "--holdout", "0.9"], "must be in [0.05, 0.5]"),
])
def test_bad_options_exit_2(capsys, hover_csv, estimator, argv, message):
    with pytest.raises(SystemExit) as exc:
        main(["identify", str(hover_csv), *argv])
    assert exc.value.code == command.EXIT_USAGE
    assert message in capsys.readouterr().err


@pytest.mark.parametrize("argv, message", [
    ([], "the log does not say which airframe flew it: give --airframe"),
    (["--airframe", "nosuch"], "unknown airframe 'nosuch'"),
    (["--airframe", "report", "--vehicle", "missing.toml"], "--vehicle missing.toml"),
])
def test_unknown_vehicle_exits_2(capsys, hover_csv, estimator, tmp_path, argv, message):
    code, _, err = _run(capsys, "identify", hover_csv, "--mass-kg", 0.65, *argv,
                        "--out", tmp_path / "ident")
    assert code == command.EXIT_USAGE
    assert message in err and "Traceback" not in err
    assert not (tmp_path / "ident").exists()


def test_out_that_cannot_be_written_exits_2_without_traceback(capsys, tmp_path, hover_csv,
                                                             estimator):
    blocker = tmp_path / "ident"
    blocker.write_text("a file, not a folder")
    code, _, err = _run(capsys, "identify", hover_csv, "--airframe", "report", "--mass-kg",
                        0.65, "--out", blocker)
    assert code == command.EXIT_USAGE
    assert f"cannot write to {blocker}" in err and "Traceback" not in err


def test_hover_thrust_of_an_identified_vehicle():
    from quadsitl.identify.outputs import identified_params
    from quadsitl.vehicles import vehicle_config_for

    v = vehicle_config_for(get_airframe("iris"))
    expected = 1.5 * STANDARD_GRAVITY_M_S2 / (4 * v.max_thrust_per_rotor_n)
    assert identified_params(v) == {"COM_HOVER_THR": pytest.approx(expected)}


def _tlog(path: Path, seconds: float, rate_hz: float = 50.0) -> Path:
    """A ground station's .tlog of a vehicle hovering 3 m up: RAW_IMU, SERVO_OUTPUT_RAW
    and LOCAL_POSITION_NED at ``rate_hz``, a HEARTBEAT (armed) every second."""
    import struct

    from pymavlink.dialects.v20 import common as m

    mav = m.MAVLink(None, srcSystem=1, srcComponent=1)
    armed = m.MAV_MODE_FLAG_SAFETY_ARMED | m.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
    frames = []
    for k in range(round(seconds * rate_hz)):
        t = 100.0 + k / rate_hz
        msgs = [m.MAVLink_raw_imu_message(round(t * 1e6), 0, 0, -1000, 0, 0, 0, 0, 0, 0),
                m.MAVLink_servo_output_raw_message(round(t * 1e6), 0, 1500, 1500, 1500, 1500,
                                                   *([0] * 12)),
                m.MAVLink_local_position_ned_message(round(t * 1e3), 0, 0, -3.0, 0, 0, 0)]
        if k % round(rate_hz) == 0:
            msgs.insert(0, m.MAVLink_heartbeat_message(
                m.MAV_TYPE_QUADROTOR, m.MAV_AUTOPILOT_ARDUPILOTMEGA, armed, 2, 4, 3))
        stamp = struct.pack(">Q", round((1.7e9 + t) * 1e6))
        frames += [stamp + msg.pack(mav) for msg in msgs]
    path.write_bytes(b"".join(frames))
    return path


def test_tlog_is_read_checked_and_identified(capsys, tmp_path, estimator):
    calls = estimator()
    code, out, err = _run(capsys, "identify", _tlog(tmp_path / "flight.tlog", 25.0),
                          "--airframe", "report", "--mass-kg", 0.65)
    assert code == command.EXIT_OK, err
    record = calls[0].seen["record"]
    assert "(tlog)" in record.source and record.sample_rate_hz == pytest.approx(50.0)
    assert record.motor_commands.mean() == pytest.approx(0.5)  # 1500 us of 1000..2000
    assert (tmp_path / "flight-identification" / AIRFRAME_FILE).is_file()


def test_tlog_pwm_range_maps_the_outputs(capsys, tmp_path, estimator):
    calls = estimator()
    code, _, err = _run(capsys, "identify", _tlog(tmp_path / "flight.tlog", 25.0),
                        "--airframe", "report", "--mass-kg", 0.65, "--pwm-range", 1100, 1900)
    assert code == command.EXIT_OK, err
    # 1500 us is half way between 1100 and 1900 us too
    assert calls[0].seen["record"].motor_commands.mean() == pytest.approx(0.5)
    code, _, err = _run(capsys, "identify", _tlog(tmp_path / "flight.tlog", 25.0),
                        "--airframe", "report", "--mass-kg", 0.65, "--pwm-range", 1000, 1250)
    assert code == command.EXIT_OK, err
    assert calls[1].seen["record"].motor_commands.mean() == 1.0  # clipped at full command


@pytest.mark.parametrize("log, pwm, message", [
    ("fc.csv", ["1000", "2000"], "only for a .tlog"),
    ("flight.tlog", ["1900", "1100"], "MIN_US must be below MAX_US"),
])
def test_bad_pwm_range_exits_2(capsys, tmp_path, estimator, log, pwm, message):
    path = tmp_path / log
    path.write_bytes(b"")
    code, _, err = _run(capsys, "identify", path, "--airframe", "report", "--mass-kg", 0.65,
                        "--pwm-range", *pwm)
    assert code == command.EXIT_USAGE and message in err


def test_short_tlog_is_refused_with_how_long_it_flew(capsys, tmp_path, estimator):
    code, _, err = _run(capsys, "identify", _tlog(tmp_path / "flight.tlog", 12.0),
                        "--airframe", "report", "--mass-kg", 0.65)
    assert code == command.EXIT_BAD_LOG
    assert "(tlog)" in err and "s of armed flight" in err
