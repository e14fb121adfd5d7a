"""Bad input to the identification: each refused with what is missing and how to record
it; a few NaN rows dropped with a note."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
from helpers.identify_logs import airframe_and_vehicle, hover_columns

from quadsitl.identify.checks import MIN_FLIGHT_S, airborne, check_record
from quadsitl.identify.readers import record_from_columns
from quadsitl.identify.record import IdentificationError, Reference


def _record(cols=None, **changes):
    rec = record_from_columns(cols if cols is not None else hover_columns(), "test.csv")
    return replace(rec, **changes) if changes else rec


@pytest.fixture
def reference():
    return Reference(airframe_and_vehicle("report")[1], mass_kg=0.65)


def _refused(record, reference) -> str:
    with pytest.raises(IdentificationError) as err:
        check_record(record, reference)
    return str(err.value)


def test_clean_hover_log_passes_with_its_flight_time(reference):
    checked = check_record(_record(), reference)
    assert checked.notes == ()
    assert checked.flight_s == pytest.approx(30.0, abs=0.01)
    assert len(checked.record) == 7500


def test_log_with_no_motor_command_says_there_is_no_actuator_data(reference):
    cols = hover_columns()
    for k in range(4):
        cols[f"esc_{k}"][:] = 0.0
    text = _refused(_record(cols), reference)
    assert "no actuator data" in text and "SERVO_OUTPUT_RAW" in text


def test_log_with_motor_columns_all_nan_has_no_actuator_data(reference):
    cols = hover_columns()
    for k in range(4):
        cols[f"esc_{k}"][:] = math.nan
    assert "no actuator data" in _refused(_record(cols), reference)


def test_short_log_says_how_long_it_flew_and_how_to_record_more(reference):
    text = _refused(_record(hover_columns(duration_s=12.0)), reference)
    assert "only 12.0 s of armed flight" in text
    assert f"{MIN_FLIGHT_S:g} s at least" in text
    assert "quadsitl fly sysid" in text


def test_only_the_airborne_time_counts(reference):
    cols = hover_columns(duration_s=40.0)
    cols["est_altitude_m"][: 250 * 25] = 0.0  # 25 s armed on the ground, 15 s flying
    assert "only 15.0 s of armed flight" in _refused(_record(cols), reference)


def test_only_one_stretch_of_flight_counts(reference):
    cols = hover_columns(duration_s=40.0)
    cols["est_altitude_m"][250 * 15: 250 * 25] = 0.0  # landed for 10 s: 15 s flights
    assert "only 15.0 s of armed flight" in _refused(_record(cols), reference)


def test_gap_on_the_ground_disarmed_is_harmless(reference):
    cols = hover_columns(duration_s=40.0)
    cols["armed"][:1000] = 0.0
    cols["est_altitude_m"][:1000] = 0.0
    keep = np.ones(len(cols["time_s"]), bool)
    keep[200:400] = False  # 0.8 s missing before arming
    checked = check_record(_record({k: v[keep] for k, v in cols.items()}), reference)
    assert checked.flight_s == pytest.approx(36.0, abs=0.01)


def test_gap_armed_on_the_ground_before_take_off_is_harmless(reference):
    # a ground station's tlog loses packets while it arms; the fit takes the flight only
    cols = hover_columns(duration_s=40.0)
    cols["est_altitude_m"][:1000] = 0.0  # armed on the ground for 4 s
    keep = np.ones(len(cols["time_s"]), bool)
    keep[200:400] = False  # 0.8 s missing, armed, before the take-off
    checked = check_record(_record({k: v[keep] for k, v in cols.items()}), reference)
    assert checked.flight_s == pytest.approx(36.0, abs=0.01)


def test_run_cut_short_is_noted(reference):
    checked = check_record(_record(meta={"complete": False}), reference)
    assert checked.notes == ("the run was cut short (its metrics.json says complete: "
                             "false)",)


def test_gap_is_refused_and_located(reference):
    cols = hover_columns()
    keep = np.ones(len(cols["time_s"]), bool)
    keep[2500:2550] = False  # 0.2 s missing after t = 9.996 s
    text = _refused(_record({k: v[keep] for k, v in cols.items()}), reference)
    assert "1 gap(s) in the flight" in text
    assert "0.204 s after t = 9.996 s" in text
    assert "sample period is 4 ms" in text


def test_many_gaps_name_the_first_three(reference):
    cols = hover_columns()
    keep = np.ones(len(cols["time_s"]), bool)
    for start in (1000, 2000, 3000, 4000, 5000):
        keep[start:start + 10] = False
    text = _refused(_record({k: v[keep] for k, v in cols.items()}), reference)
    assert "5 gap(s)" in text and "and 2 more" in text


def test_a_few_nan_rows_are_dropped_with_a_note(reference):
    cols = hover_columns()
    cols["gyro_y_rad_s"][100] = math.nan
    cols["esc_2"][4000] = math.nan
    cols["time_s"][6000] = math.nan
    checked = check_record(_record(cols), reference)
    assert len(checked.record) == 7500 - 3
    assert np.isfinite(checked.record.gyro_frd_rad_s).all()
    assert np.all(np.diff(checked.record.time_s) > 0)
    assert checked.notes == ("dropped 3 row(s) with NaN in the fitted columns "
                             "(at t = 0.400 s, 16.000 s, row 6001)",)
    assert len(checked.record.truth["true_altitude_m"]) == 7500 - 3


def test_many_nan_rows_are_refused(reference):
    cols = hover_columns()
    cols["accel_z_m_s2"][::20] = math.nan  # 5 % of the rows
    text = _refused(_record(cols), reference)
    assert "375 of 7500 rows (5.0 %) have NaN" in text
    assert "up to 1 % are dropped" in text


def test_nan_rows_in_a_block_are_a_gap(reference):
    cols = hover_columns()
    cols["gyro_x_rad_s"][3000:3040] = math.nan  # 0.5 % of the rows, but 0.16 s in one go
    assert "gap(s)" in _refused(_record(cols), reference)


def test_other_airframes_rotor_count_is_refused(reference):
    text = _refused(_record(hover_columns(n_motors=6)), reference)
    assert "drives 6 motors" in text and "has 4 rotors" in text
    assert "--airframe" in text


def test_unused_trailing_output_channels_are_dropped(reference):
    cols = hover_columns(n_motors=8)
    for k in range(4, 8):
        cols[f"esc_{k}"][:] = 0.0
    checked = check_record(_record(cols), reference)
    assert checked.record.n_rotors == 4
    assert checked.notes == ("motor columns 5..8 stay at zero: dropped",)


def test_never_armed_log_is_refused(reference):
    cols = hover_columns()
    cols["armed"][:] = 0.0
    assert "never armed" in _refused(_record(cols), reference)


def test_log_that_never_leaves_the_ground_is_refused(reference):
    cols = hover_columns()
    cols["est_altitude_m"][:] = 0.4
    assert "never leaves the ground" in _refused(_record(cols), reference)


def test_ground_level_is_where_the_vehicle_sat_disarmed():
    _, vehicle = airframe_and_vehicle("report")
    cols = hover_columns(duration_s=4.0)
    cols["est_altitude_m"][:] = 480.0  # an altitude above sea level
    cols["armed"][:500] = 0.0
    cols["est_altitude_m"][750:] = 482.0
    flying = airborne(_record(cols), vehicle.idle_command)
    assert not flying[:750].any() and flying[750:].all()


def test_without_altitude_the_motor_commands_tell_flight():
    _, vehicle = airframe_and_vehicle("report")
    cols = hover_columns(duration_s=4.0)
    del cols["est_altitude_m"]
    for k in range(4):
        cols[f"esc_{k}"][:500] = vehicle.idle_command
    flying = airborne(_record(cols), vehicle.idle_command)
    assert not flying[:500].any() and flying[500:].all()


def test_slow_log_is_refused_with_the_stream_rate_to_set(reference):
    text = _refused(_record(hover_columns(duration_s=60.0, rate_hz=10.0)), reference)
    assert "samples at 10 Hz" in text and "streamrate" in text


def test_empty_log_is_refused(reference):
    rec = _record(hover_columns(duration_s=0.004))
    assert "1 sample(s)" in _refused(rec, reference)
