"""The AUTOTUNE flight mode's core: twitch each axis, fit its model, place its poles.

ArduCopter's AUTOTUNE (mode 15) twitches one axis at a time and retunes it from the
response. This one, entered hovering (it holds the altitude and heading of its start,
level, as ALT_HOLD with centred sticks would), works per axis of ``AUTOTUNE_AXES``
(bit 0 roll, 1 pitch, 2 yaw as ArduCopter's; bit 4 the collective, ours; ArduCopter's
bit 3, yaw D, is refused) in ``AUTOTUNE_ROUNDS`` rounds of:

1. a twitch: the set-point steps by ``AUTOTUNE_TWITCH`` (roll, pitch; 1.5 times it for
   yaw) or ``AUTOTUNE_CLIMB`` (altitude) for ``AUTOTUNE_HOLD`` seconds (twice that for
   the collective) and back, alternating its sign;
2. a fit of the axis model ``rate' = gain * lag_tau(command) + bias`` to the commanded
   acceleration and the measured rate of the twitch (`firmware_py.autotune_design.
   fit_axis`);
3. the cascade's gains placed for the fitted model at the default gains' reference
   poles (`firmware_py.autotune_design.place_cascade`), each gain moved at most a
   factor 2 per round, and pushed into the running controller. The collective has no
   rate D to place its fourth pole with, and placing the other three for a slower lag
   slows its outer loop, which a large, thrust-limited climb pays for: there the rate
   P and I are the reference's over the fitted gain (the reference's loop gain back,
   e.g. for a mass the controller was not told) and the integrator limit is raised to
   hold the fitted weight error. The same loop-gain rule serves an axis whose fit
   resolves no lag (yaw, where the rotors' reaction torque acts at once).

A last twitch of each axis with the new gains checks the overshoot: beyond
``AUTOTUNE_AGGR`` (a fraction of the step, ArduCopter's aggressiveness) the outer P is
lowered by 15 % (at most three times). For the collective this is what keeps a larger
step's overshoot down once the rate loop has its loop gain back (on a vehicle whose
thrust is sized for its weight; with little thrust margin it slows the climb). A poor
fit (less than half of the rate change explained) leaves the gains as they are.

Safety band: tilt beyond ``AUTOTUNE_TILT`` or the altitude more than ``AUTOTUNE_HGT``
from the start aborts: the gains of the start come back and the loop switches to
ALT_HOLD. When every axis is done the vehicle holds with the new gains; disarming in
AUTOTUNE keeps them (ArduCopter saves them on disarm), leaving the mode in the air
(or disarming before the end) restores the gains of the start. STATUSTEXTs (the
``events`` of each step) say what it does.

Pure core: no I/O, no clock (time is the sum of the cycles' ``dt``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

from quadbase.units import param as _param

from .autotune_design import (
    AxisFit,
    AxisGains,
    AxisPlant,
    PlacementError,
    axis_gains,
    fit_axis,
    place_cascade,
    reference_poles,
)
from .commander_types import Severity
from .control import GAIN_SETS, GainSet, Setpoint

__all__ = ["AXIS_BITS", "AutotuneCore", "AutotuneParams", "AutotuneStep"]

AXIS_BITS = {"roll": 1, "pitch": 2, "yaw": 4, "altitude": 16}
"""``AUTOTUNE_AXES`` bits (roll, pitch, yaw as ArduCopter's; the collective ours)."""
_YAW_D_BIT = 8
_MAX_STEP = 2.0  # a gain changes by at most this factor per round
_SETTLE_S = 0.6  # level hold before each twitch [s]
_TAU_FLOOR_S = 0.0055  # a fitted lag at the fit's shortest (5 ms): no lag resolved


@dataclass(frozen=True)
class AutotuneParams:
    """AUTOTUNE's parameters (``AUTOTUNE_*``).

    Attributes
    ----------
    axes : int
        Bit mask of the axes to tune: 1 roll, 2 pitch, 4 yaw, 16 collective.
    aggr : float
        Largest overshoot of the check twitch, as a fraction of the step [-].
    twitch_rad : float
        Roll and pitch twitch [rad] (yaw: 1.5 times it).
    climb_m : float
        Collective twitch: altitude step [m].
    hold_s : float
        How long a twitch holds its step, and then zero [s] (collective: twice).
    rounds : int
        Fit-and-place rounds per axis.
    tilt_rad : float
        Safety band: largest tilt [rad]; beyond it the tune aborts.
    height_m : float
        Safety band: largest distance from the start altitude [m].
    """

    axes: int = _param(23, "-", "axes to tune: 1 roll, 2 pitch, 4 yaw, 16 collective",
                       lo=1, hi=31)
    aggr: float = _param(0.015, "-", "largest overshoot of the check twitch (fraction)",
                         lo=0.01, hi=0.3)
    twitch_rad: float = _param(math.radians(10.0), "rad", "roll/pitch twitch size",
                               lo=math.radians(2.0), hi=math.radians(20.0))
    climb_m: float = _param(1.0, "m", "collective twitch size", lo=0.2, hi=3.0)
    hold_s: float = _param(1.0, "s", "twitch hold time", lo=0.3, hi=5.0)
    rounds: int = _param(2, "-", "fit-and-place rounds per axis", lo=1, hi=5)
    tilt_rad: float = _param(math.radians(25.0), "rad", "safety band: largest tilt",
                             lo=math.radians(5.0), hi=math.radians(60.0))
    height_m: float = _param(3.0, "m", "safety band: largest altitude change",
                             lo=0.5, hi=20.0)

    def __post_init__(self) -> None:
        if isinstance(self.axes, bool) or not isinstance(self.axes, int):
            raise ValueError(f"axes: an integer bit mask, got {self.axes!r}")
        if self.axes & _YAW_D_BIT:
            raise ValueError("axes: bit 3 (8, ArduCopter's yaw D) is not tuned here; use "
                             "1 roll, 2 pitch, 4 yaw, 16 collective")
        if not 0 < self.axes <= 31:
            raise ValueError(f"axes: 1..31, got {self.axes}")
        for name in ("aggr", "twitch_rad", "climb_m", "hold_s", "tilt_rad", "height_m"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0.0):
                raise ValueError(f"{name}: a positive number, got {v!r}")
        if isinstance(self.rounds, bool) or not isinstance(self.rounds, int) or self.rounds < 1:
            raise ValueError(f"rounds: an integer >= 1, got {self.rounds!r}")

    def axis_list(self) -> tuple[str, ...]:
        return tuple(a for a, bit in AXIS_BITS.items() if self.axes & bit)


@dataclass(frozen=True)
class AutotuneStep:
    """One cycle's answer of :meth:`AutotuneCore.update`.

    Attributes
    ----------
    setpoint : Setpoint
    gains : GainSet or None
        New gains to push into the running controller (None: no change).
    events : tuple of (Severity, str)
        STATUSTEXTs.
    aborted : bool
        The band was left: the gains of the start are in ``gains``; switch to ALT_HOLD.
    """

    setpoint: Setpoint
    gains: GainSet | None = None
    events: tuple[tuple[Severity, str], ...] = ()
    aborted: bool = False


@dataclass
class _Probe:
    """One twitch's record."""

    axis: str
    sign: float
    start_s: float
    check: bool = False
    base: float | None = None
    command: list[float] = field(default_factory=list)
    rate: list[float] = field(default_factory=list)
    response: list[float] = field(default_factory=list)


class AutotuneCore:
    """See the module docstring. :meth:`start` on entry (hovering), :meth:`update`
    every cycle, :meth:`finish` when the mode ends."""

    def __init__(self, params: AutotuneParams | None = None) -> None:
        self.params = params or AutotuneParams()
        self.active = False
        self.done = False
        self.original: GainSet | None = None
        self.gains: GainSet | None = None
        self.fits: dict[str, AxisFit] = {}

    # Life cycle ------------------------------------------------------------------------
    def start(self, gains: GainSet, altitude_m: float, yaw_rad: float,
              control_period_s: float) -> tuple[tuple[Severity, str], ...]:
        """Begin a tune from a hover at ``altitude_m``, heading ``yaw_rad``."""
        self.active, self.done = True, False
        self.original = self.gains = gains
        self.fits = {}
        self._alt0, self._yaw0, self._period = altitude_m, yaw_rad, control_period_s
        self._t = 0.0
        self._queue = [(a, r) for a in self.params.axis_list()
                       for r in range(self.params.rounds)]
        self._probe: _Probe | None = None
        self._checks = 0
        self._sign = 1.0
        if not gains.cascade:
            self.active = False
            return ((Severity.WARNING, "AutoTune: needs a cascade gain set (CTL_CASCADE 1)"),)
        axes = ", ".join(self.params.axis_list())
        return ((Severity.INFO, f"AutoTune: started ({axes})"),)

    def finish(self, keep: bool) -> tuple[GainSet | None, tuple[tuple[Severity, str], ...]]:
        """End the tune: the gains to fly on (None: no tune ran) and what to say.
        ``keep`` (disarmed in AUTOTUNE) keeps finished gains; else the start's return."""
        if self.original is None or (not self.active and not self.done):
            return None, ()
        self.active = False
        if keep and self.done:
            return self.gains, ((Severity.NOTICE, "AutoTune: saved gains"),)
        self.gains = self.original
        return self.original, ((Severity.NOTICE, "AutoTune: gains restored"),)

    # Every cycle ----------------------------------------------------------------------
    def update(self, dt_s: float, euler_rad: tuple[float, float, float],
               rates_frd_rad_s: tuple[float, float, float], altitude_m: float,
               climb_rate_m_s: float, command: tuple[float, float, float, float]
               ) -> AutotuneStep:
        """One cycle: the set-point to fly and any gain change.

        ``command`` is the last cycle's commanded acceleration per axis: roll, pitch,
        yaw [rad/s^2] and vertical [m/s^2, up].
        """
        self._t += dt_s
        hold = Setpoint(altitude_m=self._alt0, yaw_rad=self._yaw0)
        if not self.active:
            return AutotuneStep(hold)
        tilt = math.acos(max(-1.0, min(1.0, math.cos(euler_rad[0]) * math.cos(euler_rad[1]))))
        if tilt > self.params.tilt_rad or abs(altitude_m - self._alt0) > self.params.height_m:
            return self._abort(tilt, altitude_m)
        if self._probe is None:
            return self._next_probe(hold)
        return self._record(hold, euler_rad, rates_frd_rad_s, altitude_m, climb_rate_m_s,
                            command)

    def _abort(self, tilt: float, altitude_m: float) -> AutotuneStep:
        self.active = False
        self.gains = self.original
        why = (f"tilt {math.degrees(tilt):.0f} deg" if tilt > self.params.tilt_rad
               else f"altitude {altitude_m - self._alt0:+.1f} m")
        return AutotuneStep(Setpoint(altitude_m=self._alt0, yaw_rad=self._yaw0),
                            gains=self.original, aborted=True,
                            events=((Severity.CRITICAL,
                                     f"AutoTune: left its band ({why}): gains restored"),))

    def _next_probe(self, hold: Setpoint) -> AutotuneStep:
        if not self._queue:
            self.active, self.done = False, True
            return AutotuneStep(hold, events=((Severity.NOTICE,
                                               "AutoTune: done, flying the new gains"),))
        axis, _ = self._queue[0]
        check = self._queue[0][1] < 0
        self._sign = -self._sign
        self._probe = _Probe(axis, self._sign, self._t, check=check)
        return AutotuneStep(hold)

    def _record(self, hold: Setpoint, euler, rates, altitude_m, climb, command
                ) -> AutotuneStep:
        probe = self._probe
        assert probe is not None
        p = self.params
        i = ("roll", "pitch", "yaw", "altitude").index(probe.axis)
        hold_s = p.hold_s * (2.0 if probe.axis == "altitude" else 1.0)
        size = {"roll": p.twitch_rad, "pitch": p.twitch_rad, "yaw": 1.5 * p.twitch_rad,
                "altitude": p.climb_m}[probe.axis] * probe.sign
        t = self._t - probe.start_s
        if t < _SETTLE_S:
            return AutotuneStep(hold)
        if t < _SETTLE_S + 2.0 * hold_s:
            stepped = t < _SETTLE_S + hold_s
            probe.command.append(command[i])
            probe.rate.append(climb if i == 3 else rates[i])
            value = altitude_m - self._alt0 if i == 3 else (
                euler[i] - self._yaw0 if i == 2 else euler[i])
            if probe.base is None:
                probe.base = value  # the response is measured from where it started
            if stepped:
                probe.response.append(math.remainder(value - probe.base, math.tau) / size)
            return AutotuneStep(self._twitch_setpoint(probe.axis, size if stepped else 0.0))
        self._probe = None
        return self._analyse(hold, probe)

    def _twitch_setpoint(self, axis: str, offset: float) -> Setpoint:
        alt, yaw = self._alt0, self._yaw0
        if axis == "roll":
            return Setpoint(altitude_m=alt, roll_rad=offset, yaw_rad=yaw)
        if axis == "pitch":
            return Setpoint(altitude_m=alt, pitch_rad=offset, yaw_rad=yaw)
        if axis == "yaw":
            return Setpoint(altitude_m=alt, yaw_rad=math.remainder(yaw + offset, math.tau))
        return Setpoint(altitude_m=alt + offset, yaw_rad=yaw)

    # Analysis -------------------------------------------------------------------------
    def _analyse(self, hold: Setpoint, probe: _Probe) -> AutotuneStep:
        axis = probe.axis
        if probe.check:
            return self._after_check(hold, probe)
        self._queue.pop(0)
        step = self._fit_and_place(hold, probe)
        if (axis in self.fits
                and not any(a == axis for a, _ in self._queue)):
            self._queue.insert(0, (axis, -1))  # the check twitch
        return step

    def _fit_and_place(self, hold: Setpoint, probe: _Probe) -> AutotuneStep:
        axis = probe.axis
        try:
            fit = fit_axis(probe.command, probe.rate, self._period)
        except ValueError as exc:
            return AutotuneStep(hold, events=((Severity.WARNING,
                                               f"AutoTune: {axis}: {exc}; gains kept"),))
        if fit.explained < 0.5:
            return AutotuneStep(hold, events=((Severity.WARNING,
                                               f"AutoTune: {axis}: poor fit "
                                               f"({fit.explained:.2f}); gains kept"),))
        self.fits[axis] = fit
        assert self.gains is not None
        try:
            placed = _place(axis, fit, self._period)
        except PlacementError as exc:
            return AutotuneStep(hold, events=((Severity.WARNING,
                                               f"AutoTune: {axis}: {exc}; gains kept"),))
        self.gains = _with_axis(self.gains, axis, _limited(axis_gains(self.gains, axis),
                                                           placed), fit)
        g = axis_gains(self.gains, axis)
        text = (f"AutoTune: {axis} gain {fit.gain:.2f} lag {fit.tau_s * 1e3:.0f} ms -> "
                f"P {g.kp:.3g} I {g.ki:.3g} D {g.kd:.3g} outer {g.ka:.3g}")
        return AutotuneStep(hold, gains=self.gains, events=((Severity.INFO, text),))

    def _after_check(self, hold: Setpoint, probe: _Probe) -> AutotuneStep:
        """The check twitch: lower the outer P while the overshoot exceeds AGGR."""
        overshoot = max(probe.response, default=0.0) - 1.0
        axis = probe.axis
        assert self.gains is not None
        if overshoot <= self.params.aggr or self._checks >= 3:
            self._queue.pop(0)
            self._checks = 0
            return AutotuneStep(hold, events=((Severity.INFO,
                                               f"AutoTune: {axis} done, overshoot "
                                               f"{100 * max(overshoot, 0.0):.1f} %"),))
        self._checks += 1
        g = axis_gains(self.gains, axis)
        self.gains = _with_axis(self.gains, axis, replace(g, ka=0.85 * g.ka), None)
        return AutotuneStep(hold, gains=self.gains, events=(
            (Severity.INFO, f"AutoTune: {axis} overshoot {100 * overshoot:.1f} %, outer P "
                            f"-> {0.85 * g.ka:.3g}"),))


def _place(axis: str, fit: AxisFit, period_s: float) -> AxisGains:
    """The reference poles placed for the fitted axis: with the rate D where the lag
    leaves room for it (a lag shorter than the reference's, e.g. yaw's reaction
    torque, would need a negative D: the fastest pole is then left to the lag)."""
    if axis == "altitude" or fit.tau_s <= _TAU_FLOOR_S:
        # the reference's loop gain back (see the module docstring); also where no lag
        # was resolved (yaw: the rotors' reaction torque acts at once, so the lag model
        # does not hold and a placement on it would be a guess)
        ref = axis_gains(GAIN_SETS["default"], axis)
        return AxisGains(ref.kp / fit.gain, ref.ki / fit.gain, ref.kd / fit.gain, ref.ka)
    plant = AxisPlant(fit.gain, fit.tau_s)
    poles = reference_poles(GAIN_SETS["default"], axis, period_s)
    if axis != "altitude":
        try:
            return place_cascade(plant, poles)
        except PlacementError:
            pass
    return place_cascade(plant, poles, use_d=False)


def _limited(old: AxisGains, new: AxisGains) -> AxisGains:
    """``new`` with each gain within a factor :data:`_MAX_STEP` of ``old`` (a zero gain
    may grow to what is asked)."""
    def lim(a: float, b: float) -> float:
        return b if a <= 0.0 else min(max(b, a / _MAX_STEP), a * _MAX_STEP)
    return AxisGains(lim(old.kp, new.kp), lim(old.ki, new.ki), lim(old.kd, new.kd),
                     lim(old.ka, new.ka))


def _with_axis(gains: GainSet, axis: str, g: AxisGains, fit: AxisFit | None) -> GainSet:
    """``gains`` with ``axis``'s cascade gains replaced (the collective's integrator
    limit raised to hold the fitted weight error, with room)."""
    pid = getattr(gains, axis)
    if axis == "altitude":
        limit = pid.integral_limit
        if fit is not None:
            limit = max(limit, 1.5 * abs(fit.bias) / fit.gain + 1.0)
        new_pid = replace(pid, kp=g.kp, ki=g.ki, integral_limit=limit)
        return replace(gains, altitude=new_pid, altitude_p_1_s=g.ka)
    i = ("roll", "pitch", "yaw").index(axis)
    angle = list(gains.angle_p_1_s)
    angle[i] = g.ka
    return replace(gains, **{axis: replace(pid, kp=g.kp, ki=g.ki, kd=g.kd)},
                   angle_p_1_s=(angle[0], angle[1], angle[2]))
