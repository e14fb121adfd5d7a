"""The quadrotor plant: rigid body + rotors + battery + environment + sensors.

``Plant.step(dt_s, esc_commands=...)`` (or ``rotor_speed_commands=...``) advances the
vehicle by one fixed RK4 step. The motors' first-order lag is solved exactly over the
step (set-points held), so the rotor speeds, thrusts and torques are evaluated at the
RK4 stage times t, t + h/2 and t + h in closed form and the whole step keeps fourth-order
accuracy. ``Plant.advance(duration_s, ...)`` sub-steps at the configured physics rate.

Rotor forces and torques (report Tables 4.1-4.3): the plain equations are
:func:`simulator.rotors.rotor_wrench` (thrust ``b w^2``, reaction torque ``d w^2``, the
roll and pitch moments from the rotor positions) and
:func:`simulator.rotors.rotor_angular_momentum_n_m_s`; the step evaluates the same
terms as polynomials of the motor lag (:meth:`Plant._rotor_polynomials`), and the tests
check both against each other.

Ground contact (report 5.3): the ground is the plane at altitude 0 (NED z = 0). A vehicle
that reaches it stops there: no sinking, no sliding, no bounce; its attitude settles
level on its legs (yaw kept) and it stays landed until its thrust lifts it off.

Aerodynamics (``PlantConfig.aerodynamics``, off by default): hub forces, blade flapping,
induced velocity and translational lift (:mod:`simulator.aerodynamics`) add to the rotor
terms at every RK4 stage, from the stage's air velocity and rotor speeds; off, the step
runs exactly the code it runs without them.

Faults (:mod:`quadbase.faults`): ``Plant.inject_fault(fault)`` puts a fault in force
from the plant's current time; ``Plant.faults`` holds them. With none in force the step
runs exactly the code (and gives exactly the numbers) it does without fault support.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from quadbase.faults import (
    BatterySag,
    ClearFaults,
    MotorStuck,
    SensorBias,
    SensorOff,
    SensorStuck,
    WindGust,
    describe,
    fault_from_dict,
)
from quadbase.rotations import euler_to_quat, quat_to_euler, quat_to_rotmat

from .aerodynamics import AIR_DENSITY_KG_M3, RotorAerodynamics
from .airframe import Airframe
from .battery import Battery, BatteryState
from .environment import GRAVITY_M_S2, Wind, WindParams
from .fault_set import FaultSet
from .motors import MotorBank
from .rigid_body import RigidBody

__all__ = ["AIR_DENSITY_KG_M3", "Plant", "PlantConfig"]


@dataclass(frozen=True)
class PlantConfig:
    """Options of the plant that are not properties of the airframe.

    Attributes
    ----------
    physics_rate_hz : float
        Rate of ``advance`` sub-steps [Hz].
    gravity_m_s2 : float
        Gravitational acceleration [m/s^2].
    ground : bool
        Model ground contact at altitude 0.
    ground_effect : bool
        Thrust gain near the ground (Cheeseman-Bennett).
    battery : bool
        Model the airframe's battery (an ideal supply if False or the airframe has none).
    initial_state_of_charge : float
        Battery charge at reset, 0..1.
    aerodynamics : bool
        Hub forces, blade flapping and translational lift with the airframe's
        coefficients (:mod:`simulator.aerodynamics`); False: the hover rotor model.
    """

    physics_rate_hz: float = field(default=1000.0, metadata={"unit": "Hz"})
    gravity_m_s2: float = field(default=GRAVITY_M_S2, metadata={"unit": "m/s^2"})
    ground: bool = True
    ground_effect: bool = False
    battery: bool = True
    initial_state_of_charge: float = field(default=1.0, metadata={"unit": "1"})
    aerodynamics: bool = False

    def __post_init__(self) -> None:
        for name in ("physics_rate_hz", "gravity_m_s2"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise ValueError(f"PlantConfig.{name} must be a positive finite number: {v!r}")
        soc = self.initial_state_of_charge
        if not (math.isfinite(soc) and 0.0 <= soc <= 1.0):
            raise ValueError(f"PlantConfig.initial_state_of_charge must be in [0, 1]: {soc}")


def _vector(name: str, value, n: int) -> tuple[float, ...]:
    """A tuple of ``n`` finite floats, or ValueError naming ``name``."""
    try:
        out = tuple(float(v) for v in value)
    except TypeError:
        raise ValueError(f"{name} must be a sequence of {n} numbers, got {value!r}") from None
    if len(out) != n:
        raise ValueError(f"{name} needs {n} values, got {len(out)}")
    for v in out:
        if not math.isfinite(v):
            raise ValueError(f"{name} must be finite, got {out}")
    return out


class Plant:
    """A quadrotor (or any multirotor) flying over flat ground.

    Parameters
    ----------
    airframe : Airframe
    config : PlantConfig, optional
    wind : object with ``update(dt_s, altitude_m, airspeed_m_s) -> (n, e, d)``, optional
        Air velocity NED [m/s]; None for still air.
    ground_effect_gain : callable ``(height_m, rotor_radius_m) -> float``, optional
        Used when ``config.ground_effect`` is set
        (:func:`simulator.environment.ground_effect_gain`).
    sensors : SensorSuite, optional
        Sampled by :meth:`read_sensors`.
    """

    def __init__(
        self,
        airframe: Airframe,
        config: PlantConfig | None = None,
        wind=None,
        ground_effect_gain=None,
        sensors=None,
    ) -> None:
        self.airframe = airframe
        self.sensors = sensors
        self.config = config or PlantConfig()
        cfg = self.config
        self.body = RigidBody(
            airframe.mass_kg,
            airframe.inertia_kg_m2,
            airframe.drag_linear_n_s_m,
            airframe.drag_quadratic_n_s2_m2,
            cfg.gravity_m_s2,
        )
        self._derivative = self.body.derivative
        self._stage_derivative = self.body.stage_derivative
        self.n_rotors = len(airframe.rotors)
        self.motors = MotorBank(
            self.n_rotors,
            airframe.motor_time_constant_s,
            airframe.rotor_speed_min_rad_s,
            airframe.rotor_speed_max_rad_s,
            airframe.thrust_linear_esc,
        )
        b = airframe.thrust_coeff_n_s2
        d = airframe.torque_coeff_n_m_s2
        jr = airframe.rotor_inertia_kg_m2
        # Per-rotor coefficients: roll and pitch torque per w^2, yaw per w^2, spin * Jr
        # (the terms of simulator.rotors.rotor_wrench, factored for _rotor_polynomials).
        self._rotor_coeffs = tuple(
            (-b * r.position_frd_m[1], b * r.position_frd_m[0], r.spin * d, r.spin * jr)
            for r in airframe.rotors
        )
        self._b = b
        area = math.pi * airframe.rotor_radius_m**2
        self._power_coeff = b**1.5 / (
            airframe.rotor_figure_of_merit * math.sqrt(2.0 * AIR_DENSITY_KG_M3 * area)
        )
        self.battery = (
            Battery(airframe.battery, cfg.initial_state_of_charge)
            if cfg.battery and airframe.battery is not None
            else None
        )
        self.wind = wind
        if cfg.ground_effect and ground_effect_gain is None:
            raise ValueError("PlantConfig.ground_effect is set but no ground_effect_gain given")
        self._ge = ground_effect_gain if cfg.ground_effect else None
        self._rotor_radius = airframe.rotor_radius_m
        self.dt_s = 1.0 / cfg.physics_rate_hz
        self.faults = FaultSet(self.n_rotors)
        self._fault_wind = False
        self._aero = RotorAerodynamics(airframe) if cfg.aerodynamics else None
        self._m_inv = 1.0 / airframe.mass_kg
        if self._aero is not None:
            self._rk4 = self._rk4_aero  # type: ignore[method-assign]
        self.reset()

    # State ---------------------------------------------------------------------------
    def reset(
        self,
        position_ned_m: Sequence[float] = (0.0, 0.0, 0.0),
        velocity_ned_m_s: Sequence[float] = (0.0, 0.0, 0.0),
        attitude: Sequence[float] = (1.0, 0.0, 0.0, 0.0),
        body_rates_frd_rad_s: Sequence[float] = (0.0, 0.0, 0.0),
        rotor_speeds_rad_s: Sequence[float] | None = None,
        time_s: float = 0.0,
    ) -> None:
        """Set the state.

        ``attitude`` is a quaternion (w, x, y, z) (normalised here) or Euler angles
        (roll, pitch, yaw) [rad]. ``rotor_speeds_rad_s`` defaults to stopped rotors.
        """
        pos = _vector("position_ned_m", position_ned_m, 3)
        vel = _vector("velocity_ned_m_s", velocity_ned_m_s, 3)
        att = tuple(float(v) for v in attitude)
        quat: tuple[float, ...]
        if len(att) == 3:
            quat = euler_to_quat(*_vector("attitude (roll, pitch, yaw)", att, 3))
        else:
            quat = _vector("attitude quaternion", att, 4)
            norm = math.sqrt(sum(v * v for v in quat))
            if norm < 1e-9:
                raise ValueError("attitude quaternion must not be zero")
            quat = tuple(v / norm for v in quat)
        rates = _vector("body_rates_frd_rad_s", body_rates_frd_rad_s, 3)
        if rotor_speeds_rad_s is None:
            speeds = (0.0,) * self.n_rotors
        else:
            speeds = _vector("rotor_speeds_rad_s", rotor_speeds_rad_s, self.n_rotors)
            if min(speeds) < 0.0:
                raise ValueError("rotor_speeds_rad_s must not be negative")
        if not math.isfinite(time_s):
            raise ValueError(f"time_s must be finite, got {time_s}")
        self._clear_all_faults()
        self._s = pos + vel + quat + rates
        self._w = list(speeds)
        self._w_set = list(speeds)
        self._esc: tuple[float, ...] | None = None
        self.time_s = float(time_s)
        self.landed = self.config.ground and pos[2] >= 0.0
        self.impact_speed_m_s = 0.0
        self.motors_enabled = True
        if self.battery is not None:
            self.battery.reset()
        if self.sensors is not None:
            self.sensors.reset()
        if self.wind is not None:
            self.wind.reset()
        self._wind_ned = (0.0, 0.0, 0.0)

    def hover(self, altitude_m: float = 0.0) -> None:
        """Reset to a hover at ``altitude_m`` with every rotor at the hover speed."""
        w = self.airframe.hover_rotor_speed_rad_s
        self.reset(position_ned_m=(0.0, 0.0, -altitude_m), rotor_speeds_rad_s=[w] * self.n_rotors)

    # Stepping ------------------------------------------------------------------------
    def step(
        self,
        dt_s: float,
        esc_commands: Sequence[float] | None = None,
        rotor_speed_commands: Sequence[float] | None = None,
    ) -> None:
        """Advance by ``dt_s`` seconds with one RK4 step.

        Exactly one of ``esc_commands`` (normalised, [0, 1], command order) or
        ``rotor_speed_commands`` [rad/s] may be given; with neither, the last set-points
        are held. While ``motors_enabled`` is False the rotors are commanded to stop.
        """
        if not (dt_s > 0.0 and math.isfinite(dt_s)):
            raise ValueError(f"dt_s must be positive and finite, got {dt_s}")
        if self.time_s >= self._fault_end_s:
            self._expire_faults()
        ratio = self.battery.voltage_ratio if self.battery is not None else 1.0
        if esc_commands is not None:
            if rotor_speed_commands is not None:
                raise ValueError("give esc_commands or rotor_speed_commands, not both")
            self._esc = self.motors.check_esc(esc_commands)
            self._w_set = self.motors.setpoints_from_esc(self._esc, ratio)
        elif rotor_speed_commands is not None:
            self._w_set = self.motors.saturate_speeds(rotor_speed_commands, ratio)
            self._esc = None
        w_mid = None
        if not self.motors_enabled:
            self._w_set = [0.0] * self.n_rotors
        elif self._esc is not None and self.battery is not None:
            self._w_set, w_mid = self._midpoint_setpoints(dt_s)
        if self._motor_override is not None:
            ws = list(self._w_set)
            for i, w in self._motor_override:
                ws[i] = w
            self._w_set = ws
            if w_mid is not None:
                w_mid = self._speeds_at_mid_step(dt_s)
        if self.wind is not None:
            s, (wn, we, wd) = self._s, self._wind_ned
            airspeed = math.sqrt((s[3] - wn) ** 2 + (s[4] - we) ** 2 + (s[5] - wd) ** 2)
            self._wind_ned = tuple(self.wind.update(dt_s, -s[2], airspeed))
        if self.battery is not None and w_mid is None:
            w_mid = self._speeds_at_mid_step(dt_s)
        if self.landed and self.config.ground:
            self._integrate_on_ground(dt_s)
        else:
            self._rk4(dt_s)
        if self.battery is not None:
            self.battery.update(dt_s, self._shaft_power_w(w_mid))
        if self.config.ground:
            self._ground_contact()
        self.time_s += dt_s

    def _shaft_power_w(self, speeds) -> float:
        """Shaft power from momentum theory: T^1.5 / (FM sqrt(2 rho A)) per rotor."""
        total = 0.0
        for w in speeds:
            total += w * w * w
        return self._power_coeff * total

    def _speeds_at_mid_step(self, dt_s: float) -> list[float]:
        e_half = self.motors.decay(dt_s)[0]
        return [c + (a - c) * e_half for a, c in zip(self._w, self._w_set)]

    def _midpoint_setpoints(self, dt_s: float) -> tuple[list[float], list[float]]:
        """Set-points of held ESC commands at the battery voltage of mid-step, and the
        first guess of the mid-step speeds (which also sets the step's battery draw).

        The reachable speed follows the voltage, which sags with the current the rotors
        draw: evaluating it at the step's midpoint (from a first guess of the speeds
        there) keeps the motor-battery coupling second-order accurate in dt.
        """
        battery = self.battery
        assert battery is not None, "only called when the airframe has a battery"
        w_mid = self._speeds_at_mid_step(dt_s)
        ratio = battery.terminal_voltage_v(self._shaft_power_w(w_mid)) / battery.full_v
        return self.motors.setpoints_from_esc(self._esc, ratio), w_mid

    def advance(
        self,
        duration_s: float,
        esc_commands: Sequence[float] | None = None,
        rotor_speed_commands: Sequence[float] | None = None,
    ) -> None:
        """Advance by ``duration_s`` in steps of the physics period, commands held."""
        if not (duration_s >= 0.0 and math.isfinite(duration_s)):
            raise ValueError(f"duration_s must be non-negative and finite, got {duration_s}")
        n = round(duration_s / self.dt_s)
        if n and abs(n * self.dt_s - duration_s) > 1e-9 * max(1.0, duration_s):
            raise ValueError(
                f"duration_s={duration_s} is not a multiple of the physics period {self.dt_s}"
            )
        if n:
            self.step(self.dt_s, esc_commands, rotor_speed_commands)
        for _ in range(n - 1):
            self.step(self.dt_s)

    def _rotor_polynomials(self, w0, ws):
        """Rotor terms as functions of the lag factor e = exp(-t/tau) inside the step.

        With w_i(e) = ws_i + d_i e (d_i = w0_i - ws_i) every thrust and torque term is a
        quadratic in e and the gyroscopic momentum is linear, so one pass over the rotors
        gives the coefficients and each stage time costs a few multiplications.
        :meth:`_terms_at` then gives thrust, roll, pitch and yaw torque and the rotors'
        momentum: :func:`simulator.rotors.rotor_wrench` and
        :func:`~simulator.rotors.rotor_angular_momentum_n_m_s` at the speeds w_i(e),
        the yaw torque including the spin-up reaction Jr spin_i dw_i/dt.
        """
        a = [0.0] * 4  # sum of w_s^2 weighted by (1, cx, cy, cz)
        b = [0.0] * 4  # ... of 2 w_s d
        c = [0.0] * 4  # ... of d^2
        j0 = j1 = 0.0  # sum cj ws, sum cj d
        for w_0, w_s, (cx, cy, cz, cj) in zip(w0, ws, self._rotor_coeffs):
            d = w_0 - w_s
            s2, sd, dd = w_s * w_s, 2.0 * w_s * d, d * d
            a[0] += s2
            b[0] += sd
            c[0] += dd
            a[1] += cx * s2
            b[1] += cx * sd
            c[1] += cx * dd
            a[2] += cy * s2
            b[2] += cy * sd
            c[2] += cy * dd
            a[3] += cz * s2
            b[3] += cz * sd
            c[3] += cz * dd
            j0 += cj * w_s
            j1 += cj * d
        return a, b, c, j0, j1

    def _weighted_polynomials(self, w0, ws):
        """:meth:`_rotor_polynomials` with each rotor's thrust and torque scaled by its
        efficiency (motor faults in force)."""
        a = [0.0] * 4
        b = [0.0] * 4
        c = [0.0] * 4
        j0 = j1 = 0.0
        eff = self._eff
        assert eff is not None, "chosen by _apply_faults only while motor faults are in force"
        for w_0, w_s, (cx, cy, cz, cj), k in zip(w0, ws, self._rotor_coeffs, eff):
            d = w_0 - w_s
            s2, sd, dd = w_s * w_s, 2.0 * w_s * d, d * d
            for axis, coeff in enumerate((k, k * cx, k * cy, k * cz)):
                a[axis] += coeff * s2
                b[axis] += coeff * sd
                c[axis] += coeff * dd
            j0 += cj * w_s
            j1 += cj * d
        return a, b, c, j0, j1

    def _terms_at(self, poly, e: float, inv_tau: float):
        a, b, c, j0, j1 = poly
        ee = e * e
        return (
            (a[0] + b[0] * e + c[0] * ee) * self._b,
            a[1] + b[1] * e + c[1] * ee,
            a[2] + b[2] * e + c[2] * ee,
            a[3] + b[3] * e + c[3] * ee - j1 * e * inv_tau,
            -(j0 + j1 * e),
        )

    def _rk4(self, h: float) -> None:
        e_half, e_full = self.motors.decay(h)
        inv_tau = 1.0 / self.motors.tau_s
        w0, ws = self._w, self._w_set
        poly = self._polys(w0, ws)
        f0 = self._terms_at(poly, 1.0, inv_tau)
        fh = self._terms_at(poly, e_half, inv_tau)
        f1 = self._terms_at(poly, e_full, inv_tau)
        wn, we, wd = self._wind_ned
        f = self._derivative
        s = self._s
        h2 = 0.5 * h
        fs = self._stage_derivative
        if fs is not None and self._ge is None:
            k1 = f(s, *f0, wn, we, wd)
            k2 = fs(s, k1, h2, *fh, wn, we, wd)
            k3 = fs(s, k2, h2, *fh, wn, we, wd)
            k4 = fs(s, k3, h, *f1, wn, we, wd)
        elif self._ge is None:
            k1 = f(s, *f0, wn, we, wd)
            s2 = tuple([a + h2 * b for a, b in zip(s, k1)])
            k2 = f(s2, *fh, wn, we, wd)
            s3 = tuple([a + h2 * b for a, b in zip(s, k2)])
            k3 = f(s3, *fh, wn, we, wd)
            s4 = tuple([a + h * b for a, b in zip(s, k3)])
            k4 = f(s4, *f1, wn, we, wd)
        else:
            ge = self._ge_scale
            k1 = f(s, *ge(s, f0), wn, we, wd)
            s2 = tuple([a + h2 * b for a, b in zip(s, k1)])
            k2 = f(s2, *ge(s2, fh), wn, we, wd)
            s3 = tuple([a + h2 * b for a, b in zip(s, k2)])
            k3 = f(s3, *ge(s3, fh), wn, we, wd)
            s4 = tuple([a + h * b for a, b in zip(s, k3)])
            k4 = f(s4, *ge(s4, f1), wn, we, wd)
        h6 = h / 6.0
        out = [
            a + h6 * (b + 2.0 * (c + d) + e)
            for a, b, c, d, e in zip(s, k1, k2, k3, k4)
        ]
        self._s = self._post_rk4(out)
        self._w = [c + (a - c) * e_full for a, c in zip(w0, ws)]
        self._terms_end = f1

    def _rk4_aero(self, h: float) -> None:
        """:meth:`_rk4` with the aerodynamic terms: each stage adds the increments of
        :mod:`simulator.aerodynamics` at its own state and rotor speeds (the stage
        states are built explicitly, with the same sums as the stage derivative)."""
        e_half, e_full = self.motors.decay(h)
        inv_tau = 1.0 / self.motors.tau_s
        w0, ws = self._w, self._w_set
        poly = self._polys(w0, ws)
        f0 = self._terms_at(poly, 1.0, inv_tau)
        fh = self._terms_at(poly, e_half, inv_tau)
        f1 = self._terms_at(poly, e_full, inv_tau)
        w_half = [c + (a - c) * e_half for a, c in zip(w0, ws)]
        w_full = [c + (a - c) * e_full for a, c in zip(w0, ws)]
        f = self._aero_derivative
        s = self._s
        h2 = 0.5 * h
        k1 = f(s, f0, w0)
        k2 = f(tuple([a + h2 * b for a, b in zip(s, k1)]), fh, w_half)
        k3 = f(tuple([a + h2 * b for a, b in zip(s, k2)]), fh, w_half)
        k4 = f(tuple([a + h * b for a, b in zip(s, k3)]), f1, w_full)
        h6 = h / 6.0
        out = [
            a + h6 * (b + 2.0 * (c + d) + e)
            for a, b, c, d, e in zip(s, k1, k2, k3, k4)
        ]
        self._s = self._post_rk4(out)
        self._w = w_full
        self._terms_end = f1

    def _aero_derivative(self, s, terms, speeds):
        """The rigid body's derivative with the rotor terms (ground effect applied) plus
        the aerodynamic increments at state ``s`` and rotor speeds ``speeds``."""
        aero = self._aero
        assert aero is not None, "called only with the aerodynamics option on"
        if self._ge is not None:
            terms = self._ge_scale(s, terms)
        inc, axes = aero.body_increments(s, self._wind_ned, speeds, self._eff)
        t, tx, ty, tz, hr = terms
        k = list(self._derivative(s, t + inc.thrust_n, tx + inc.roll_torque_n_m,
                                  ty + inc.pitch_torque_n_m, tz + inc.yaw_torque_n_m, hr,
                                  *self._wind_ned))
        fx, fy = inc.force_x_n * self._m_inv, inc.force_y_n * self._m_inv
        r00, r10, r20, r01, r11, r21 = axes
        k[3] += r00 * fx + r01 * fy
        k[4] += r10 * fx + r11 * fy
        k[5] += r20 * fx + r21 * fy
        return k

    def _ge_scale(self, s, terms):
        ge = self._ge
        assert ge is not None, "called only with ground effect on"
        gain = ge(-s[2], self._rotor_radius)
        t, tx, ty, tz, hr = terms
        return t * gain, tx * gain, ty * gain, tz, hr

    def _integrate_on_ground(self, h: float) -> None:
        """A step that starts landed (at rest, level): the ground holds the vehicle until
        its thrust carries its weight. The lift-off instant inside the step is solved
        from the rotors' closed-form spin-up (thrust is a quadratic in the lag factor
        e = exp(-t/tau)), and the flight is integrated from there, so lift-off does not
        depend on the step size."""
        e_half, e_full = self.motors.decay(h)
        poly = self._polys(self._w, self._w_set)
        gain = self._ge(0.0, self._rotor_radius) if self._ge is not None else 1.0
        k = self._b * gain
        a, b, c = poly[0][0] * k, poly[1][0] * k, poly[2][0] * k
        weight = self.airframe.mass_kg * self.config.gravity_m_s2
        if a + b + c >= weight:  # carrying its weight already: fly the whole step
            self._rk4(h)
            return
        e_lift = _liftoff_factor(a, b, c, weight, e_full)
        if e_lift is None:  # still resting at the end of the step
            inv_tau = 1.0 / self.motors.tau_s
            self._terms_end = self._terms_at(poly, e_full, inv_tau)
            self._w = [s + (w - s) * e_full for w, s in zip(self._w, self._w_set)]
            self.motors.decay(h)
            return
        t_lift = -self.motors.tau_s * math.log(e_lift)
        self._w = [s + (w - s) * e_lift for w, s in zip(self._w, self._w_set)]
        if h - t_lift > 1e-12:
            self._rk4(h - t_lift)
        self.motors.decay(h)  # keep the cache for the usual step size

    def _post_rk4(self, out: list[float]) -> tuple[float, ...]:
        """The integrated state with its quaternion renormalised."""
        qw, qx, qy, qz = out[6:10]
        n = 1.0 / math.sqrt(qw * qw + qx * qx + qy * qy + qz * qz)
        out[6:10] = (qw * n, qx * n, qy * n, qz * n)
        return tuple(out)

    def _ground_contact(self) -> None:
        s = self._s
        if s[2] < 0.0:
            self.landed = False
            return
        if not self.landed:
            self.impact_speed_m_s = math.sqrt(s[3] ** 2 + s[4] ** 2 + s[5] ** 2)
        _, _, yaw = quat_to_euler(s[6:10])
        self._s = (s[0], s[1], 0.0, 0.0, 0.0, 0.0, *euler_to_quat(0.0, 0.0, yaw), 0.0, 0.0, 0.0)
        self.landed = True

    # Faults --------------------------------------------------------------------------
    def inject_fault(self, fault) -> str:
        """Put a fault (:mod:`quadbase.faults`, or its dict form) in force from now.

        Returns a one-line description for logs. A :class:`~quadbase.faults.ClearFaults`
        ends faults instead. A fault this plant cannot apply (a battery fault without a
        battery model, a sensor fault without a sensor suite, a motor index out of range)
        raises ValueError and changes nothing.
        """
        if isinstance(fault, dict):
            fault = fault_from_dict(fault)
        if isinstance(fault, BatterySag) and self.battery is None:
            raise ValueError("battery: this plant has no battery model")
        if isinstance(fault, (SensorBias, SensorStuck, SensorOff)) and self.sensors is None:
            raise ValueError("sensor: this plant has no sensor suite")
        self.faults.inject(fault, self.time_s)
        if isinstance(fault, MotorStuck):
            self._stuck_speed[fault.index] = self._w[fault.index]
        elif isinstance(fault, BatterySag) and fault.capacity_loss and self.battery is not None:
            self.battery.state_of_charge *= 1.0 - fault.capacity_loss
        elif isinstance(fault, WindGust):
            if self.wind is None:  # still air: a wind block for the gust alone
                self.wind = Wind(WindParams(enabled=False), rng=0)
                self._fault_wind = True
            self.wind.add_gust(fault.velocity_ned_m_s, fault.duration_s, fault.shape)
        elif (isinstance(fault, ClearFaults) and fault.target in ("all", "gust")
              and self.wind is not None):
            self.wind.clear_gusts()
        self._apply_faults()
        return describe(fault)

    def _expire_faults(self) -> None:
        self.faults.expire(self.time_s)
        self._apply_faults()

    def _clear_all_faults(self) -> None:
        self.faults.reset()
        self._stuck_speed: dict[int, float] = {}
        if self._fault_wind:
            self.wind, self._fault_wind = None, False
        self._apply_faults()

    def _apply_faults(self) -> None:
        """Hand the faults in force to the blocks (motors, battery, sensors)."""
        f = self.faults
        self._fault_end_s = f.next_end_s - 1e-9
        self._eff = f.motor_efficiency()
        self._polys = self._rotor_polynomials if self._eff is None else (
            self._weighted_polynomials)
        override = [(i, 0.0) for i, e in enumerate(self._eff or ()) if e == 0.0]
        stuck = {i for i, _ in f.stuck_motors()}
        self._stuck_speed = {i: w for i, w in self._stuck_speed.items() if i in stuck}
        override += sorted(self._stuck_speed.items())
        self._motor_override = override or None
        if self.battery is not None:
            self.battery.voltage_drop_v, self.battery.extra_resistance_ohm = f.battery_sag()
        if self.sensors is not None:
            self.sensors.set_faults(f.sensor_faults())

    # Readings ------------------------------------------------------------------------
    @property
    def state(self) -> tuple[float, ...]:
        """The 13-float rigid-body state (position, velocity, quaternion, rates)."""
        return self._s

    @property
    def position_ned_m(self) -> np.ndarray:
        return np.array(self._s[0:3])

    @property
    def velocity_ned_m_s(self) -> np.ndarray:
        return np.array(self._s[3:6])

    @property
    def quaternion_wxyz(self) -> np.ndarray:
        return np.array(self._s[6:10])

    @property
    def euler_rad(self) -> np.ndarray:
        """Roll, pitch, yaw [rad], each wrapped to [-pi, pi]."""
        return np.array(quat_to_euler(self._s[6:10]))

    @property
    def body_rates_frd_rad_s(self) -> np.ndarray:
        return np.array(self._s[10:13])

    @property
    def rotor_speeds_rad_s(self) -> np.ndarray:
        return np.array(self._w)

    @property
    def altitude_m(self) -> float:
        return -self._s[2]

    @property
    def wind_ned_m_s(self) -> tuple[float, float, float]:
        return self._wind_ned

    @property
    def battery_state(self) -> BatteryState | None:
        return self.battery.reading() if self.battery is not None else None

    def read_sensors(self, dt_s: float):
        """Sample the sensor suite at the current state (``dt_s`` since the last call).

        Returns :class:`simulator.sensor_suite.SensorReadings`; a sensor whose rate has
        not come round yet reads None.
        """
        if self.sensors is None:
            raise ValueError("this plant has no sensor suite")
        s = self._s
        return self.sensors.update(
            self.time_s,
            dt_s,
            specific_force_frd_m_s2=self.specific_force_frd_m_s2(),
            omega_frd_rad_s=s[10:13],
            q_ned_from_frd_wxyz=s[6:10],
            pos_ned_m=s[0:3],
            vel_ned_m_s=s[3:6],
        )

    def specific_force_frd_m_s2(self) -> tuple[float, float, float]:
        """What an ideal accelerometer at the centre of mass reads [m/s^2, FRD].

        Non-gravitational force per mass: thrust and drag in flight (and the
        aerodynamic terms when they are on); on the ground the contact force balances
        gravity, so a landed vehicle reads ``-g`` along body z.
        """
        s = self._s
        r = quat_to_rotmat(s[6:10])
        g = self.config.gravity_m_s2
        if self.landed:
            return (-g * r[2][0], -g * r[2][1], -g * r[2][2])
        if hasattr(self, "_terms_end"):
            terms = self._terms_end
        else:
            poly = self._polys(self._w, self._w)
            terms = self._terms_at(poly, 0.0, 0.0)
        thrust = terms[0]
        if self._ge is not None:
            thrust *= self._ge(-s[2], self._rotor_radius)
        wn, we, wd = self._wind_ned
        a = (s[3] - wn, s[4] - we, s[5] - wd)
        m = self.airframe.mass_kg
        out = []
        for axis in range(3):
            vb = r[0][axis] * a[0] + r[1][axis] * a[1] + r[2][axis] * a[2]
            lin = self.airframe.drag_linear_n_s_m[axis]
            quad = self.airframe.drag_quadratic_n_s2_m2[axis]
            out.append((-lin * vb - quad * vb * abs(vb)) / m)
        if self._aero is not None:
            inc, _ = self._aero.body_increments(s, self._wind_ned, self._w, self._eff)
            thrust += inc.thrust_n
            out[0] += inc.force_x_n / m
            out[1] += inc.force_y_n / m
        out[2] -= thrust / m
        return (out[0], out[1], out[2])


def _liftoff_factor(a: float, b: float, c: float, weight: float, e_end: float) -> float | None:
    """The largest e in [e_end, 1) with a + b e + c e^2 = weight (the first instant the
    thrust reaches the weight, e falling from 1 as time goes on), or None."""
    a0 = a - weight
    if abs(c) < 1e-15 * max(abs(a), abs(b), 1.0):
        roots = [-a0 / b] if b else []
    else:
        disc = b * b - 4.0 * c * a0
        if disc < 0.0:
            return None
        r = math.sqrt(disc)
        roots = [(-b - r) / (2.0 * c), (-b + r) / (2.0 * c)]
    inside = [e for e in roots if e_end <= e < 1.0]
    return max(inside) if inside else None

