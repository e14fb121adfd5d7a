"""PID block: analytic responses of each term, anti-windup, limits and bad input."""

import math

import pytest
from hypothesis import given
from hypothesis import strategies as st

from firmware_py.pid import Pid, PidParams

DT = 0.004


def _run(pid, n, setpoint, measurement, dt=DT, **kw):
    out = 0.0
    for _ in range(n):
        out = pid.update(setpoint, measurement, dt, **kw)
    return out


@pytest.mark.parametrize(("setpoint", "measurement"), [(1.0, 0.0), (0.2, 0.7), (-3.0, 2.0)])
def test_p_only_output_is_kp_times_error(setpoint, measurement):
    pid = Pid(PidParams(kp=2.5))
    assert pid.update(setpoint, measurement, DT) == pytest.approx(2.5 * (setpoint - measurement))


def test_i_term_ramps_as_ki_error_time():
    ki, error, n = 0.8, 0.5, 250
    pid = Pid(PidParams(ki=ki))
    assert _run(pid, n, error, 0.0) == pytest.approx(ki * error * n * DT)


def test_setpoint_step_gives_no_derivative_kick():
    pid = Pid(PidParams(kd=1.0))
    pid.update(0.0, 0.3, DT)
    assert pid.update(10.0, 0.3, DT) == 0.0


def test_derivative_opposes_measurement_motion():
    kd, speed = 0.5, 2.0
    pid = Pid(PidParams(kd=kd))
    pid.update(0.0, 0.0, DT)
    assert pid.update(0.0, speed * DT, DT) == pytest.approx(-kd * speed)


def test_supplied_measurement_rate_replaces_differentiation():
    pid = Pid(PidParams(kd=0.5))
    pid.update(0.0, 0.0, DT, measurement_rate=3.0)
    assert pid.update(0.0, 100.0, DT, measurement_rate=3.0) == pytest.approx(-1.5)


def test_first_update_after_reset_has_no_derivative():
    pid = Pid(PidParams(kd=1.0))
    assert pid.update(0.0, 5.0, DT) == 0.0


@pytest.mark.parametrize("freq_ratio", [0.25, 1.0, 4.0, 10.0])
def test_derivative_filter_attenuates_as_first_order_low_pass(freq_ratio):
    cutoff_hz, dt = 20.0, 1e-4
    freq_hz = freq_ratio * cutoff_hz
    pid = Pid(PidParams(kd=1.0, d_cutoff_hz=cutoff_hz))
    n_period = round(1.0 / (freq_hz * dt))
    n_total = max(20 * n_period, round(0.2 / dt))  # >= 25 filter time constants
    peak = 0.0
    for k in range(n_total):
        rate = math.sin(2.0 * math.pi * freq_hz * k * dt)
        out = pid.update(0.0, 0.0, dt, measurement_rate=rate)
        if k >= n_total - n_period:
            peak = max(peak, abs(out))
    assert peak == pytest.approx(1.0 / math.sqrt(1.0 + freq_ratio**2), rel=0.02)


def test_derivative_filter_passes_a_constant_rate():
    pid = Pid(PidParams(kd=2.0, d_cutoff_hz=5.0))
    assert _run(pid, 500, 0.0, 0.0, measurement_rate=1.5) == pytest.approx(-3.0)


@pytest.mark.parametrize(
    ("error", "flags", "may_change"),
    [
        (1.0, {"limit_upper": True}, False),  # would grow: frozen
        (-1.0, {"limit_upper": True}, True),  # shrinks: allowed
        (-1.0, {"limit_lower": True}, False),
        (1.0, {"limit_lower": True}, True),
    ],
)
def test_limit_flags_block_integration_only_towards_the_limit(error, flags, may_change):
    pid = Pid(PidParams(ki=1.0))
    _run(pid, 10, 0.0, 0.0)  # start from a zero integrator
    before = pid.integral
    pid.update(error, 0.0, DT, **flags)
    assert (pid.integral != before) == may_change
    if may_change:
        assert pid.integral == pytest.approx(before + error * DT)


def test_integrator_can_shrink_while_flagged_upper():
    pid = Pid(PidParams(ki=1.0))
    _run(pid, 100, 1.0, 0.0)
    wound = pid.integral
    _run(pid, 50, -1.0, 0.0, limit_upper=True)
    assert pid.integral == pytest.approx(wound - 50 * DT)


def test_integrator_does_not_wind_up_while_output_saturated():
    pid = Pid(PidParams(kp=10.0, ki=1.0, output_max=1.0))
    _run(pid, 1000, 1.0, 0.0)  # P alone (10) saturates the output
    assert pid.integral == 0.0


def test_integrator_is_clamped_to_its_limit():
    pid = Pid(PidParams(ki=1.0, integral_limit=0.2))
    assert _run(pid, 1000, 1.0, 0.0) == pytest.approx(0.2)
    assert _run(pid, 2000, -1.0, 0.0) == pytest.approx(-0.2)


@pytest.mark.parametrize(("error", "expected"), [(100.0, 2.0), (-100.0, -0.5), (0.1, 0.1)])
def test_output_is_clamped_to_limits(error, expected):
    pid = Pid(PidParams(kp=1.0, output_min=-0.5, output_max=2.0))
    assert pid.update(error, 0.0, DT) == pytest.approx(expected)


def test_feed_forward_adds_gain_times_setpoint():
    pid = Pid(PidParams(ff_gain=0.3))
    assert pid.update(2.0, 2.0, DT) == pytest.approx(0.6)


def test_reset_clears_integrator_derivative_history_and_output():
    pid = Pid(PidParams(kp=1.0, ki=1.0, kd=1.0))
    _run(pid, 100, 1.0, 0.5)
    pid.reset()
    assert (pid.integral, pid.output) == (0.0, 0.0)
    # Fresh: no derivative from the jump to the new measurement, no stored I.
    assert pid.update(0.0, 3.0, DT) == pytest.approx(-3.0 - 3.0 * DT)


BAD = [math.nan, math.inf, -math.inf]


@pytest.mark.parametrize("bad", BAD)
@pytest.mark.parametrize("where", ["setpoint", "measurement", "dt", "rate"])
def test_nonfinite_input_holds_last_output_and_keeps_state(bad, where):
    pid = Pid(PidParams(kp=1.0, ki=0.5, kd=0.01))
    twin = Pid(PidParams(kp=1.0, ki=0.5, kd=0.01))
    for p in (pid, twin):
        _run(p, 20, 1.0, 0.2)
    held = pid.output
    args = {"setpoint": 1.0, "measurement": 0.2, "dt": DT, "rate": 0.0}
    args[where] = bad
    out = pid.update(args["setpoint"], args["measurement"], args["dt"],
                     measurement_rate=args["rate"])
    assert out == held
    assert not pid.last_input_valid
    # The next good sample behaves like a controller that never saw the bad one.
    assert pid.update(1.0, 0.2, DT) == pytest.approx(twin.update(1.0, 0.2, DT))
    assert pid.last_input_valid


@pytest.mark.parametrize("dt", [0.0, -0.01])
def test_nonpositive_dt_holds_output_without_dividing(dt):
    pid = Pid(PidParams(kp=1.0, ki=1.0, kd=1.0))
    first = pid.update(1.0, 0.0, DT)
    assert pid.update(1.0, 0.5, dt) == first
    assert pid.integral == pytest.approx(DT)


def test_overflowing_finite_input_does_not_poison_state():
    pid = Pid(PidParams(kp=1e10, ki=1.0, output_min=-1.0, output_max=1.0))
    assert pid.update(1e308, -1e308, DT) == 0.0
    assert pid.integral == 0.0
    assert pid.update(0.5, 0.0, DT) == 1.0


@pytest.mark.parametrize(("setpoint_deg", "measurement_deg", "error_deg"),
                         [(179.0, -179.0, -2.0), (-179.0, 179.0, 2.0), (10.0, -10.0, 20.0)])
def test_angle_wrap_takes_the_short_way(setpoint_deg, measurement_deg, error_deg):
    pid = Pid(PidParams(kp=1.0, wrap_angle=True))
    out = pid.update(math.radians(setpoint_deg), math.radians(measurement_deg), DT)
    assert out == pytest.approx(math.radians(error_deg))


def test_angle_wrap_differentiates_across_the_seam():
    pid = Pid(PidParams(kd=1.0, wrap_angle=True))
    pid.update(0.0, math.radians(179.0), DT)
    out = pid.update(0.0, math.radians(-179.0), DT)  # moved +2 deg
    assert out == pytest.approx(-math.radians(2.0) / DT)


@pytest.mark.parametrize(
    ("kwargs", "name"),
    [
        ({"kp": -1.0}, "kp"),
        ({"ki": math.nan}, "ki"),
        ({"kd": math.inf}, "kd"),
        ({"d_cutoff_hz": -5.0}, "d_cutoff_hz"),
        ({"integral_limit": -1.0}, "integral_limit"),
        ({"ff_gain": math.nan}, "ff_gain"),
        ({"output_min": 1.0, "output_max": 1.0}, "output_min"),
        ({"output_max": math.nan}, "output_max"),
    ],
)
def test_bad_params_raise_naming_the_field(kwargs, name):
    with pytest.raises(ValueError, match=name):
        PidParams(**kwargs)


def test_new_params_apply_without_losing_the_integrator():
    pid = Pid(PidParams(ki=1.0))
    _run(pid, 100, 1.0, 0.0)
    pid.params = PidParams(ki=1.0, kp=2.0)
    assert pid.update(0.0, 0.0, DT) == pytest.approx(100 * DT)


finite_or_not = st.floats(allow_nan=True, allow_infinity=True)


@given(st.lists(st.tuples(finite_or_not, finite_or_not, finite_or_not,
                          st.booleans(), st.booleans()), max_size=30))
def test_output_is_always_finite_and_within_limits(samples):
    pid = Pid(PidParams(kp=3.0, ki=2.0, kd=0.5, d_cutoff_hz=30.0, integral_limit=0.5,
                        output_min=-1.0, output_max=1.0))
    for setpoint, measurement, dt, up, low in samples:
        out = pid.update(setpoint, measurement, dt, up, low)
        assert math.isfinite(out)
        assert -1.0 <= out <= 1.0
        assert math.isfinite(pid.integral)
