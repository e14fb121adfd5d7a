"""Step-response metrics against analytic first- and second-order responses."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from quadbase.metrics import run_metrics, step_metrics, wrap_deg

DT = 1e-3
TAU = 0.8


def first_order(t, t0, y0, yf, tau=TAU):
    """Response of 1/(tau s + 1) to a step y0 -> yf at t0."""
    s = np.clip(t - t0, 0.0, None)
    return y0 + (yf - y0) * (1.0 - np.exp(-s / tau))


def second_order(t, t0, y0, yf, zeta, wn):
    """Response of wn^2/(s^2 + 2 zeta wn s + wn^2) to a step y0 -> yf at t0."""
    s = np.clip(t - t0, 0.0, None)
    wd = wn * math.sqrt(1.0 - zeta**2)
    x = 1.0 - np.exp(-zeta * wn * s) / math.sqrt(1 - zeta**2) * np.sin(wd * s + math.acos(zeta))
    return y0 + (yf - y0) * x


def step_setpoint(t, t0, y0, yf):
    return np.where(t >= t0 - 1e-12, yf, y0)


@pytest.mark.parametrize(("t0", "y0", "yf"), [(2.0, 0.0, 1.0), (2.0, 0.0, 5.0),
                                               (1.0, 5.0, 2.0), (3.0, -1.0, -4.0)])
def test_first_order_step_matches_analytic_rise_and_settling(t0, y0, yf):
    t = np.arange(0.0, t0 + 12 * TAU, DT)
    m = step_metrics(t, step_setpoint(t, t0, y0, yf), first_order(t, t0, y0, yf))
    assert m["transition"] == "step"
    assert m["t_step_s"] == pytest.approx(t0, abs=DT)
    assert m["step_size"] == pytest.approx(yf - y0)
    assert m["rise_time_s"] == pytest.approx(TAU * math.log(9.0), abs=1e-4)
    assert m["settling_time_s"] == pytest.approx(TAU * math.log(50.0), abs=1e-4)
    assert m["overshoot_pct"] == 0.0
    assert m["peak_time_s"] is None
    assert m["steady_state_error"] < 1e-4 * abs(yf - y0)


def test_setpoint_held_from_start_counts_as_step_from_initial_response():
    t = np.arange(0.0, 10.0, DT)
    m = step_metrics(t, np.full_like(t, 5.0), first_order(t, 0.0, 0.0, 5.0))
    assert m["t_step_s"] == 0.0
    assert m["step_size"] == pytest.approx(5.0)
    assert m["settling_time_s"] == pytest.approx(TAU * math.log(50.0), abs=1e-4)


@pytest.mark.parametrize("band", [0.02, 0.05])
def test_settling_band_sets_first_order_settling_time(band):
    t = np.arange(0.0, 10.0, DT)
    m = step_metrics(t, np.ones_like(t), first_order(t, 0.0, 0.0, 1.0), band=band)
    assert m["settling_time_s"] == pytest.approx(TAU * math.log(1.0 / band), abs=1e-4)


@pytest.mark.parametrize("zeta", [0.2, 0.5, 0.7])
@pytest.mark.parametrize(("y0", "yf"), [(0.0, 1.0), (4.0, 1.0)])
def test_second_order_overshoot_and_peak_time_match_analytic(zeta, y0, yf):
    wn = 3.0
    t = np.arange(0.0, 1.0 + 12.0 / (zeta * wn), DT)
    m = step_metrics(t, step_setpoint(t, 1.0, y0, yf), second_order(t, 1.0, y0, yf, zeta, wn))
    expected = 100.0 * math.exp(-zeta * math.pi / math.sqrt(1.0 - zeta**2))
    assert m["overshoot_pct"] == pytest.approx(expected, rel=1e-4)
    assert m["peak_time_s"] == pytest.approx(math.pi / (wn * math.sqrt(1 - zeta**2)), abs=DT)


def test_second_order_settling_lies_within_envelope_bound():
    zeta, wn = 0.3, 2.0
    t = np.arange(0.0, 20.0, DT)
    m = step_metrics(t, np.ones_like(t), second_order(t, 0.0, 0.0, 1.0, zeta, wn))
    envelope = math.log(50.0 / math.sqrt(1 - zeta**2)) / (zeta * wn)
    half_period = math.pi / (wn * math.sqrt(1 - zeta**2))
    assert envelope - half_period <= m["settling_time_s"] <= envelope


def test_response_never_settling_gives_none():
    t = np.arange(0.0, 2.0, DT)
    m = step_metrics(t, np.ones_like(t), first_order(t, 0.0, 0.0, 1.0, tau=5.0))
    assert m["settling_time_s"] is None
    assert m["rise_time_s"] is None


def test_window_ends_at_next_setpoint_change():
    t = np.arange(0.0, 12.0, DT)
    sp = step_setpoint(t, 1.0, 0.0, 1.0) + step_setpoint(t, 6.0, 0.0, 2.0)
    y = first_order(t, 1.0, 0.0, 1.0) + first_order(t, 6.0, 0.0, 2.0)
    first = step_metrics(t, sp, y)
    assert first["step_size"] == pytest.approx(1.0)
    assert first["settling_time_s"] == pytest.approx(TAU * math.log(50.0), abs=1e-4)
    second = step_metrics(t, sp, y, t_step=5.0)
    assert second["t_step_s"] == pytest.approx(6.0, abs=DT)
    assert second["step_size"] == pytest.approx(2.0)


def test_t_step_after_last_change_is_rejected():
    t = np.arange(0.0, 5.0, DT)
    sp = step_setpoint(t, 1.0, 0.0, 1.0)
    with pytest.raises(ValueError, match="t_step"):
        step_metrics(t, sp, sp, t_step=3.0)


def test_yaw_step_across_180_deg_is_unwrapped():
    t = np.arange(0.0, 8.0, DT)
    sp = step_setpoint(t, 1.0, 170.0, 190.0)
    y_continuous = first_order(t, 1.0, 170.0, 190.0)
    wrapped = step_metrics(t, sp, wrap_deg(y_continuous), angle_deg=True)
    plain = step_metrics(t, sp, y_continuous)
    for key in ("rise_time_s", "settling_time_s", "overshoot_pct", "steady_state_error",
                "tracking_rms"):
        assert wrapped[key] == pytest.approx(plain[key], abs=1e-9)


def test_yaw_tracking_error_is_the_short_way_round():
    t = np.arange(0.0, 1.0, DT)
    m = step_metrics(t, np.full_like(t, 179.0), np.full_like(t, -179.0), angle_deg=True,
                     min_step=5.0)
    assert m["tracking_rms"] == pytest.approx(2.0)
    assert m["steady_state_error"] == pytest.approx(2.0)


def test_ramp_with_constant_lag_has_analytic_tracking_rms():
    slope, lag, T = 1.5, 0.4, 6.0
    t = np.arange(0.0, T + DT / 2, DT)
    sp = slope * t
    y = slope * np.clip(t - lag, 0.0, None)
    m = step_metrics(t, sp, y)
    expected = slope * lag * math.sqrt((T - 2.0 * lag / 3.0) / T)
    assert m["tracking_rms"] == pytest.approx(expected, rel=1e-4)


def test_ramp_then_hold_measures_from_ramp_end():
    slope, top, lag = 1.5, 5.0, 0.5
    t = np.arange(0.0, 12.0, DT)
    sp = np.clip(slope * t, 0.0, top)
    y = np.clip(slope * (t - lag), 0.0, top)
    m = step_metrics(t, sp, y)
    assert m["transition"] == "ramp"
    assert m["t_step_s"] == 0.0
    assert m["rise_time_s"] == pytest.approx(0.8 * top / slope, abs=2 * DT)
    assert m["overshoot_pct"] == 0.0
    assert m["settling_time_s"] == pytest.approx(lag - 0.02 * top / slope, abs=2 * DT)
    assert m["steady_state_error"] == pytest.approx(0.0, abs=1e-12)


def test_constant_setpoint_gives_only_tracking_metrics():
    t = np.arange(0.0, 3.0, DT)
    m = step_metrics(t, np.full_like(t, 2.0), np.full_like(t, 2.1), min_step=0.5)
    assert m["transition"] == "none"
    assert m["rise_time_s"] is None and m["settling_time_s"] is None
    assert m["overshoot_pct"] is None
    assert m["steady_state_error"] == pytest.approx(0.1)
    assert m["tracking_rms"] == pytest.approx(0.1)


def test_result_is_strict_json():
    t = np.arange(0.0, 1.0, DT)
    m = step_metrics(t, np.ones_like(t), first_order(t, 0.0, 0.0, 1.0, tau=5.0))
    assert json.loads(json.dumps(m, allow_nan=False)) == m


@pytest.mark.parametrize(("kwargs", "field"), [
    ({"response": [0.0, float("nan"), 1.0]}, "response"),
    ({"t": [0.0, 0.2, 0.1]}, "t"),
    ({"setpoint": [1.0, 1.0]}, "setpoint"),
    ({"band": 0.0}, "band"),
    ({"ss_fraction": 1.5}, "ss_fraction"),
])
def test_bad_arguments_name_the_argument(kwargs, field):
    args = {"t": [0.0, 0.1, 0.2], "setpoint": [1.0, 1.0, 1.0], "response": [0.0, 0.5, 0.9]}
    args.update(kwargs)
    with pytest.raises(ValueError, match=field):
        step_metrics(**args)


def _synthetic_columns():
    t = np.arange(0.0, 10.0, DT)
    return {
        "time_s": t,
        "sp_altitude_m": np.full_like(t, 5.0),
        "true_altitude_m": first_order(t, 0.0, 0.0, 5.0),
        "est_altitude_m": first_order(t, 0.0, 0.0, 5.0) + 0.1,
        "sp_roll_deg": step_setpoint(t, 2.0, 0.0, 12.0),
        "true_roll_deg": first_order(t, 2.0, 0.0, 12.0, tau=0.1),
        "est_roll_deg": first_order(t, 2.0, 0.0, 12.0, tau=0.1) + 0.5,
        "true_pitch_deg": np.zeros_like(t),
        "est_pitch_deg": np.zeros_like(t),
        "true_yaw_deg": np.full_like(t, 179.9),
        "est_yaw_deg": np.full_like(t, -179.9),
    }


def test_run_metrics_builds_channel_estimator_and_timing_sections():
    m = run_metrics(_synthetic_columns(), ["altitude", "roll", "throttle"],
                    sim_time_s=10.0, wall_time_s=2.0)
    assert set(m["channels"]) == set(m["channels_true"]) == {"altitude", "roll"}
    assert m["channels_true"]["altitude"]["settling_time_s"] == pytest.approx(
        TAU * math.log(50.0), abs=1e-4)
    assert m["channels_true"]["roll"]["rise_time_s"] == pytest.approx(
        0.1 * math.log(9.0), abs=1e-4)
    # "channels" measures the estimate (truth + the synthetic estimate error)
    assert m["channels"]["altitude"]["tracking_rms"] != m["channels_true"]["altitude"][
        "tracking_rms"]
    assert m["estimator"]["altitude_rms_m"] == pytest.approx(0.1)
    assert m["estimator"]["yaw_rms_deg"] == pytest.approx(0.2)
    assert m["estimator"]["attitude_rms_deg"] == pytest.approx(math.sqrt((0.25 + 0.04) / 3))
    assert m["realtime_factor"] == pytest.approx(5.0)
    json.dumps(m, allow_nan=False)


def test_run_metrics_defaults_to_channels_with_setpoint_columns():
    m = run_metrics(_synthetic_columns(), sim_time_s=10.0, wall_time_s=0.0)
    assert set(m["channels"]) == {"altitude", "roll"}
    assert m["realtime_factor"] is None


def test_run_metrics_missing_column_is_named():
    columns = _synthetic_columns()
    del columns["true_roll_deg"]
    with pytest.raises(ValueError, match="true_roll_deg"):
        run_metrics(columns, ["roll"], sim_time_s=1.0, wall_time_s=1.0)


def test_measure_at_s_picks_the_later_step_of_one_channel_only():
    """A take-off to 2.5 m (tau 0.8 s) then a step to 5 m at 8 s (tau 0.4 s): measured
    from 8 s, altitude gives the second step's first-order settling time; roll, not
    named, still measures its first step."""
    columns = _synthetic_columns()
    t = columns["time_s"]
    columns["sp_altitude_m"] = np.where(t < 8.0, 2.5, 5.0)
    response = first_order(t, 0.0, 0.0, 2.5)
    response = np.where(t < 8.0, response, first_order(t, 8.0, response[t < 8.0][-1], 5.0,
                                                       tau=0.4))
    columns["true_altitude_m"] = columns["est_altitude_m"] = response
    m = run_metrics(columns, ["altitude", "roll"], sim_time_s=10.0, wall_time_s=1.0,
                    measure_at_s={"altitude": 8.0})
    alt = m["channels_true"]["altitude"]
    assert alt["t_step_s"] == pytest.approx(8.0)
    assert alt["step_size"] == pytest.approx(2.5)
    # the take-off left 2.5 * exp(-8 / 0.8) below 2.5: within 2 % of the step
    assert alt["settling_time_s"] == pytest.approx(0.4 * math.log(50.0), abs=2 * DT)
    assert m["channels"]["altitude"]["t_step_s"] == pytest.approx(8.0)
    assert m["channels_true"]["roll"]["t_step_s"] == pytest.approx(2.0)
