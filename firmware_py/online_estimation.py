"""Online estimation in flight: the hover thrust, and the thrust-to-mass ratio.

Two estimators run on what the flight controller sees every cycle (the IMU sample, the
attitude and altitude estimates, and the motor commands it sent), in the air only:

:class:`HoverThrustEstimator`
    The collective thrust that holds the vehicle up, as a fraction of full thrust (PX4's
    hover thrust estimator ``mc_hover_thrust_estimator``, ArduCopter's ``MOT_THST_HOVER``
    learning). One state ``h`` in a Kalman filter on the vertical acceleration: with
    ``T`` the vertical part of the normalized collective thrust (the motors' relative
    thrusts under the configured thrust curve, summed over the rotors and lagged by the
    motor time constant, divided by their number, times ``cos roll cos pitch``), the
    measured upward acceleration is ``a = g T / h - g``. ``h`` is modelled as a random
    walk whose rate has the 1-sigma ``HTE_HT_NOISE`` [1/s]: over a cycle of ``dt`` its
    variance grows by ``(HTE_HT_NOISE dt)^2``. A measurement whose innovation lies
    beyond ``HTE_ACC_GATE`` standard deviations is not fused; when the innovations stay
    on one side (their signed test ratio, low-passed over 1 s, beyond 0.2: the hover
    thrust changed, e.g. a battery sagged) the variance is raised until the filter
    takes them again. The measurement noise is learnt from the residuals (low-passed
    over 2 s). Above ``HTE_VZ_THR`` of vertical or ``HTE_VXY_THR`` of horizontal speed
    the measurement noise's standard deviation grows in proportion to one plus the
    excess [m/s] (drag and the rotors' inflow bias the measurement: the filter has no
    drag term), and beyond twice either threshold no sample is fused.
:class:`ThrustMassRls`
    A recursive least-squares estimate, with exponential forgetting over
    ``EST_RLS_MEMORY`` seconds, of ``theta = T_max / m``: the rotors' thrust at full
    command over the mass [N/kg], from the body-z specific force of the accelerometer,
    ``-f_z = theta * sum_i r(c_i)``, with ``r`` the configured thrust curve and ``c_i``
    the motor commands (the sum lagged by the motor time constant). A log or a flight
    fixes only that ratio; one of the two is held at the configured value
    (``EST_RLS_HOLD``): 0 the thrust (the mass is estimated,
    :attr:`OnlineEstimator.mass_kg`), 1 the mass (the thrust at full command per rotor
    is estimated, :attr:`OnlineEstimator.max_thrust_per_rotor_n`). A battery that sags
    lowers the true thrust at full command: with the thrust held, it reads as mass.

"In the air" is armed, flying (the commander's FLYING or LANDING state) and at least
1 m above the ground reference (no ground contact, little ground effect, as PX4 gates
its estimator). Non-finite inputs are ignored. The estimators start at every arming:
the hover thrust from ``MOT_THST_HOVER`` with the 1-sigma ``HTE_HT_ERR_INIT``, the
ratio from the configured vehicle.

``MOT_HOVER_LEARN`` (ArduCopter's codes; default 0 here, 2 in ArduCopter: the
estimators cost some microseconds per cycle, and a flight controller that does not ask
for them runs exactly as before): 0 nothing is learnt; 1 both estimators run
(telemetry shows them; NAMED_VALUE_FLOAT ``HOVER_THR``, ``MASS_EST``, ``THR_EST``);
2 as 1, and at disarm a valid hover-thrust estimate is stored as ``MOT_THST_HOVER``
(clamped to ArduCopter's range [0.125, 0.6875]; a parameter file saved then holds it,
and the next flight starts from it). ``MPC_USE_HTE`` (PX4's name; default 0 here, so
that a vehicle flies as configured until asked): the PID altitude loop takes its hover
feed-forward and its mass from the hover thrust, ``m = h N T_max / g``: the estimate
while it is valid (its variance below 1e-3 for 2 s in the air, as PX4's), else
``MOT_THST_HOVER``. The switch is bumpless (see
:meth:`firmware_py.control.AltitudeController.set_hover_thrust_n`).

Pure core: no I/O, no clock; Python floats in the cycle.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from enum import IntEnum

from quadbase.units import param as _param

from .config import VehicleConfig
from .mixer import command_for_relative_thrust

__all__ = [
    "HOVER_THRUST_SAVE_RANGE",
    "HoverLearn",
    "HoverThrustEstimator",
    "OnlineEstimationParams",
    "OnlineEstimator",
    "RlsHold",
    "ThrustMassRls",
]

_isfinite = math.isfinite

HOVER_THRUST_SAVE_RANGE = (0.125, 0.6875)
"""ArduCopter's range of ``MOT_THST_HOVER`` (AP_MotorsMulticopter's limits)."""
_HOVER_RANGE = _H_MIN, _H_MAX = (0.1, 0.9)
"""Range of the estimate itself (PX4's limits): a vehicle heavier than ArduCopter's
range allows (hover thrust above 0.6875) is still estimated right."""
_VALID_VAR = 1e-3
"""Hover-thrust variance below which the estimate counts as valid (PX4's)."""
_VALID_HOLD_S = 2.0
"""How long the variance must stay below :data:`_VALID_VAR` in the air [s] (PX4's)."""
_MIN_HEIGHT_M = 1.0
"""Height above the ground reference from which samples are taken [m] (PX4's)."""
_LPF_S = 1.0
"""Low-pass time constant of the residual and of the signed test ratio [s]."""
_NOISE_LEARN_S = 2.0
"""Low-pass time constant of the learnt measurement-noise variance [s]."""
_ACC_VAR_RANGE = _ACC_VAR_MIN, _ACC_VAR_MAX = (1e-4, 400.0)
"""Bounds of the learnt measurement-noise variance [(m/s^2)^2]."""
_OFFSET_RATIO = 0.2
"""|low-passed signed test ratio| beyond which the hover thrust is taken to have moved."""
_BUMP_1_S = 1000.0
"""While it has moved, the variance grows by this many times ``HTE_HT_NOISE^2 dt``
per cycle [1/s] (the gate opens again within about a second)."""


class HoverLearn(IntEnum):
    """``MOT_HOVER_LEARN`` (ArduCopter's codes)."""

    OFF = 0
    LEARN = 1
    LEARN_AND_SAVE = 2


class RlsHold(IntEnum):
    """``EST_RLS_HOLD``: which of thrust and mass the ratio estimate holds known."""

    THRUST = 0
    """The thrust at full command is the configured one: the mass is estimated."""
    MASS = 1
    """The mass is the configured one: the thrust at full command is estimated."""


@dataclass(frozen=True)
class OnlineEstimationParams:
    """Online estimation (see the module docstring for the names and their meaning).

    Parameters
    ----------
    hover_learn : HoverLearn
        ``MOT_HOVER_LEARN``: 0 off (default), 1 learn, 2 learn and store at disarm.
    hover_thrust_norm : float
        ``MOT_THST_HOVER``: the hover thrust the estimate starts from at arming, as a
        fraction of full thrust, in ArduCopter's range [0.125, 0.6875]. The flight
        controller sets it to its vehicle's ``m g / (N T_max)`` unless given.
    use_hover_estimate : bool
        ``MPC_USE_HTE``: the PID altitude loop's hover feed-forward and mass come from
        the hover thrust (the estimate while valid, else ``MOT_THST_HOVER``).
    ht_noise_1_s : float
        ``HTE_HT_NOISE``: 1-sigma rate of change of the hover thrust [1/s].
    acc_gate : float
        ``HTE_ACC_GATE``: innovation gate [standard deviations].
    ht_err_init : float
        ``HTE_HT_ERR_INIT``: 1-sigma uncertainty of the hover thrust at arming [-].
    vxy_thr_m_s, vz_thr_m_s : float
        ``HTE_VXY_THR``, ``HTE_VZ_THR``: horizontal and vertical speeds above which the
        measurement noise grows [m/s]; beyond twice either, samples are not fused.
    rls_hold : RlsHold
        ``EST_RLS_HOLD``: 0 the thrust is held (mass estimated), 1 the mass is held
        (thrust at full command estimated).
    rls_memory_s : float
        ``EST_RLS_MEMORY``: forgetting time of the least-squares estimate [s].
    """

    hover_learn: HoverLearn = _param(HoverLearn.OFF, "-",
                                     "hover thrust learning: 0 off, 1 learn, 2 learn and save")
    hover_thrust_norm: float = _param(0.5, "0..1", "hover thrust (learnt; start of the estimate)",
                                      lo=HOVER_THRUST_SAVE_RANGE[0], hi=HOVER_THRUST_SAVE_RANGE[1])
    use_hover_estimate: bool = _param(False, "-",
                                      "altitude loop's hover feed-forward from the estimate")
    ht_noise_1_s: float = _param(0.0036, "1/s", "hover thrust process noise (rate, 1-sigma)",
                                 lo=1e-4, hi=1.0)
    acc_gate: float = _param(3.0, "SD", "innovation gate of the acceleration", lo=1.0, hi=10.0)
    ht_err_init: float = _param(0.1, "-", "1-sigma hover thrust uncertainty at arming",
                                lo=0.0, hi=1.0)
    vxy_thr_m_s: float = _param(10.0, "m/s", "horizontal speed above which the noise grows",
                                lo=1.0, hi=20.0)
    vz_thr_m_s: float = _param(2.0, "m/s", "vertical speed above which the noise grows",
                               lo=1.0, hi=10.0)
    rls_hold: RlsHold = _param(RlsHold.THRUST, "-",
                               "ratio estimate holds: 0 thrust (mass estimated), 1 mass")
    rls_memory_s: float = _param(2.0, "s", "forgetting time of the thrust/mass estimate",
                                 lo=0.5, hi=600.0)

    def __post_init__(self) -> None:
        for name, cls in (("hover_learn", HoverLearn), ("rls_hold", RlsHold)):
            value = getattr(self, name)
            if isinstance(value, bool) or value not in set(cls):
                raise ValueError(f"{name}: must be one of {[int(m) for m in cls]}, got {value!r}")
            object.__setattr__(self, name, cls(value))
        if not isinstance(self.use_hover_estimate, bool):
            raise ValueError(f"use_hover_estimate: must be a bool, got "
                             f"{self.use_hover_estimate!r}")
        for f in dataclasses.fields(self):
            if "min" not in f.metadata:
                continue
            v = getattr(self, f.name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not (
                    f.metadata["min"] <= v <= f.metadata["max"]):  # NaN fails too
                raise ValueError(f"{f.name}: must be a number in [{f.metadata['min']:g}, "
                                 f"{f.metadata['max']:g}], got {v!r}")
            object.__setattr__(self, f.name, float(v))


def _clamp(v: float, lo: float, hi: float) -> float:
    return lo if v < lo else (hi if v > hi else v)


class HoverThrustEstimator:
    """The hover thrust [fraction of full thrust] from the vertical acceleration.

    Parameters
    ----------
    params : OnlineEstimationParams
    gravity_m_s2 : float
        Gravity [m/s^2].
    """

    def __init__(self, params: OnlineEstimationParams, gravity_m_s2: float) -> None:
        self.params = params
        self.g = float(gravity_m_s2)
        self.reset()

    def reset(self, hover_thrust: float | None = None) -> None:
        """Start again from ``hover_thrust`` (default ``MOT_THST_HOVER``) with the
        variance ``HTE_HT_ERR_INIT^2``."""
        p = self.params
        h = p.hover_thrust_norm if hover_thrust is None else hover_thrust
        self.hover_thrust = _clamp(float(h), *_HOVER_RANGE)
        """The estimate [-]."""
        self.variance = max(p.ht_err_init * p.ht_err_init, 1e-10)
        """Its variance [-^2]."""
        self.accel_var = 1.0
        """The learnt measurement-noise variance [(m/s^2)^2]."""
        self.test_ratio = 0.0
        """Innovation^2 / (gate^2 innovation variance) of the last sample."""
        self.fused = 0
        """Samples fused since the reset."""
        self._residual_lpf = 0.0
        self._ratio_lpf = 0.0

    def update(self, accel_up_m_s2: float, thrust_up: float, dt_s: float,
               noise_scale: float = 1.0) -> bool:
        """Fuse one sample; return whether it was fused (False: gated or invalid).

        Parameters
        ----------
        accel_up_m_s2 : float
            Measured upward acceleration [m/s^2] (0 in a hover).
        thrust_up : float
            Vertical part of the collective thrust over full thrust [-], > 0.
        dt_s : float
            Time since the last sample [s], > 0.
        noise_scale : float
            Factor on the measurement-noise variance (>= 1 at speed).
        """
        if not (_isfinite(accel_up_m_s2) and _isfinite(thrust_up) and _isfinite(dt_s)
                and 0.0 < dt_s < 1.0 and thrust_up > 0.0 and noise_scale >= 1.0):
            return False
        p, g, h = self.params, self.g, self.hover_thrust
        q = p.ht_noise_1_s * dt_s
        var = self.variance + q * q
        jac = -g * thrust_up / (h * h)
        innov_var = jac * var * jac + self.accel_var * noise_scale
        innov = accel_up_m_s2 - (g * thrust_up / h - g)
        gate = p.acc_gate
        ratio = innov * innov / (gate * gate * innov_var)
        residual = innov
        fused = ratio < 1.0
        if fused:
            gain = var * jac / innov_var
            h += gain * innov
            h = _H_MIN if h < _H_MIN else (_H_MAX if h > _H_MAX else h)
            var *= 1.0 - gain * jac
            var = 1e-10 if var < 1e-10 else (1.0 if var > 1.0 else var)
            self.hover_thrust = h
            residual = accel_up_m_s2 - (g * thrust_up / h - g)
            self.fused += 1
        elif self._ratio_lpf > _OFFSET_RATIO or self._ratio_lpf < -_OFFSET_RATIO:
            var = min(var + _BUMP_1_S * p.ht_noise_1_s * p.ht_noise_1_s * dt_s, 1.0)
        self.variance = var
        self.test_ratio = ratio
        a = dt_s / (_LPF_S + dt_s)
        self._residual_lpf += a * (residual - self._residual_lpf)
        signed = (ratio if ratio < 1.0 else 1.0) if innov >= 0.0 else (
            -ratio if ratio < 1.0 else -1.0)
        self._ratio_lpf += a * (signed - self._ratio_lpf)
        a = dt_s / (_NOISE_LEARN_S + dt_s)
        unbiased = residual - self._residual_lpf
        learnt = self.accel_var + a * (unbiased * unbiased + jac * var * jac - self.accel_var)
        self.accel_var = (_ACC_VAR_MIN if learnt < _ACC_VAR_MIN else
                          (_ACC_VAR_MAX if learnt > _ACC_VAR_MAX else learnt))
        return fused


class ThrustMassRls:
    """Recursive least squares with forgetting of ``theta = T_max / m`` [N/kg].

    Parameters
    ----------
    theta0 : float
        Start value [N/kg] (the configured thrust at full command over the mass).
    memory_s : float
        Forgetting time [s]: a sample's weight falls by 1/e over it.
    """

    _P0 = 1.0
    """Start covariance (over the noise variance) [(N/kg)^2 per (m/s^2)^2]: large
    against 1/phi^2 (phi ~ N h), so the first samples set the estimate."""

    def __init__(self, theta0: float, memory_s: float) -> None:
        self.theta0 = float(theta0)
        self.memory_s = float(memory_s)
        self._lambda_dt = (-1.0, 1.0)
        self.reset()

    def set_memory(self, memory_s: float) -> None:
        """A new forgetting time [s], from the next sample on (the estimate is kept)."""
        self.memory_s = float(memory_s)
        self._lambda_dt = (-1.0, 1.0)

    def reset(self) -> None:
        self.theta = self.theta0
        """The estimate [N/kg]."""
        self.covariance = self._P0
        self.time_s = 0.0
        """Time with samples fused since the reset [s]."""

    def update(self, specific_force_up_m_s2: float, thrust_sum: float, dt_s: float) -> bool:
        """Fuse ``-f_z = theta * thrust_sum``; return whether it was taken.

        Parameters
        ----------
        specific_force_up_m_s2 : float
            Minus the body-z specific force [m/s^2] (about g in a hover).
        thrust_sum : float
            Sum of the rotors' relative thrusts [-], > 0.
        dt_s : float
            Time since the last sample [s], > 0.
        """
        y, phi = specific_force_up_m_s2, thrust_sum
        if not (_isfinite(y) and _isfinite(phi) and _isfinite(dt_s) and 0.0 < dt_s < 1.0
                and phi > 0.0):
            return False
        cached_dt, lam = self._lambda_dt
        if cached_dt != dt_s:
            lam = math.exp(-dt_s / self.memory_s)
            self._lambda_dt = (dt_s, lam)
        p = self.covariance
        k = p * phi / (lam + phi * phi * p)
        self.theta += k * (y - phi * self.theta)
        self.covariance = (p - k * phi * p) / lam
        self.time_s += dt_s
        return True


class OnlineEstimator:
    """Both estimators for one vehicle, fed once per control cycle.

    Parameters
    ----------
    vehicle : VehicleConfig
        The configured vehicle (thrust curve, motor lag, mass, thrust, gravity).
    params : OnlineEstimationParams, optional
        Default: the defaults with ``MOT_THST_HOVER`` set to the vehicle's hover thrust.
    """

    def __init__(self, vehicle: VehicleConfig,
                 params: OnlineEstimationParams | None = None) -> None:
        self.vehicle = vehicle
        n = len(vehicle.rotors)
        self._n = n
        self._inv_n = 1.0 / n
        self._tmax = vehicle.max_thrust_per_rotor_n
        self._f = vehicle.thrust_model_factor
        self._tau_s = vehicle.motor_time_constant_s
        self._lag_gain = (-1.0, 1.0)  # (dt [s], its first-order lag gain)
        self.configured_hover_thrust = vehicle.hover_thrust_n / (n * self._tmax)
        """The configured vehicle's hover thrust ``m g / (N T_max)`` [-]."""
        if params is None:
            params = OnlineEstimationParams(hover_thrust_norm=_clamp(
                self.configured_hover_thrust, *HOVER_THRUST_SAVE_RANGE))
        self._params = params
        self.hover = HoverThrustEstimator(params, vehicle.gravity_m_s2)
        self.rls = ThrustMassRls(self._tmax / vehicle.mass_kg, params.rls_memory_s)
        self._armed = False
        self.reset()

    @property
    def params(self) -> OnlineEstimationParams:
        return self._params

    @params.setter
    def params(self, params: OnlineEstimationParams) -> None:
        """New parameters (the estimates are kept; a new ``EST_RLS_MEMORY`` applies
        from the next sample)."""
        if not isinstance(params, OnlineEstimationParams):
            raise ValueError(f"params: expected OnlineEstimationParams, got "
                             f"{type(params).__name__}")
        self._params = params
        self.hover.params = params
        self.rls.set_memory(params.rls_memory_s)

    def reset(self) -> None:
        """Start again (at arming): hover thrust from ``MOT_THST_HOVER``."""
        self.hover.reset()
        self.rls.reset()
        self._lagged = 0.0
        self._valid_since_s: float | None = None
        self._air_s = 0.0
        self.hover_valid = False
        """The hover-thrust estimate is valid (see the module docstring)."""
        self.in_air = False
        """The last cycle's samples were taken (armed, flying, 1 m up)."""
        self.learning = False
        """The estimators ran in this flight (telemetry has values to show)."""

    # Results ---------------------------------------------------------------------
    @property
    def hover_thrust(self) -> float:
        """Hover thrust estimate [fraction of full thrust]."""
        return self.hover.hover_thrust

    @property
    def hover_command(self) -> float:
        """The motor command of the hover thrust under the configured thrust curve."""
        return command_for_relative_thrust(self.hover.hover_thrust, self._f)

    @property
    def mass_kg(self) -> float:
        """Mass [kg]: estimated (``EST_RLS_HOLD`` 0) or the configured one."""
        if self._params.rls_hold is RlsHold.MASS:
            return self.vehicle.mass_kg
        theta = self.rls.theta
        return self._tmax / theta if theta > 0.0 else math.nan  # nan: nothing to show

    @property
    def max_thrust_per_rotor_n(self) -> float:
        """Thrust of one rotor at full command [N]: estimated (``EST_RLS_HOLD`` 1) or
        the configured one."""
        if self._params.rls_hold is RlsHold.MASS:
            return self.rls.theta * self.vehicle.mass_kg
        return self._tmax

    def feedforward_hover_thrust(self) -> float:
        """The hover thrust the altitude loop takes under ``MPC_USE_HTE`` [-]."""
        if self.hover_valid:
            return self.hover.hover_thrust
        return self._params.hover_thrust_norm

    # The cycle -------------------------------------------------------------------
    def update(self, armed: bool, flying: bool, height_m: float, climb_rate_m_s: float,
               speed_xy_m_s: float, accel_frd_m_s2, roll_rad: float, pitch_rad: float,
               commands, dt_s: float) -> None:
        """One control cycle.

        Parameters
        ----------
        armed, flying : bool
            Armed; the commander says FLYING or LANDING.
        height_m : float
            Height above the ground reference [m].
        climb_rate_m_s, speed_xy_m_s : float
            Vertical (up) and horizontal speed [m/s].
        accel_frd_m_s2 : tuple of 3 float or None
            This cycle's accelerometer sample, body FRD [m/s^2] (None: no IMU sample).
        roll_rad, pitch_rad : float
            Attitude estimate [rad].
        commands : sequence of float
            The motor commands of the last cycle [0, 1], in output order.
        dt_s : float
            Time since the last cycle [s].
        """
        if armed != self._armed:
            self._on_arming(armed)
        if not armed or self._params.hover_learn is HoverLearn.OFF:
            return
        phi = self._lag(commands, dt_s)
        self.in_air = in_air = flying and height_m > _MIN_HEIGHT_M
        if not in_air or accel_frd_m_s2 is None:
            return
        p = self._params
        vz_thr, vxy_thr = p.vz_thr_m_s, p.vxy_thr_m_s
        excess_z = (climb_rate_m_s if climb_rate_m_s >= 0.0 else -climb_rate_m_s) - vz_thr
        excess_xy = speed_xy_m_s - vxy_thr
        if not (excess_z <= vz_thr and excess_xy <= vxy_thr and _isfinite(roll_rad)
                and _isfinite(pitch_rad)):
            return  # beyond twice a threshold, or NaN (a NaN fails every comparison)
        scale = 1.0 + (excess_z if excess_z > excess_xy else excess_xy)
        if scale < 1.0:
            scale = 1.0
        fx, fy, fz = accel_frd_m_s2
        cr, sr = math.cos(roll_rad), math.sin(roll_rad)
        cp, sp = math.cos(pitch_rad), math.sin(pitch_rad)
        tilt = cr * cp
        hover = self.hover
        accel_up = -(-sp * fx + sr * cp * fy + tilt * fz) - hover.g
        hover.update(accel_up, phi * self._inv_n * tilt, dt_s, scale * scale)
        self.rls.update(-fz, phi, dt_s)
        self.learning = True
        self._judge_validity(dt_s)

    def _lag(self, commands, dt_s: float) -> float:
        """The sum of the rotors' relative thrusts under the configured thrust curve,
        through a first-order lag of the motor time constant (the thrust the commands
        of the last cycles give now)."""
        cached_dt, a = self._lag_gain
        if dt_s != cached_dt:
            a = 1.0 if self._tau_s <= 0.0 else dt_s / (self._tau_s + dt_s)
            if not (_isfinite(a) and 0.0 < a <= 1.0):
                a = 1.0
            self._lag_gain = (dt_s, a)
        f = self._f
        lin = 1.0 - f
        total = 0.0
        for c in commands:
            total += (f * c + lin) * c
        lagged = self._lagged
        if total == total:  # a NaN command leaves the model as it was
            lagged += a * (total - lagged)
            self._lagged = lagged
        return lagged

    def _judge_validity(self, dt_s: float) -> None:
        self._air_s += dt_s
        if self.hover.variance >= _VALID_VAR:
            self._valid_since_s = None
            return
        if self._valid_since_s is None:
            self._valid_since_s = self._air_s
        if self._air_s - self._valid_since_s >= _VALID_HOLD_S:
            self.hover_valid = True

    def _on_arming(self, armed: bool) -> None:
        """Arming starts the estimators again; disarming stores a valid hover thrust
        as ``MOT_THST_HOVER`` under ``MOT_HOVER_LEARN`` 2."""
        self._armed = armed
        if armed:
            self.reset()
            return
        p = self._params
        if p.hover_learn is HoverLearn.LEARN_AND_SAVE and self.hover_valid:
            self.params = dataclasses.replace(p, hover_thrust_norm=_clamp(
                self.hover.hover_thrust, *HOVER_THRUST_SAVE_RANGE))
        self.hover_valid = False
        self.in_air = False
