"""Control allocation (mixer): thrust and body torques to normalized motor commands.

As in PX4's control allocation, the mixer is computed once from the rotor geometry:
the 4 x N effectiveness matrix ``B`` maps per-rotor thrust ``T`` [N] to::

    U1 = sum T_i                 collective thrust [N], positive up (body -z)
    U2 = sum -y_i * T_i          roll torque about body +x [N m] (right side down)
    U3 = sum  x_i * T_i          pitch torque about body +y [N m] (nose up)
    U4 = sum spin_i * k * T_i    yaw torque about body +z [N m] (nose right)

with FRD rotor positions (x_i, y_i), ``k = yaw_moment_per_thrust_m`` and spin +1 for a
CCW rotor. Its pseudo-inverse gives the thrusts for a demand; they are then normalized
by the rotor's maximum thrust and mapped to an ESC command through the inverse of the
thrust model (see :mod:`firmware_py.config`).

A demand whose pseudo-inverse thrusts all lie between idle and full thrust is delivered
exactly (with four rotors the solution is unique, so that is every demand the rotors
can produce; with more, the minimum-norm split is used, as in PX4). Otherwise it is
desaturated with the priority roll/pitch > collective thrust > yaw:

1. yaw is scaled down until everything fits at the demanded collective; if no amount
   of yaw fits there,
2. the collective is shifted (up or down) as little as needed for roll and pitch to
   fit, and yaw is scaled down until it fits at that collective;
3. if roll and pitch fit at no collective, both are scaled down by the same factor
   (keeping the direction of the tilt torque) until they just fit.

Each axis that was reduced gets a limit flag in the direction it fell short (``upper``:
less than the positive demand was delivered), which the rate and thrust controllers
feed to :meth:`firmware_py.pid.Pid.update` so their integrators stop winding up.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from firmware_py.config import VehicleConfig

_isfinite = math.isfinite
_FIT_TOL = 1e-12
"""Relative-thrust slack for rounding when testing whether yaw fits [-]."""


def relative_thrust(command: float, thrust_model_factor: float) -> float:
    """Thrust / max thrust for a command in [0, 1]: f*c**2 + (1 - f)*c."""
    return thrust_model_factor * command * command + (1.0 - thrust_model_factor) * command


def command_for_relative_thrust(rel_thrust: float, thrust_model_factor: float) -> float:
    """Inverse of :func:`relative_thrust` for rel_thrust >= 0 (0 for rel_thrust <= 0).

    Uses the root ``2t / ((1-f) + sqrt((1-f)**2 + 4 f t))``, which is the quadratic's
    positive root written without cancellation, valid for every f in [0, 1].
    """
    if rel_thrust <= 0.0:
        return 0.0
    lin = 1.0 - thrust_model_factor
    return 2.0 * rel_thrust / (lin + math.sqrt(lin * lin + 4.0 * thrust_model_factor * rel_thrust))


def effectiveness_matrix(vehicle: VehicleConfig) -> np.ndarray:
    """Matrix ``B`` (shape 4 x N) from per-rotor thrust [N] to (U1, U2, U3, U4).

    Rows: collective thrust [N, up], roll, pitch, yaw torque [N m, body FRD].
    """
    k = vehicle.yaw_moment_per_thrust_m
    return np.array(
        [
            [1.0 for _ in vehicle.rotors],
            [-r.position_frd_m[1] for r in vehicle.rotors],
            [r.position_frd_m[0] for r in vehicle.rotors],
            [r.spin * k for r in vehicle.rotors],
        ]
    )


@dataclass(frozen=True, slots=True)
class SaturationFlags:
    """Which demands the mixer could not fully deliver, per axis and direction.

    ``<axis>_upper``: a positive demand was reduced, so more of it is not available:
    an integrator feeding that axis must not increase. ``<axis>_lower``: a negative
    demand was reduced: the integrator must not decrease.
    """

    roll_upper: bool = False
    roll_lower: bool = False
    pitch_upper: bool = False
    pitch_lower: bool = False
    yaw_upper: bool = False
    yaw_lower: bool = False
    thrust_upper: bool = False
    thrust_lower: bool = False


# Every combination, built once: creating a frozen dataclass costs ~1 us, a lookup
# ~0.1 us. Bit b of the index is the b-th field in declaration order.
_FLAGS_BY_BITS = tuple(
    SaturationFlags(*(bool(bits >> b & 1) for b in range(8))) for bits in range(256)
)
NO_SATURATION = _FLAGS_BY_BITS[0]
ALL_SATURATED = _FLAGS_BY_BITS[255]


def _vec4(values) -> tuple[float, float, float, float]:
    """The first four entries of ``values`` as a 4-tuple of floats."""
    return (float(values[0]), float(values[1]), float(values[2]), float(values[3]))


@dataclass(frozen=True, slots=True)
class MixerOutput:
    """Result of one allocation.

    Parameters
    ----------
    commands : tuple of float
        Normalized ESC commands in [0, 1], in output order (N values).
    thrust_n : tuple of float
        Per-rotor thrust those commands give under the configured thrust model [N].
    allocated : tuple of 4 float
        (U1 [N], U2, U3, U4 [N m]) delivered after desaturation.
    limits : SaturationFlags
        Axes that were reduced.
    input_valid : bool
        False if a demand was NaN or inf: every motor is then at idle and every axis
        flagged.
    """

    commands: tuple[float, ...]
    thrust_n: tuple[float, ...]
    allocated: tuple[float, float, float, float]
    limits: SaturationFlags
    input_valid: bool = True


class Mixer:
    """Allocator for one vehicle; call :meth:`update` each control cycle.

    Parameters
    ----------
    vehicle : VehicleConfig
        Rotor geometry, thrust and thrust model. The geometry must produce independent
        thrust, roll, pitch and yaw (``B`` of rank 4), and raising the collective must
        raise every rotor's thrust.

    Raises
    ------
    ValueError
        If the geometry cannot be allocated (see above).
    """

    __slots__ = ("vehicle", "_coef", "_ia", "_lo", "_tmax", "_f", "_idle_output",
                 "_disarmed_output")

    def __init__(self, vehicle: VehicleConfig) -> None:
        b = effectiveness_matrix(vehicle)
        if np.linalg.matrix_rank(b) < 4:
            raise ValueError(
                "vehicle.rotors: geometry cannot produce independent thrust, roll, pitch "
                "and yaw (effectiveness matrix rank < 4)"
            )
        # Rows of pinv(B) / max thrust: each rotor's relative thrust per unit demand.
        m = np.linalg.pinv(b) / vehicle.max_thrust_per_rotor_n
        if np.any(m[:, 0] <= 0.0):
            raise ValueError("vehicle.rotors: collective thrust does not raise every rotor")
        self.vehicle = vehicle
        # Per rotor (per U1, 1 / per U1, per U2, per U3, per U4) as Python floats.
        self._coef = tuple(
            (float(r[0]), float(1.0 / r[0]), float(r[1]), float(r[2]), float(r[3])) for r in m
        )
        self._ia = tuple(c[1] for c in self._coef)
        self._tmax = float(vehicle.max_thrust_per_rotor_n)
        self._f = float(vehicle.thrust_model_factor)
        self._lo = relative_thrust(vehicle.idle_command, self._f)
        n = len(vehicle.rotors)
        idle_thrust = (self._lo * self._tmax,) * n
        self._idle_output = MixerOutput(
            (float(vehicle.idle_command),) * n, idle_thrust,
            _vec4(b @ np.array(idle_thrust)), ALL_SATURATED, False,
        )
        self._disarmed_output = MixerOutput((0.0,) * n, (0.0,) * n, (0.0,) * 4, ALL_SATURATED)

    def reset(self) -> None:
        """No state to reset (present for the block interface)."""

    def disarmed(self) -> MixerOutput:
        """All motors stopped (command 0), every axis flagged."""
        return self._disarmed_output

    def update(self, u1_n: float, u2_nm: float, u3_nm: float, u4_nm: float,
               armed: bool = True) -> MixerOutput:
        """Allocate one demand.

        Parameters
        ----------
        u1_n : float
            Collective thrust [N], positive up.
        u2_nm, u3_nm, u4_nm : float
            Roll, pitch, yaw torque [N m], body FRD.
        armed : bool
            False returns :meth:`disarmed`.

        Returns
        -------
        MixerOutput
            Commands in [idle_command, 1] while armed, never NaN. A NaN or inf demand
            gives the idle output with ``input_valid`` False.
        """
        if not armed:
            return self._disarmed_output
        if not (_isfinite(u1_n) and _isfinite(u2_nm) and _isfinite(u3_nm)
                and _isfinite(u4_nm)):
            return self._idle_output
        # Fast path: the demand is feasible as it is.
        lo = self._lo
        rel = []
        for per_u1, _, per_u2, per_u3, per_u4 in self._coef:
            t = per_u1 * u1_n + per_u2 * u2_nm + per_u3 * u3_nm + per_u4 * u4_nm
            if not lo <= t <= 1.0:
                return self._desaturate(u1_n, u2_nm, u3_nm, u4_nm)
            rel.append(t)
        return self._output(rel, (u1_n, u2_nm, u3_nm, u4_nm), NO_SATURATION)

    def _desaturate(self, u1_n: float, u2_nm: float, u3_nm: float,
                    u4_nm: float) -> MixerOutput:
        """Allocate an infeasible demand by the priorities in the module docstring."""
        lo, coef = self._lo, self._coef
        rp, low_u1, high_u1 = _roll_pitch(coef, u2_nm, u3_nm, 1.0, lo)
        # 1. the demanded collective with as much yaw as fits.
        u1, s_rp = u1_n, 1.0
        base, yaw, s_yaw = _yaw_fit(coef, rp, u1, u4_nm, lo)
        if s_yaw < 0.0:
            if low_u1 > high_u1:  # 3. roll/pitch fit at no collective: scale them
                s_rp = _roll_pitch_scale(rp, self._ia, lo)
                rp, low_u1, high_u1 = _roll_pitch(coef, u2_nm, u3_nm, s_rp, lo)
            # 2. the nearest collective that holds roll/pitch, and yaw around it.
            u1 = min(max(u1_n, low_u1), high_u1)
            base, yaw, s_yaw = _yaw_fit(coef, rp, u1, u4_nm, lo)
            s_yaw = max(s_yaw, 0.0)
        rel = []
        for b, y in zip(base, yaw):
            t = b + s_yaw * y
            rel.append(lo if t < lo else 1.0 if t > 1.0 else t)  # guards rounding
        rp_cut, yaw_cut = s_rp < 1.0, s_yaw < 1.0
        limits = _FLAGS_BY_BITS[
            (rp_cut and u2_nm > 0.0)  # roll_upper
            | (rp_cut and u2_nm < 0.0) << 1  # roll_lower
            | (rp_cut and u3_nm > 0.0) << 2  # pitch_upper
            | (rp_cut and u3_nm < 0.0) << 3  # pitch_lower
            | (yaw_cut and u4_nm > 0.0) << 4  # yaw_upper
            | (yaw_cut and u4_nm < 0.0) << 5  # yaw_lower
            | (u1 < u1_n) << 6  # thrust_upper
            | (u1 > u1_n) << 7  # thrust_lower
        ]
        return self._output(rel, (u1, s_rp * u2_nm, s_rp * u3_nm, s_yaw * u4_nm), limits)

    def _output(self, rel: list[float], allocated: tuple[float, float, float, float],
                limits: SaturationFlags) -> MixerOutput:
        """Output for relative thrusts in [idle thrust, 1]: commands by the inverse
        thrust model (:func:`command_for_relative_thrust`, inlined for speed)."""
        f4, lin, tmax = 4.0 * self._f, 1.0 - self._f, self._tmax
        lin2 = lin * lin
        commands = []
        thrusts = []
        for t in rel:
            commands.append(2.0 * t / (lin + math.sqrt(lin2 + f4 * t)) if t > 0.0 else 0.0)
            thrusts.append(t * tmax)
        if not _isfinite(sum(thrusts)):  # finite but huge demands overflowed
            return self._idle_output
        return MixerOutput(tuple(commands), tuple(thrusts), allocated, limits)


# The helpers use explicit loops rather than comprehensions: in CPython 3.11 each
# comprehension is a function call, and those calls were most of the mixer's cost.

def _roll_pitch(coef: tuple[tuple[float, ...], ...], u2: float, u3: float, scale: float,
                lo: float) -> tuple[list[float], float, float]:
    """Relative thrust differential for scale*(u2, u3) and the collective window [N].

    The window [low, high] holds every U1 that keeps all rotors in [lo, 1]; it is
    empty (low > high) when the differential is wider than that range.
    """
    u2 *= scale
    u3 *= scale
    rp = []
    low = -math.inf
    high = math.inf
    for _, ia, per_u2, per_u3, _ in coef:
        v = per_u2 * u2 + per_u3 * u3
        rp.append(v)
        bound = (lo - v) * ia
        if bound > low:
            low = bound
        bound = (1.0 - v) * ia
        if bound < high:
            high = bound
    return rp, low, high


def _roll_pitch_scale(rp: list[float], ia: tuple[float, ...], lo: float) -> float:
    """Largest s in [0, 1] for which some collective holds s*rp within [lo, 1].

    Rotor i admits U1 in [(lo - s rp_i) ia_i, (1 - s rp_i) ia_i] (ia_i = 1/a_i). The
    intervals overlap iff for every pair (i, j): s (q_j - q_i) <= ia_j - lo ia_i with
    q = rp * ia. For equal a_i this is s = (1 - lo) / (max rp - min rp).
    """
    q = []
    for v, w in zip(rp, ia):
        q.append(v * w)
    s = 1.0
    for q_i, ia_i in zip(q, ia):
        for q_j, ia_j in zip(q, ia):
            slope = q_j - q_i
            if slope > 0.0:
                limit = (ia_j - lo * ia_i) / slope
                if limit < s:
                    s = limit
    return s if s > 0.0 else 0.0


def _yaw_fit(coef: tuple[tuple[float, ...], ...], rp: list[float], u1: float, u4: float,
             lo: float) -> tuple[list[float], list[float], float]:
    """Relative thrusts without yaw, relative thrusts of u4, and the yaw scale.

    The scale is the largest k in [0, 1] with every rotor's base + k*yaw in [lo, 1],
    or -1 if no such k exists at this collective.
    """
    base = []
    yaw = []
    fits = True
    for (per_u1, _, _, _, per_u4), v in zip(coef, rp):
        b = v + per_u1 * u1
        y = per_u4 * u4
        base.append(b)
        yaw.append(y)
        if not lo <= b + y <= 1.0:
            fits = False
    if fits:
        return base, yaw, 1.0
    k_low, k_high = 0.0, 1.0
    lo_tol, hi_tol = lo - _FIT_TOL, 1.0 + _FIT_TOL  # admit rounding at a window edge
    for b, y in zip(base, yaw):
        if y == 0.0:
            if not lo_tol <= b <= hi_tol:
                return base, yaw, -1.0
            continue
        k_a, k_b = (lo_tol - b) / y, (hi_tol - b) / y
        if k_a > k_b:
            k_a, k_b = k_b, k_a
        if k_a > k_low:
            k_low = k_a
        if k_b < k_high:
            k_high = k_b
    return base, yaw, (k_high if k_low <= k_high else -1.0)
