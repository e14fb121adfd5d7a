"""Sliding-mode control with a boundary layer: altitude, roll, pitch and yaw.

Each channel is a second-order plant ``x'' = a + d`` (``a`` the acceleration the law
commands through the Newton-Euler model of the flight controller's
:class:`~firmware_py.config.VehicleConfig`, ``d`` what the model misses: a mass or
inertia error, wind, a weak rotor). With the tracking error ``e = x - x_sp`` and its
rate ``e' = x' - x_sp'`` (measured: the climb-rate estimate, the Euler rates from the
gyro), the sliding variable is::

    s = e' + phi(e)        phi(e) = lambda e near e = 0

so that on the surface ``s = 0`` the error decays as ``exp(-lambda t)`` (the surface's
time constant ``1 / lambda``). Far from the set-point ``phi`` grows as a square root
(the surface then asks no more than a deceleration ``accel``) and is bounded by the
rate limits, as ArduPilot's square-root controller shapes its position loops. The
commanded acceleration is the equivalent control (what keeps ``s`` constant on the
model) plus a switching term and an integral::

    a = -phi'(e) e'  -  k sat(s / Phi)  -  i        i' = kappa k sat(s / Phi)

``sat`` is the boundary layer of width ``Phi`` (Slotine and Li, "Applied Nonlinear
Control", 1991, Sec. 7.2): outside it the switching term is ``k sign(s)`` and drives
the state to the layer at the rate ``k``; inside it is the continuous ``(k / Phi) s``,
so the motors see no chattering. ``Phi = 0`` gives the ideal ``sign(s)`` law (kept for
comparison: it chatters at the control rate). The integral ``i`` (integrated only
inside the layer and while the mixer delivers, so it does not wind up in the reaching
phase or in saturation) removes the offset a boundary layer leaves under a constant
disturbance; inside the layer, ``s`` then obeys ``s'' + K s' + kappa K s = 0`` with
``K = k / Phi``: poles near ``-K`` and ``-kappa``.

The rotors follow their commands with the lag ``motor_time_constant_s`` (``T``); the
law asks them for a faster response ``lag_tc_s`` (``Tc``) by commanding
``u_m + (T / Tc) (u - u_m)``, with ``u_m`` the model of what the rotors deliver (the
commanded demand through the lag, bounded by what the mixer can deliver at hover).

The altitude channel reads the altitude and climb-rate estimates through a first-order
low-pass (``alt_lpf_hz``: the barometer corrects them in steps at its 50 Hz), the
attitude channels the body rates through another (``rate_lpf_hz``): the motors then
carry less sensor noise above 20 Hz.

The collective is ``U1 = m (g + a_z) / (cos roll cos pitch)`` (tilt compensation as the
PID's, bounded at 60 degrees); the torques are ``tau = I W(eta) eta'' + w x I w`` with
``W`` the Euler-rate matrix (``w = W eta'``). Climb-rate set-points (``altitude_m``
None) and yaw-rate set-points put ``e = 0`` and track the rate; a direct throttle
bypasses the altitude channel, as the PID does.

The mixer gives roll and pitch priority over the collective, and the collective over
yaw. A rotor at its limit (one at half thrust on an airframe of thrust-to-weight 2 sits
at full command with no margin) then turns every demand of the altitude channel beyond
that limit, its noise included, into a cut of the yaw torque: the vehicle spins up.
After the mixer cut yaw the law therefore caps the collective, for ``yaw_hold_s``, at
the largest value at which every rotor can give the commanded torques (yaw bounded to
``yaw_keep`` of its hover authority), with the altitude integral held: the vehicle
keeps its heading and yields altitude, unless it would then descend faster than
``cap_sink_m_s``. With the yaw rate bounded the four rotors of an X quadrotor must give
equal thrust, so no law holds both heading and altitude on a rotor weaker than its
hover share.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from firmware_py.config import VehicleConfig
from firmware_py.mixer import NO_SATURATION, effectiveness_matrix, relative_thrust
from quadbase.units import check_ranges
from quadbase.units import param as _param

from . import LawDesignError

__all__ = ["SmcLaw", "SmcParams"]

_isfinite = math.isfinite
_MIN_TILT_COS = 0.5  # tilt compensation stops growing beyond 60 degrees (as the PID)
_MIN_PITCH_COS = 0.1  # Euler-rate kinematics are not evaluated nearer than this to 90 deg


@dataclass(frozen=True)
class SmcParams:
    """Sliding surfaces, switching gains and boundary layers per channel.

    ``alt_*``: altitude (error in m); ``rp_*``: roll and pitch (rad); ``yaw_*``: yaw
    (rad). ``slope``: the surface's slope lambda (error decay rate on the surface);
    ``gain``: the switching gain k (acceleration); ``layer``: the boundary layer's
    half width Phi (rate; 0 = the ideal sign() law); ``int``: the integral's rate
    kappa (0 = none); ``ilim``: its bound; ``accel``: the deceleration the surface asks
    at most far from the set-point; the rate limits bound the surface's rate.
    """

    alt_slope_1_s: float = _param(7.0, "1/s", "altitude surface slope lambda", lo=0.1, hi=20.0)
    alt_gain_m_s2: float = _param(12.0, "m/s^2", "altitude switching gain k", lo=0.1, hi=50.0)
    alt_layer_m_s: float = _param(1.5, "m/s", "altitude boundary layer Phi (0: sign)",
                                  lo=0.0, hi=10.0)
    alt_int_1_s: float = _param(0.5, "1/s", "altitude integral rate kappa", lo=0.0, hi=10.0)
    alt_ilim_m_s2: float = _param(4.0, "m/s^2", "altitude integral bound", lo=0.0, hi=20.0)
    alt_accel_m_s2: float = _param(10.0, "m/s^2", "altitude surface deceleration",
                                   lo=0.5, hi=50.0)
    climb_max_m_s: float = _param(6.0, "m/s", "fastest climb the surface asks", lo=0.1, hi=20.0)
    desc_max_m_s: float = _param(3.0, "m/s", "fastest descent the surface asks", lo=0.1, hi=20.0)
    rp_slope_1_s: float = _param(16.0, "1/s", "roll/pitch surface slope lambda", lo=0.5, hi=50.0)
    rp_gain_1_s2: float = _param(60.0, "rad/s^2", "roll/pitch switching gain k",
                                   lo=0.5, hi=500.0)
    rp_layer_rad_s: float = _param(3.0, "rad/s", "roll/pitch boundary layer Phi (0: sign)",
                                   lo=0.0, hi=20.0)
    rp_int_1_s: float = _param(0.3, "1/s", "roll/pitch integral rate kappa", lo=0.0, hi=20.0)
    rp_ilim_1_s2: float = _param(20.0, "rad/s^2", "roll/pitch integral bound",
                                   lo=0.0, hi=200.0)
    rp_accel_1_s2: float = _param(80.0, "rad/s^2", "roll/pitch surface deceleration",
                                    lo=1.0, hi=1000.0)
    rp_rate_rad_s: float = _param(4.0, "rad/s", "roll/pitch surface rate limit", lo=0.1, hi=20.0)
    yaw_slope_1_s: float = _param(6.0, "1/s", "yaw surface slope lambda", lo=0.2, hi=50.0)
    yaw_gain_1_s2: float = _param(10.0, "rad/s^2", "yaw switching gain k", lo=0.1, hi=200.0)
    yaw_layer_rad_s: float = _param(0.5, "rad/s", "yaw boundary layer Phi (0: sign)",
                                    lo=0.0, hi=20.0)
    yaw_int_1_s: float = _param(0.5, "1/s", "yaw integral rate kappa", lo=0.0, hi=20.0)
    yaw_ilim_1_s2: float = _param(5.0, "rad/s^2", "yaw integral bound", lo=0.0, hi=100.0)
    yaw_accel_1_s2: float = _param(15.0, "rad/s^2", "yaw surface deceleration",
                                     lo=0.5, hi=500.0)
    yaw_rate_rad_s: float = _param(2.0, "rad/s", "yaw surface rate limit", lo=0.1, hi=20.0)
    yaw_hold_s: float = _param(1.0, "s", "the collective stays capped this long after "
                               "the mixer last cut yaw (0: no cap)", lo=0.0, hi=10.0)
    yaw_keep: float = _param(0.3, "1", "share of the hover yaw authority the capped "
                             "collective leaves free", lo=0.0, hi=1.0)
    cap_sink_m_s: float = _param(1.5, "m/s", "descent rate beyond which the collective "
                                 "is not capped (yaw yields again)", lo=0.0, hi=20.0)
    cap_floor: float = _param(0.9, "1", "lowest cap on the collective, in hover thrusts "
                              "(tilt-compensated)", lo=0.0, hi=1.0)
    lag_tc_s: float = _param(0.035, "s", "rotor response time asked for (>= the rotors' "
                             "lag: no compensation)", lo=0.002, hi=1.0)
    alt_lpf_hz: float = _param(10.0, "Hz", "low-pass on the altitude and climb-rate "
                               "estimates (0: off)", lo=0.0, hi=1000.0)
    rate_lpf_hz: float = _param(30.0, "Hz", "low-pass on the body rates (0: off)",
                                lo=0.0, hi=1000.0)

    def __post_init__(self) -> None:
        check_ranges(self)


class _Channel:
    """One sliding-mode channel: error and rate -> commanded acceleration.

    Parameters are the channel's lambda [1/s], k [u/s^2], Phi [u/s], kappa [1/s], the
    integral bound [u/s^2], the surface's deceleration [u/s^2] and its rate limits
    [u/s] (``rate_up``: the fastest ``x' - x_sp'`` it asks upwards, ``rate_down``
    downwards).
    """

    __slots__ = ("lam", "k", "layer", "kappa", "ilim", "accel", "rate_up", "rate_down",
                 "e_lin", "integral", "s", "pending")

    def __init__(self, lam: float, k: float, layer: float, kappa: float, ilim: float,
                 accel: float, rate_up: float, rate_down: float) -> None:
        self.lam, self.k, self.layer, self.kappa, self.ilim = lam, k, layer, kappa, ilim
        self.accel, self.rate_up, self.rate_down = accel, rate_up, rate_down
        self.e_lin = accel / (lam * lam)  # where phi turns from linear to square root
        self.reset()

    def reset(self) -> None:
        self.integral = 0.0
        self.s = 0.0
        self.pending: float | None = None  # a seeded acceleration for the next update

    def surface(self, e: float) -> tuple[float, float]:
        """``phi(e)`` [u/s] and its slope ``phi'(e)`` [1/s]."""
        lam, a = self.lam, self.accel
        mag = abs(e)
        if mag <= self.e_lin:
            phi, slope = lam * e, lam
        else:
            root = math.sqrt(2.0 * a * (mag - 0.5 * self.e_lin))
            phi, slope = math.copysign(root, e), a / root
        if phi > self.rate_down:  # e > 0: the surface asks x' < 0 at most rate_down
            return self.rate_down, 0.0
        if phi < -self.rate_up:
            return -self.rate_up, 0.0
        return phi, slope

    def switching(self, s: float) -> float:
        """``k sat(s / Phi)`` [u/s^2]: ``k sign(s)`` outside the layer (and for Phi 0)."""
        layer = self.layer
        if layer > 0.0 and -layer < s < layer:
            return self.k * s / layer
        return self.k if s > 0.0 else (-self.k if s < 0.0 else 0.0)

    def update(self, e: float, rate_err: float, dt_s: float, upper: bool, lower: bool,
               track: bool = True) -> float:
        """Commanded acceleration [u/s^2].

        ``e`` is ``x - x_sp``, ``rate_err`` ``x' - x_sp'``; ``track`` False (a rate
        set-point) regulates the rate alone. ``upper``/``lower``: the mixer cut a
        positive/negative demand of this channel last cycle (the integral then may only
        move the output back).
        """
        phi, slope = self.surface(e) if track else (0.0, 0.0)
        s = rate_err + phi
        self.s = s
        sw = self.switching(s)
        base = -slope * rate_err - sw
        if self.pending is not None:  # bumpless take-over: continue from the seed
            self.integral = min(max(base - self.pending, -self.ilim), self.ilim)
            self.pending = None
        elif self.kappa > 0.0 and (self.layer == 0.0 or abs(s) < self.layer):
            di = self.kappa * sw * dt_s  # the output moves by -di
            if not ((di < 0.0 and upper) or (di > 0.0 and lower)):
                self.integral = min(max(self.integral + di, -self.ilim), self.ilim)
        return base - self.integral


def _torque_bounds(vehicle: VehicleConfig) -> tuple[float, float, float]:
    """The largest roll, pitch and yaw torque [N m] the rotors give alone at hover."""
    b = effectiveness_matrix(vehicle)
    m = np.linalg.pinv(b) / vehicle.max_thrust_per_rotor_n  # relative thrust per demand
    hover = m[:, 0] * vehicle.hover_thrust_n
    lo = relative_thrust(vehicle.idle_command, vehicle.thrust_model_factor)
    out = []
    for axis in (1, 2, 3):
        col = m[:, axis]
        room = [((1.0 - h) if c > 0 else (h - lo)) / abs(c)
                for h, c in zip(hover, col) if abs(c) > 1e-12]
        out.append(max(min(room), 0.0) if room else 0.0)
    return out[0], out[1], out[2]


def _finite(*values: float) -> bool:
    """All finite (a sum is NaN or inf if any term is, or if finite terms overflow)."""
    total = sum(values)
    return total - total == 0.0


class SmcLaw:
    """Sliding-mode altitude and attitude control (see the module docstring).

    Parameters
    ----------
    vehicle : VehicleConfig
        The flight controller's vehicle: mass, inertia, thrust, rotor lag.
    params : SmcParams, optional
        Surfaces, gains and layers (default :class:`SmcParams`).

    Raises
    ------
    LawDesignError
        ``params`` is not an :class:`SmcParams`, or the rotors give no torque about an
        axis at hover (nothing to slide with).
    """

    name = "smc"

    def __init__(self, vehicle: VehicleConfig, params: SmcParams | None = None) -> None:
        p = SmcParams() if params is None else params
        if not isinstance(p, SmcParams):
            raise LawDesignError(f"params: expected SmcParams, got {type(p).__name__}")
        inertia = vehicle.inertia_diag_kg_m2
        assert inertia is not None, "VehicleConfig.__post_init__ fills it in"
        self.params, self.vehicle = p, vehicle
        self._mass_kg, self._g = float(vehicle.mass_kg), float(vehicle.gravity_m_s2)
        self._inertia = (float(inertia[0]), float(inertia[1]), float(inertia[2]))
        self._max_thrust_n = vehicle.max_thrust_per_rotor_n * len(vehicle.rotors)
        self._tau_max = _torque_bounds(vehicle)
        rows = np.linalg.pinv(effectiveness_matrix(vehicle)) / vehicle.max_thrust_per_rotor_n
        self._rows = tuple((float(r[0]), float(r[1]), float(r[2]), float(r[3])) for r in rows)
        self._yaw_keep_nm = p.yaw_keep * self._tau_max[2]
        if min(self._tau_max) <= 0.0:
            raise LawDesignError("vehicle: the rotors give no torque about an axis at hover")
        lag = float(vehicle.motor_time_constant_s)
        self._lag_s = lag
        self._boost = lag / p.lag_tc_s if lag > p.lag_tc_s else 1.0
        self.altitude = _Channel(p.alt_slope_1_s, p.alt_gain_m_s2, p.alt_layer_m_s,
                                 p.alt_int_1_s, p.alt_ilim_m_s2, p.alt_accel_m_s2,
                                 p.climb_max_m_s, p.desc_max_m_s)
        rp = (p.rp_slope_1_s, p.rp_gain_1_s2, p.rp_layer_rad_s, p.rp_int_1_s,
              p.rp_ilim_1_s2, p.rp_accel_1_s2, p.rp_rate_rad_s, p.rp_rate_rad_s)
        self.roll, self.pitch = _Channel(*rp), _Channel(*rp)
        self.yaw = _Channel(p.yaw_slope_1_s, p.yaw_gain_1_s2, p.yaw_layer_rad_s,
                            p.yaw_int_1_s, p.yaw_ilim_1_s2, p.yaw_accel_1_s2,
                            p.yaw_rate_rad_s, p.yaw_rate_rad_s)
        self.reset()

    def reset(self) -> None:
        """Forget the integrals and the rotor model; hover thrust, no torque."""
        for ch in (self.altitude, self.roll, self.pitch, self.yaw):
            ch.reset()
        hover = self._mass_kg * self._g
        self._model = [hover, 0.0, 0.0, 0.0]  # what the rotors deliver (lag model)
        self._out = (hover, 0.0, 0.0, 0.0)
        self._seed: tuple[float, float, float, float] | None = None
        self._alt_f: list[float] | None = None  # filtered altitude, climb rate
        self._rates_f: list[float] | None = None  # filtered body rates
        self._factors = (0.0, 0.0, 0.0, 0.0)  # dt and its filter and lag factors
        self._cap_s = 0.0  # time left with the collective capped for yaw [s]
        self._capped = False  # the cap cut the collective demand last cycle

    def _factors_for(self, dt_s: float) -> tuple[float, float, float, float]:
        """(dt, altitude low-pass, rate low-pass, rotor-lag) step factors, cached."""
        f = self._factors
        if f[0] != dt_s:
            p, lag = self.params, self._lag_s
            f = self._factors = (
                dt_s, 1.0 - math.exp(-2.0 * math.pi * p.alt_lpf_hz * dt_s),
                1.0 - math.exp(-2.0 * math.pi * p.rate_lpf_hz * dt_s),
                1.0 if lag <= 0.0 else 1.0 - math.exp(-dt_s / lag))
        return f

    def seed(self, u) -> None:
        """Continue from another law's last output ``u`` = (U1 [N], U2..U4 [N m]): the
        next :meth:`update` sets the integrals so that its output is ``u`` (on the same
        state) and the rotor model starts at ``u``. A non-finite ``u`` is ignored."""
        u1, u2, u3, u4 = (float(v) for v in u)
        if _finite(u1, u2, u3, u4):
            self._seed = (u1, u2, u3, u4)
            self._model = [u1, u2, u3, u4]
            self._out = (u1, u2, u3, u4)

    def update(self, sp, euler_rad, rates_frd_rad_s, altitude_m: float,
               climb_rate_m_s: float, dt_s: float,
               limits=None) -> tuple[float, float, float, float]:
        """U1 [N, up], U2, U3, U4 [N m, body FRD] for one control period.

        A non-finite input (or dt <= 0) holds the affected part of the last output
        (hover thrust and no torque after :meth:`reset`); the result is never NaN.
        """
        roll, pitch, yaw = euler_rad
        if not (_finite(dt_s) and dt_s > 0.0):
            return self._out
        p, q, r = self._filtered_rates(rates_frd_rad_s, dt_s)
        if limits is None or limits is NO_SATURATION:
            limits = NO_SATURATION
        u1_old, u2_old, u3_old, u4_old = self._out
        attitude_ok = _finite(roll, pitch, yaw, p, q, r, sp.roll_rad, sp.pitch_rad,
                              sp.yaw_rad) and (sp.yaw_rate_rad_s is None
                                               or _isfinite(sp.yaw_rate_rad_s))
        if attitude_ok:
            u2, u3, u4 = self._torques(sp, roll, pitch, yaw, p, q, r, dt_s, limits)
            u2 = self._command(1, u2, dt_s)
            u3 = self._command(2, u3, dt_s)
            u4 = self._command(3, u4, dt_s)
        else:
            u2, u3, u4 = self._held(1, u2_old, dt_s), self._held(2, u3_old, dt_s), (
                self._held(3, u4_old, dt_s))
        if sp.throttle is not None:  # direct throttle (a NaN one holds the collective)
            self.altitude.reset()
            u1 = self._held(0, min(max(sp.throttle, 0.0), 1.0) * self._max_thrust_n
                            if _isfinite(sp.throttle) else u1_old, dt_s)
        else:
            demand = self._collective(sp, roll, pitch, altitude_m, climb_rate_m_s, dt_s,
                                      limits) if attitude_ok else None
            if demand is None:
                u1 = self._held(0, u1_old, dt_s)
            else:
                u1 = self._command(0, demand, dt_s, self._yaw_cap(u2, u3, u4, roll, pitch,
                                                                  dt_s, limits))
        self._seed = None
        self._out = (u1, u2, u3, u4)
        return self._out

    def _filtered_rates(self, rates, dt_s: float) -> tuple[float, float, float]:
        """Body rates through ``rate_lpf_hz``'s first-order low-pass (non-finite
        rates pass unfiltered, to be refused by the caller)."""
        p, q, r = rates
        hz = self.params.rate_lpf_hz
        if hz <= 0.0 or not _finite(p, q, r):
            return p, q, r
        f = self._rates_f
        if f is None:
            self._rates_f = [p, q, r]
            return p, q, r
        a = self._factors_for(dt_s)[2]
        f[0] += a * (p - f[0])
        f[1] += a * (q - f[1])
        f[2] += a * (r - f[2])
        return f[0], f[1], f[2]

    def _filtered_altitude(self, altitude_m: float, climb_rate_m_s: float,
                           dt_s: float) -> tuple[float, float]:
        """Altitude and climb rate through ``alt_lpf_hz``'s first-order low-pass (the
        barometer corrects the estimate in steps at its rate)."""
        hz = self.params.alt_lpf_hz
        if hz <= 0.0:
            return altitude_m, climb_rate_m_s
        f = self._alt_f
        if f is None:
            self._alt_f = [altitude_m, climb_rate_m_s]
            return altitude_m, climb_rate_m_s
        a = self._factors_for(dt_s)[1]
        f[0] += a * (altitude_m - f[0])
        f[1] += a * (climb_rate_m_s - f[1])
        return f[0], f[1]

    def _command(self, i: int, demand: float, dt_s: float,
                 ceiling: float = math.inf) -> float:
        """The command for ``demand`` on output ``i`` (U1..U4) that makes the rotors'
        lagged response reach it with ``lag_tc_s``: ``m + (T / Tc) (demand - m)``, ``m``
        the modelled delivered value; bounded to what the rotors can give (and, for the
        collective, to ``ceiling`` [N]: :meth:`_yaw_cap`)."""
        model = self._model[i]
        u = model + self._boost * (demand - model)
        if i == 0:
            self._capped = u > ceiling
            u = min(max(u, 0.0), self._max_thrust_n, ceiling)
        else:
            lim = self._tau_max[i - 1]
            u = min(max(u, -lim), lim)
        return self._held(i, u, dt_s)

    def _held(self, i: int, u: float, dt_s: float) -> float:
        """``u``, commanded on output ``i``: the rotor model follows it."""
        model = self._model[i]
        self._model[i] = model + self._factors_for(dt_s)[3] * (u - model)
        return u

    def _yaw_cap(self, u2: float, u3: float, u4: float, roll: float, pitch: float,
                 dt_s: float, limits) -> float:
        """The largest collective [N] at which the rotors give the torques ``u2``, ``u3``
        [N m] and a yaw torque ``u4`` [N m] bounded to ``yaw_keep`` of the hover yaw
        authority, for ``yaw_hold_s`` after the mixer last cut yaw (the filtered climb
        rate not below ``-cap_sink_m_s``); never below
        ``cap_floor`` hover thrusts; ``inf``: no cap.

        The mixer gives the collective priority over yaw. With a rotor at its limit (a
        weak one) the altitude loop's demand beyond that limit, its noise included, is
        paid for in yaw torque: the vehicle spins up until the failure detector calls
        it a loss of control. Capped, it keeps its heading and yields altitude instead
        (the altitude integral stops meanwhile), unless it then descends faster than
        ``cap_sink_m_s`` (a rotor too weak to carry its share: altitude comes first)."""
        p = self.params
        if limits.yaw_upper or limits.yaw_lower:
            self._cap_s = p.yaw_hold_s
        elif self._cap_s > 0.0:
            self._cap_s -= dt_s
        if self._cap_s <= 0.0 or (self._alt_f is not None
                                  and self._alt_f[1] < -p.cap_sink_m_s):
            return math.inf
        keep = self._yaw_keep_nm
        u4 = min(max(u4, -keep), keep)
        cap = math.inf
        for per_u1, per_u2, per_u3, per_u4 in self._rows:
            fit = (1.0 - per_u2 * u2 - per_u3 * u3 - per_u4 * u4) / per_u1
            if fit < cap:
                cap = fit
        tilt = max(math.cos(roll) * math.cos(pitch), _MIN_TILT_COS)
        return max(cap, self.params.cap_floor * self._mass_kg * self._g / tilt)

    def _collective(self, sp, roll: float, pitch: float, altitude_m: float,
                    climb_rate_m_s: float, dt_s: float, limits) -> float | None:
        """Collective thrust demand [N] (None: a non-finite input)."""
        if not _finite(altitude_m, climb_rate_m_s, sp.climb_rate_m_s):
            return None
        altitude_m, climb_rate_m_s = self._filtered_altitude(altitude_m, climb_rate_m_s, dt_s)
        target = sp.altitude_m
        if target is not None and not _isfinite(target):
            return None
        tilt = max(math.cos(roll) * math.cos(pitch), _MIN_TILT_COS)
        ch = self.altitude
        if self._seed is not None:
            ch.pending = self._seed[0] * tilt / self._mass_kg - self._g
        rate_err = climb_rate_m_s - sp.climb_rate_m_s
        upper = limits.thrust_upper or self._capped
        if target is None:
            accel = ch.update(0.0, rate_err, dt_s, upper, limits.thrust_lower, track=False)
        else:
            accel = ch.update(altitude_m - target, rate_err, dt_s, upper,
                              limits.thrust_lower)
        thrust = self._mass_kg * (self._g + accel) / tilt
        return min(max(thrust, 0.0), self._max_thrust_n)

    def _torques(self, sp, roll: float, pitch: float, yaw: float, p: float, q: float,
                 r: float, dt_s: float, limits) -> tuple[float, float, float]:
        """Body torques [N m]: Euler accelerations from the three channels, mapped
        through ``omega' = W eta'' + W' eta'`` and Euler's equations."""
        sr, cr = math.sin(roll), math.cos(roll)
        sy_p, cp = math.sin(pitch), math.cos(pitch)
        if cp < _MIN_PITCH_COS:
            cp = _MIN_PITCH_COS
        tp = sy_p / cp
        qs_rc = q * sr + r * cr
        d_roll, d_pitch, d_yaw = p + tp * qs_rc, q * cr - r * sr, qs_rc / cp
        if self._seed is not None:
            self._seed_attitude(sr, cr, sy_p, cp, p, q, r, d_roll, d_pitch, d_yaw)
        a_roll = self.roll.update(roll - sp.roll_rad, d_roll, dt_s, limits.roll_upper,
                                  limits.roll_lower)
        a_pitch = self.pitch.update(pitch - sp.pitch_rad, d_pitch, dt_s,
                                    limits.pitch_upper, limits.pitch_lower)
        if sp.yaw_rate_rad_s is None:
            a_yaw = self.yaw.update(math.remainder(yaw - sp.yaw_rad, 2.0 * math.pi), d_yaw,
                                    dt_s, limits.yaw_upper, limits.yaw_lower)
        else:
            a_yaw = self.yaw.update(0.0, d_yaw - sp.yaw_rate_rad_s, dt_s, limits.yaw_upper,
                                    limits.yaw_lower, track=False)
        # omega' = W eta'' + W' eta' (W: Euler rates -> body rates)
        wp = a_roll - sy_p * a_yaw - cp * d_pitch * d_yaw
        wq = (cr * a_pitch + sr * cp * a_yaw - sr * d_roll * d_pitch
              + cr * cp * d_roll * d_yaw - sr * sy_p * d_pitch * d_yaw)
        wr = (-sr * a_pitch + cr * cp * a_yaw - cr * d_roll * d_pitch
              - sr * cp * d_roll * d_yaw - cr * sy_p * d_pitch * d_yaw)
        ixx, iyy, izz = self._inertia
        return (ixx * wp + (izz - iyy) * q * r, iyy * wq + (ixx - izz) * p * r,
                izz * wr + (iyy - ixx) * p * q)

    def _seed_attitude(self, sr: float, cr: float, sp_: float, cp: float, p: float,
                       q: float, r: float, d_roll: float, d_pitch: float,
                       d_yaw: float) -> None:
        """Set the attitude channels' pending accelerations from the seeded torques:
        the Euler accelerations that give them on this state (inverse of
        :meth:`_torques`)."""
        assert self._seed is not None, "called only with a seed pending"
        _, u2, u3, u4 = self._seed
        ixx, iyy, izz = self._inertia
        wp = (u2 - (izz - iyy) * q * r) / ixx - (-cp * d_pitch * d_yaw)
        wq = (u3 - (ixx - izz) * p * r) / iyy - (
            -sr * d_roll * d_pitch + cr * cp * d_roll * d_yaw - sr * sp_ * d_pitch * d_yaw)
        wr = (u4 - (iyy - ixx) * p * q) / izz - (
            -cr * d_roll * d_pitch - sr * cp * d_roll * d_yaw - cr * sp_ * d_pitch * d_yaw)
        # W = [[1, 0, -sp], [0, cr, sr cp], [0, -sr, cr cp]]: solve W a = w
        a_yaw = (sr * wq + cr * wr) / cp
        a_pitch = cr * wq - sr * wr
        self.roll.pending = wp + sp_ * a_yaw
        self.pitch.pending = a_pitch
        self.yaw.pending = a_yaw
