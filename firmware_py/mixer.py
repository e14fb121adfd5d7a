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

Saturation, with priority roll/pitch > collective thrust > yaw:

1. roll and pitch are scaled down together only if their differential cannot fit in
   the [idle, full] thrust range at any collective;
2. the collective is shifted (up or down) as little as needed for roll/pitch to fit;
3. yaw is scaled down until it fits around that, without moving the collective.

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
    """Which demands the mixer could not deliver, per axis and direction.

    ``<axis>_upper``: the axis got less than its positive demand (or more of a negative
    one was impossible to deliver upwards): integrators must not increase.
    ``<axis>_lower``: the same downwards: integrators must not decrease.
    """

    roll_upper: bool = False
    roll_lower: bool = False
    pitch_upper: bool = False
    pitch_lower: bool = False
    yaw_upper: bool = False
    yaw_lower: bool = False
    thrust_upper: bool = False
    thrust_lower: bool = False

    @property
    def any(self) -> bool:
        """True if any axis is limited."""
        return (self.roll_upper or self.roll_lower or self.pitch_upper or self.pitch_lower
                or self.yaw_upper or self.yaw_lower or self.thrust_upper
                or self.thrust_lower)


NO_SATURATION = SaturationFlags()
ALL_SATURATED = SaturationFlags(True, True, True, True, True, True, True, True)


@dataclass(frozen=True, slots=True)
class MixerOutput:
    """Result of one allocation.

    Parameters
    ----------
    commands : tuple of float
        Normalized ESC commands in [0, 1], in output order (N values).
    thrust_n : tuple of float
        Per-rotor thrust those commands produce by the configured model [N].
    allocated : tuple of 4 float
        (U1 [N], U2, U3, U4 [N m]) actually delivered after desaturation.
    limits : SaturationFlags
        Axes that were reduced.
    input_valid : bool
        False if a demand was NaN/inf: every motor is then at idle and every axis
        flagged.
    """

    commands: tuple[float, ...]
    thrust_n: tuple[float, ...]
    allocated: tuple[float, float, float, float]
    limits: SaturationFlags
    input_valid: bool = True


class Mixer:
    """Allocator for one vehicle; :meth:`update` each control cycle.

    Parameters
    ----------
    vehicle : VehicleConfig
        Rotor geometry, thrust and thrust model. The geometry must be able to produce
        independent thrust, roll, pitch and yaw (``B`` of rank 4) and raising the
        collective must raise every rotor's thrust.

    Raises
    ------
    ValueError
        If the geometry cannot be allocated (see above).
    """

    __slots__ = ("vehicle", "_n", "_ia", "_a", "_mr", "_mp", "_my", "_lo", "_tmax", "_f",
                 "_idle", "_idle_output", "_disarmed_output")

    def __init__(self, vehicle: VehicleConfig) -> None:
        b = effectiveness_matrix(vehicle)
        if np.linalg.matrix_rank(b) < 4:
            raise ValueError(
                "vehicle.rotors: geometry cannot produce independent thrust, roll, pitch "
                "and yaw (effectiveness matrix rank < 4)"
            )
        # Columns of pinv(B), divided by max thrust: relative thrust per unit demand.
        m = np.linalg.pinv(b) / vehicle.max_thrust_per_rotor_n
        if np.any(m[:, 0] <= 0.0):
            raise ValueError("vehicle.rotors: collective thrust does not raise every rotor")
        self.vehicle = vehicle
        self._n = len(vehicle.rotors)
        self._a = tuple(float(v) for v in m[:, 0])
        self._ia = tuple(1.0 / v for v in self._a)
        self._mr = tuple(float(v) for v in m[:, 1])
        self._mp = tuple(float(v) for v in m[:, 2])
        self._my = tuple(float(v) for v in m[:, 3])
        self._tmax = float(vehicle.max_thrust_per_rotor_n)
        self._f = float(vehicle.thrust_model_factor)
        self._idle = float(vehicle.idle_command)
        self._lo = relative_thrust(self._idle, self._f)
        idle_thrust = self._lo * self._tmax
        self._idle_output = MixerOutput(
            (self._idle,) * self._n, (idle_thrust,) * self._n,
            (idle_thrust * self._n, 0.0, 0.0, 0.0), ALL_SATURATED, False,
        )
        self._disarmed_output = MixerOutput(
            (0.0,) * self._n, (0.0,) * self._n, (0.0, 0.0, 0.0, 0.0), ALL_SATURATED,
        )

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
            Commands in [idle_command, 1] while armed; never NaN.
        """
        if not armed:
            return self._disarmed_output
        if not (_isfinite(u1_n) and _isfinite(u2_nm) and _isfinite(u3_nm)
                and _isfinite(u4_nm)):
            return self._idle_output
        lo, a, ia = self._lo, self._a, self._ia

        # 1. roll/pitch differential; scale it only if no collective can hold it.
        rp = [r * u2_nm + p * u3_nm for r, p in zip(self._mr, self._mp)]
        s_rp = _scale_to_fit_with_collective(rp, ia, lo)
        if s_rp < 1.0:
            rp = [s_rp * v for v in rp]
        # 2. collective: the demand, moved into the window that holds roll/pitch.
        low_u1 = max([(lo - v) * w for v, w in zip(rp, ia)])
        high_u1 = min([(1.0 - v) * w for v, w in zip(rp, ia)])
        u1 = min(max(u1_n, low_u1), high_u1)
        base = [v + w * u1 for v, w in zip(rp, a)]
        # 3. yaw around that, collective fixed.
        yaw = [m * u4_nm for m in self._my]
        s_yaw = _scale_to_fit_fixed(base, yaw, lo)

        rel = [min(max(b + s_yaw * y, lo), 1.0) for b, y in zip(base, yaw)]
        if not all(map(_isfinite, rel)):  # finite but huge demands overflowed
            return self._idle_output
        f, idle = self._f, self._idle
        commands = tuple(max(command_for_relative_thrust(t, f), idle) for t in rel)
        if s_rp == 1.0 and s_yaw == 1.0 and u1 == u1_n:
            limits = NO_SATURATION
        else:
            limits = SaturationFlags(
                roll_upper=s_rp < 1.0 and u2_nm > 0.0,
                roll_lower=s_rp < 1.0 and u2_nm < 0.0,
                pitch_upper=s_rp < 1.0 and u3_nm > 0.0,
                pitch_lower=s_rp < 1.0 and u3_nm < 0.0,
                yaw_upper=s_yaw < 1.0 and u4_nm > 0.0,
                yaw_lower=s_yaw < 1.0 and u4_nm < 0.0,
                thrust_upper=u1 < u1_n,
                thrust_lower=u1 > u1_n,
            )
        tmax = self._tmax
        return MixerOutput(
            commands,
            tuple(t * tmax for t in rel),
            (u1, s_rp * u2_nm, s_rp * u3_nm, s_yaw * u4_nm),
            limits,
        )


def _scale_to_fit_with_collective(d: list[float], ia: tuple[float, ...], lo: float) -> float:
    """Largest s in [0, 1] such that some collective c puts every s*d_i + a_i*c in [lo, 1].

    With ``ia_i = 1/a_i``, rotor i admits c in [(lo - s d_i) ia_i, (1 - s d_i) ia_i]; all
    intervals overlap iff every pair (i, j) satisfies
    ``s (d_j ia_j - d_i ia_i) <= ia_j - lo ia_i``.
    """
    p = [v * w for v, w in zip(d, ia)]
    if max([lo * w - v for v, w in zip(p, ia)]) <= min([w - v for v, w in zip(p, ia)]):
        return 1.0
    s = 1.0
    for p_i, ia_i in zip(p, ia):
        for p_j, ia_j in zip(p, ia):
            slope = p_j - p_i
            if slope > 0.0:
                s = min(s, max(0.0, (ia_j - lo * ia_i) / slope))
    return s


def _scale_to_fit_fixed(base: list[float], d: list[float], lo: float) -> float:
    """Largest s in [0, 1] with every base_i + s*d_i in [lo, 1] (0 if base is outside)."""
    s = 1.0
    for b, v in zip(base, d):
        if v > 0.0 and b + v > 1.0:
            s = min(s, max(0.0, (1.0 - b) / v))
        elif v < 0.0 and b + v < lo:
            s = min(s, max(0.0, (lo - b) / v))
    return s
