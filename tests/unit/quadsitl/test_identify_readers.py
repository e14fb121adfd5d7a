"""The log readers: a run folder, a quad-fc CSV, the suffix dispatch, what a log lacks."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from helpers.identify_logs import fly_sensor_run, hover_columns, write_csv

from quadsitl.identify.readers import read_fc_csv, read_log, read_run_folder
from quadsitl.identify.record import IdentificationError


@pytest.fixture(scope="module")
def hover_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("run") / "hover-default"
    cols = fly_sensor_run(out, "hover", "quad250")
    return out, cols


def test_run_folder_gives_the_samples_the_flight_controller_handled(hover_run):
    out, cols = hover_run
    rec = read_run_folder(out)
    assert len(rec) == len(cols["time_s"]) == 2500  # 10 s at 250 Hz
    assert rec.sample_rate_hz == pytest.approx(250.0)
    # the gyro reads the plant's body rates, off by its noise and bias only
    err = rec.gyro_frd_rad_s - np.column_stack([rec.truth[f"true_{a}_rad_s"] for a in "pqr"])
    assert np.abs(np.mean(err, axis=0)).max() < 0.02
    assert np.std(err, axis=0).max() < 0.02
    assert rec.n_rotors == 4
    np.testing.assert_allclose(rec.motor_commands[:, 3], cols["esc_3"], rtol=1e-9)
    # a quad250 (thrust-to-weight 4, quadratic ESC) hovers at sqrt(1/4) = 0.5
    assert rec.motor_commands.mean() == pytest.approx(0.5, abs=0.05)
    assert rec.armed.all()


def test_run_folder_says_which_airframe_and_scenario_flew(hover_run):
    rec = read_run_folder(hover_run[0])
    assert rec.airframe == "quad250"
    assert rec.meta["scenario"] == "hover"


def test_run_folder_hovering_vehicle_reads_its_weight_on_the_accelerometer(hover_run):
    rec = read_log(hover_run[0])
    # a steady hover: the specific force is about (0, 0, -g) in body FRD
    assert np.mean(rec.accel_frd_m_s2[:, 2]) == pytest.approx(-9.81, abs=0.1)
    assert np.mean(rec.altitude_m) == pytest.approx(2.0, abs=0.1)
    np.testing.assert_allclose(np.degrees(rec.attitude_rad[:, 0]),
                               hover_run[1]["est_roll_deg"], atol=1e-7)


def test_run_folder_estimates_and_truth_in_their_places(hover_run):
    rec = read_log(hover_run[0])
    # down velocity is minus the climb-rate estimate
    np.testing.assert_allclose(rec.velocity_ned_m_s[:, 2], -hover_run[1]["est_climb_m_s"],
                               rtol=1e-9, atol=1e-12)
    assert np.isfinite(rec.velocity_ned_m_s[:, :2]).all()  # a sensor log has them
    assert {"true_p_rad_s", "true_altitude_m", "north_m"} <= set(rec.truth)


def test_run_folder_battery_voltage_is_the_flight_controllers_5_hz_reading(hover_run):
    rec = read_log(hover_run[0])
    v = rec.battery_v
    # a 4S pack under load, in millivolt steps per cell, read every 0.2 s (50 samples)
    assert v.min() > 4 * 3.3 and v.max() < 4 * 4.2
    changes = np.flatnonzero(np.diff(v))
    assert len(changes) >= 40 and set(np.diff(changes) % 50) == {0}
    assert v[-1] < v[0]  # the pack discharges


def test_fc_csv_has_no_airframe_record(tmp_path):
    path = write_csv(tmp_path / "fc.csv", hover_columns(5.0))
    rec = read_log(path)
    assert rec.airframe is None
    assert len(rec) == 1250
    assert rec.motor_commands.shape == (1250, 4)
    assert rec.altitude_m[0] == 2.0
    assert rec.battery_v is not None and np.all(rec.battery_v == 12.0)
    assert "quad-fc CSV" in rec.source


def test_fc_csv_reads_as_many_motors_as_the_log_has(tmp_path):
    rec = read_fc_csv(write_csv(tmp_path / "hexa.csv", hover_columns(2.0, n_motors=6)))
    assert rec.n_rotors == 6


def test_csv_without_armed_column_counts_spinning_motors_as_armed(tmp_path):
    cols = hover_columns(2.0)
    del cols["armed"]
    for k in range(4):
        cols[f"esc_{k}"][:100] = 0.0
    rec = read_fc_csv(write_csv(tmp_path / "fc.csv", cols))
    assert not rec.armed[:100].any() and rec.armed[100:].all()


def test_log_without_sensor_columns_says_how_to_record_them(tmp_path):
    cols = hover_columns(2.0)
    for name in ("gyro_x_rad_s", "gyro_y_rad_s", "gyro_z_rad_s", "accel_x_m_s2",
                 "accel_y_m_s2", "accel_z_m_s2"):
        del cols[name]
    with pytest.raises(IdentificationError) as err:
        read_log(write_csv(tmp_path / "old.csv", cols))
    text = str(err.value)
    assert "no IMU columns" in text
    assert "quadsitl fly sysid" in text and "log_sensors = true" in text
    assert "--log-sensors" in text


def test_old_run_folder_without_sensor_columns_is_refused(tmp_path):
    from quadsitl.flight import fly_to_folder
    from quadsitl.runner import RunConfig

    fly_to_folder("hover", RunConfig(), tmp_path / "run")
    with pytest.raises(IdentificationError, match="no IMU columns"):
        read_log(tmp_path / "run")


def test_log_without_motor_columns_is_refused(tmp_path):
    cols = {k: v for k, v in hover_columns(2.0).items() if not k.startswith("esc_")}
    with pytest.raises(IdentificationError, match="no motor commands"):
        read_log(write_csv(tmp_path / "fc.csv", cols))


def test_rows_out_of_time_order_are_refused_with_the_row(tmp_path):
    cols = hover_columns(2.0)
    cols["time_s"][10] = cols["time_s"][9]
    with pytest.raises(IdentificationError, match="time does not increase at data row 11"):
        read_log(write_csv(tmp_path / "fc.csv", cols))


def test_nan_values_are_kept_for_the_checks(tmp_path):
    cols = hover_columns(2.0)
    cols["gyro_x_rad_s"][5] = math.nan
    cols["time_s"][7] = math.nan
    rec = read_log(write_csv(tmp_path / "fc.csv", cols))
    assert np.isnan(rec.gyro_frd_rad_s[5, 0]) and np.isnan(rec.time_s[7])


@pytest.mark.parametrize("name, message", [
    ("missing.csv", "no such file"),
    ("log.bin", "not a log this reads"),
])
def test_unknown_path_or_kind_is_refused(tmp_path, name, message):
    path = tmp_path / name
    if name.endswith(".bin"):
        path.write_bytes(b"\0\1")
    with pytest.raises(IdentificationError, match=message):
        read_log(path)


def test_folder_that_is_no_run_folder_is_refused(tmp_path):
    with pytest.raises(IdentificationError, match="not a run folder"):
        read_log(tmp_path)


def test_unreadable_csv_is_refused(tmp_path):
    path = tmp_path / "fc.csv"
    path.write_text("")
    with pytest.raises(IdentificationError, match="cannot read the CSV"):
        read_log(path)


def test_run_folder_with_unreadable_metrics_has_no_airframe(tmp_path):
    write_csv(tmp_path / "timeseries.csv", hover_columns(2.0))
    (tmp_path / "metrics.json").write_text("{not json")
    assert read_log(tmp_path).airframe is None
    (tmp_path / "metrics.json").write_text(json.dumps({"airframe": "iris"}))
    assert read_log(tmp_path).airframe == "iris"


def test_tlog_goes_to_the_tlog_reader(tmp_path, monkeypatch):
    import sys
    import types

    seen = []
    fake = types.ModuleType("quadsitl.identify.tlog_reader")
    fake.read_tlog = lambda path: seen.append(path) or "record"  # type: ignore[attr-defined]
    monkeypatch.setitem(sys.modules, "quadsitl.identify.tlog_reader", fake)
    path = tmp_path / "flight.tlog"
    path.write_bytes(b"")
    assert read_log(path) == "record"
    assert seen == [path]
