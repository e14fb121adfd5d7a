"""Commander: arming checks, modes, takeoff, landing detection, auto-disarm, failsafes."""

import math

import numpy as np
import pytest

from firmware_py.commander import (
    Commander,
    CommanderInputs,
    CommanderParams,
    CommandResult,
    FlightMode,
    LinkLossAction,
    MavResult,
    Severity,
    VehicleState,
)

EPOCH_US = 1_700_000_000_000_000  # a Unix-epoch time base (2023), in us
DT_S = 0.02
HOVER = 0.5  # thrust command that holds the vehicle in the air (default hover_thrust_norm)


def _inputs(t_s, t0_us=0, **kw):
    """On-ground, level, healthy inputs at ``t_s`` seconds after ``t0_us``."""
    values = dict(estimator_converged=True, roll_rad=0.0, pitch_rad=0.0, sensors_healthy=True,
                  altitude_m=0.0, climb_rate_m_s=0.0, thrust_cmd_norm=0.0)
    values.update(kw)
    return CommanderInputs(time_us=t0_us + round(t_s * 1e6), **values)


class Clock:
    """Drives a commander with inputs on a fixed step and collects its events."""

    def __init__(self, cmd, t0_us=0):
        self.cmd, self.t0_us, self.t_s, self.events, self.out = cmd, t0_us, 0.0, [], None

    def step(self, **kw):
        self.out = self.cmd.update(_inputs(self.t_s, self.t0_us, **kw))
        self.events.extend(self.out.events)
        self.t_s += DT_S
        return self.out

    def run(self, duration_s, **kw):
        for _ in range(round(duration_s / DT_S)):
            self.step(**kw)
        return self.out

    def texts(self):
        return [text for _, text in self.events]


def _armed(params=None, t0_us=0, **kw):
    cmd = Commander(params or CommanderParams())
    clock = Clock(cmd, t0_us)
    clock.step(**kw)
    assert cmd.request_arm().accepted
    clock.step(**kw)
    return cmd, clock


def _flying(params=None, t0_us=0, altitude_m=2.5):
    """Armed, taken off and hovering at ``altitude_m`` in the hold mode."""
    cmd, clock = _armed(params, t0_us)
    assert cmd.request_takeoff(altitude_m).accepted
    clock.run(1.0, altitude_m=altitude_m, thrust_cmd_norm=HOVER)
    assert cmd.state is VehicleState.FLYING
    return cmd, clock


# ------------------------------------------------------------------ arming checks
@pytest.mark.parametrize(("mode", "kw", "reason"), [
    (FlightMode.ALT_HOLD, dict(estimator_converged=False), "estimator not converged"),
    (FlightMode.ALT_HOLD, dict(sensors_healthy=False, sensors_reason="baro timeout"),
     "sensors unhealthy: baro timeout"),
    (FlightMode.ALT_HOLD, dict(sensors_healthy=False), "sensors unhealthy"),
    (FlightMode.ALT_HOLD, dict(roll_rad=math.radians(25.0)), "vehicle not level"),
    (FlightMode.GUIDED, dict(pitch_rad=math.radians(-30.0)), "vehicle not level"),
    (FlightMode.ALT_HOLD, dict(battery_low=True), "battery low"),
    (FlightMode.ALT_HOLD, dict(throttle_stick_norm=0.5), "throttle not low"),
    (FlightMode.STABILIZE, dict(throttle_stick_norm=0.11), "throttle not low"),
    (FlightMode.STABILIZE, dict(), "STABILIZE needs RC"),
    (FlightMode.STABILIZE, dict(throttle_stick_norm=0.0, rc_lost=True), "STABILIZE needs RC"),
])
def test_arming_refused_with_reason(mode, kw, reason):
    cmd = Commander()
    assert cmd.request_mode(mode).accepted
    cmd.update(_inputs(0.0, **kw))
    res = cmd.request_arm()
    assert not res.accepted
    assert res.result is MavResult.TEMPORARILY_REJECTED
    assert res.reason.startswith(f"Arming denied: {reason}")
    assert cmd.state is VehicleState.DISARMED
    assert cmd.update(_inputs(0.1, **kw)).events == ()


def test_tilt_combines_roll_and_pitch():
    # cos(tilt) = cos(15 deg)^2 -> tilt = 21.1 deg > 20 deg although each angle is 15 deg.
    cmd = Commander()
    angle = math.radians(15.0)
    cmd.update(_inputs(0.0, roll_rad=angle, pitch_rad=angle))
    res = cmd.request_arm()
    assert not res.accepted and "tilt 21.1 deg" in res.reason


@pytest.mark.parametrize("tilt_deg", [0.0, 19.9])
def test_arming_allowed_below_max_tilt(tilt_deg):
    cmd = Commander()
    cmd.update(_inputs(0.0, roll_rad=math.radians(tilt_deg)))
    assert cmd.request_arm().accepted


@pytest.mark.parametrize("mode", [FlightMode.GUIDED, FlightMode.TAKEOFF])
def test_throttle_position_not_checked_outside_manual_modes(mode):
    cmd = Commander()
    cmd.request_mode(mode)
    cmd.update(_inputs(0.0, throttle_stick_norm=0.9))
    assert cmd.request_arm().accepted


@pytest.mark.parametrize("mode", [FlightMode.STABILIZE, FlightMode.ALT_HOLD])
def test_manual_mode_arms_with_throttle_low(mode):
    cmd = Commander()
    cmd.request_mode(mode)
    cmd.update(_inputs(0.0, throttle_stick_norm=0.05))
    assert cmd.request_arm().accepted
    assert cmd.state is VehicleState.ARMED


def test_alt_hold_arms_without_rc():
    cmd = Commander(CommanderParams(default_mode=FlightMode.ALT_HOLD))
    cmd.update(_inputs(0.0))
    assert cmd.request_arm().accepted


def test_arming_refused_before_any_sensor_data_even_forced():
    res = Commander().request_arm(force=True)
    assert res.result is MavResult.TEMPORARILY_REJECTED
    assert res.reason == "Arming denied: no sensor data"


def test_arm_gives_armed_state_and_event():
    cmd, clock = _armed()
    assert clock.out.state is VehicleState.ARMED
    assert clock.out.armed and clock.out.landed
    assert clock.events == [(Severity.INFO, "Armed")]


@pytest.mark.parametrize("kw", [
    dict(estimator_converged=False), dict(roll_rad=1.0), dict(sensors_healthy=False),
    dict(battery_low=True), dict(throttle_stick_norm=1.0),
])
def test_force_arm_bypasses_checks(kw):
    cmd = Commander()
    clock = Clock(cmd)
    clock.step(**kw)
    res = cmd.request_arm(force=True)
    assert res == CommandResult(True, "Armed", MavResult.ACCEPTED)
    clock.step(**kw)
    assert clock.out.state is VehicleState.ARMED
    assert (Severity.WARNING, "Armed: checks bypassed") in clock.events


def test_arming_in_takeoff_mode_takes_off_to_default_altitude():
    cmd = Commander()
    assert cmd.request_mode(FlightMode.TAKEOFF).accepted
    cmd.update(_inputs(0.0, altitude_m=10.0))
    assert cmd.request_arm().accepted
    out = cmd.update(_inputs(0.02, altitude_m=10.0))
    assert (out.state, out.mode) == (VehicleState.FLYING, FlightMode.TAKEOFF)
    assert out.takeoff_target_m == pytest.approx(12.5)
    assert [t for _, t in out.events] == ["Armed", "Takeoff to 2.5 m"]


# ------------------------------------------------------------------------ disarm
def test_disarm_on_ground_accepted():
    cmd, clock = _armed()
    assert cmd.request_disarm().accepted
    clock.step()
    assert clock.out.state is VehicleState.DISARMED
    assert clock.events[-1] == (Severity.INFO, "Disarmed")


def test_disarm_refused_in_flight():
    cmd, clock = _flying()
    res = cmd.request_disarm()
    assert res.result is MavResult.TEMPORARILY_REJECTED
    assert res.reason == "Disarm denied: vehicle is flying"
    assert clock.step(altitude_m=2.5, thrust_cmd_norm=HOVER).armed


def test_forced_disarm_allowed_in_flight():
    cmd, clock = _flying()
    assert cmd.request_disarm(force=True).accepted
    out = clock.step(altitude_m=2.5, thrust_cmd_norm=HOVER)
    assert out.state is VehicleState.DISARMED
    assert out.events == ((Severity.CRITICAL, "Disarmed: forced in flight"),)


def test_disarm_in_land_mode_stays_in_land_and_refuses_to_arm_until_the_mode_changes():
    cmd, clock = _armed()
    cmd.request_land()
    cmd.request_disarm()
    assert clock.step().mode is FlightMode.LAND  # as ArduCopter: LAND stays LAND
    refused = cmd.request_arm()
    assert not refused.accepted and "LAND not armable" in refused.reason
    assert cmd.request_mode(FlightMode.ALT_HOLD).accepted
    assert cmd.request_arm().accepted


# ----------------------------------------------------------------------- takeoff
def test_takeoff_requires_armed():
    cmd = Commander()
    cmd.update(_inputs(0.0))
    res = cmd.request_takeoff(2.5)
    assert res.result is MavResult.TEMPORARILY_REJECTED
    assert res.reason == "Takeoff denied: not armed"


@pytest.mark.parametrize("altitude_m", [math.nan, math.inf, -1.0, 0.0, 0.49, 100.1, "3"])
def test_takeoff_refuses_bad_altitude(altitude_m):
    cmd, _ = _armed()
    res = cmd.request_takeoff(altitude_m)
    assert res.result is MavResult.DENIED
    assert res.reason.startswith("Takeoff denied: altitude")
    assert cmd.state is VehicleState.ARMED


def test_takeoff_sets_flying_and_target_above_ground():
    cmd, clock = _armed(altitude_m=100.0)
    res = cmd.request_takeoff(2.5)
    assert res == CommandResult(True, "Takeoff to 2.5 m", MavResult.ACCEPTED)
    out = clock.step(altitude_m=100.0, thrust_cmd_norm=HOVER)
    assert (out.state, out.mode) == (VehicleState.FLYING, FlightMode.TAKEOFF)
    assert out.takeoff_target_m == pytest.approx(102.5)
    assert out.events == ((Severity.INFO, "Takeoff to 2.5 m"),)


def test_takeoff_completes_within_tolerance_and_switches_to_alt_hold():
    cmd, clock = _armed()
    cmd.request_takeoff(2.5)
    for altitude_m in (0.0, 0.5, 1.5, 2.15):  # 2.15 m is 0.35 m short: not done
        assert clock.step(altitude_m=altitude_m, thrust_cmd_norm=HOVER,
                          climb_rate_m_s=1.0).mode is FlightMode.TAKEOFF
    out = clock.step(altitude_m=2.25, thrust_cmd_norm=HOVER, climb_rate_m_s=1.0)
    assert (out.state, out.mode) == (VehicleState.FLYING, FlightMode.ALT_HOLD)
    assert out.takeoff_target_m == pytest.approx(2.5)  # the hold's initial set-point
    assert out.events == ((Severity.INFO, "Takeoff complete, ALT_HOLD"),)


def test_takeoff_hold_mode_is_configurable():
    cmd, clock = _flying(CommanderParams(hold_mode=FlightMode.GUIDED))
    assert clock.out.mode is FlightMode.GUIDED


def test_no_landed_detection_while_spooling_up_for_takeoff():
    cmd, clock = _armed()
    cmd.request_takeoff(2.5)
    out = clock.run(3.0)  # thrust still idle: motors slow to spool up
    assert (out.state, out.mode) == (VehicleState.FLYING, FlightMode.TAKEOFF)


def test_takeoff_refused_when_flying_in_another_mode():
    cmd, clock = _flying()
    res = cmd.request_takeoff(5.0)
    assert res.result is MavResult.TEMPORARILY_REJECTED
    assert res.reason == "Takeoff denied: already flying"


def test_new_takeoff_target_during_takeoff_is_taken():
    cmd, clock = _armed()
    cmd.request_takeoff(2.5)
    clock.step(thrust_cmd_norm=HOVER)
    assert cmd.request_takeoff(4.0).accepted
    out = clock.step(thrust_cmd_norm=HOVER)
    assert out.takeoff_target_m == pytest.approx(4.0)
    assert out.events == ((Severity.INFO, "Takeoff to 4 m"),)


def test_liftoff_in_manual_mode_gives_flying():
    cmd, clock = _armed()
    clock.step(altitude_m=0.2, thrust_cmd_norm=0.6)
    assert clock.out.state is VehicleState.ARMED
    out = clock.step(altitude_m=0.6, thrust_cmd_norm=0.6)
    assert out.state is VehicleState.FLYING
    assert out.events == ((Severity.INFO, "Takeoff detected"),)


# ---------------------------------------------------- landing and auto-disarm
def _descend_and_touch_down(clock, *, touchdown_m=0.0):
    """Descend at 0.5 m/s from 2.5 m, then sit on the ground with idle thrust."""
    altitude_m = 2.5
    while altitude_m > touchdown_m:
        altitude_m = max(touchdown_m, altitude_m - 0.5 * DT_S)
        clock.step(altitude_m=altitude_m, climb_rate_m_s=-0.5, thrust_cmd_norm=0.45)
    return clock.t_s


def test_land_request_gives_landing_state():
    cmd, clock = _flying()
    assert cmd.request_land() == CommandResult(True, "Landing", MavResult.ACCEPTED)
    out = clock.step(altitude_m=2.5, thrust_cmd_norm=HOVER)
    assert (out.state, out.mode) == (VehicleState.LANDING, FlightMode.LAND)
    assert out.takeoff_target_m is None
    assert out.events == ((Severity.INFO, "Landing"),)


def test_land_detects_touchdown_then_disarms_after_delay():
    params = CommanderParams()
    cmd, clock = _flying(params)
    cmd.request_land()
    t_touch = _descend_and_touch_down(clock)
    assert clock.out.state is VehicleState.LANDING  # still descending at 0.5 m/s
    t_landed = None
    while cmd.state is not VehicleState.DISARMED and clock.t_s < t_touch + 10.0:
        out = clock.step()
        if t_landed is None and out.state is VehicleState.ARMED:
            t_landed = out.time_us / 1e6
    t_disarmed = clock.out.time_us / 1e6
    assert t_landed - t_touch == pytest.approx(params.landed_time_s, abs=1.5 * DT_S)
    assert t_disarmed - t_landed == pytest.approx(params.land_disarm_delay_s, abs=1.5 * DT_S)
    assert clock.texts()[-2:] == ["Landing detected", "Disarmed: landed"]
    assert clock.out.mode is FlightMode.LAND


def test_no_touchdown_while_thrust_holds_the_vehicle_up():
    cmd, clock = _flying()
    out = clock.run(5.0, altitude_m=2.5, thrust_cmd_norm=HOVER)
    assert out.state is VehicleState.FLYING


def test_no_touchdown_while_falling_with_low_thrust():
    cmd, clock = _flying()
    out = clock.run(2.0, altitude_m=2.5, thrust_cmd_norm=0.0, climb_rate_m_s=-3.0)
    assert out.state is VehicleState.FLYING


def test_landed_in_alt_hold_gives_armed_then_idle_disarm():
    params = CommanderParams()
    cmd, clock = _flying(params)
    _descend_and_touch_down(clock)
    clock.run(params.landed_time_s + 2 * DT_S)
    assert (clock.out.state, clock.out.mode) == (VehicleState.ARMED, FlightMode.ALT_HOLD)
    clock.run(params.ground_idle_disarm_delay_s - 4 * DT_S)
    assert clock.out.armed  # a longer idle delay than in LAND
    clock.run(4 * DT_S)
    assert clock.out.state is VehicleState.DISARMED
    assert clock.texts()[-1] == "Disarmed: idle on ground"


def test_idle_disarm_after_arming_without_takeoff():
    params = CommanderParams(ground_idle_disarm_delay_s=3.0)
    cmd, clock = _armed(params)
    assert clock.run(2.9).armed
    assert not clock.run(0.2).armed


def test_thrust_above_idle_restarts_the_idle_disarm_timer():
    params = CommanderParams(ground_idle_disarm_delay_s=3.0)
    cmd, clock = _armed(params)
    clock.run(2.0)
    clock.step(thrust_cmd_norm=0.4)
    assert clock.run(2.9).armed


def test_touchdown_on_a_roof_relearns_the_ground():
    cmd, clock = _flying()
    cmd.request_land()
    _descend_and_touch_down(clock, touchdown_m=1.0)
    out = clock.run(1.1, altitude_m=1.0)
    assert out.state is VehicleState.ARMED
    assert out.ground_altitude_m == pytest.approx(1.0)


def test_landed_height_gate_blocks_touchdown_high_above_ground():
    cmd, clock = _flying(CommanderParams(landed_max_height_m=0.5))
    out = clock.run(2.0, altitude_m=2.5)  # idle thrust, no climb rate, but 2.5 m up
    assert out.state is VehicleState.FLYING


def test_land_on_ground_disarms_after_land_delay():
    params = CommanderParams()
    cmd, clock = _armed(params)
    cmd.request_land()
    assert clock.run(params.land_disarm_delay_s - 2 * DT_S).armed
    assert not clock.run(3 * DT_S).armed


def test_land_refused_when_disarmed():
    cmd = Commander()
    cmd.update(_inputs(0.0))
    res = cmd.request_mode(FlightMode.LAND)
    assert res.result is MavResult.TEMPORARILY_REJECTED
    assert cmd.mode is not FlightMode.LAND


# -------------------------------------------------------------------- failsafes
HOLD_S = CommanderParams().failsafe_hold_s
AIR = dict(altitude_m=2.5, thrust_cmd_norm=HOVER)
BOTH_LINKS_LAND = CommanderParams(rc_loss_action=LinkLossAction.LAND,
                                  gcs_loss_action=LinkLossAction.LAND)


@pytest.mark.parametrize("link", ["rc_lost", "gcs_lost"])
def test_a_link_lost_in_flight_holds_then_lands(link):
    name = "RC" if link == "rc_lost" else "GCS"
    cmd, clock = _flying(BOTH_LINKS_LAND)
    out = clock.step(**AIR, **{link: True})
    assert (out.state, out.mode) == (VehicleState.FLYING, FlightMode.ALT_HOLD)
    assert out.failsafe and out.failsafe_hold
    assert out.events == ((Severity.CRITICAL,
                           f"Failsafe: {name} lost, holding, landing in {HOLD_S:g} s"),)
    out = clock.run(HOLD_S - 2 * DT_S, **AIR, **{link: True})
    assert out.failsafe_hold and out.mode is FlightMode.ALT_HOLD
    out = clock.run(3 * DT_S, **AIR, **{link: True})
    assert (out.state, out.mode) == (VehicleState.LANDING, FlightMode.LAND)
    assert not out.failsafe_hold
    assert clock.texts()[-1] == f"Failsafe: {name} lost, landing"


@pytest.mark.parametrize("link", ["rc_lost", "gcs_lost"])
def test_a_link_regained_during_the_hold_ends_it(link):
    cmd, clock = _flying(BOTH_LINKS_LAND)
    clock.run(1.0, **AIR, **{link: True})
    out = clock.step(**AIR, throttle_stick_norm=0.5)
    assert (out.mode, out.failsafe_hold, out.failsafe) == (FlightMode.ALT_HOLD, False, False)
    assert out.events[-1][1].endswith("regained: hold ended, ALT_HOLD")
    assert clock.run(HOLD_S + 1.0, **AIR).mode is FlightMode.ALT_HOLD


def test_hold_action_holds_until_the_link_returns():
    cmd, clock = _flying(CommanderParams(rc_loss_action=LinkLossAction.HOLD))
    out = clock.run(3 * HOLD_S, **AIR, rc_lost=True)
    assert out.failsafe_hold and out.mode is FlightMode.ALT_HOLD
    assert clock.texts()[-1] == "Failsafe: RC lost, holding"


def test_gcs_loss_only_warns_by_default_as_px4_does():
    assert CommanderParams().gcs_loss_action is LinkLossAction.WARN
    assert CommanderParams().rc_loss_action is LinkLossAction.LAND


def test_warn_action_only_says_so():
    cmd, clock = _flying(CommanderParams(gcs_loss_action=LinkLossAction.WARN))
    out = clock.run(2 * HOLD_S, **AIR, gcs_lost=True)
    assert not out.failsafe_hold and out.mode is FlightMode.ALT_HOLD and out.failsafe
    assert clock.texts()[-1] == "GCS lost"


def test_zero_hold_time_lands_at_once():
    cmd, clock = _flying(CommanderParams(failsafe_hold_s=0.0))
    out = clock.step(**AIR, rc_lost=True)
    assert (out.state, out.mode) == (VehicleState.LANDING, FlightMode.LAND)
    assert out.events == ((Severity.CRITICAL, "Failsafe: RC lost, landing"),)


def test_rc_regained_keeps_land_until_operator_switches():
    cmd, clock = _flying()
    clock.run(HOLD_S + 0.1, **AIR, rc_lost=True)
    out = clock.step(**AIR, throttle_stick_norm=0.5)
    assert out.mode is FlightMode.LAND and not out.failsafe
    assert out.events == ((Severity.INFO, "RC regained: change mode to take over"),)
    assert cmd.request_mode(FlightMode.STABILIZE).accepted
    out = clock.step(**AIR, throttle_stick_norm=0.5)
    assert (out.state, out.mode) == (VehicleState.FLYING, FlightMode.STABILIZE)


@pytest.mark.parametrize("mode", [FlightMode.GUIDED, FlightMode.ALT_HOLD])
def test_a_mode_change_during_the_hold_is_the_operator_taking_over(mode):
    cmd, clock = _flying()
    clock.run(1.0, **AIR, rc_lost=True)
    assert cmd.request_mode(mode).accepted
    out = clock.run(HOLD_S + 1.0, **AIR, rc_lost=True)
    assert (out.mode, out.failsafe_hold) == (mode, False)
    assert out.failsafe  # RC is still lost; it does not trigger again until regained
    assert f"Failsafe hold ended by mode change: {mode.name}" in clock.texts()


def test_stabilize_cannot_take_over_without_rc():
    cmd, clock = _flying()
    clock.run(1.0, **AIR, rc_lost=True)
    assert not cmd.request_mode(FlightMode.STABILIZE).accepted
    assert clock.step(**AIR, rc_lost=True).failsafe_hold


def test_gcs_lost_on_the_ground_only_warns():
    cmd, clock = _armed()
    out = clock.step(gcs_lost=True)
    assert out.state is VehicleState.ARMED
    assert out.events == ((Severity.WARNING, "GCS lost"),)


@pytest.mark.parametrize("mode", [FlightMode.ALT_HOLD, FlightMode.GUIDED])
def test_arming_without_rc_after_rc_was_lost_is_allowed_where_no_sticks_are_needed(mode):
    cmd = Commander()
    assert cmd.request_mode(mode).accepted
    cmd.update(_inputs(0.0, throttle_stick_norm=0.0, rc_lost=True))
    assert cmd.request_arm().accepted


def test_rc_loss_ignored_in_exempt_mode():
    params = CommanderParams(hold_mode=FlightMode.GUIDED,
                             rc_loss_exempt_modes=(FlightMode.GUIDED,))
    cmd, clock = _flying(params)
    out = clock.step(altitude_m=2.5, thrust_cmd_norm=HOVER, rc_lost=True)
    assert (out.state, out.mode) == (VehicleState.FLYING, FlightMode.GUIDED)
    assert out.events == ((Severity.WARNING, "RC lost"),)


def test_rc_loss_on_ground_disarms():
    cmd, clock = _armed()
    out = clock.step(rc_lost=True)
    assert out.state is VehicleState.DISARMED
    assert out.events == ((Severity.CRITICAL, "Failsafe: RC lost, disarming"),)


@pytest.mark.parametrize(("lands", "mode", "text"), [
    (False, FlightMode.ALT_HOLD, "Battery low"),
    (True, FlightMode.LAND, "Failsafe: battery low, landing"),
])
def test_battery_low_in_flight(lands, mode, text):
    cmd, clock = _flying(CommanderParams(battery_low_lands=lands))
    out = clock.step(altitude_m=2.5, thrust_cmd_norm=HOVER, battery_low=True)
    assert out.mode is mode and out.failsafe
    assert [t for _, t in out.events] == [text]


def test_a_single_bad_sample_says_nothing():
    cmd, clock = _flying()
    clock.events.clear()
    clock.step(**AIR, baro_healthy=False, baro_reason="pressure_alt not finite")
    clock.run(1.0, **AIR)
    assert clock.events == []


@pytest.mark.parametrize(("sensor", "name"), [("imu", "IMU"), ("baro", "Barometer"),
                                              ("mag", "Compass")])
def test_a_sensor_failure_is_announced_once_and_its_end_too(sensor, name):
    cmd, clock = _flying(CommanderParams(imu_fail_time_s=10.0, baro_fail_time_s=10.0,
                                         mag_fail_time_s=10.0))
    bad = {f"{sensor}_healthy": False, f"{sensor}_reason": "timeout"}
    clock.events.clear()
    clock.run(1.0, **AIR, **bad)
    assert clock.events == [(Severity.WARNING, f"{name} unhealthy: timeout")]
    clock.run(1.0, **AIR)
    assert clock.events[1:] == [(Severity.INFO, f"{name} healthy again")]


def test_imu_failure_in_flight_stops_the_motors():
    cmd, clock = _flying()
    fail_s = cmd.params.imu_fail_time_s
    assert clock.run(fail_s - DT_S, **AIR, imu_healthy=False).armed
    out = clock.run(2 * DT_S, **AIR, imu_healthy=False)
    assert out.state is VehicleState.DISARMED
    assert (Severity.EMERGENCY, "Failsafe: IMU failed, motors stopped") in clock.events


def test_baro_failure_in_flight_lands_and_refuses_altitude_modes():
    cmd, clock = _flying()
    out = clock.run(cmd.params.baro_fail_time_s + DT_S, **AIR, baro_healthy=False)
    assert (out.state, out.mode) == (VehicleState.LANDING, FlightMode.LAND)
    assert clock.texts()[-1] == "Failsafe: baro failed, landing on GPS climb rate"
    for mode in (FlightMode.ALT_HOLD, FlightMode.GUIDED, FlightMode.TAKEOFF):
        res = cmd.request_mode(mode)
        assert res.result is MavResult.TEMPORARILY_REJECTED and "barometer" in res.reason
    assert cmd.mode is FlightMode.LAND
    clock.run(1.0, **AIR)  # healthy again: the operator may take over
    assert cmd.request_mode(FlightMode.ALT_HOLD).accepted


def test_baro_failure_armed_on_the_ground_disarms():
    cmd, clock = _armed()
    out = clock.run(cmd.params.baro_fail_time_s + DT_S, baro_healthy=False)
    assert out.state is VehicleState.DISARMED
    assert clock.texts()[-1] == "Failsafe: baro failed, disarming"


def test_mag_failure_only_warns():
    cmd, clock = _flying()
    out = clock.run(cmd.params.mag_fail_time_s + DT_S, **AIR, mag_healthy=False)
    assert (out.state, out.mode) == (VehicleState.FLYING, FlightMode.ALT_HOLD)
    assert clock.texts()[-1] == "Compass failed: heading may drift"


@pytest.mark.parametrize("jump_s", [-3600.0, 1e7])
def test_a_new_time_base_carries_the_timers_on(jump_s):
    """The landed-then-disarm timer keeps counting across a rebase (backwards or ahead)."""
    cmd, clock = _armed(t0_us=EPOCH_US)
    clock.run(5.0)
    clock.t0_us += round(jump_s * 1e6)
    clock.step(rebased=True)
    delay = cmd.params.ground_idle_disarm_delay_s
    assert clock.run(delay - 5.0 - 3 * DT_S).armed
    assert not clock.run(4 * DT_S).armed


def test_time_going_backwards_without_rebase_is_an_error():
    cmd, clock = _armed()
    with pytest.raises(ValueError, match="went backwards"):
        cmd.update(_inputs(-1.0, clock.t0_us + 10**6))


# ------------------------------------------------------------------------ modes
@pytest.mark.parametrize("requested", [FlightMode.GUIDED, 4, "GUIDED", "guided"])
def test_mode_request_by_member_number_or_name(requested):
    cmd = Commander()
    res = cmd.request_mode(requested)
    assert res == CommandResult(True, "Mode GUIDED", MavResult.ACCEPTED)
    assert cmd.mode is FlightMode.GUIDED


@pytest.mark.parametrize("requested", [99, -1, "ACRO", "", None, 2.0, True])
def test_unknown_mode_is_unsupported(requested):
    cmd = Commander()
    res = cmd.request_mode(requested)
    assert res.result is MavResult.UNSUPPORTED and not res.accepted
    assert cmd.mode is FlightMode.ALT_HOLD


def test_mode_ids_and_names_are_stable():
    assert {m.name: m.value for m in FlightMode} == {
        "STABILIZE": 0, "ALT_HOLD": 2, "AUTO": 3, "GUIDED": 4, "LOITER": 5, "RTL": 6,
        "LAND": 9, "TAKEOFF": 12, "AUTOTUNE": 15, "POSHOLD": 16,
        "SYSTEMID": 25}


def test_reported_mode_numbers_are_arducopters_with_takeoff_inside_guided():
    from pymavlink import mavutil

    reported = {m.name: mavutil.mode_mapping_acm[m.custom_mode] for m in FlightMode}
    assert reported == {"STABILIZE": "STABILIZE", "ALT_HOLD": "ALT_HOLD", "GUIDED": "GUIDED",
                        "LAND": "LAND", "TAKEOFF": "GUIDED", "AUTO": "AUTO",
                        "LOITER": "LOITER", "RTL": "RTL", "POSHOLD": "POSHOLD",
                        "AUTOTUNE": "AUTOTUNE",
                        "SYSTEMID": "SYSTEMID"}


def test_heartbeat_state_is_standby_disarmed_active_armed():
    assert [s.mav_state for s in VehicleState] == [3, 4, 4, 4]


def test_stabilize_refused_in_flight_without_rc():
    cmd, clock = _flying()
    res = cmd.request_mode(FlightMode.STABILIZE)
    assert res.result is MavResult.TEMPORARILY_REJECTED
    assert cmd.mode is FlightMode.ALT_HOLD


def test_leaving_land_in_flight_gives_flying():
    cmd, clock = _flying()
    cmd.request_land()
    clock.step(altitude_m=2.5, thrust_cmd_norm=HOVER)
    assert cmd.request_mode(FlightMode.GUIDED).accepted
    assert clock.step(altitude_m=2.5, thrust_cmd_norm=HOVER).state is VehicleState.FLYING


# ---------------------------------------------------------------- idempotence
@pytest.mark.parametrize("action", [
    lambda c: c.request_arm(),
    lambda c: c.request_arm(force=True),
    lambda c: c.request_takeoff(3.0),
    lambda c: c.request_land(),
    lambda c: c.request_mode(FlightMode.GUIDED),
    lambda c: c.request_mode(FlightMode.TAKEOFF),
    lambda c: c.request_disarm(),
])
def test_retransmitted_request_gives_same_result_and_one_event(action):
    cmd, clock = _armed()
    clock.events.clear()
    first = action(cmd)
    clock.step()
    n_events = len(clock.events)
    second = action(cmd)
    clock.step()
    assert first.accepted and second == first
    assert len(clock.events) == n_events


def test_retransmitted_takeoff_after_completion_is_still_accepted():
    cmd, clock = _flying(altitude_m=3.0)
    assert cmd.request_takeoff(3.0).accepted
    assert clock.step(altitude_m=3.0, thrust_cmd_norm=HOVER).events == ()


# -------------------------------------------------------------- time and inputs
def _scripted_flight(t0_us):
    """Arm, take off, hover, land, touch down and sit until auto-disarm."""
    cmd, clock = _flying(t0_us=t0_us)
    cmd.request_land()
    _descend_and_touch_down(clock)
    trace = []
    for _ in range(round(4.0 / DT_S)):
        out = clock.step()
        trace.append((out.time_us - t0_us, out.state, out.mode, out.events))
    return clock.texts(), trace


def test_behaviour_independent_of_time_base():
    assert _scripted_flight(0) == _scripted_flight(EPOCH_US)


def test_time_going_backwards_is_refused():
    cmd = Commander()
    cmd.update(_inputs(1.0))
    with pytest.raises(ValueError, match="time_us"):
        cmd.update(_inputs(0.5))


@pytest.mark.parametrize(("name", "value"), [
    ("altitude_m", math.nan), ("climb_rate_m_s", math.inf), ("roll_rad", math.nan),
    ("thrust_cmd_norm", 1.5), ("thrust_cmd_norm", math.nan), ("throttle_stick_norm", -0.1),
])
def test_bad_inputs_raise(name, value):
    with pytest.raises(ValueError, match=name):
        _inputs(0.0, **{name: value})


def test_numpy_scalars_are_accepted():
    cmd = Commander()
    cmd.update(CommanderInputs(np.int64(5), True, np.float64(0.0), np.float32(0.0), True,
                               np.float64(1.0), 0.0, np.float64(0.0)))
    assert cmd.request_arm().accepted
    assert cmd.request_mode(np.int64(4)).accepted


def test_negative_time_raises():
    with pytest.raises(ValueError, match="time_us"):
        _inputs(0.0, t0_us=-1)


@pytest.mark.parametrize(("name", "value"), [
    ("max_arming_tilt_rad", -0.1), ("landed_time_s", math.nan),
    ("land_descent_rate_m_s", 0.0), ("takeoff_altitude_default_m", 200.0),
    ("hold_mode", FlightMode.STABILIZE), ("default_mode", FlightMode.LAND),
    ("rc_loss_exempt_modes", (4,)),
])
def test_bad_params_raise(name, value):
    with pytest.raises(ValueError, match=name):
        CommanderParams(**{name: value})


def test_reset_returns_to_disarmed_default_mode():
    cmd, clock = _flying()
    cmd.reset()
    assert (cmd.state, cmd.mode, cmd.armed) == (VehicleState.DISARMED, FlightMode.ALT_HOLD, False)
