"""Flight on three rotors of a quad: the relaxed hover of a spinning vehicle.

When one rotor of a quadrotor is lost, no set of the other three thrusts gives zero
torque with the weight carried: the rotor diagonally opposite the dead one cannot be
used without a roll/pitch torque, and without it the two others leave a net yaw
torque. Mueller and D'Andrea (ICRA 2014, "Stability and control of a quadrocopter
despite the complete loss of one, two, or three propellers") show the way out: let the
vehicle spin about a body-fixed axis ``n`` that points up; the gyroscopic torque
``omega x I omega`` of the spin then balances the rotors' roll/pitch torque, and the
thrust, tilted from ``n`` by a constant angle, carries the weight on average (the
vehicle circles a few millimetres).

Our plant has no aerodynamic yaw damping, so the spin only stays constant with zero net
rotor yaw torque: with rotor ``i`` dead on a quad-X, its diagonal partner (same
turning direction) must carry half the total thrust, the two others the other half.
That sets what each airframe can do (:func:`capability`): with a thrust-to-weight
ratio of 4 (``quad250``) the partner runs at ~55 % and the vehicle hovers; at 2
(``report``, ``iris``) the partner at full thrust carries at most about the weight, so
the vehicle descends, slowed by its drag, while the spin may grow.

The law (:class:`MotorOutLaw`):

* the equilibrium (spin rate ``spin_rate``, the axis ``n`` in the body, the three
  thrusts) is solved numerically from the flight controller's
  :class:`~firmware_py.config.VehicleConfig` once, when the dead rotor is named;
* the reduced attitude (the direction of gravity in the body, ``d``) is propagated
  from the gyro alone (an accelerometer only sees the thrust axis while spinning, so
  the complementary filter's correction is wrong here), started from the estimate's
  roll and pitch when the law takes over;
* a nonlinear dynamic inversion controls ``d`` and the body rates about x and y: the
  demanded angular acceleration ``k_rate (omega_sp - omega)`` with
  ``omega_sp = k_att (n_sp x d) + (omega . d) d`` (the spin about ``d`` is left free)
  becomes a torque through ``I alpha + omega x I omega``; the tilt of ``n_sp`` from the
  body z axis follows the spin rate so that the torque the partner rotor gives stays
  the equilibrium's (this makes the spin converge to ``spin_rate``: slower spin, less
  torque needed, more net yaw torque);
* an altitude loop (a triple pole at ``alt_bw``) gives the collective thrust, capped so
  that the net yaw torque cannot spin the vehicle beyond ``spin_max`` (the gyro range);
* the three thrusts come from the 3 x 3 allocation of (thrust, roll, pitch torque),
  roll and pitch first when a rotor saturates; the dead rotor gets command 0.

The flight: hold the altitude of the take-over for ``hold_time`` seconds, then descend
at ``land_rate``; at touchdown (the spin stops at once) the motors go to 0, and the
commander's landing detection disarms. The law says what it does in :attr:`events`.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, fields

import numpy as np

from firmware_py.commander_types import Severity
from firmware_py.config import VehicleConfig
from firmware_py.laws import LawDesignError
from firmware_py.mixer import (
    NO_SATURATION,
    MixerOutput,
    SaturationFlags,
    command_for_relative_thrust,
    effectiveness_matrix,
)
from quadbase.units import param

__all__ = ["Capability", "MotorOutLaw", "MotorOutParams", "RotorLossWatch", "capability"]

_TORQUE_WEIGHT = 10.0
"""Allocation under saturation: a roll/pitch torque error weighs this many times the
same error as a thrust at the arm's length (attitude before thrust)."""
_THRUST_LIMITED = SaturationFlags(thrust_upper=True)
_TORQUE_LIMITED = SaturationFlags(roll_upper=True, roll_lower=True, pitch_upper=True,
                                  pitch_lower=True, thrust_upper=True)


@dataclass(frozen=True)
class MotorOutParams:
    """Motor-out flight (``MOUT_*``): when it engages and how it flies."""

    enabled: bool = param(True, "1", "fly on the other rotors when one is named dead",
                          lo=0, hi=1)
    hold_time_s: float = param(10.0, "s", "altitude hold after the take-over, then land",
                               lo=0.0, hi=120.0)
    land_rate_m_s: float = param(0.7, "m/s", "descent rate of the landing", lo=0.2, hi=3.0)
    weak_rate_m_s: float = param(1.5, "m/s", "descent rate, from the take-over on, of a "
                                 "vehicle whose three rotors cannot carry it", lo=0.2, hi=3.0)
    spin_rate_rad_s: float = param(22.0, "rad/s", "spin rate of the equilibrium",
                                   lo=8.0, hi=30.0)
    weak_spin_rad_s: float = param(18.0, "rad/s", "spin rate of the equilibrium of a "
                                   "vehicle whose three rotors cannot carry it (a lower "
                                   "one leaves more spin-up for the descent)", lo=8.0, hi=30.0)
    spin_max_rad_s: float = param(31.0, "rad/s", "spin rate the thrust cap keeps below "
                                  "(the gyro range is 34.9 rad/s)", lo=10.0, hi=33.0)
    spin_gain_1_s: float = param(2.0, "1/s", "yaw acceleration allowed per rad/s below "
                                 "spin_max (thrust cap)", lo=0.1, hi=20.0)
    att_gain_1_s: float = param(5.0, "1/s", "reduced-attitude gain", lo=0.5, hi=30.0)
    rate_gain_1_s: float = param(14.0, "1/s", "body-rate gain (x, y)", lo=1.0, hi=80.0)
    alt_bw_rad_s: float = param(1.6, "rad/s", "altitude loop: triple pole", lo=0.2, hi=6.0)
    headroom: float = param(0.92, "1", "largest fraction of a rotor's full thrust the "
                            "equilibrium may use", lo=0.5, hi=1.0)
    max_tilt_rad: float = param(0.6, "rad", "largest tilt of the thrust axis set-point",
                                lo=0.1, hi=1.0)
    loss_ratio: float = param(0.65, "1", "rotor-loss watch: fraction of a rotor's "
                              "torque missing that counts as lost", lo=0.3, hi=1.0)
    loss_time_s: float = param(0.012, "s", "rotor-loss watch: time the loss must last",
                               lo=0.0, hi=1.0)
    loss_min_n: float = param(0.3, "N", "rotor-loss watch: a rotor commanded below this "
                              "thrust is not watched", lo=0.0, hi=100.0)

    def __post_init__(self) -> None:
        for f in fields(self):
            v = getattr(self, f.name)
            if not isinstance(v, (int, float)) or not math.isfinite(v):
                raise ValueError(f"{f.name}: must be a finite number, got {v!r}")
            lo, hi = f.metadata["min"], f.metadata["max"]
            if not lo <= v <= hi:
                raise ValueError(f"{f.name}: {v!r} {f.metadata['unit']} outside "
                                 f"[{lo:g}, {hi:g}]")
        if self.spin_max_rad_s < max(self.spin_rate_rad_s, self.weak_spin_rad_s):
            raise ValueError("spin_max_rad_s: must be >= spin_rate_rad_s and weak_spin_rad_s")


@dataclass(frozen=True)
class Capability:
    """What three rotors can do at zero net yaw torque (one equilibrium of the spin).

    Attributes
    ----------
    failed_motor : int
        The dead rotor (0-based ESC output).
    spin_rate_rad_s : float
        Signed body z rate of the equilibrium [rad/s, FRD].
    rates_frd_rad_s : tuple of 3 float
        The equilibrium's body rates [rad/s].
    thrusts_n : tuple of float
        Per-rotor thrust [N] (the dead rotor 0).
    tilt_rad : float
        Angle of the thrust axis from the vertical [rad].
    vertical_thrust_n : float
        Thrust along the vertical [N]: the weight if it hovers, less if it cannot.
    weight_n : float
        mass * gravity [N].
    hovers : bool
        The equilibrium carries the weight within the rotors' headroom.
    """

    failed_motor: int
    spin_rate_rad_s: float
    rates_frd_rad_s: tuple[float, float, float]
    thrusts_n: tuple[float, ...]
    tilt_rad: float
    vertical_thrust_n: float
    weight_n: float
    hovers: bool

    def descent_rate_m_s(self, drag_n_s_m: float) -> float:
        """Steady descent rate [m/s] (0 if it hovers) with a linear drag [N s/m]."""
        return max(0.0, self.weight_n - self.vertical_thrust_n) / drag_n_s_m


def _inertia_cross(w, inertia) -> np.ndarray:
    """omega x (I omega) for a diagonal inertia [N m]."""
    iw = np.asarray(inertia) * w
    return np.cross(w, iw)


def capability(vehicle: VehicleConfig, failed_motor: int, spin_rate_rad_s: float = 22.0,
               headroom: float = 1.0) -> Capability:
    """The spinning equilibrium with ``failed_motor`` dead (see the module docstring).

    The body z rate is fixed at ``spin_rate_rad_s`` in the direction the remaining
    rotors' yaw torque turns the vehicle; the two other body rates and the three
    thrusts solve the torque balance ``tau(f) = omega x I omega`` and the weight
    ``sum(f) cos(tilt) = m g``, with the smallest sum of squared relative thrusts. If no
    thrusts within ``headroom`` of full carry the weight, the one with the largest
    vertical thrust.

    Raises
    ------
    LawDesignError
        Not a four-rotor vehicle, a motor index out of range, or no equilibrium.
    """
    from scipy.optimize import minimize  # here: only when a rotor is named dead

    n = len(vehicle.rotors)
    if n != 4 or not 0 <= failed_motor < n:
        raise LawDesignError(f"motor-out flight needs a quad and a motor 1-4, got motor "
                             f"{failed_motor + 1} of {n}")
    active = [i for i in range(n) if i != failed_motor]
    b = effectiveness_matrix(vehicle)[:, active]
    inertia = vehicle.inertia_diag_kg_m2
    fmax = vehicle.max_thrust_per_rotor_n * headroom
    weight = vehicle.hover_thrust_n
    r = -vehicle.rotors[failed_motor].spin * abs(spin_rate_rad_s)

    def rates(z):
        return np.array([z[0], z[1], r])

    def tilt_cos(z):
        w = rates(z)
        return abs(r) / float(np.linalg.norm(w))

    def torque_balance(z):
        return b[1:] @ z[2:] - _inertia_cross(rates(z), inertia)

    cons = [{"type": "eq", "fun": torque_balance}]
    bounds = [(-40.0, 40.0), (-40.0, 40.0)] + [(0.0, fmax)] * 3
    z0 = np.array([0.0, 0.0] + [weight / 3.0] * 3)
    # The largest vertical thrust first (a few iterations): where it is below the
    # weight the vehicle cannot hover, and the hover problem (infeasible) is not tried,
    # which would run SLSQP to its iteration cap (about a second).
    sol = minimize(lambda z: -float(np.sum(z[2:]) * tilt_cos(z)) / weight, z0,
                   method="SLSQP", bounds=bounds, constraints=cons,
                   options={"maxiter": 300, "ftol": 1e-12})
    if not sol.success or float(np.max(np.abs(torque_balance(sol.x)))) > 1e-6:
        raise LawDesignError(f"motor-out flight: no spinning equilibrium with motor "
                             f"{failed_motor + 1} out ({sol.message})")
    hovers = float(np.sum(sol.x[2:])) * tilt_cos(sol.x) >= weight
    if hovers:
        hover = minimize(lambda z: float(np.sum((z[2:] / fmax) ** 2)), z0, method="SLSQP",
                         bounds=bounds, constraints=cons + [
                             {"type": "eq",
                              "fun": lambda z: np.sum(z[2:]) * tilt_cos(z) - weight}],
                         options={"maxiter": 300, "ftol": 1e-12})
        hovers = bool(hover.success) and float(
            np.max(np.abs(torque_balance(hover.x)))) < 1e-6
        if hovers:
            sol = hover
    z = sol.x
    thrusts = [0.0] * n
    for j, i in enumerate(active):
        thrusts[i] = float(z[2 + j])
    c = tilt_cos(z)
    return Capability(failed_motor, r, (float(z[0]), float(z[1]), r), tuple(thrusts),
                      math.acos(min(1.0, c)), float(np.sum(z[2:])) * c, weight, hovers)


@functools.lru_cache(maxsize=32)
def design_for(vehicle: VehicleConfig, failed_motor: int,
               params: MotorOutParams) -> Capability:
    """The equilibrium the law flies about with ``failed_motor`` dead: at
    ``spin_rate_rad_s``, or at ``weak_spin_rad_s`` where three rotors cannot carry the
    vehicle. Kept per (vehicle, rotor, parameters): a real-time flight controller
    computes every rotor's before it flies (:meth:`FlightController.prepare_motor_out`),
    so naming a dead rotor costs no solver time (about 20 ms per rotor, and half a
    second for scipy's optimiser the first time).

    Raises
    ------
    LawDesignError
        As :func:`capability`.
    """
    cap = capability(vehicle, failed_motor, params.spin_rate_rad_s, params.headroom)
    if not cap.hovers:
        cap = capability(vehicle, failed_motor, params.weak_spin_rad_s, params.headroom)
    return cap


class MotorOutLaw:
    """The motor-out law for one vehicle and one dead rotor (see the module docstring).

    Parameters
    ----------
    vehicle : VehicleConfig
        The flight controller's vehicle (a quad).
    failed_motor : int
        The dead rotor, 0-based ESC output.
    params : MotorOutParams, optional

    Attributes
    ----------
    design : Capability
        The equilibrium the law flies about (``design.hovers``: it can hold altitude).
    output : MixerOutput or None
        The motor commands of the last :meth:`update` (the dead rotor at 0).
    events : list of (Severity, str)
        What the law did, for STATUSTEXTs (drained by the caller).
    touched_down : bool
        The vehicle is on the ground (the spin stopped); the motors are at 0.

    Raises
    ------
    LawDesignError
        No equilibrium for this vehicle (see :func:`capability`).
    """

    name = "motor_out"

    def __init__(self, vehicle: VehicleConfig, failed_motor: int,
                 params: MotorOutParams | None = None) -> None:
        p = self.params = params if params is not None else MotorOutParams()
        self.vehicle = vehicle
        self.failed_motor = failed_motor
        cap = self.design = design_for(vehicle, failed_motor, p)
        self._spin_design = abs(cap.spin_rate_rad_s)
        self._active = [i for i in range(4) if i != failed_motor]
        b = effectiveness_matrix(vehicle)
        self._b = b
        try:
            inv = np.linalg.inv(b[:3, self._active])  # (T, roll, pitch) -> active thrusts
        except np.linalg.LinAlgError as exc:
            raise LawDesignError("motor-out flight: the three rotors are in line") from exc
        self._alloc = tuple(tuple(float(v) for v in row) for row in inv)
        self._b3 = tuple(tuple(float(v) for v in row) for row in b[:3, self._active])
        arm = float(np.mean([math.hypot(*vehicle.rotors[i].position_frd_m[:2])
                             for i in self._active]))
        self._fit_weights = (1.0, _TORQUE_WEIGHT / arm ** 2, _TORQUE_WEIGHT / arm ** 2)
        yaw = b[3, self._active] @ inv  # yaw torque per (T, roll, pitch)
        self._spin_sign = 1.0 if cap.spin_rate_rad_s > 0.0 else -1.0
        self._yaw_row = tuple(float(v) * self._spin_sign for v in yaw)
        if self._yaw_row[0] <= 0.0:
            raise LawDesignError("motor-out flight: the thrust does not turn the spin up")
        assert vehicle.inertia_diag_kg_m2 is not None  # filled in by VehicleConfig
        ixx, iyy, izz = vehicle.inertia_diag_kg_m2
        self._inertia = (ixx, iyy, izz)
        self._d_inertia = izz - 0.5 * (ixx + iyy)
        if self._d_inertia <= 0.0:
            raise LawDesignError("motor-out flight: needs Izz > Ixx, Iyy (a flat vehicle)")
        wx, wy, wz = cap.rates_frd_rad_s
        norm = math.sqrt(wx * wx + wy * wy + wz * wz)
        dx, dy = wx * self._spin_sign / norm, wy * self._spin_sign / norm
        h = math.hypot(dx, dy)
        self._axis_xy = (dx / h, dy / h) if h > 1e-9 else (1.0, 0.0)
        self._tilt_eq = cap.tilt_rad
        # torque magnitude the equilibrium spin needs: dI lambda^2 sin(t) cos(t)
        self._torque_eq = self._d_inertia * norm * norm * math.sin(cap.tilt_rad) * math.cos(
            cap.tilt_rad)
        self._fmax = vehicle.max_thrust_per_rotor_n
        w = p.alt_bw_rad_s
        self._alt_gains = (3.0 * w * w, 3.0 * w, w * w * w)
        self.events: list[tuple[Severity, str]] = []
        self.output: MixerOutput | None = None
        self.ground_altitude_m: float | None = None
        """The ground's altitude in the estimate's frame [m] (set by the flight
        controller): a vehicle that cannot hover spends its spin-up by touchdown."""
        self.reset()

    def reset(self) -> None:
        """Forget the flight: the next :meth:`update` takes over afresh."""
        self._d: list[float] | None = None
        self._t_s = 0.0
        self._h_ref = 0.0
        self._int = 0.0
        self._landing = False
        self._rate_m_s = self.params.land_rate_m_s
        self._spun_up = False
        self.touched_down = False

    # -- the cycle ---------------------------------------------------------------------
    def update(self, sp, euler_rad, rates_frd_rad_s, altitude_m: float,
               climb_rate_m_s: float, dt_s: float,
               limits=None) -> tuple[float, float, float, float]:
        """One cycle: the motor commands in :attr:`output`; returns what they give as
        (U1 [N], U2, U3, U4 [N m]). ``sp`` is not used: the law flies its own hold and
        landing."""
        if self._d is None:
            self._take_over(euler_rad, altitude_m)
        wx, wy, wz = (float(v) for v in rates_frd_rad_s)
        d = self._propagate(wx, wy, wz, dt_s)
        spin = wx * d[0] + wy * d[1] + wz * d[2]
        self._phase(abs(spin), dt_s)
        if self.touched_down:
            return self._emit_thrusts((0.0, 0.0, 0.0), NO_SATURATION)
        tx, ty = self._torque(d, (wx, wy, wz), abs(spin))
        thrust, capped = self._thrust(d, altitude_m, climb_rate_m_s, abs(spin), tx, ty, dt_s)
        f, flags = self._allocate(thrust, tx, ty)
        if capped and flags is NO_SATURATION:
            flags = _THRUST_LIMITED
        return self._emit_thrusts(f, flags)

    def _take_over(self, euler_rad, altitude_m: float) -> None:
        roll, pitch = float(euler_rad[0]), float(euler_rad[1])
        cp = math.cos(pitch)
        self._d = [-math.sin(pitch), math.sin(roll) * cp, math.cos(roll) * cp]
        self._h_ref = float(altitude_m)
        cap = self.design
        share = cap.vertical_thrust_n / cap.weight_n
        motor = self.failed_motor + 1
        if cap.hovers:
            self.events.append((Severity.CRITICAL, f"Motor {motor} out: spinning, holding "
                                f"altitude {self.params.hold_time_s:g} s"))
        else:
            self._landing = True
            self._rate_m_s = self.params.weak_rate_m_s
            self.events.append((Severity.CRITICAL, f"Motor {motor} out: spinning, "
                                f"{100 * share:.0f}% lift, descent {self._rate_m_s:g} m/s"))

    def _propagate(self, wx: float, wy: float, wz: float, dt_s: float) -> list[float]:
        """Gravity's direction in the body after ``dt_s`` of the rates (exact rotation
        by -omega dt, renormalised)."""
        d = self._d
        assert d is not None
        rate = math.sqrt(wx * wx + wy * wy + wz * wz)
        angle = rate * dt_s
        if angle > 1e-12:
            kx, ky, kz = wx / rate, wy / rate, wz / rate
            c, s = math.cos(angle), -math.sin(angle)
            dot = (kx * d[0] + ky * d[1] + kz * d[2]) * (1.0 - c)
            cx, cy, cz = ky * d[2] - kz * d[1], kz * d[0] - kx * d[2], kx * d[1] - ky * d[0]
            d = [d[0] * c + cx * s + kx * dot, d[1] * c + cy * s + ky * dot,
                 d[2] * c + cz * s + kz * dot]
            n = 1.0 / math.sqrt(d[0] * d[0] + d[1] * d[1] + d[2] * d[2])
            d = [d[0] * n, d[1] * n, d[2] * n]
            self._d = d
        return d

    def _phase(self, spin_rad_s: float, dt_s: float) -> None:
        """Hold, then land; touchdown when a spin that was up stops."""
        p = self.params
        self._t_s += dt_s
        if spin_rad_s > 0.5 * self._spin_design:
            self._spun_up = True
        if not self.touched_down and self._spun_up and spin_rad_s < 2.0:
            self.touched_down = True
            self.events.append((Severity.INFO, "Motor-out: touchdown, motors off"))
            return
        if self.touched_down:
            return
        if not self._landing and self._t_s >= p.hold_time_s:
            self._landing = True
            self.events.append((Severity.CRITICAL, f"Motor-out: landing at "
                                f"{p.land_rate_m_s:g} m/s"))
        if self._landing:
            self._h_ref -= self._rate_m_s * dt_s

    def _torque(self, d, w, spin_rad_s: float) -> tuple[float, float]:
        """Roll and pitch torque [N m]: dynamic inversion of the reduced attitude."""
        p = self.params
        s2 = 2.0 * self._torque_eq / (self._d_inertia * max(spin_rad_s, 1.0) ** 2)
        tilt = min(self._tilt_eq, p.max_tilt_rad, 0.5 * math.asin(min(1.0, s2)))
        st = math.sin(tilt)
        n = (st * self._axis_xy[0], st * self._axis_xy[1], math.cos(tilt))
        wx, wy, wz = w
        k = p.att_gain_1_s
        spin = wx * d[0] + wy * d[1] + wz * d[2]
        # omega_sp = k (n x d) + spin d
        ox = k * (n[1] * d[2] - n[2] * d[1]) + spin * d[0]
        oy = k * (n[2] * d[0] - n[0] * d[2]) + spin * d[1]
        kr = p.rate_gain_1_s
        ixx, iyy, izz = self._inertia
        ax, ay = kr * (ox - wx), kr * (oy - wy)
        return (ixx * ax + (izz - iyy) * wy * wz, iyy * ay + (ixx - izz) * wx * wz)

    def _thrust(self, d, altitude_m: float, climb_m_s: float, spin_rad_s: float,
                tx: float, ty: float, dt_s: float) -> tuple[float, bool]:
        """Collective thrust [N] for the altitude reference, capped so that the net yaw
        torque cannot spin the vehicle past ``spin_max``; True if capped."""
        p = self.params
        kp, kd, ki = self._alt_gains
        err = self._h_ref - altitude_m
        v_ref = -self._rate_m_s if self._landing else 0.0
        g = self.vehicle.gravity_m_s2
        acc = kp * err + kd * (v_ref - climb_m_s) + ki * self._int
        acc = min(max(acc, -0.6 * g), 0.8 * g)
        up = max(d[2], 0.5)
        thrust = self.vehicle.mass_kg * (g + acc) / up
        yt, yx, yy = self._yaw_row
        gain = p.spin_gain_1_s
        ground = self.ground_altitude_m
        if not self.design.hovers and ground is not None:  # the spin budget lasts to the ground
            gain = min(gain, self._rate_m_s / max(altitude_m - ground, 0.5))
        allowed = self._inertia[2] * max(
            p.spin_gain_1_s * (self._spin_design - spin_rad_s),  # up to the design spin
            gain * (p.spin_max_rad_s - spin_rad_s))
        cap = (allowed - yx * tx - yy * ty) / yt
        capped = thrust > cap
        if capped:
            thrust = cap
        if not capped or err < 0.0:
            self._int += err * dt_s
        return max(thrust, 0.0), capped

    def _allocate(self, thrust: float, tx: float, ty: float):
        """Active-rotor thrusts [N] for (thrust, roll, pitch torque) within [0, fmax]: the
        exact solution if it fits, else a weighted least-squares fit with the rotors that
        do not fit at their limit (the torque weighs ``_TORQUE_WEIGHT`` times a thrust at
        the arm's length: attitude first)."""
        a = self._alloc
        fmax = self._fmax
        f = [a[j][0] * thrust + a[j][1] * tx + a[j][2] * ty for j in range(3)]
        if all(0.0 <= v <= fmax for v in f):
            return tuple(f), NO_SATURATION
        fixed: dict[int, float] = {}
        for _ in range(3):
            for j, v in enumerate(f):
                if j not in fixed and not 0.0 <= v <= fmax:
                    fixed[j] = 0.0 if v < 0.0 else fmax
            f = self._fit((thrust, tx, ty), fixed)
            if all(-1e-9 <= v <= fmax + 1e-9 for v in f):
                break
        return tuple(min(max(v, 0.0), fmax) for v in f), _TORQUE_LIMITED

    def _fit(self, u, fixed: dict[int, float]) -> list[float]:
        """The thrusts with ``fixed`` rotors at their values and the others fitted to
        ``u`` = (T, roll, pitch) in weighted least squares."""
        b, w = self._b3, self._fit_weights
        free = [j for j in range(3) if j not in fixed]
        r = [u[k] - sum(b[k][j] * v for j, v in fixed.items()) for k in range(3)]
        f = [fixed.get(j, 0.0) for j in range(3)]
        if len(free) == 1:
            (i,) = free
            m = sum(w[k] * b[k][i] * b[k][i] for k in range(3))
            f[i] = sum(w[k] * b[k][i] * r[k] for k in range(3)) / m
        elif len(free) == 2:
            i, j = free
            mii = sum(w[k] * b[k][i] * b[k][i] for k in range(3))
            mij = sum(w[k] * b[k][i] * b[k][j] for k in range(3))
            mjj = sum(w[k] * b[k][j] * b[k][j] for k in range(3))
            bi = sum(w[k] * b[k][i] * r[k] for k in range(3))
            bj = sum(w[k] * b[k][j] * r[k] for k in range(3))
            det = mii * mjj - mij * mij
            f[i], f[j] = (mjj * bi - mij * bj) / det, (mii * bj - mij * bi) / det
        return f

    def _emit_thrusts(self, f, flags) -> tuple[float, float, float, float]:
        """Motor commands for the active thrusts ``f`` into :attr:`output`; returns the
        (U1..U4) they give."""
        thrusts = [0.0, 0.0, 0.0, 0.0]
        commands = [0.0, 0.0, 0.0, 0.0]
        fmax, tmf = self._fmax, self.vehicle.thrust_model_factor
        for j, i in enumerate(self._active):
            thrusts[i] = f[j]
            commands[i] = command_for_relative_thrust(f[j] / fmax, tmf)
        b = self._b
        u = tuple(float(b[r][0] * thrusts[0] + b[r][1] * thrusts[1] + b[r][2] * thrusts[2]
                        + b[r][3] * thrusts[3]) for r in range(4))
        self.output = MixerOutput(tuple(commands), tuple(thrusts), u, flags)  # type: ignore[arg-type]
        return u  # type: ignore[return-value]


class RotorLossWatch:
    """A fast, model-based watch for a rotor that stopped (complete loss).

    The generic failure detector confirms a motor failure after its motor has been at
    full command for a while with its corner sagging (0.2-0.3 s): by then a light quad
    has tumbled past 60 deg about the dead rotor's diagonal, a tumble no torque of the
    other rotors can stop (the partner's pushes the same way). This watch compares the
    body's angular acceleration (gyro difference) with the torque the last motor
    commands give (a first-order thrust lag of ``motor_time_constant_s``): a residual
    roll/pitch torque along one rotor's lever, ``loss_ratio`` of that rotor's torque or
    more, for ``loss_time_s``, names that rotor. A half-efficient rotor (50 %) stays
    below the ratio.

    Parameters
    ----------
    vehicle : VehicleConfig
        A quad (other vehicles: the watch never fires).
    params : MotorOutParams, optional
    """

    def __init__(self, vehicle: VehicleConfig, params: MotorOutParams | None = None) -> None:
        p = self.params = params if params is not None else MotorOutParams()
        self._n = n = len(vehicle.rotors)
        assert vehicle.inertia_diag_kg_m2 is not None  # filled in by VehicleConfig
        self._inertia = tuple(vehicle.inertia_diag_kg_m2)
        self._lever = tuple((-r.position_frd_m[1], r.position_frd_m[0]) for r in vehicle.rotors)
        tau = vehicle.motor_time_constant_s
        self._tau_s = tau
        self._confirm_s = p.loss_time_s
        self._ratio = p.loss_ratio
        self._min_n = p.loss_min_n
        self._enabled = n == 4
        self._min_lever_m = min(math.hypot(*lv) for lv in self._lever)
        self._lever_flat = tuple(c for lv in self._lever for c in lv) if n == 4 else ()
        self._floor2 = (self._ratio * self._min_lever_m * self._min_n) ** 2
        self._lag_dt_s = -1.0
        self._lag_k = 1.0
        self.reset()

    def reset(self) -> None:
        """Forget the history (on the ground, after a disarm; called every idle cycle,
        so a watch at rest returns at once)."""
        if getattr(self, "_clean", False):
            return
        self._thrust = [0.0] * self._n
        self._prev_rates: tuple[float, float, float] | None = None
        self._suspect = -1
        self._since_s = 0.0
        self._clean = True

    def observe(self, rates_frd_rad_s, thrusts_n, dt_s: float) -> int | None:
        """One cycle: the body rates now [rad/s] and the thrusts [N] the motors were just
        commanded to. Returns the lost rotor's index once confirmed (every cycle after),
        else None. (Unrolled for the four rotors it watches: it runs every cycle.)"""
        wx, wy, wz = rates_frd_rad_s
        prev, self._prev_rates = self._prev_rates, rates_frd_rad_s
        self._clean = False
        if prev is None or dt_s <= 0.0 or not self._enabled:
            self._lag(thrusts_n, dt_s)
            return None
        ixx, iyy, izz = self._inertia
        # residual torque: I dw/dt + w x I w - tau(thrust) (roll, pitch)
        l0x, l0y, l1x, l1y, l2x, l2y, l3x, l3y = self._lever_flat
        f = self._thrust
        f0, f1, f2, f3 = f
        rx = (ixx * (wx - prev[0]) / dt_s + (izz - iyy) * wy * wz
              - l0x * f0 - l1x * f1 - l2x * f2 - l3x * f3)
        ry = (iyy * (wy - prev[1]) / dt_s + (ixx - izz) * wx * wz
              - l0y * f0 - l1y * f1 - l2y * f2 - l3y * f3)
        # quick reject: below the smallest watched rotor's loss torque times the ratio
        found = None if rx * rx + ry * ry < self._floor2 else self._match(rx, ry)
        if dt_s != self._lag_dt_s:
            self._lag(thrusts_n, dt_s)
        else:  # the thrust lag, inlined
            k = self._lag_k
            t0, t1, t2, t3 = thrusts_n
            f[0] = f0 + (t0 - f0) * k
            f[1] = f1 + (t1 - f1) * k
            f[2] = f2 + (t2 - f2) * k
            f[3] = f3 + (t3 - f3) * k
        if found is None and self._suspect < 0:
            return None
        if found is None or found != self._suspect:
            self._suspect = -1 if found is None else found
            self._since_s = 0.0
            return None
        self._since_s += dt_s
        return found if self._since_s >= self._confirm_s else None

    def _match(self, rx: float, ry: float) -> int | None:
        """The rotor whose missing thrust explains the residual (along its lever, at
        least ``loss_ratio`` of its torque, little across it), or None."""
        for i, (lx, ly) in enumerate(self._lever):
            fi = self._thrust[i]
            if fi < self._min_n:
                continue
            sx, sy = -lx * fi, -ly * fi  # the torque its loss leaves
            s2 = sx * sx + sy * sy
            along = (rx * sx + ry * sy) / s2
            across = abs(rx * sy - ry * sx) / s2
            if along >= self._ratio and across < 0.5 * along:
                return i
        return None

    def _lag(self, thrusts_n, dt_s: float) -> None:
        if dt_s != self._lag_dt_s:  # the factor of the last interval, kept (one exp)
            tau = self._tau_s
            self._lag_dt_s = dt_s
            self._lag_k = 1.0 if tau <= 0.0 else 1.0 - math.exp(-max(dt_s, 0.0) / tau)
        k = self._lag_k
        f = self._thrust
        for i in range(self._n):
            f[i] += (thrusts_n[i] - f[i]) * k
