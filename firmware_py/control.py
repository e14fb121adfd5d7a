"""Altitude and attitude control: set-points and estimates -> U1..U4 for the mixer.

Two gain sets ship (:data:`GAIN_SETS`):

``report``
    The report's Tables 6.1-6.3, exactly: four independent PIDs on the altitude, roll,
    pitch and yaw errors (Eq. 6-1). The report does not state units. The reading used
    here (see :data:`REPORT_UNITS` and the README) is the one under which the report's
    described behaviour comes out: the altitude PID acts on the error in metres and its
    output is a force [N] added to the hover thrust (read as an acceleration instead,
    the 5 m step does not settle within 10 s); the attitude PIDs act on the angle
    errors in degrees (the unit of the report's 12-degree set-points and plots) and
    their outputs are the torques l*U2, l*U3 and U4 in N m. These forces and torques
    are the report's vehicle's (:attr:`GainSet.reference_mass_kg`,
    :attr:`GainSet.reference_inertia_kg_m2`: the OS4 constants the report's model
    takes); on another vehicle they are scaled by its mass and inertia over the
    reference's, so that they give the accelerations the report's tuning gives (an
    airframe with a third of the inertia would otherwise see three times the loop gain,
    beyond what its motors follow, and a heavier one a sluggish, oscillating altitude).
    On the report's vehicle the scale is exactly 1.
``default``
    A tuned cascade like PX4's and ArduPilot's: altitude P -> climb-rate PID ->
    acceleration, and for each axis angle P -> body-rate PID -> angular acceleration.
    Outputs are accelerations, multiplied by the configured mass and inertia, so the
    same gains fly any airframe the controller is told about.

Both add the hover feed-forward ``m g`` and tilt compensation ``1 / (cos roll cos pitch)``
to the collective, and both take the saturation flags of the last mixer output so that
their integrators do not wind up.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from .config import VehicleConfig
from .mixer import NO_SATURATION
from .pid import Pid, PidParams

__all__ = [
    "GAIN_SETS",
    "REPORT_UNITS",
    "AltitudeController",
    "AttitudeController",
    "Controller",
    "GainSet",
    "Setpoint",
]

REPORT_UNITS = {
    "altitude": "error in m, output in N added to the hover thrust m g",
    "attitude": "error in degrees, output in N m (torques l*U2, l*U3, U4)",
}

_DEG = 180.0 / math.pi
_MIN_TILT_COS = 0.5  # tilt compensation stops growing beyond 60 degrees
_NO_LIMITS = (False, False, False)


@dataclass(frozen=True, slots=True)
class Setpoint:
    """What the commander asks the controllers for (SI units, radians).

    ``altitude_m`` None means climb-rate control at ``climb_rate_m_s``; ``throttle``
    (0..1, collective as a fraction of full thrust) set means direct throttle
    (STABILIZE) and overrides both. ``yaw_rate_rad_s`` set means yaw-rate control.
    """

    altitude_m: float | None = 0.0
    climb_rate_m_s: float = 0.0
    roll_rad: float = 0.0
    pitch_rad: float = 0.0
    yaw_rad: float = 0.0
    yaw_rate_rad_s: float | None = None
    throttle: float | None = None


@dataclass(frozen=True)
class GainSet:
    """A controller tuning.

    Attributes
    ----------
    name : str
    cascade : bool
        False: single PID per loop on the angle/altitude error (the report's
        structure); True: P on the angle/altitude -> PID on the rate.
    altitude : PidParams
        ``cascade`` False: on altitude [m] -> acceleration [m/s^2].
        ``cascade`` True: on climb rate [m/s] -> acceleration [m/s^2].
    altitude_p_1_s : float
        Cascade only: altitude error [m] -> climb-rate set-point [m/s].
    max_climb_rate_m_s, max_descent_rate_m_s : float
        Cascade only: climb-rate set-point limits [m/s].
    roll, pitch, yaw : PidParams
        ``cascade`` False: on angle (in ``angle_unit``) -> torque [N m].
        ``cascade`` True: on body rate [rad/s] -> angular acceleration [rad/s^2].
    angle_p_1_s : tuple of 3 floats
        Cascade only: angle error [rad] -> rate set-point [rad/s], roll/pitch/yaw.
    max_rate_rad_s : tuple of 3 floats
        Cascade only: rate set-point limits [rad/s].
    angle_unit : str
        Non-cascade only: "deg" or "rad", the unit of the angle errors fed to the PIDs.
    altitude_output : str
        "accel": the altitude loop's output is an acceleration [m/s^2] (times the mass);
        "force": it is a force [N] added to the hover thrust.
    reference_mass_kg : float or None
        Non-cascade only: the mass [kg] the "force" altitude gains were tuned for; the
        force is scaled by the configured mass over it (None: not scaled).
    reference_inertia_kg_m2 : tuple of 3 floats or None
        Non-cascade only: Ixx, Iyy, Izz [kg m^2] the torque gains were tuned for; each
        axis's torque is scaled by the configured inertia over it (None: not scaled).
    """

    name: str
    cascade: bool
    altitude: PidParams
    roll: PidParams
    pitch: PidParams
    yaw: PidParams
    altitude_p_1_s: float = field(default=0.0, metadata={"unit": "1/s"})
    max_climb_rate_m_s: float = field(default=3.0, metadata={"unit": "m/s"})
    max_descent_rate_m_s: float = field(default=2.0, metadata={"unit": "m/s"})
    angle_p_1_s: tuple[float, float, float] = field(default=(0.0, 0.0, 0.0))
    max_rate_rad_s: tuple[float, float, float] = field(default=(3.5, 3.5, 2.0))
    angle_unit: str = "deg"
    altitude_output: str = "accel"
    reference_mass_kg: float | None = field(default=None, metadata={"unit": "kg"})
    reference_inertia_kg_m2: tuple[float, float, float] | None = field(
        default=None, metadata={"unit": "kg m^2"})


def _report_gains() -> GainSet:
    d_filter = 20.0  # Hz: a derivative needs a filter on noisy estimates (Simulink's N)
    rp = PidParams(kp=0.006, ki=0.000009, kd=0.013, d_cutoff_hz=d_filter)
    return GainSet(
        name="report",
        cascade=False,
        altitude=PidParams(kp=4.3, ki=4.5, kd=2.0, d_cutoff_hz=d_filter, integral_limit=5.0),
        roll=rp,
        pitch=rp,
        yaw=PidParams(kp=0.01, ki=0.0002, kd=0.03, d_cutoff_hz=d_filter),
        angle_unit="deg",
        altitude_output="force",
        reference_mass_kg=0.65,  # OS4 (Bouabdallah & Siegwart 2005, Table 1)
        reference_inertia_kg_m2=(7.5e-3, 7.5e-3, 1.3e-2),
    )


def _default_gains() -> GainSet:
    """Tuned on the closed loop (``report`` airframe, slowest motors of the presets) and
    checked on ``quad250`` and ``iris`` with +-30 % mass and inertia errors."""
    rate_rp = PidParams(kp=24.0, ki=8.0, kd=0.2, d_cutoff_hz=30.0, integral_limit=20.0)
    return GainSet(
        name="default",
        cascade=True,
        altitude=PidParams(kp=7.0, ki=3.0, kd=0.0, integral_limit=4.0),
        altitude_p_1_s=3.0,
        max_climb_rate_m_s=5.0,
        max_descent_rate_m_s=3.0,
        roll=rate_rp,
        pitch=rate_rp,
        yaw=PidParams(kp=12.0, ki=0.3, kd=0.0, integral_limit=5.0),
        angle_p_1_s=(7.0, 7.0, 4.0),
        max_rate_rad_s=(4.0, 4.0, 2.0),
    )


GAIN_SETS: dict[str, GainSet] = {"report": _report_gains(), "default": _default_gains()}


def _clamp(v: float, lo: float, hi: float) -> float:
    return lo if v < lo else (hi if v > hi else v)


RATE_TARGET_LEAD_M = 1.0
"""How far a single-loop altitude set-point moved by a climb rate may run ahead of the
vehicle [m] (on the ground at the end of a LAND: the thrust it takes down is bounded)."""


def _wrap_pi(a: float) -> float:
    return math.remainder(a, 2.0 * math.pi)


class AltitudeController:
    """Altitude (or climb rate, or direct throttle) -> collective thrust U1 [N, up]."""

    def __init__(self, gains: GainSet, vehicle: VehicleConfig) -> None:
        self.gains = gains
        self.mass_kg = vehicle.mass_kg
        self.g = vehicle.gravity_m_s2
        self.max_thrust_n = vehicle.max_thrust_per_rotor_n * len(vehicle.rotors)
        self.pid = Pid(gains.altitude)
        ref = gains.reference_mass_kg
        self._force_scale = 1.0 if ref is None else vehicle.mass_kg / ref
        self._rate_target_m: float | None = None
        """Single-loop gains under climb-rate control: the altitude set-point the climb
        rate moves (None while an altitude set-point is given)."""

    def reset(self) -> None:
        self.pid.reset()
        self._rate_target_m = None

    def set_mass_kg(self, mass_kg: float) -> None:
        """Fly with this mass [kg] from now on: the hover feed-forward ``m g`` and the
        acceleration-to-force scale (the hover thrust learnt in flight, divided by g,
        is such a mass: `firmware_py.online_estimation`).

        Bumpless: the integrator takes up the change, so that the last cycle's PID
        output gives the same collective under the new mass as under the old one (within
        the integrator's limit); the loop then settles on the new feed-forward. A
        non-finite or non-positive value is ignored.
        """
        m_old, m_new = self.mass_kg, mass_kg
        if m_new == m_old or not (math.isfinite(m_new) and m_new > 0.0):
            return
        out = self.pid.output
        ref = self.gains.reference_mass_kg
        if self.gains.altitude_output == "force":
            s_old = self._force_scale
            s_new = s_old if ref is None else m_new / ref
            shift = ((m_old - m_new) * self.g + out * s_old) / s_new - out
            self._force_scale = s_new
        else:
            shift = (m_old / m_new - 1.0) * (self.g + out)
        self.pid.shift_integral(shift)
        self.mass_kg = m_new

    def update(
        self,
        sp: Setpoint,
        altitude_m: float,
        climb_rate_m_s: float,
        tilt_cos: float,
        dt_s: float,
        limit_upper: bool = False,
        limit_lower: bool = False,
    ) -> float:
        """Collective thrust [N] for one control period."""
        if sp.throttle is not None:
            self.pid.reset()
            return _clamp(sp.throttle, 0.0, 1.0) * self.max_thrust_n
        g = self.gains
        if g.cascade:
            if sp.altitude_m is None:
                rate_sp = sp.climb_rate_m_s
            else:
                rate_sp = g.altitude_p_1_s * (sp.altitude_m - altitude_m) + sp.climb_rate_m_s
            rate_sp = _clamp(rate_sp, -g.max_descent_rate_m_s, g.max_climb_rate_m_s)
            accel = self.pid.update(
                rate_sp, climb_rate_m_s, dt_s, limit_upper, limit_lower
            )
        else:
            target = self._single_loop_target(sp, altitude_m, dt_s)
            accel = self.pid.update(
                target, altitude_m, dt_s, limit_upper, limit_lower,
                measurement_rate=climb_rate_m_s,
            )
        if g.altitude_output == "force":
            thrust = (self.mass_kg * self.g + accel * self._force_scale) / max(
                tilt_cos, _MIN_TILT_COS)
        else:
            thrust = self.mass_kg * (self.g + accel) / max(tilt_cos, _MIN_TILT_COS)
        return _clamp(thrust, 0.0, self.max_thrust_n)

    def _single_loop_target(self, sp: Setpoint, altitude_m: float, dt_s: float) -> float:
        """The altitude the single PID (the report's Eq. 6-1) flies to. A climb-rate
        set-point (a LAND, a descent without altitude) moves an altitude set-point from
        where the vehicle was, at that rate, kept within ``RATE_TARGET_LEAD_M`` of the
        vehicle: a loop on the altitude error alone then climbs or descends at the rate
        asked (lagging it by the PID's own tracking error), where a target one period
        ahead of the vehicle left it hovering."""
        if sp.altitude_m is not None:
            self._rate_target_m = None
            return sp.altitude_m
        target = altitude_m if self._rate_target_m is None else self._rate_target_m
        target += sp.climb_rate_m_s * dt_s
        lead = RATE_TARGET_LEAD_M
        self._rate_target_m = min(max(target, altitude_m - lead), altitude_m + lead)
        return self._rate_target_m


class AttitudeController:
    """Roll, pitch, yaw set-points and estimates -> body torques U2, U3, U4 [N m]."""

    def __init__(self, gains: GainSet, vehicle: VehicleConfig) -> None:
        self.gains = gains
        inertia = vehicle.inertia_diag_kg_m2
        assert inertia is not None, "VehicleConfig.__post_init__ fills it in"
        self.inertia = inertia
        self.pids = (Pid(gains.roll), Pid(gains.pitch), Pid(gains.yaw))
        self._scale = _DEG if gains.angle_unit == "deg" else 1.0
        ref = gains.reference_inertia_kg_m2
        self._torque_scale = (1.0, 1.0, 1.0) if ref is None else (
            inertia[0] / ref[0], inertia[1] / ref[1], inertia[2] / ref[2])

    def reset(self) -> None:
        for pid in self.pids:
            pid.reset()

    def update(
        self,
        sp: Setpoint,
        euler_rad: tuple[float, float, float],
        rates_frd_rad_s: tuple[float, float, float],
        dt_s: float,
        limits_upper: tuple[bool, bool, bool] = (False, False, False),
        limits_lower: tuple[bool, bool, bool] = (False, False, False),
    ) -> tuple[float, float, float]:
        """Torques (roll, pitch, yaw) [N m] for one control period."""
        if self.gains.cascade:
            return self._cascade(sp, euler_rad, rates_frd_rad_s, dt_s, limits_upper, limits_lower)
        k = self._scale
        roll, pitch, yaw = euler_rad
        p, q, r = rates_frd_rad_s
        out = []
        targets = (sp.roll_rad, sp.pitch_rad, sp.yaw_rad)
        for axis, (pid, target, angle, rate, scale) in enumerate(
            zip(self.pids, targets, (roll, pitch, yaw), (p, q, r), self._torque_scale)
        ):
            if axis == 2:  # the yaw error is wrapped in radians, before any unit scaling
                if sp.yaw_rate_rad_s is not None:
                    target = angle + sp.yaw_rate_rad_s * dt_s
                else:
                    target = angle + _wrap_pi(target - angle)
            out.append(
                pid.update(
                    target * k, angle * k, dt_s, limits_upper[axis], limits_lower[axis],
                    measurement_rate=rate * k,
                ) * scale
            )
        return out[0], out[1], out[2]

    def _cascade(self, sp, euler_rad, rates, dt_s, limits_upper, limits_lower):
        """Angle P -> rate PID per axis (unrolled: this runs every control cycle)."""
        g = self.gains
        roll, pitch, yaw = euler_rad
        kp, lim, inertia = g.angle_p_1_s, g.max_rate_rad_s, self.inertia
        pid_roll, pid_pitch, pid_yaw = self.pids
        m = lim[0]
        v = kp[0] * (sp.roll_rad - roll)
        v = -m if v < -m else (m if v > m else v)
        u_roll = pid_roll.update(v, rates[0], dt_s, limits_upper[0], limits_lower[0])
        m = lim[1]
        v = kp[1] * (sp.pitch_rad - pitch)
        v = -m if v < -m else (m if v > m else v)
        u_pitch = pid_pitch.update(v, rates[1], dt_s, limits_upper[1], limits_lower[1])
        m = lim[2]
        v = sp.yaw_rate_rad_s
        if v is None:
            v = kp[2] * _wrap_pi(sp.yaw_rad - yaw)
        v = -m if v < -m else (m if v > m else v)
        u_yaw = pid_yaw.update(v, rates[2], dt_s, limits_upper[2], limits_lower[2])
        return u_roll * inertia[0], u_pitch * inertia[1], u_yaw * inertia[2]


class Controller:
    """Altitude + attitude control for one vehicle."""

    def __init__(self, gains: GainSet | str, vehicle: VehicleConfig) -> None:
        if isinstance(gains, str):
            if gains not in GAIN_SETS:
                raise ValueError(f"unknown gain set {gains!r}: use one of {sorted(GAIN_SETS)}")
            gains = GAIN_SETS[gains]
        self.gains = gains
        self.altitude = AltitudeController(gains, vehicle)
        self.attitude = AttitudeController(gains, vehicle)

    def reset(self) -> None:
        self.altitude.reset()
        self.attitude.reset()

    def retune(self, gains: GainSet) -> None:
        """New gains of the same structure (``cascade``, ``angle_unit``,
        ``altitude_output``) into the running loops, keeping their state."""
        self.gains = self.altitude.gains = self.attitude.gains = gains
        self.altitude.pid.params = gains.altitude
        for pid, p in zip(self.attitude.pids, (gains.roll, gains.pitch, gains.yaw)):
            pid.params = p

    def update(self, sp: Setpoint, euler_rad, rates_frd_rad_s, altitude_m, climb_rate_m_s,
               dt_s: float, limits=None) -> tuple[float, float, float, float]:
        """U1 [N], U2, U3, U4 [N m] from set-points and estimates.

        ``limits`` is the :class:`~firmware_py.mixer.SaturationFlags` of the last mixer
        output (None: no saturation).
        """
        roll, pitch, _ = euler_rad
        tilt_cos = math.cos(roll) * math.cos(pitch)
        if limits is None or limits is NO_SATURATION:  # the mixer's interned "none"
            up = lo = _NO_LIMITS
            t_up = t_lo = False
        else:
            up = (limits.roll_upper, limits.pitch_upper, limits.yaw_upper)
            lo = (limits.roll_lower, limits.pitch_lower, limits.yaw_lower)
            t_up, t_lo = limits.thrust_upper, limits.thrust_lower
        u1 = self.altitude.update(sp, altitude_m, climb_rate_m_s, tilt_cos, dt_s, t_up, t_lo)
        u2, u3, u4 = self.attitude.update(sp, euler_rad, rates_frd_rad_s, dt_s, up, lo)
        return u1, u2, u3, u4
