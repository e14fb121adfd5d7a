"""LQR with integral action on the altitude and attitude channels.

Design (at construction and on :meth:`LqrLaw.redesign`): each channel of the hover
model (:mod:`firmware_py.laws.hover_model`: x = (integral of the error, error, rate,
delivered force or torque)) gets the gain ``K = R^-1 B^T P`` of the infinite-horizon
LQR, ``P`` the stabilising solution of the continuous algebraic Riccati equation
``A^T P + P A - P B R^-1 B^T P + Q = 0`` (:func:`scipy.linalg.solve_continuous_are`).
The weights follow Bryson's rule: ``Q = diag(1/xi_max^2, 1/e_max^2, 1/rate_max^2, 0)``
and ``R = 1/u_max^2`` with the acceptable sizes of :class:`LqrParams`. The input's size
is given as an acceleration (``u_max = J * acc``, J the mass or the axis inertia), so
the same parameters give every airframe the same closed-loop dynamics up to its motor
lag, as the ``default`` PID's accelerations do.

Control (every cycle, Python floats)::

    U1 = (m g + dF) / max(cos(roll) cos(pitch), 0.5),  dF = -K x_alt
    U2, U3, U4 = -K x_roll, -K x_pitch, -K x_yaw

with the error ``y - y_sp`` (yaw wrapped to [-pi, pi]) clamped to what the channel's
rate limit allows at the design's gains (``|e| <= rate_max K_rate / K_e``, so a large
step is flown at about the rate limit instead of a saturated sprint), the rate error
against the set-point's rate (a climb rate given with the altitude, a yaw rate), and
the delivered force or torque reconstructed from what the law itself commanded (a
first-order filter of its own output with the motor time constant: it is not measured).
The integral term is kept in output units (a redesign does not make the output jump):
it runs only while the error is within ``alt_band_m``/``att_band_rad`` (it removes
steady errors, a mass or trim error, and does not wind up during a step's transient,
which is what kept a 12-degree step from settling), not towards a side the mixer
reports saturated (``SaturationFlags``), and it is bounded.

Between altitude set-points the altitude channel tracks a reference (:class:`_Reference`)
that moves to the set-point at most at the climb or descent limit and ``alt_amax_m_s2``,
braking on a square-root curve, with its acceleration fed forward as ``m a``: the LQR
alone, handed a 5 m step, saturates the thrust and overshoots; the reference is a path
the thrust can fly (the two-degree-of-freedom structure of a tracking LQR).

Set-points are handled as the PID does: ``altitude_m`` None is climb-rate control (an
altitude target moved at the climb rate from where the vehicle was, kept within
:data:`firmware_py.control.RATE_TARGET_LEAD_M` of it, as the single-loop PID does);
``throttle`` set is direct throttle (the altitude integrator reset);
``yaw_rate_rad_s`` set moves the yaw target at that rate the same way (within
``yaw_lead_rad`` of the heading). A non-finite estimate, set-point or period returns the
last output, the state untouched.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from quadbase.units import check_ranges, param

from ..config import VehicleConfig
from ..control import RATE_TARGET_LEAD_M, Setpoint
from ..mixer import NO_SATURATION
from . import LawDesignError
from .hover_model import CHANNELS, Channel, channel_gain, channel_model

__all__ = ["LqrLaw", "LqrParams", "design_gain"]

_isfinite = math.isfinite
_MIN_TILT_COS = 0.5  # as the PID: tilt compensation stops growing beyond 60 degrees
_TWO_PI = 2.0 * math.pi


@dataclass(frozen=True)
class LqrParams:
    """LQR weights (Bryson's rule: each is the acceptable size of a state or input) and
    limits, per channel."""

    alt_int_m_s: float = param(0.2, "m s", "altitude: acceptable integral of the error",
                               lo=1e-3, hi=1e3)
    alt_m: float = param(0.03, "m", "altitude: acceptable error", lo=1e-3, hi=1e2)
    alt_rate_m_s: float = param(0.3, "m/s", "altitude: acceptable climb-rate error",
                                lo=1e-3, hi=1e2)
    alt_acc_m_s2: float = param(2.0, "m/s^2", "altitude: acceptable thrust deviation "
                                "from hover, over the mass", lo=1e-3, hi=1e3)
    roll_int_rad_s: float = param(0.03, "rad s", "roll: acceptable integral of the error",
                                  lo=1e-4, hi=1e2)
    roll_rad: float = param(0.003, "rad", "roll: acceptable error", lo=1e-4, hi=10.0)
    roll_rate_rad_s: float = param(0.06, "rad/s", "roll: acceptable rate error",
                                   lo=1e-4, hi=1e2)
    roll_acc_1_s2: float = param(2.0, "rad/s^2", "roll: acceptable torque over Ixx",
                                   lo=1e-3, hi=1e4)
    pitch_int_rad_s: float = param(0.03, "rad s", "pitch: acceptable integral of the "
                                   "error", lo=1e-4, hi=1e2)
    pitch_rad: float = param(0.003, "rad", "pitch: acceptable error", lo=1e-4, hi=10.0)
    pitch_rate_rad_s: float = param(0.06, "rad/s", "pitch: acceptable rate error",
                                    lo=1e-4, hi=1e2)
    pitch_acc_1_s2: float = param(2.0, "rad/s^2", "pitch: acceptable torque over Iyy",
                                    lo=1e-3, hi=1e4)
    yaw_int_rad_s: float = param(0.2, "rad s", "yaw: acceptable integral of the error",
                                 lo=1e-4, hi=1e2)
    yaw_rad: float = param(0.005, "rad", "yaw: acceptable error", lo=1e-4, hi=10.0)
    yaw_rate_rad_s: float = param(0.07, "rad/s", "yaw: acceptable rate error",
                                  lo=1e-4, hi=1e2)
    yaw_acc_1_s2: float = param(2.0, "rad/s^2", "yaw: acceptable torque over Izz",
                                  lo=1e-3, hi=1e4)
    climb_m_s: float = param(5.0, "m/s", "climb-rate limit of a large altitude step",
                             lo=0.1, hi=20.0)
    descent_m_s: float = param(3.0, "m/s", "descent-rate limit of a large altitude step",
                               lo=0.1, hi=20.0)
    alt_amax_m_s2: float = param(7.0, "m/s^2", "acceleration of the altitude reference "
                                 "between altitude set-points", lo=0.1, hi=50.0)
    alt_ref_1_s: float = param(8.0, "1/s", "altitude reference's final approach rate "
                               "(climb rate per metre to go)", lo=0.1, hi=50.0)
    rate_rp_rad_s: float = param(4.0, "rad/s", "roll and pitch rate limit of a large "
                                 "step", lo=0.1, hi=20.0)
    rate_yaw_rad_s: float = param(2.0, "rad/s", "yaw rate limit of a large step",
                                  lo=0.1, hi=20.0)
    alt_ilim_m_s2: float = param(4.0, "m/s^2", "bound on the altitude integral term, over "
                                 "the mass", lo=0.0, hi=50.0)
    att_ilim_1_s2: float = param(20.0, "rad/s^2", "bound on the roll, pitch and yaw "
                                   "integral terms, over the inertia", lo=0.0, hi=500.0)
    alt_band_m: float = param(0.3, "m", "the altitude integrator runs only while the "
                              "error is within this", lo=0.0, hi=100.0)
    att_band_rad: float = param(0.03, "rad", "the roll, pitch and yaw integrators run "
                                "only while their error is within this", lo=0.0, hi=math.pi)
    yaw_lead_rad: float = param(0.5, "rad", "how far a yaw-rate target may run ahead of "
                                "the heading", lo=0.01, hi=math.pi)

    def __post_init__(self) -> None:
        check_ranges(self)

    def weights(self, channel: Channel) -> tuple[float, float, float, float]:
        """(integral, error, rate, input-over-J) acceptable sizes of one channel."""
        prefix = {Channel.ALTITUDE: "alt", Channel.ROLL: "roll", Channel.PITCH: "pitch",
                  Channel.YAW: "yaw"}[channel]
        lin, acc = ("m", "m_s2") if channel is Channel.ALTITUDE else ("rad", "1_s2")
        return (getattr(self, f"{prefix}_int_{lin}_s"), getattr(self, f"{prefix}_{lin}"),
                getattr(self, f"{prefix}_rate_{lin}_s"), getattr(self, f"{prefix}_acc_{acc}"))


def design_gain(a: np.ndarray, b: np.ndarray, q: np.ndarray, r: np.ndarray) -> np.ndarray:
    """The stabilising LQR gain ``K`` (u = -K x) of ``x' = A x + B u``.

    Raises
    ------
    LawDesignError
        If the Riccati equation has no stabilising solution (an unstabilisable pair, a
        weight that is not positive), or the gain is not finite, or ``A - B K`` is not
        Hurwitz.
    """
    try:
        import scipy.linalg  # on first design: the parameter table needs no scipy
        p = scipy.linalg.solve_continuous_are(a, b, q, r)
        k = np.linalg.solve(r, b.T @ p)
    except (np.linalg.LinAlgError, ValueError) as exc:
        raise LawDesignError(f"LQR: no stabilising Riccati solution ({exc})") from exc
    if not np.all(np.isfinite(k)):
        raise LawDesignError("LQR: the gain is not finite")
    poles = np.linalg.eigvals(a - b @ k)
    if not np.all(poles.real < 0.0):
        raise LawDesignError(f"LQR: closed loop not stable (poles {poles})")
    return k


def channel_gains(vehicle: VehicleConfig, params: LqrParams,
                  channel: Channel) -> tuple[float, float, float, float]:
    """LQR gains (integral, error, rate, delivered input) of one channel, in SI units
    (N or N m per m s, m, m/s, N); the last is 0 without a motor lag."""
    a, b = channel_model(vehicle, channel)
    s_int, s_err, s_rate, s_acc = params.weights(channel)
    q_diag = [1.0 / s_int ** 2, 1.0 / s_err ** 2, 1.0 / s_rate ** 2]
    if a.shape[0] == 4:
        q_diag.append(0.0)
    u_max = s_acc / channel_gain(vehicle, channel)
    k = design_gain(a, b, np.diag(q_diag), np.array([[1.0 / u_max ** 2]]))
    gains = [float(v) for v in k[0]]
    if len(gains) == 3:
        gains.append(0.0)
    return gains[0], gains[1], gains[2], gains[3]


class _Axis:
    """One channel's feedback: u = c_int - k_e e - k_r (rate - rate_sp) - k_w w_hat."""

    __slots__ = ("k_int", "k_e", "k_rate", "k_w", "e_min", "e_max", "band", "i_max",
                 "tau_s", "integral", "w_hat")

    def __init__(self) -> None:
        self.integral = 0.0  # the integral term itself [N or N m]
        self.w_hat = 0.0  # the delivered force/torque deviation, reconstructed [N, N m]

    def set_gains(self, gains: tuple[float, float, float, float], rate_up: float,
                  rate_down: float, band: float, i_max: float, tau_s: float) -> None:
        """Gains, the rate limits [m/s or rad/s] a large positive error (``rate_down``:
        the output must fall) and a large negative one (``rate_up``) are flown at, the
        error band the integrator runs in [m or rad], the integral bound [N or N m] and
        the motor lag [s]."""
        self.k_int, self.k_e, self.k_rate, self.k_w = gains
        self.e_max = rate_down * self.k_rate / self.k_e
        self.e_min = -rate_up * self.k_rate / self.k_e
        self.band, self.i_max, self.tau_s = band, i_max, tau_s

    def reset(self) -> None:
        self.integral = 0.0
        self.w_hat = 0.0

    def feedback(self, e: float, rate_err: float) -> float:
        """The state-feedback part (all but the integral) for the error ``e`` (clamped
        here) and the rate error."""
        e = self.e_min if e < self.e_min else (self.e_max if e > self.e_max else e)
        return -self.k_e * e - self.k_rate * rate_err - self.k_w * self.w_hat

    def integrate(self, e: float, dt_s: float, upper: bool, lower: bool) -> None:
        """Integrate the error (only within the band, not towards a saturated side)."""
        if e > self.band or e < -self.band:
            return
        d = -self.k_int * e * dt_s
        if (d > 0.0 and upper) or (d < 0.0 and lower):
            return
        v = self.integral + d
        m = self.i_max
        if (v > m and d > 0.0) or (v < -m and d < 0.0):  # bounded: may only shrink back
            return
        self.integral = v

    def lag(self, u: float, dt_s: float) -> None:
        """Advance the reconstructed delivered input towards the command ``u``."""
        tau = self.tau_s
        self.w_hat = u if tau <= 0.0 else self.w_hat + (u - self.w_hat) * (
            1.0 - math.exp(-dt_s / tau))


class _Reference:
    """Altitude reference between set-points: moves towards the set-point with at most
    the climb or descent rate and the acceleration ``a``, on the braking curve
    ``v = sqrt(2 a d)`` ``d`` metres before it and on ``v = k d`` at the end (the
    square-root controller ArduPilot shapes its position targets with), so the LQR
    tracks a path the thrust can fly instead of a step."""

    __slots__ = ("up_m_s", "down_m_s", "a_m_s2", "k_1_s", "d_lin_m", "pos_m", "vel_m_s")

    def __init__(self) -> None:
        self.pos_m: float | None = None
        self.vel_m_s = 0.0

    def configure(self, up_m_s: float, down_m_s: float, a_m_s2: float, k_1_s: float) -> None:
        self.up_m_s, self.down_m_s, self.a_m_s2, self.k_1_s = up_m_s, down_m_s, a_m_s2, k_1_s
        self.d_lin_m = a_m_s2 / (k_1_s * k_1_s)  # where sqrt(2 a (d - d_lin/2)) = k d

    def hold(self, pos_m: float, vel_m_s: float) -> None:
        """Follow the vehicle's target (climb-rate control, a reset)."""
        self.pos_m, self.vel_m_s = pos_m, vel_m_s

    def step(self, target_m: float, target_rate_m_s: float,
             dt_s: float) -> tuple[float, float, float]:
        """(reference [m], its rate [m/s], its acceleration [m/s^2]) one period on, for
        a set-point at ``target_m`` moving at ``target_rate_m_s``."""
        pos = target_m if self.pos_m is None else self.pos_m
        d = target_m - pos
        a = self.a_m_s2
        if -self.d_lin_m <= d <= self.d_lin_m:
            v_des = self.k_1_s * d
        else:
            v_des = math.sqrt(2.0 * a * (abs(d) - 0.5 * self.d_lin_m))
            v_des = v_des if d > 0.0 else -v_des
        v_des += target_rate_m_s
        v_des = -self.down_m_s if v_des < -self.down_m_s else (
            self.up_m_s if v_des > self.up_m_s else v_des)
        dv_max = a * dt_s
        dv = v_des - self.vel_m_s
        dv = -dv_max if dv < -dv_max else (dv_max if dv > dv_max else dv)
        self.vel_m_s += dv
        self.pos_m = pos + self.vel_m_s * dt_s
        return self.pos_m, self.vel_m_s, dv / dt_s


class LqrLaw:
    """LQR with integral action (see the module docstring).

    Parameters
    ----------
    vehicle : VehicleConfig
        The flight controller's vehicle (mass, inertia, thrust, motor lag).
    params : LqrParams, optional
        Weights and limits (defaults if None).

    Raises
    ------
    LawDesignError
        If a channel has no stabilising design.
    """

    name = "lqr"

    def __init__(self, vehicle: VehicleConfig, params: LqrParams | None = None) -> None:
        self.vehicle = vehicle
        self.params = params or LqrParams()
        self.events: list = []
        self._axes = (_Axis(), _Axis(), _Axis(), _Axis())
        self._reference = _Reference()
        self._design(vehicle, self.params)
        self.reset()

    # Design ---------------------------------------------------------------------------
    def _design(self, vehicle: VehicleConfig, params: LqrParams) -> None:
        gains = {c: channel_gains(vehicle, params, c) for c in CHANNELS}  # may raise
        inertia = vehicle.inertia_diag_kg_m2
        assert inertia is not None
        p = params
        tau = vehicle.motor_time_constant_s
        rate_up = (p.climb_m_s, p.rate_rp_rad_s, p.rate_rp_rad_s, p.rate_yaw_rad_s)
        rate_down = (p.descent_m_s, p.rate_rp_rad_s, p.rate_rp_rad_s, p.rate_yaw_rad_s)
        i_max = (p.alt_ilim_m_s2 * vehicle.mass_kg, p.att_ilim_1_s2 * inertia[0],
                 p.att_ilim_1_s2 * inertia[1], p.att_ilim_1_s2 * inertia[2])
        for axis, c in zip(self._axes, CHANNELS):
            band = p.alt_band_m if c is Channel.ALTITUDE else p.att_band_rad
            axis.set_gains(gains[c], rate_up[c.value], rate_down[c.value], band,
                           i_max[c.value], tau)
        self.gains = gains
        """Channel -> (integral, error, rate, delivered input) gains [SI]."""
        self._reference.configure(p.climb_m_s, p.descent_m_s, p.alt_amax_m_s2, p.alt_ref_1_s)
        self._mass_kg = vehicle.mass_kg
        self._hover_n = vehicle.mass_kg * vehicle.gravity_m_s2
        self._max_thrust_n = vehicle.max_thrust_per_rotor_n * len(vehicle.rotors)

    def redesign(self, vehicle: VehicleConfig | None = None,
                 params: LqrParams | None = None) -> None:
        """Design again for a changed vehicle or parameters (integrators kept: their
        terms are in output units, so the output does not jump).

        Raises
        ------
        LawDesignError
            The new design fails; the law keeps its previous design.
        """
        vehicle = vehicle or self.vehicle
        params = params or self.params
        self._design(vehicle, params)  # designs every channel before it changes a gain
        self.vehicle, self.params = vehicle, params

    def with_params(self, **changes) -> LqrParams:
        """The current parameters with ``changes`` (for :meth:`redesign`)."""
        return replace(self.params, **changes)

    # Block interface ------------------------------------------------------------------
    def reset(self) -> None:
        for axis in self._axes:
            axis.reset()
        self._alt_target_m: float | None = None
        self._reference.pos_m = None
        self._yaw_target_rad: float | None = None
        self._seed_u: tuple[float, float, float, float] | None = None
        self._last_u = (self.vehicle.mass_kg * self.vehicle.gravity_m_s2, 0.0, 0.0, 0.0)

    def seed(self, u) -> None:
        """Take over from an output ``u`` (U1 [N], U2..U4 [N m]): the next
        :meth:`update` sets the integral terms so that its output equals ``u``, and the
        reconstructed delivered input is ``u``'s."""
        if len(u) != 4 or not all(_isfinite(float(v)) for v in u):
            raise ValueError(f"u: expected 4 finite values, got {u!r}")
        self.reset()
        self._seed_u = (float(u[0]), float(u[1]), float(u[2]), float(u[3]))
        a_roll, a_pitch, a_yaw = self._axes[1:]
        a_roll.w_hat, a_pitch.w_hat, a_yaw.w_hat = self._seed_u[1:]

    def update(self, sp: Setpoint, euler_rad, rates_frd_rad_s, altitude_m: float,
               climb_rate_m_s: float, dt_s: float,
               limits=None) -> tuple[float, float, float, float]:
        """U1 [N], U2, U3, U4 [N m] (arguments as :meth:`Controller.update`). A
        non-finite input or dt <= 0 returns the last output, state untouched."""
        roll, pitch, yaw = euler_rad
        p, q, r = rates_frd_rad_s
        return self.control(sp, roll, pitch, yaw, p, q, r, altitude_m, climb_rate_m_s,
                            dt_s, limits)

    def control(self, sp: Setpoint, roll: float, pitch: float, yaw: float, p: float,
                q: float, r: float, altitude_m: float, climb_rate_m_s: float, dt_s: float,
                limits=None) -> tuple[float, float, float, float]:
        """:meth:`update` on unpacked estimates (the LQG feeds its own here)."""
        if not (_isfinite(roll) and _isfinite(pitch) and _isfinite(yaw) and _isfinite(p)
                and _isfinite(q) and _isfinite(r) and _isfinite(altitude_m)
                and _isfinite(climb_rate_m_s) and _isfinite(dt_s) and dt_s > 0.0
                and _setpoint_finite(sp)):
            return self._last_u
        if limits is None or limits is NO_SATURATION:
            t_up = t_lo = r_up = r_lo = p_up = p_lo = y_up = y_lo = False
        else:
            t_up, t_lo = limits.thrust_upper, limits.thrust_lower
            r_up, r_lo = limits.roll_upper, limits.roll_lower
            p_up, p_lo = limits.pitch_upper, limits.pitch_lower
            y_up, y_lo = limits.yaw_upper, limits.yaw_lower
        tilt_cos = math.cos(roll) * math.cos(pitch)
        tilt_cos = tilt_cos if tilt_cos > _MIN_TILT_COS else _MIN_TILT_COS
        a_alt, a_roll, a_pitch, a_yaw = self._axes
        e_roll, e_pitch = roll - sp.roll_rad, pitch - sp.pitch_rad
        e_yaw, yaw_rate_sp = self._yaw_error(sp, yaw, dt_s)
        u2 = a_roll.feedback(e_roll, p)
        u3 = a_pitch.feedback(e_pitch, q)
        u4 = a_yaw.feedback(e_yaw, r - yaw_rate_sp)
        e_alt, rate_ref, accel_ref = self._altitude_reference(sp, altitude_m, climb_rate_m_s,
                                                              dt_s)
        e_alt = altitude_m - e_alt
        d_f = a_alt.feedback(e_alt, climb_rate_m_s - rate_ref) + accel_ref * self._mass_kg
        if self._seed_u is not None:
            d_f = self._apply_seed(d_f, u2, u3, u4, tilt_cos)
        else:
            a_roll.integrate(e_roll, dt_s, r_up, r_lo)
            a_pitch.integrate(e_pitch, dt_s, p_up, p_lo)
            a_yaw.integrate(e_yaw, dt_s, y_up, y_lo)
        u2 += a_roll.integral
        u3 += a_pitch.integral
        u4 += a_yaw.integral
        if sp.throttle is not None:
            a_alt.integral = 0.0
            u1 = min(max(sp.throttle, 0.0), 1.0) * self._max_thrust_n
        else:
            u1 = (self._hover_n + d_f + a_alt.integral) / tilt_cos
            if u1 > self._max_thrust_n:
                u1, t_up = self._max_thrust_n, True
            elif u1 < 0.0:
                u1, t_lo = 0.0, True
            a_alt.integrate(e_alt, dt_s, t_up, t_lo)
        a_alt.lag(u1 * tilt_cos - self._hover_n, dt_s)
        a_roll.lag(u2, dt_s)
        a_pitch.lag(u3, dt_s)
        a_yaw.lag(u4, dt_s)
        self._last_u = (u1, u2, u3, u4)
        return self._last_u

    # Set-points -----------------------------------------------------------------------
    def _altitude_reference(self, sp: Setpoint, altitude_m: float, climb_rate_m_s: float,
                            dt_s: float) -> tuple[float, float, float]:
        """(reference altitude [m], climb rate [m/s], acceleration [m/s^2]): the
        reference generator's towards an altitude set-point, or under climb-rate
        control a target moved at the climb rate (see the module docstring)."""
        ref = self._reference
        if sp.throttle is not None:  # direct throttle: the reference waits at the vehicle
            self._alt_target_m = None
            ref.hold(altitude_m, climb_rate_m_s)
            return altitude_m, climb_rate_m_s, 0.0
        if sp.altitude_m is not None:
            self._alt_target_m = None
            if ref.pos_m is None:
                ref.hold(altitude_m, climb_rate_m_s)
            return ref.step(sp.altitude_m, sp.climb_rate_m_s, dt_s)
        target = altitude_m if self._alt_target_m is None else self._alt_target_m
        target += sp.climb_rate_m_s * dt_s
        lead = RATE_TARGET_LEAD_M
        target = min(max(target, altitude_m - lead), altitude_m + lead)
        self._alt_target_m = target
        ref.hold(target, sp.climb_rate_m_s)
        return target, sp.climb_rate_m_s, 0.0

    def _yaw_error(self, sp: Setpoint, yaw: float, dt_s: float) -> tuple[float, float]:
        """(yaw minus its target, wrapped [rad]; the yaw-rate set-point [rad/s])."""
        rate = sp.yaw_rate_rad_s
        if rate is None:
            self._yaw_target_rad = None
            return math.remainder(yaw - sp.yaw_rad, _TWO_PI), 0.0
        lead = self.params.yaw_lead_rad
        ahead = 0.0 if self._yaw_target_rad is None else math.remainder(
            self._yaw_target_rad - yaw, _TWO_PI)
        ahead = min(max(ahead + rate * dt_s, -lead), lead)
        self._yaw_target_rad = math.remainder(yaw + ahead, _TWO_PI)
        return -ahead, rate

    def _apply_seed(self, d_f: float, u2: float, u3: float, u4: float,
                    tilt_cos: float) -> float:
        """Integral terms that make this output the seed's (the delivered torques were
        set to the seed's by :meth:`seed`; the delivered force is set here, where the
        tilt is known). Returns the altitude feedback with that delivered force."""
        s1, s2, s3, s4 = self._seed_u  # type: ignore[misc]
        self._seed_u = None
        a_alt, a_roll, a_pitch, a_yaw = self._axes
        w = s1 * tilt_cos - self._hover_n
        d_f -= a_alt.k_w * (w - a_alt.w_hat)
        a_alt.w_hat = w
        a_alt.integral = w - d_f
        a_roll.integral, a_pitch.integral, a_yaw.integral = s2 - u2, s3 - u3, s4 - u4
        return d_f


def _setpoint_finite(sp: Setpoint) -> bool:
    if not (_isfinite(sp.roll_rad) and _isfinite(sp.pitch_rad) and _isfinite(sp.yaw_rad)
            and _isfinite(sp.climb_rate_m_s)):
        return False
    for v in (sp.altitude_m, sp.yaw_rate_rad_s, sp.throttle):
        if v is not None and not _isfinite(v):
            return False
    return True
