"""The motor-out law's design (firmware_py.laws.motor_out): the spinning equilibrium
against the torque balance worked by hand, its parameters, and its output."""

from __future__ import annotations

import math

import pytest

from firmware_py.config import RotorConfig, VehicleConfig
from firmware_py.control import Setpoint
from firmware_py.laws import LawDesignError
from firmware_py.laws.motor_out import MotorOutLaw, MotorOutParams, RotorLossWatch, capability
from firmware_py.vehicle_presets import load_vehicle


def test_quad250_hovers_spinning_with_the_diagonal_partner_carrying_half():
    v = load_vehicle("quad250")
    c = capability(v, 0, 22.0)
    f = c.thrusts_n
    total = sum(f)
    assert c.hovers and f[0] == 0.0
    assert f[1] == pytest.approx(total / 2, rel=1e-6)  # zero net yaw torque
    assert f[2] == pytest.approx(f[3], rel=1e-6)
    # motor 1 is CCW: the three left spin the vehicle clockwise seen from above
    assert c.spin_rate_rad_s == -22.0
    wx, wy, wz = c.rates_frd_rad_s
    assert math.tan(c.tilt_rad) == pytest.approx(math.hypot(wx, wy) / abs(wz), rel=1e-6)
    assert total * math.cos(c.tilt_rad) == pytest.approx(v.hover_thrust_n, rel=1e-6)
    # the partner's torque a f2 sqrt(2) is balanced by the gyroscopic (Izz - Ixx) r w_xy
    ixx, _, izz = v.inertia_diag_kg_m2
    arm = math.hypot(*v.rotors[1].position_frd_m[:2])
    assert arm * f[1] == pytest.approx((izz - ixx) * abs(wz) * math.hypot(wx, wy), rel=1e-6)


def test_at_thrust_to_weight_2_the_partner_runs_full_and_the_report_quad_descends():
    v = load_vehicle("report")
    c = capability(v, 0, 22.0)
    assert not c.hovers
    assert c.thrusts_n[1] == pytest.approx(v.max_thrust_per_rotor_n, rel=1e-6)
    assert c.vertical_thrust_n < c.weight_n
    # 2 f_max = m g here: what is missing is the tilt, 1 - cos(tilt) of the weight
    assert c.vertical_thrust_n == pytest.approx(c.weight_n * math.cos(c.tilt_rad), rel=1e-6)
    assert c.descent_rate_m_s(0.25) == pytest.approx(
        c.weight_n * (1 - math.cos(c.tilt_rad)) / 0.25, rel=1e-6)


def test_a_faster_spin_needs_less_tilt():
    v = load_vehicle("quad250")
    tilts = [capability(v, 0, r).tilt_rad for r in (15.0, 22.0, 28.0)]
    assert tilts[0] > tilts[1] > tilts[2]


@pytest.mark.parametrize("field, value", [("hold_time_s", math.nan), ("spin_rate_rad_s", 50.0),
                                          ("headroom", 0.0), ("land_rate_m_s", -1.0)])
def test_a_bad_parameter_is_refused_naming_it(field, value):
    with pytest.raises(ValueError, match=field):
        MotorOutParams(**{field: value})


def test_spin_max_below_the_design_spin_is_refused():
    with pytest.raises(ValueError, match="spin_max_rad_s"):
        MotorOutParams(spin_rate_rad_s=25.0, spin_max_rad_s=20.0)


def test_a_hexacopter_or_a_motor_it_lacks_is_a_design_error():
    hexa = VehicleConfig(mass_kg=1.0, max_thrust_per_rotor_n=5.0, yaw_moment_per_thrust_m=0.02,
                         rotors=tuple(RotorConfig((0.2 * math.cos(a), 0.2 * math.sin(a), 0.0),
                                                  1 if i % 2 else -1)
                                      for i, a in enumerate(k * math.pi / 3 for k in range(6))))
    with pytest.raises(LawDesignError):
        MotorOutLaw(hexa, 0)
    with pytest.raises(LawDesignError):
        MotorOutLaw(load_vehicle("report"), 4)


@pytest.mark.parametrize("motor", [0, 1, 2, 3])
def test_the_law_drives_three_rotors_and_leaves_the_dead_one_at_zero(motor):
    v = load_vehicle("iris")
    law = MotorOutLaw(v, motor)
    for _ in range(50):  # near its equilibrium, a little low
        law.update(Setpoint(altitude_m=10.0), (0.0, 0.0, 0.0), law.design.rates_frd_rad_s,
                   9.5, -1.0, 0.004)
    out = law.output
    assert out is not None and out.commands[motor] == 0.0
    assert all(0.0 <= c <= 1.0 and math.isfinite(c) for c in out.commands)
    assert sum(c > 0.0 for c in out.commands) >= 2
    assert law.events and law.events[0][1].startswith(f"Motor {motor + 1} out: spinning")


def _watch_hover(vehicle, lost: int | None, remaining: float, cycles: int = 12):
    """Feed a watch a hover (its thrust lag settled for 0.4 s) whose rotor ``lost`` then
    keeps ``remaining`` of its thrust: the body's angular acceleration is what the missing
    thrust's torque gives."""
    watch = RotorLossWatch(vehicle)
    hover = vehicle.hover_thrust_n / 4
    ixx, iyy, _ = vehicle.inertia_diag_kg_m2
    w = [0.0, 0.0, 0.0]
    for _ in range(100):
        assert watch.observe(tuple(w), (hover,) * 4, 0.004) is None
    fired = []
    for k in range(cycles):
        fired.append(watch.observe(tuple(w), (hover,) * 4, 0.004))
        if lost is not None and k >= 2:
            x, y, _ = vehicle.rotors[lost].position_frd_m
            missing = (1.0 - remaining) * hover
            w[0] += -(-y * missing) / ixx * 0.004
            w[1] += -(x * missing) / iyy * 0.004
    return fired


@pytest.mark.parametrize("motor", [0, 1, 2, 3])
def test_the_rotor_loss_watch_names_a_stopped_rotor_within_a_few_cycles(motor):
    fired = _watch_hover(load_vehicle("quad250"), motor, 0.0)
    first = next(i for i, f in enumerate(fired) if f is not None)
    assert fired[first] == motor and first <= 8  # 12 ms of confirmation at 250 Hz


def test_the_rotor_loss_watch_leaves_a_half_rotor_and_a_healthy_hover_alone():
    v = load_vehicle("report")
    assert all(f is None for f in _watch_hover(v, 0, 0.5, cycles=40))
    assert all(f is None for f in _watch_hover(v, None, 1.0, cycles=40))
