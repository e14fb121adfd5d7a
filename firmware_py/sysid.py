"""SYSTEMID: the excitation flight for parameter estimation (ArduCopter's mode 25).

Around a hover held like ALT_HOLD (the altitude and heading of the mode's entry, level;
the sticks are not read), the mode injects chirps and doublets on the axes ``SID_AXIS``
names, for ``SID_T_REC_S`` seconds, then returns to ALT_HOLD and says so. If the
estimated tilt leaves ``SID_MAX_ANG`` or the altitude leaves ``SID_ALT_BAND`` around
the entry altitude, it stops the injection in that cycle and returns to ALT_HOLD with
a status text (an abort), as it does on any failsafe hold or motor-out take-over. It is
entered only armed and flying.

Axes (``SID_AXIS``, ArduCopter's codes where it has them; :class:`SysIdAxis`):

==== ================== ================================================ ===============
code name               chirp (amplitude ``SID_MAGNITUDE``)              doublet
==== ================== ================================================ ===============
1-3  input roll/pitch/  added to the angle set-point [rad]               angle set-point
     yaw angle                                                           (``SID_DBL_ANG``)
10-11 mixer roll/     added to the torque demand before the mixer,     angle set-point
     pitch              as a fraction of a rotor's full thrust per rotor (``SID_DBL_ANG``)
12   mixer yaw          the same                                         mixer (same
                                                                         magnitude)
13   mixer thrust       added to the collective before the mixer, same   mixer (same
                        unit                                             magnitude)
100  all axes           mixer roll, pitch, yaw, thrust in turn (each for one quarter of
                        ``SID_T_REC_S``): the identification flight of ``quadsitl identify``
==== ================== ================================================ ===============

ArduCopter's 4-6 (recovery angle), 7-9 (rate) and 14-19 (position/velocity) are not
supported (refused as parameter values). A mixer-axis magnitude of 0.1 moves each
rotor's thrust by +-10 % of its full thrust (for an x quad, the roll chirp is +-0.1 on
the left rotors and -+0.1 on the right ones).

Each axis's part of the record (``SID_T_REC_S`` divided by the number of axes) is: an
exponential chirp sweeping ``SID_F_START_HZ`` to ``SID_F_STOP_HZ`` over the part less
three doublet times, faded in over ``SID_T_FADE_IN`` and out over ``SID_T_FADE_OUT``;
then a doublet (+ for ``SID_T_DBL``, - for ``SID_T_DBL``); then ``SID_T_DBL`` at rest.
The chirp's instantaneous frequency is ``f0 * (f1 / f0) ** (t / T)`` (equal time per
octave, so the low frequencies that fix the thrust curve and drag get as much of it as
the high ones that fix the motor lag and inertia); the doublets add the large, slow
attitude and climb excursions that make horizontal and vertical speed for the drag
terms: each half is held ``SID_T_DBL`` = 1.5 s by default, so that the 8 degree roll
and pitch doublets build about 2 m/s of air speed each way (a chirp's tilts reverse
too quickly to), and the collective doublet a climb and a descent.

Pure core: no I/O, no clock; time comes from the samples' ``time_us``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from enum import IntEnum
from typing import Any

from quadbase.units import check_ranges, param

from .commander_types import (
    CommandResult,
    FlightMode,
    MavResult,
    Severity,
    VehicleState,
)
from .control import Setpoint

__all__ = ["SysIdAxis", "SysIdFlight", "SysIdParams", "SysIdPlan", "SysIdSegment",
           "SystemIdMode", "band_violation", "chirp_frequency_hz", "chirp_phase_rad",
           "doublet", "fade_gain"]

_TWO_PI = 2.0 * math.pi


class SysIdAxis(IntEnum):
    """``SID_AXIS``: what is excited (ArduCopter's numbers; ALL_AXES is this project's)."""

    NONE = 0
    INPUT_ROLL = 1
    INPUT_PITCH = 2
    INPUT_YAW = 3
    MIXER_ROLL = 10
    MIXER_PITCH = 11
    MIXER_YAW = 12
    MIXER_THRUST = 13
    ALL_AXES = 100


_ANGLE_AXES = {SysIdAxis.INPUT_ROLL: 0, SysIdAxis.INPUT_PITCH: 1, SysIdAxis.INPUT_YAW: 2}
_MIXER_AXES = {SysIdAxis.MIXER_THRUST: 0, SysIdAxis.MIXER_ROLL: 1, SysIdAxis.MIXER_PITCH: 2,
               SysIdAxis.MIXER_YAW: 3}
_SEQUENCE = (SysIdAxis.MIXER_ROLL, SysIdAxis.MIXER_PITCH, SysIdAxis.MIXER_YAW,
             SysIdAxis.MIXER_THRUST)
"""The axes of ALL_AXES, in their order."""
MIN_CHIRP_S = 1.0
"""Shortest chirp of one axis [s] a parameter set may leave."""


@dataclass(frozen=True)
class SysIdParams:
    """``SID_*``: the SYSTEMID mode's excitation and its safety band.

    Parameters are SI: ``magnitude`` is in rad for the angle axes and a fraction of a
    rotor's full thrust (per rotor) for the mixer axes (ArduCopter's SID_MAGNITUDE is in
    degrees for angles). The default axis is ALL_AXES, so the mode flies the
    identification sequence as it comes (ArduCopter's default 0 needs setting first;
    here 0 refuses the mode).
    """

    axis: SysIdAxis = param(SysIdAxis.ALL_AXES, "", "what is excited: 0 none, 1-3 roll/"
                            "pitch/yaw angle, 10-12 mixer roll/pitch/yaw, 13 mixer "
                            "thrust, 100 all axes in turn (mixer roll, pitch, yaw, thrust)",
                            lo=0, hi=100)
    magnitude: float = param(0.08, "rad or 1", "chirp amplitude: rad (angle axes) or a "
                             "fraction of a rotor's full thrust per rotor (mixer axes); "
                             "also the mixer yaw and collective doublets'", lo=0.0, hi=0.5)
    f_start_hz: float = param(0.3, "Hz", "chirp start frequency", lo=0.01, hi=50.0)
    f_stop_hz: float = param(12.0, "Hz", "chirp stop frequency (>= the start)",
                             lo=0.01, hi=60.0)
    t_fade_in_s: float = param(1.0, "s", "chirp amplitude ramp-up time", lo=0.0, hi=20.0)
    t_fade_out_s: float = param(0.5, "s", "chirp amplitude ramp-down time", lo=0.0, hi=20.0)
    t_rec_s: float = field(default=60.0, metadata={
        "unit": "s", "doc": "length of the whole record (all its axes)", "min": 2.0,
        "max": 600.0, "ardupilot": "SID_T_REC"})
    doublet_angle_rad: float = param(0.14, "rad", "angle doublet amplitude (roll and pitch "
                                     "set-points; yaw's for SID_AXIS 3)", lo=0.0, hi=0.6)
    t_doublet_s: float = param(1.5, "s", "duration of each half of a doublet (and of the "
                               "rest after it); 0: no doublets", lo=0.0, hi=5.0)
    max_angle_rad: float = param(0.52, "rad", "abort to ALT_HOLD when roll or pitch "
                                 "exceeds this", lo=0.05, hi=1.2)
    alt_band_m: float = param(2.5, "m", "abort to ALT_HOLD when the altitude leaves the "
                              "entry altitude by more than this", lo=0.1, hi=50.0)

    def __post_init__(self) -> None:
        if not isinstance(self.axis, SysIdAxis):
            try:
                object.__setattr__(self, "axis", SysIdAxis(self.axis))
            except ValueError:
                raise ValueError(f"axis: {self.axis!r} is no supported SID_AXIS "
                                 f"(use one of {[int(a) for a in SysIdAxis]})") from None
        check_ranges(self)
        self._check_cross_fields()

    def _check_cross_fields(self) -> None:
        if self.f_stop_hz < self.f_start_hz:
            raise ValueError(f"f_stop_hz: {self.f_stop_hz:g} Hz below f_start_hz "
                             f"{self.f_start_hz:g} Hz")
        if self.doublet_angle_rad >= self.max_angle_rad:
            raise ValueError("doublet_angle_rad: must be below max_angle_rad (the abort band)")
        if self.axis in _ANGLE_AXES and self.magnitude >= self.max_angle_rad:
            raise ValueError("magnitude: an angle chirp must stay below max_angle_rad")
        chirp_s = self.chirp_s
        if chirp_s < max(MIN_CHIRP_S, self.t_fade_in_s + self.t_fade_out_s):
            raise ValueError(f"t_rec_s: {self.t_rec_s:g} s leaves {chirp_s:.2f} s of chirp "
                             f"per axis, less than {MIN_CHIRP_S:g} s or the two fades")

    @property
    def axes(self) -> tuple[SysIdAxis, ...]:
        """The axes excited, in their order (none for NONE)."""
        if self.axis is SysIdAxis.ALL_AXES:
            return _SEQUENCE
        return () if self.axis is SysIdAxis.NONE else (self.axis,)

    @property
    def segment_s(self) -> float:
        """Length of one axis's part of the record [s]."""
        return self.t_rec_s / max(len(self.axes), 1)

    @property
    def chirp_s(self) -> float:
        """Length of one axis's chirp [s] (its part less the doublet and the rest)."""
        return self.segment_s - 3.0 * self.t_doublet_s


# The signals -------------------------------------------------------------------------
def chirp_phase_rad(t_s: float, f_start_hz: float, f_stop_hz: float, duration_s: float
                    ) -> float:
    """Phase [rad] at ``t_s`` of an exponential sweep from ``f_start_hz`` to
    ``f_stop_hz`` over ``duration_s`` (a constant tone when they are equal)."""
    k = f_stop_hz / f_start_hz
    if abs(k - 1.0) < 1e-12:
        return _TWO_PI * f_start_hz * t_s
    rate = math.log(k) / duration_s
    return _TWO_PI * f_start_hz * math.expm1(rate * t_s) / rate


def chirp_frequency_hz(t_s: float, f_start_hz: float, f_stop_hz: float,
                       duration_s: float) -> float:
    """Instantaneous frequency [Hz] of :func:`chirp_phase_rad`'s sweep at ``t_s``."""
    return f_start_hz * (f_stop_hz / f_start_hz) ** (t_s / duration_s)


def fade_gain(t_s: float, duration_s: float, fade_in_s: float, fade_out_s: float) -> float:
    """Amplitude envelope in [0, 1]: linear ramps over the first ``fade_in_s`` and the
    last ``fade_out_s`` of ``duration_s``, 1 between, 0 outside."""
    if t_s < 0.0 or t_s > duration_s:
        return 0.0
    g = 1.0
    if fade_in_s > 0.0 and t_s < fade_in_s:
        g = t_s / fade_in_s
    left = duration_s - t_s
    if fade_out_s > 0.0 and left < fade_out_s:
        g = min(g, left / fade_out_s)
    return g


def doublet(t_s: float, half_s: float) -> float:
    """+1 on [0, half_s), -1 on [half_s, 2 half_s), 0 elsewhere."""
    if half_s <= 0.0 or t_s < 0.0:
        return 0.0
    if t_s < half_s:
        return 1.0
    return -1.0 if t_s < 2.0 * half_s else 0.0


def band_violation(p: SysIdParams, roll_rad: float, pitch_rad: float, altitude_m: float,
                   entry_altitude_m: float) -> str | None:
    """Why the vehicle is outside the safety band (None: inside it)."""
    for name, angle in (("roll", roll_rad), ("pitch", pitch_rad)):
        if not abs(angle) <= p.max_angle_rad:  # a NaN is outside too
            return (f"{name} {math.degrees(angle):.2f} deg > SID_MAX_ANG "
                    f"{math.degrees(p.max_angle_rad):.2f}")
    off = altitude_m - entry_altitude_m
    if not abs(off) <= p.alt_band_m:
        return f"altitude {off:+.2f} m > SID_ALT_BAND {p.alt_band_m:g}"
    return None


# The plan ----------------------------------------------------------------------------
@dataclass(frozen=True)
class SysIdSegment:
    """One axis's part of the record.

    Attributes
    ----------
    axis : SysIdAxis
    start_s : float
        Its start from the mode's entry [s].
    angle_index, mixer_index : int
        Angle set-point channel (0 roll, 1 pitch, 2 yaw) or mixer channel (0 thrust,
        1 roll, 2 pitch, 3 yaw) of its chirp; -1 for the other kind.
    doublet_angle_index, doublet_mixer_index : int
        The same for its doublet.
    """

    axis: SysIdAxis
    start_s: float
    angle_index: int
    mixer_index: int
    doublet_angle_index: int
    doublet_mixer_index: int


def _segment(axis: SysIdAxis, start_s: float) -> SysIdSegment:
    if axis in _ANGLE_AXES:
        i = _ANGLE_AXES[axis]
        return SysIdSegment(axis, start_s, i, -1, i, -1)
    m = _MIXER_AXES[axis]
    if m in (0, 3):  # collective, yaw: a mixer doublet (a yaw angle step saturates)
        return SysIdSegment(axis, start_s, -1, m, -1, m)
    return SysIdSegment(axis, start_s, -1, m, m - 1, -1)


@dataclass(frozen=True)
class SysIdInjection:
    """What the excitation adds in one cycle.

    Attributes
    ----------
    angle_rad : (float, float, float)
        To the roll, pitch, yaw set-points [rad].
    mixer : (float, float, float, float)
        To the collective and the roll, pitch, yaw demands, as a fraction of a rotor's
        full thrust per rotor.
    """

    angle_rad: tuple[float, float, float]
    mixer: tuple[float, float, float, float]


_ZERO = SysIdInjection((0.0, 0.0, 0.0), (0.0, 0.0, 0.0, 0.0))


class SysIdPlan:
    """The excitation of one parameter set as a function of time (pure)."""

    def __init__(self, params: SysIdParams) -> None:
        self.params = params
        seg = params.segment_s
        self.segments = tuple(_segment(a, k * seg) for k, a in enumerate(params.axes))
        self.duration_s = params.t_rec_s if self.segments else 0.0

    def segment_at(self, t_s: float) -> SysIdSegment | None:
        """The segment flying at ``t_s`` [s from entry] (None: before or after)."""
        if not 0.0 <= t_s < self.duration_s:
            return None
        k = min(int(t_s / self.params.segment_s), len(self.segments) - 1)
        return self.segments[k]

    def at(self, t_s: float) -> SysIdInjection:
        """The injection at ``t_s`` [s from the mode's entry] (zero outside the record)."""
        seg = self.segment_at(t_s)
        if seg is None:
            return _ZERO
        p = self.params
        tau = t_s - seg.start_s
        chirp_s = p.chirp_s
        angle = [0.0, 0.0, 0.0]
        mixer = [0.0, 0.0, 0.0, 0.0]
        if tau < chirp_s:
            v = p.magnitude * fade_gain(tau, chirp_s, p.t_fade_in_s, p.t_fade_out_s) * (
                math.sin(chirp_phase_rad(tau, p.f_start_hz, p.f_stop_hz, chirp_s)))
            if seg.angle_index >= 0:
                angle[seg.angle_index] = v
            else:
                mixer[seg.mixer_index] = v
        else:
            d = doublet(tau - chirp_s, p.t_doublet_s)
            if seg.doublet_angle_index >= 0:
                angle[seg.doublet_angle_index] = d * p.doublet_angle_rad
            else:
                mixer[seg.doublet_mixer_index] = d * p.magnitude
        return SysIdInjection((angle[0], angle[1], angle[2]),
                              (mixer[0], mixer[1], mixer[2], mixer[3]))


# The mode's state machine --------------------------------------------------------------
class SystemIdMode:
    """The excitation and the band watch of one SYSTEMID flight (pure state machine).

    :meth:`start` at the entry, then :meth:`step` every cycle until it returns a
    finished step; ``text`` then says why (done or aborted).
    """

    def __init__(self, params: SysIdParams | None = None) -> None:
        self.params = params or SysIdParams()
        self.reset()

    def reset(self) -> None:
        self.plan: SysIdPlan | None = None
        self.entry_us = 0
        self.entry_altitude_m = 0.0
        self.entry_yaw_rad = 0.0
        self.injection = _ZERO
        self.text = ""
        self.aborted = False

    @property
    def active(self) -> bool:
        return self.plan is not None

    def start(self, time_us: int, altitude_m: float, yaw_rad: float) -> str:
        """Begin a record from this sample; the status text that says so."""
        self.reset()
        self.plan = SysIdPlan(self.params)
        self.entry_us, self.entry_altitude_m, self.entry_yaw_rad = time_us, altitude_m, yaw_rad
        p = self.params
        return (f"SYSTEMID: {p.axis.name.lower()} for {p.t_rec_s:g} s, "
                f"{p.f_start_hz:g}-{p.f_stop_hz:g} Hz")

    def step(self, time_us: int, roll_rad: float, pitch_rad: float, altitude_m: float
             ) -> bool:
        """This cycle's injection into :attr:`injection`; True while the record goes on
        (False: it ended or was aborted in this cycle, :attr:`text` says which, and the
        injection is zero)."""
        plan = self.plan
        if plan is None:
            self.injection = _ZERO
            return False
        why = band_violation(self.params, roll_rad, pitch_rad, altitude_m,
                             self.entry_altitude_m)
        if why is not None:
            return self.abort(why)
        t_s = (time_us - self.entry_us) * 1e-6
        if t_s >= plan.duration_s:
            self.plan, self.injection = None, _ZERO
            self.text = f"SYSTEMID done ({plan.duration_s:g} s recorded), ALT_HOLD"
            return False
        self.injection = plan.at(t_s)
        return True

    def abort(self, why: str, then: str = "ALT_HOLD") -> bool:
        """Stop now (zero injection), saying ``why`` and the mode ``then``; returns
        False (for :meth:`step`)."""
        self.plan, self.injection, self.aborted = None, _ZERO, True
        self.text = f"SYSTEMID aborted: {why}; {then}"
        return False


# The flight controller's side ----------------------------------------------------------
_SYSTEMID = FlightMode.SYSTEMID
_FLYING = VehicleState.FLYING


class SysIdFlight:
    """SYSTEMID in a flight controller (:class:`firmware_py.loop.FlightController`
    calls :meth:`setpoint` in the mode's cycles, :meth:`mix` on the controllers' demand
    while :attr:`active`, :meth:`stop` when the motors idle).

    Attributes
    ----------
    params : SysIdParams
        ``SID_*`` (read at each entry).
    mode : SystemIdMode
        The record in progress.
    """

    def __init__(self) -> None:
        self.params = SysIdParams()
        self.mode = SystemIdMode(self.params)
        self._scale = (0.0, 0.0, 0.0, 0.0)
        self._mixer = (0.0, 0.0, 0.0, 0.0)
        self._latched = False  # the record ended in this mode: no restart until it changes
        self.active = False

    def stop(self) -> None:
        """The motors idle (on the ground, disarmed): no record goes on."""
        if self.active:
            self.mode.reset()
            self.active = False
            self._mixer = (0.0, 0.0, 0.0, 0.0)

    def refusal(self, state: VehicleState) -> CommandResult | None:
        """Why the mode may not be entered now (None: it may)."""
        if state is not _FLYING:
            return CommandResult(False, "Mode change denied: SYSTEMID needs the vehicle "
                                 "armed and flying", MavResult.TEMPORARILY_REJECTED)
        if self.params.axis is SysIdAxis.NONE:
            return CommandResult(False, "Mode change denied: SYSTEMID needs SID_AXIS set",
                                 MavResult.TEMPORARILY_REJECTED)
        return None

    def request(self) -> None:
        """SYSTEMID was selected (and accepted): a record starts at its next cycle,
        unless one is going on."""
        self._latched = False

    def setpoint(self, fc: Any, status: Any, att: Any, alt: Any, sp: Setpoint,
                 time_us: int) -> Setpoint:
        """This cycle's set-point: in SYSTEMID the hold plus the angle injection (else
        ``sp``); starts, ends or aborts the record and says so."""
        mode = self.mode
        if status.mode is not _SYSTEMID:
            if self.active:  # another mode was selected: it flies from now on
                mode.abort("mode changed", then=status.mode.name)
                self._finish(fc, to_alt_hold=False)
            return sp
        if status.failsafe_hold or status.failure_descent or fc.motor_out is not None:
            if self.active:  # the failsafe's set-point flies; its mode change follows
                mode.abort("failsafe", then="failsafe")
                self._finish(fc, to_alt_hold=False)
            return sp
        if self._latched:  # ended, and ALT_HOLD was refused: hold
            return Setpoint(altitude_m=mode.entry_altitude_m, yaw_rad=mode.entry_yaw_rad)
        if not self.active:
            self._begin(fc, time_us, alt.altitude_m, att.yaw_rad)
        if status.state is not _FLYING:
            mode.abort(f"vehicle {status.state.name.lower()}")
        if not mode.active or not mode.step(time_us, att.roll_rad, att.pitch_rad,
                                            alt.altitude_m):
            self._finish(fc, to_alt_hold=True)
            return Setpoint(altitude_m=alt.altitude_m, yaw_rad=mode.entry_yaw_rad)
        inj = mode.injection
        m, s = inj.mixer, self._scale
        self._mixer = (m[0] * s[0], m[1] * s[1], m[2] * s[2], m[3] * s[3])
        a = inj.angle_rad
        return Setpoint(altitude_m=mode.entry_altitude_m, climb_rate_m_s=0.0,
                        roll_rad=a[0], pitch_rad=a[1], yaw_rad=mode.entry_yaw_rad + a[2])

    def mix(self, u: tuple[float, float, float, float]) -> tuple[float, float, float, float]:
        """The controllers' demand (U1 [N], U2, U3, U4 [N m]) plus the mixer injection."""
        d = self._mixer
        return (u[0] + d[0], u[1] + d[1], u[2] + d[2], u[3] + d[3])

    def _begin(self, fc: Any, time_us: int, altitude_m: float, yaw_rad: float) -> None:
        self.mode.params = self.params
        self._scale = mixer_scales(fc.vehicle)
        fc.commander.announce(Severity.INFO, self.mode.start(time_us, altitude_m, yaw_rad))
        self.active = True

    def _finish(self, fc: Any, *, to_alt_hold: bool) -> None:
        """The record ended (its text is ``mode.text``): zero injection, ALT_HOLD."""
        mode = self.mode
        self.active = False
        self._mixer = (0.0, 0.0, 0.0, 0.0)
        self._latched = True  # no new record before SYSTEMID is selected again
        severity = Severity.WARNING if mode.aborted else Severity.INFO
        fc.commander.announce(severity, mode.text)
        if to_alt_hold:
            result = fc.set_mode(FlightMode.ALT_HOLD)
            if not result.accepted:
                fc.commander.announce(Severity.CRITICAL, f"SYSTEMID: {result.reason}")


def mixer_scales(vehicle: Any) -> tuple[float, float, float, float]:
    """Collective [N] and roll, pitch, yaw torque [N m] of a mixer injection of 1 (each
    rotor's thrust moved by its full thrust in the axis's pattern), from the geometry."""
    t_max = vehicle.max_thrust_per_rotor_n
    rotors = vehicle.rotors
    return (len(rotors) * t_max,
            sum(abs(r.position_frd_m[1]) for r in rotors) * t_max,
            sum(abs(r.position_frd_m[0]) for r in rotors) * t_max,
            len(rotors) * vehicle.yaw_moment_per_thrust_m * t_max)
