"""One control cycle of the flight controller, and the inputs it takes between cycles.

``FlightController.handle_sensor(msg)`` runs the cycle for one HIL_SENSOR sample
(any object with its fields): sensor intake -> estimator -> commander -> set-points
for the mode -> altitude/attitude control -> mixer, and returns the motor commands.
Time comes only from the samples' ``time_usec``. Sticks, guided set-points and
commands arrive between cycles through the other methods; the in-process runner and the
flight-controller process call exactly this code.

Robustness: ``handle_sensor`` never raises and never commands a motor outside [0, 1].
A malformed sample or one with an unusable time stamp is skipped (the motors keep their
last output); a new time base (``IntakeResult.rebased``) runs the commander at once,
which re-anchors its timers. The controllers run on IMU samples only: a cycle without
one keeps the last motor output (until the IMU failsafe stops the motors).

Failures: every cycle that runs the controllers also runs the failure detector
(`firmware_py.failure_detector`) on what the cycle saw and commanded; a new detection
goes to the commander (:meth:`Commander.report_failure`), which answers by
``CommanderParams.failure_action`` and ``impact_disarms`` at the next cycle. In a
failure descent the cycle flies LAND level at ``failure_descent_rate_m_s``, with no
heading to hold (the yaw set-point follows the estimate, so only the yaw rate is damped,
and the mixer gives up yaw first when the motors saturate).
``FlightController.failures`` holds the detections of the flight (reset on disarm).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from quadbase.mission_items import MISSION_TYPE_FENCE

from .autotune_flight import AutotuneFlight
from .commander import (
    Commander,
    CommanderInputs,
    CommanderOutput,
    CommanderParams,
    CommandResult,
    FailureAction,
    FlightMode,
    MavResult,
    Severity,
    VehicleState,
)
from .config import VehicleConfig
from .control import Controller, GainSet, Setpoint
from .estimation import Estimator, EstimatorParams
from .failure_detector import (
    Detection,
    DetectorStatus,
    FailureDetector,
    FailureDetectorParams,
    FailureKind,
)
from .geofence import Geofence, arming_check
from .guided import NavTarget
from .health import VehicleHealth, vehicle_health
from .home import Home, HomeKeeper
from .intake import IntakeParams, SensorIntake
from .laws import LAW_NAMES, LawDesignError, LawKind
from .laws.motor_out import MotorOutLaw, MotorOutParams, RotorLossWatch, design_for
from .laws.registry import law_factories
from .laws.selector import LawParams, LawSelector
from .messages import AltitudeEstimate, AttitudeEstimate, GpsSample
from .mission_store import MissionStore
from .mixer import NO_SATURATION, Mixer, MixerOutput
from .nav_modes import NavModes
from .online_estimation import HoverLearn, OnlineEstimationParams, OnlineEstimator
from .position_estimator import PositionEstimate
from .sysid import SysIdFlight

__all__ = ["ActuatorOutput", "FlightController", "LoopParams", "Sticks"]

# The enum members the cycle compares with, as module constants: on CPython 3.11 looking
# a member up on its Enum class costs ~0.16 us, a module global ~0.03 us, and a cycle
# makes up to ten such comparisons.
_GUIDED, _TAKEOFF, _LAND = FlightMode.GUIDED, FlightMode.TAKEOFF, FlightMode.LAND
_AUTOTUNE = FlightMode.AUTOTUNE
_STABILIZE, _ALT_HOLD = FlightMode.STABILIZE, FlightMode.ALT_HOLD
_ARMED, _FLYING = VehicleState.ARMED, VehicleState.FLYING
_LANDING = VehicleState.LANDING
_LEARN_OFF = HoverLearn.OFF
_AUTO, _LOITER, _POSHOLD = FlightMode.AUTO, FlightMode.LOITER, FlightMode.POSHOLD
_SYSTEMID = FlightMode.SYSTEMID
_NAV_MODES = frozenset({FlightMode.LOITER, FlightMode.POSHOLD, FlightMode.AUTO,
                        FlightMode.RTL, FlightMode.LAND, FlightMode.TAKEOFF})
"""Modes that fly on position control when there is a position estimate (GUIDED too,
with a horizontal target): see `firmware_py.nav_modes`."""
_FAILURE_DISABLED = FailureAction.DISABLED
_SIM_LOST_REFUSAL = "no sensor data (simulator lost)"


@dataclass(frozen=True)
class LoopParams:
    """Stick shaping and automatic-mode profiles.

    Attributes
    ----------
    max_tilt_rad : float
        Roll/pitch set-point at full stick [rad].
    max_yaw_rate_rad_s : float
        Yaw-rate set-point at full stick [rad/s].
    max_climb_rate_m_s, max_descent_rate_m_s : float
        ALT_HOLD climb rate at full throttle stick up/down [m/s].
    throttle_deadband : float
        ALT_HOLD: throttle stick within 0.5 +- this holds altitude.
    takeoff_speed_m_s : float
        Climb rate of the TAKEOFF altitude ramp [m/s].
    commander_every : int
        The commander (arming, modes, landing detection) runs every this many control
        cycles (5: 50 Hz at 250 Hz, like PX4's land detector); a request (arm, mode,
        take-off, ...) makes it run at the next cycle.
    """

    max_tilt_rad: float = math.radians(35.0)
    max_yaw_rate_rad_s: float = math.radians(150.0)
    max_climb_rate_m_s: float = 2.5
    max_descent_rate_m_s: float = 1.5
    throttle_deadband: float = 0.1
    takeoff_speed_m_s: float = 1.5
    commander_every: int = 5


@dataclass(frozen=True)
class Sticks:
    """RC-style inputs: throttle 0..1, roll/pitch/yaw -1..1 (pitch +1 = nose down)."""

    throttle: float = 0.0
    roll: float = 0.0
    pitch: float = 0.0
    yaw: float = 0.0


@dataclass(frozen=True, slots=True)
class ActuatorOutput:
    """What one cycle sends to the motors."""

    time_us: int
    commands: tuple[float, ...]
    armed: bool
    mixer: MixerOutput | None


def _law_kind(law: str | LawKind) -> LawKind:
    if isinstance(law, LawKind):
        return law
    if isinstance(law, str) and law in LAW_NAMES:
        return LAW_NAMES[law]
    raise ValueError(f"law: {law!r} is no control law (use one of {sorted(LAW_NAMES)})")


class FlightController:
    """The flight controller's core: everything but the transport.

    Parameters
    ----------
    vehicle : VehicleConfig
    gains : str or GainSet
        "default" or "report", or a custom :class:`~firmware_py.control.GainSet`.
    law : str or LawKind
        The control law that flies ("pid", "lqr", "lqg", "mpc", "smc"; ``CTRL_LAW``):
        the PID uses ``gains``; see :mod:`firmware_py.laws.selector`.
    law_params : LawParams, optional
        ``CTRL_*`` (``law`` given overrides its ``law``).
    law_settings : mapping LawKind -> params dataclass, optional
        Each law's parameters where not its defaults (``LQR_*``, ``LMPC_*``, ...).

    Attributes
    ----------
    guided : Setpoint
        The GUIDED set-point (see :meth:`set_guided`).
    setpoint : Setpoint or None
        What the controllers tracked in the last cycle (any mode; None while the motors
        are stopped or idle on the ground): what ATTITUDE_TARGET and
        POSITION_TARGET_LOCAL_NED report.
    status : CommanderOutput or None
        The commander's last output.
    malformed : int
        Samples skipped because they were not HIL_SENSOR-like (a field missing or of a
        type that is no number).
    missions : MissionStore
        The stored mission, fence and rally lists and the current mission item (written
        by the ground-station links, read by the navigator); kept across :meth:`reset`.
    """

    def __init__(
        self,
        vehicle: VehicleConfig,
        gains: str | GainSet = "default",
        intake: IntakeParams | None = None,
        estimator: EstimatorParams | None = None,
        commander: CommanderParams | None = None,
        loop: LoopParams | None = None,
        detector: FailureDetectorParams | None = None,
        law: str | LawKind = LawKind.PID,
        law_params: LawParams | None = None,
        law_settings: Mapping[LawKind, Any] | None = None,
        online: OnlineEstimationParams | None = None,
    ) -> None:
        self.vehicle = vehicle
        self.intake = SensorIntake(intake)
        self.estimator = Estimator(estimator)
        self.home_keeper = HomeKeeper(self.estimator.position_filter)
        self.commander = Commander(commander or CommanderParams())
        self.controller = Controller(gains, vehicle)
        kind = _law_kind(law)
        self.laws = LawSelector(vehicle, self.controller, law_factories(
            self.estimator.params.attitude.mag_declination_rad,
            1.0 / self.intake.params.dt_nominal_s),
                                self.commander.announce,
                                LawParams(kind, (law_params or LawParams()).blend_s),
                                law_settings)
        """The law that flies (``laws.law``; the PID controller is ``controller``)."""
        self.mixer = Mixer(vehicle)
        self.detector = FailureDetector(
            [r.position_frd_m for r in vehicle.rotors], detector,
            max_thrust_accel_m_s2=vehicle.max_thrust_per_rotor_n * len(vehicle.rotors)
            / vehicle.mass_kg)
        self.params = loop or LoopParams()
        self.motor_out_params = MotorOutParams()
        """MOUT_* parameters: flight on after a rotor is named dead (`laws.motor_out`)."""
        self.rotor_watch = RotorLossWatch(vehicle, self.motor_out_params)
        self.online = OnlineEstimator(vehicle, online)
        """Hover thrust and thrust/mass estimated in flight (MOT_HOVER_LEARN, HTE_*,
        EST_RLS_*; `firmware_py.online_estimation`); with MPC_USE_HTE the PID altitude
        loop flies on its hover thrust."""
        self.missions = MissionStore()  # kept across reset(), as autopilots keep missions
        self._n = len(vehicle.rotors)
        self.nav = NavModes(self)
        self.autotune = AutotuneFlight(self)
        """The AUTOTUNE mode (AUTOTUNE_* parameters: ``autotune.params``)."""
        self.sysid = SysIdFlight()
        """SYSTEMID (``sysid.params``: SID_*), the excitation flight (`firmware_py.sysid`)."""
        self.geofence = Geofence()
        """FENCE_* parameters (``geofence.params``) and the uploaded zones, rebuilt from
        ``missions`` when the fence list or home changes."""
        self._fence_key: tuple | None = None
        self.battery_voltage_v: float | None = None
        """The pack voltage of the last battery reading [V] (BATTERY_STATUS; None: none
        yet). Logged for parameter estimation; the control path does not read it."""
        self.reset()

    def reset(self) -> None:
        self.intake.reset()
        self.estimator.reset()
        self.home_keeper.reset()
        self.nav.reset()
        self.autotune.reset()
        self.sysid.stop()
        self.laws.reset()
        self.mixer.reset()
        self.detector.reset()
        self._reported = 0
        self._detector_armed = False
        self.motor_out: MotorOutLaw | None = None
        """The motor-out law while it flies (a rotor named dead), else None."""
        self.sticks: Sticks | None = None
        self.rc_lost = False
        self.sim_lost = False
        self._gcs_links: dict[object, bool] = {}
        self.malformed = 0
        self.guided = Setpoint(altitude_m=0.0)
        self._guided_flown = True  # the initial set-point is no target: GUIDED holds
        self._guided_entry_pending = False
        self._fence_breached = False
        self._prev_mode: FlightMode | None = None
        self.setpoint: Setpoint | None = None
        self._hold_alt_m: float | None = None
        self._hold_yaw_rad: float | None = None
        self._failsafe_alt_m: float | None = None
        self._takeoff_sp_m = 0.0
        self._prev_guided_alt_m: float | None = None
        self._last_mix: MixerOutput | None = None
        self._last_output = ActuatorOutput(0, (0.0,) * self._n, False, None)
        self.status: CommanderOutput | None = None
        self._commander_due = True
        self._gcs_lost_reported = False
        self.cycles = 0

    # Inputs between cycles -----------------------------------------------------------
    def set_sticks(self, sticks: Sticks | None) -> None:
        """New RC-style inputs (None: no RC)."""
        self.sticks = sticks

    def set_rc_lost(self, lost: bool) -> None:
        """RC input timed out (measured by the shell in wall time)."""
        if bool(lost) != self.rc_lost:
            self._commander_due = True
        self.rc_lost = bool(lost)

    def set_sim_lost(self, lost: bool) -> None:
        """The plant's sensor stream stopped (True) or is back (False), measured by the
        shell in wall time. Meanwhile every sensor counts as unhealthy (:meth:`health`,
        SYS_STATUS; the intake only judges the samples that arrive) and arming is
        refused."""
        self.sim_lost = bool(lost)

    def set_gcs_lost(self, lost: bool, source: object = None) -> None:
        """A ground-station link's heartbeat timed out (True) or is fresh (False),
        measured by the shell in wall time. With several links (``source`` tells them
        apart), the GCS counts as lost when every link that heard one has lost it."""
        self._gcs_links[source] = bool(lost)
        if self.gcs_lost != self._gcs_lost_reported:
            self._commander_due = True

    @property
    def gcs_lost(self) -> bool:
        """Every link that heard a ground station has lost its heartbeat."""
        links = self._gcs_links
        return bool(links) and all(links.values())

    def set_guided(self, sp: Setpoint) -> None:
        """Set-points for GUIDED mode (altitude [m, up, estimator frame], attitude [rad]).

        A set-point is kept until it has been flown: a vehicle that enters GUIDED in the
        air flies the set-point given since it last flew in GUIDED; with none (or only
        the one it already flew) it holds its altitude (the take-off target after a
        take-off) and heading, as ArduCopter does, instead of going back to an old one.

        Raises
        ------
        ValueError
            A non-finite value.
        """
        for name in ("altitude_m", "climb_rate_m_s", "roll_rad", "pitch_rad", "yaw_rad",
                     "yaw_rate_rad_s", "throttle"):
            value = getattr(sp, name)
            if value is not None and not math.isfinite(value):
                raise ValueError(f"set_guided: {name} must be finite, got {value!r}")
        self.guided = sp
        self._guided_flown = False
        self.nav.clear_target()

    def set_guided_target(self, target: NavTarget) -> None:
        """A GUIDED target with a horizontal part (`firmware_py.guided.NavTarget`, the
        navigator's frames): flown on position control while there is a position
        estimate; ``NavTarget()`` holds where the vehicle is.

        Raises
        ------
        ValueError
            A non-finite value.
        """
        for name in target.__slots__:
            value = getattr(target, name)
            if value is not None and not math.isfinite(value):
                raise ValueError(f"set_guided_target: {name} must be finite, got {value!r}")
        self.nav.set_target(target)
        self._guided_flown = True  # the attitude set-point is not what GUIDED flies now

    def set_speed(self, speed_m_s: float) -> None:
        """The horizontal cruise speed of go-tos and missions from now on [m/s]
        (MAV_CMD_DO_CHANGE_SPEED); capped at MPC_XY_VEL_MAX.

        Raises
        ------
        ValueError
            Not a finite number > 0.
        """
        if not (isinstance(speed_m_s, (int, float)) and math.isfinite(speed_m_s)
                and speed_m_s > 0.0):
            raise ValueError(f"set_speed: speed_m_s must be a finite number > 0, got "
                             f"{speed_m_s!r}")
        self.nav.flight.goto.set_cruise_speed(float(speed_m_s))

    @property
    def navigator(self):
        """The mission executor and RTL (`firmware_py.navigator.Navigator`)."""
        return self.nav.navigator

    @property
    def position_flight(self):
        """Position control and set-point shaping (`firmware_py.position_flight`)."""
        return self.nav.flight

    def fence(self) -> Geofence:
        """The geofence now: the FENCE_* parameters with the stored fence list placed
        around the present home."""
        home = self.home
        store = self.missions
        key = (store.version(MISSION_TYPE_FENCE), home)  # the zones' inputs; params ride along
        if key != self._fence_key and home is not None:
            self._fence_key = key
            self.geofence = Geofence.from_items(
                store.items(MISSION_TYPE_FENCE), (home.lat_deg, home.lon_deg, home.alt_amsl_m),
                self.geofence.params)
        return self.geofence

    def _relative_position(self) -> tuple[float, float, float] | None:
        """North, east from home and height above home [m], or None."""
        pos, home, alt = self.estimator.position, self.home, self.estimator.altitude
        if pos is None or not pos.valid or home is None or alt is None:
            return None
        return (pos.north_m - home.north_m, pos.east_m - home.east_m,
                alt.altitude_m - home.ref_altitude_m)

    def _check_fence(self, status: CommanderOutput) -> None:
        """At the commander's rate, in the air: a new breach gets FENCE_ACTION (RTL or
        LAND; report only)."""
        p = self.geofence.params
        if not p.enabled or status.state not in (_FLYING, VehicleState.LANDING):
            self._fence_breached = False
            return
        where = self._relative_position()
        if where is None:  # no position: the position modes' own failsafe applies
            return
        st = self.fence().check(*where)
        if st.ok:
            self._fence_breached = False
            return
        if self._fence_breached:
            return
        self._fence_breached = True
        self.commander.fence_breach(
            f"Fence breached ({st.which}, {st.distance_outside_m:.1f} m)", p.action)
        self._commander_due = True

    @property
    def fence_breached(self) -> bool:
        """The vehicle is outside its geofence (checked in the air, FENCE_ENABLE set)."""
        return self._fence_breached

    @property
    def guided_pending(self) -> bool:
        """GUIDED was entered with an attitude/altitude set-point given that it had not
        flown yet (so it flies that, not a position hold)."""
        return self._guided_entry_pending

    @property
    def position_setpoint(self):
        """What position control flew in the last cycle (north/east in the estimator's
        local frame), or None when no position mode flies."""
        return self.nav.flown

    def handle_gps(self, sample: GpsSample) -> None:
        """Validate a GPS sample; an accepted one goes to the estimator (horizontal
        position, GPS-aided attitude) and the first that gives a valid position sets
        home."""
        accepted = self.intake.update_gps(sample)
        if accepted is not None:
            self.estimator.update_gps(accepted)
            self.home_keeper.gps_fix(accepted, self._ground_altitude_m())

    def arm(self, force: bool = False) -> CommandResult:
        """Arm (see :meth:`Commander.request_arm`); refused, even forced, while the plant
        is lost (nothing can fly without sensor data)."""
        if self.sim_lost and not self.commander.armed:
            return CommandResult(False, f"Arming denied: {_SIM_LOST_REFUSAL}",
                                 MavResult.TEMPORARILY_REJECTED)
        self._commander_due = True
        fence = None if force else self._fence_refusal()
        if fence is not None:
            return CommandResult(False, f"Arming denied: {fence}",
                                 MavResult.TEMPORARILY_REJECTED)
        return self.commander.request_arm(force)

    def arming_refusal(self) -> str | None:
        """Why an arm request would be refused now (None: it would be accepted)."""
        if self.sim_lost and not self.commander.armed:
            return _SIM_LOST_REFUSAL
        return self.commander.arming_refusal() or self._fence_refusal()

    def _fence_refusal(self) -> str | None:
        if self.commander.armed or not self.geofence.params.enabled:
            return None
        return arming_check(self.fence(), self._relative_position())

    def disarm(self, force: bool = False) -> CommandResult:
        self._commander_due = True
        return self.commander.request_disarm(force)

    def set_mode(self, mode: FlightMode) -> CommandResult:
        self._commander_due = True
        new = FlightMode.parse(mode)
        if new is _SYSTEMID:
            refusal = self.sysid.refusal(self.commander.state)
            if refusal is not None:
                return refusal
        result = self.commander.request_mode(mode)
        if result.accepted and new is _AUTO:
            self.nav.restart_mission()
        if result.accepted and new is _SYSTEMID:
            self.sysid.request()
        return result

    def takeoff(self, altitude_m: float, then: FlightMode | None = None) -> CommandResult:
        self._commander_due = True
        return self.commander.request_takeoff(altitude_m, then)

    def land(self) -> CommandResult:
        self._commander_due = True
        return self.commander.request_land()

    def set_home(self, lat_deg: float, lon_deg: float, alt_amsl_m: float) -> Home:
        """Move home to a place (MAV_CMD_DO_SET_HOME with a location); see
        :meth:`HomeKeeper.set_home`.

        Raises
        ------
        ValueError
            A bad coordinate, or no GPS fix yet to place home against.
        """
        alt = self.estimator.altitude
        return self.home_keeper.set_home(lat_deg, lon_deg, alt_amsl_m,
                                         alt.altitude_m if alt is not None else 0.0)

    def set_home_here(self) -> Home | None:
        """Home at the current position (MAV_CMD_DO_SET_HOME, use current); None and
        unchanged without a valid position estimate."""
        return self.home_keeper.set_here(self._ground_altitude_m())

    def set_home_local(self, north_m: float, east_m: float, altitude_m: float) -> Home | None:
        """Move home to a point in the navigator's frames (a mission's DO_SET_HOME);
        None and unchanged when it cannot be placed."""
        home = self.home
        projection = self.estimator.position_filter.projection
        if home is None or projection is None:
            return None
        lat, lon, _ = projection.to_geodetic(north_m, east_m, 0.0)
        try:
            return self.set_home(lat, lon, home.alt_amsl_m + (altitude_m - home.ref_altitude_m))
        except ValueError:
            return None

    def _ground_altitude_m(self) -> float:
        """The commander's ground reference (before its first run: the altitude)."""
        status = self.status
        if status is not None:
            return status.ground_altitude_m
        alt = self.estimator.altitude
        return alt.altitude_m if alt is not None else 0.0

    # Readings ------------------------------------------------------------------------
    @property
    def attitude(self) -> AttitudeEstimate | None:
        return self.estimator.attitude

    @property
    def altitude(self) -> AltitudeEstimate | None:
        return self.estimator.altitude

    @property
    def position(self) -> PositionEstimate | None:
        """Horizontal estimate (local frame from the estimator's origin; None before the
        first good GPS fix); check ``valid`` before flying on it."""
        return self.estimator.position_filter.estimate

    @property
    def home(self) -> Home | None:
        """Home (None before the first valid position estimate); set again at every
        arming and by :meth:`set_home` / :meth:`set_home_here`."""
        return self.home_keeper.home

    def health(self) -> VehicleHealth:
        """What is healthy now, for SYS_STATUS (see :mod:`firmware_py.health`)."""
        return vehicle_health(
            self.intake.health, ahrs_converged=self.estimator.attitude_filter.converged,
            baro_in_use=not self.estimator.altitude_filter.baro_fallback,
            failures=self.detector.status, sim_lost=self.sim_lost)

    @property
    def failures(self) -> DetectorStatus:
        """The failure detector's detections of this flight (oldest first; cleared when
        the vehicle disarms)."""
        return self.detector.status

    @property
    def output(self) -> ActuatorOutput:
        return self._last_output

    @property
    def collective_thrust_norm(self) -> float:
        """Collective thrust of the last cycle as a fraction of full thrust [0..1]."""
        mix = self._last_mix
        if mix is None:
            return 0.0
        thrust = mix.allocated[0] / (self.vehicle.max_thrust_per_rotor_n * self._n)
        return min(max(thrust, 0.0), 1.0)

    # The cycle -----------------------------------------------------------------------
    def handle_sensor(self, msg) -> ActuatorOutput:
        """Run one control cycle for a HIL_SENSOR sample; never raises on bad data."""
        try:
            result = self.intake.update(msg)
        except (AttributeError, TypeError, ValueError, OverflowError):
            self.malformed += 1  # not a HIL_SENSOR: nothing to learn from it
            return self._last_output
        if not result.time_ok:
            return self._last_output
        if result.rebased:
            self._commander_due = True
        att, alt = self.estimator.update(result)
        dt = result.dt_s
        status = self.status
        if (status is None or self._commander_due
                or self.cycles % self.params.commander_every == 0):
            self._commander_due = False
            status = self.status = self.commander.update(
                self._commander_inputs(result, att, alt))
            self._check_fence(status)
            self.home_keeper.on_status(status.armed, status.ground_altitude_m)
        self.cycles += 1
        if not status.armed and self._detector_armed:
            self.detector.reset()  # a new flight starts with no detections
            self._reported = 0
            self.motor_out = None
        self._detector_armed = status.armed
        self._estimate_online(status, result, att, alt, dt)
        entered_guided = status.mode is _GUIDED and self._prev_mode is not _GUIDED
        if entered_guided:
            self._guided_entry_pending = not self._guided_flown
        self._prev_mode = status.mode
        if self.autotune.session:
            self.autotune.watch(status)
        if not status.armed or att is None or alt is None:
            return self._idle(result.time_us, armed=status.armed)
        if status.state is _ARMED and not self._wants_to_fly(status):
            return self._idle(result.time_us, armed=True)
        if result.imu is None and self._last_mix is not None:
            return self._last_output  # no new attitude: hold the output (IMU failsafe)
        if status.mode is _GUIDED and status.state is _FLYING:
            self._fly_guided(status, att, alt, entered_guided)
        if status.failsafe_hold:
            sp = self._failsafe_setpoint(att, alt)
        else:
            self._failsafe_alt_m = None
            nav = self.nav
            mode = status.mode
            if mode in _NAV_MODES or nav.active or (
                    mode is _GUIDED and nav.target is not None):
                sp = nav.setpoint(status, att, alt, self.estimator.position, dt) or (
                    self._setpoint(status, att, alt, dt))
            else:
                sp = self._setpoint(status, att, alt, dt)
        sysid = self.sysid
        if sysid.active or status.mode is _SYSTEMID:
            sp = sysid.setpoint(self, status, att, alt, sp, result.time_us)
        self.setpoint = sp
        if self.motor_out is not None:  # a dead rotor: the motor-out law drives the motors
            return self._fly_motor_out(result.time_us, att, alt, sp, dt)
        laws = self.laws
        law: LawSelector | Controller = self.controller
        if laws.guarded:  # another law than the PID flies, or a switch blends
            laws.observe(result)
            law = laws
        u = law.update(
            sp, (att.roll_rad, att.pitch_rad, att.yaw_rad), att.rates_frd_rad_s,
            alt.altitude_m, alt.climb_rate_m_s, dt, self._last_mix.limits if self._last_mix
            else None,
        )
        if self.autotune.session:
            self.autotune.observe(u, att)
        if sysid.active:  # SYSTEMID's mixer-axis excitation
            u = sysid.mix(u)
        mix = self.mixer.update(*u, armed=True)
        self._last_mix = mix
        self._last_output = ActuatorOutput(result.time_us, mix.commands, True, mix)
        self._watch_failures(result, att, alt, sp, mix)
        return self._last_output

    def _estimate_online(self, status: CommanderOutput, result, att, alt, dt: float) -> None:
        """Feed the online estimators (`firmware_py.online_estimation`) the cycle's
        IMU sample and the last commands; under MPC_USE_HTE the PID altitude loop's
        mass follows the hover thrust (back to the configured one without it)."""
        online = self.online
        if online.params.hover_learn is _LEARN_OFF and not online.learning:
            pid = self.controller
            if isinstance(pid, Controller) and (
                    pid.altitude.mass_kg != self.vehicle.mass_kg
                    or online.params.use_hover_estimate):
                self._fly_hover_estimate(online)
            return
        if att is not None and alt is not None:
            pos = self.estimator.position
            speed_xy = 0.0 if pos is None else math.hypot(pos.vel_north_m_s, pos.vel_east_m_s)
            imu = result.imu
            online.update(status.armed, status.state is _FLYING or status.state is _LANDING,
                          alt.altitude_m - status.ground_altitude_m, alt.climb_rate_m_s,
                          speed_xy, None if imu is None else imu.accel_frd_m_s2,
                          att.roll_rad, att.pitch_rad, self._last_output.commands, dt)
        self._fly_hover_estimate(online)

    def _fly_hover_estimate(self, online: OnlineEstimator) -> None:
        """The PID altitude loop's mass: from the hover thrust under MPC_USE_HTE, else
        the configured one (changed bumplessly). Nothing while another object stands in
        for the PID controller (a study's or a test's law in ``controller``)."""
        if not isinstance(self.controller, Controller):
            return
        vehicle = self.vehicle
        mass = vehicle.mass_kg
        if online.params.use_hover_estimate:
            mass = (online.feedforward_hover_thrust() * self._n
                    * vehicle.max_thrust_per_rotor_n / vehicle.gravity_m_s2)
        altitude = self.controller.altitude
        if altitude.mass_kg != mass:
            altitude.set_mass_kg(mass)

    def _watch_failures(self, result, att, alt, sp: Setpoint, mix: MixerOutput) -> None:
        """Run the failure detector on this cycle; hand new detections to the commander."""
        p = self.commander.params
        if p.failure_action is _FAILURE_DISABLED and not p.impact_disarms:
            return
        if self.motor_out_params.enabled:
            self._watch_rotors(att, alt, mix, result.dt_s, result.time_us)
            if self.motor_out is not None:
                return
        imu = result.imu
        limits = mix.limits  # interned: NO_SATURATION is the unsaturated case
        status = self.detector.observe(
            result.time_us, att.roll_rad, att.pitch_rad, att.rates_frd_rad_s,
            (sp.roll_rad, sp.pitch_rad), mix.commands,
            limits is not NO_SATURATION and limits != NO_SATURATION, alt.altitude_m,
            alt.climb_rate_m_s, None if imu is None else imu.accel_frd_m_s2)
        detections = status.detections
        if len(detections) > self._reported:
            for detection in detections[self._reported:]:
                self.commander.report_failure(detection)
                self._engage_motor_out(detection)
            self._reported = len(detections)
            self._commander_due = True

    # Motor-out flight (firmware_py.laws.motor_out) ---------------------------------------
    def _engage_motor_out(self, detection) -> None:
        """A motor failure that names its rotor: the motor-out law takes over (if
        MOUT_ENABLED, armed and in the air); a vehicle it cannot design for says so."""
        p = self.motor_out_params
        status = self.status
        if (self.motor_out is not None or not p.enabled or detection.motor_index is None
                or detection.kind is not FailureKind.MOTOR_FAILURE or status is None
                or status.state not in (_FLYING, VehicleState.LANDING)
                or not self.commander.armed):
            return
        try:
            self.motor_out = MotorOutLaw(self.vehicle, detection.motor_index, p)
            self.motor_out.ground_altitude_m = status.ground_altitude_m
        except LawDesignError as exc:
            self.commander.announce(Severity.CRITICAL, f"Motor-out flight refused: {exc}")

    def prepare_motor_out(self) -> None:
        """Design the motor-out law for every rotor now (the flight-controller process
        calls it before it flies: a real-time loop must not wait for the solver when a
        rotor dies). A rotor it cannot design for is refused when it is named."""
        if not self.motor_out_params.enabled or len(self.vehicle.rotors) != 4:
            return
        for i in range(len(self.vehicle.rotors)):
            try:
                design_for(self.vehicle, i, self.motor_out_params)
            except LawDesignError:
                pass

    def _watch_rotors(self, att, alt, mix: MixerOutput, dt: float, time_us: int) -> None:
        """The fast rotor-loss watch (`laws.motor_out.RotorLossWatch`), in the air only
        (the ground holds a vehicle against its torques)."""
        if self.rotor_watch.params is not self.motor_out_params:  # MOUT_LOSS_* changed
            self.rotor_watch = RotorLossWatch(self.vehicle, self.motor_out_params)
        lost = self.rotor_watch.observe(att.rates_frd_rad_s, mix.thrust_n, dt)
        status, det = self.status, self.detector
        if (lost is None or status is None
                or alt.altitude_m - status.ground_altitude_m < self._ROTOR_WATCH_MIN_M
                or det.status.first(FailureKind.MOTOR_FAILURE) is not None):
            return
        detection = Detection(FailureKind.MOTOR_FAILURE, time_us, time_us, lost,
                              "torque lost")
        det.status = DetectorStatus((*det.status.detections, detection))  # fc.failures
        self._reported = len(det.status.detections)
        self.commander.report_failure(detection)
        self._engage_motor_out(detection)
        self._commander_due = True

    _ROTOR_WATCH_MIN_M = 1.0
    """Height above the ground reference [m] below which the rotor-loss watch is not
    acted on."""

    def _fly_motor_out(self, time_us: int, att, alt, sp: Setpoint, dt: float) -> ActuatorOutput:
        """A cycle of the motor-out law: its motor commands go out (no mixer, no
        failure detector: its checks assume a vehicle that holds its heading)."""
        law = self.motor_out
        assert law is not None
        law.update(sp, (att.roll_rad, att.pitch_rad, att.yaw_rad), att.rates_frd_rad_s,
                   alt.altitude_m, alt.climb_rate_m_s, dt)
        if law.events:
            for severity, text in law.events:
                self.commander.announce(severity, text)
            law.events.clear()
            if law.touched_down:
                self.commander.disarm_on_ground("Disarmed: motor-out landing")
            self._commander_due = True
        mix = law.output
        assert mix is not None
        self._last_mix = mix
        self._last_output = ActuatorOutput(time_us, mix.commands, True, mix)
        return self._last_output

    def guided_base(self) -> Setpoint:
        """The set-point a partial GUIDED target (only an altitude, only an attitude)
        builds on: the guided set-point while GUIDED is being flown or once one was
        given that has not been flown yet; else (in another mode, during a take-off,
        just after a switch) holding the current altitude (the take-off target while
        taking off) and heading, which is what entering GUIDED would do."""
        att, alt, status = self.attitude, self.altitude, self.status
        nav_altitude = self.nav.target_altitude_m()
        if nav_altitude is not None and att is not None:  # GUIDED flies a position target
            return Setpoint(altitude_m=nav_altitude, yaw_rad=att.yaw_rad)
        if (self._prev_mode is _GUIDED or not self._guided_flown or att is None
                or alt is None or status is None):
            return self.guided
        return _hold(status, att, alt)

    def _fly_guided(self, status: CommanderOutput, att, alt, entered: bool) -> None:
        """A GUIDED cycle in the air: entered without a new set-point, hold altitude and
        heading (see :meth:`set_guided`); the set-point in force counts as flown."""
        if entered and self._guided_flown:
            self.guided = _hold(status, att, alt)
            self._prev_guided_alt_m = None
        self._guided_flown = True

    def _idle(self, time_us: int, armed: bool) -> ActuatorOutput:
        """Motors at idle (armed) or stopped; controllers held at rest on the ground."""
        self.setpoint = None
        self.nav.idle()
        self.sysid.stop()
        self.laws.reset()
        self._last_mix = None
        self._hold_alt_m = None
        self._hold_yaw_rad = None
        self._failsafe_alt_m = None
        self.rotor_watch.reset()
        commands = self.mixer.update(0.0, 0.0, 0.0, 0.0, armed=True).commands if armed else (
            (0.0,) * self._n
        )
        self._last_output = ActuatorOutput(time_us, tuple(commands), armed, None)
        return self._last_output

    def _wants_to_fly(self, status: CommanderOutput) -> bool:
        """On the ground and armed: does the mode ask for thrust?"""
        mode = status.mode
        if mode is _TAKEOFF:
            return True
        if mode is _AUTO:
            return self.nav.wants_to_fly_auto()
        if mode is _GUIDED:
            target = self.nav.target
            if target is not None:
                return target.altitude_m is None or target.altitude_m > (
                    status.ground_altitude_m + 0.05)
            return self.guided.altitude_m is None or self.guided.altitude_m > 0.05
        s = None if self.rc_lost else self.sticks
        if s is None:
            return False
        if mode is _STABILIZE:
            return s.throttle > 0.05
        if mode is _ALT_HOLD or mode is _LOITER or mode is _POSHOLD:
            return s.throttle > 0.5 + self.params.throttle_deadband
        return False

    def _commander_inputs(self, result, att, alt) -> CommanderInputs:
        health = result.health
        imu_reason = "" if health.imu_healthy else _why(health.accel, "accel") or _why(
            health.gyro, "gyro")
        reason = "" if health.imu_healthy else "IMU unhealthy"
        if not health.mag.healthy:
            reason = "compass unhealthy"
        if not health.baro.healthy:
            reason = "barometer unhealthy"
        gcs_lost = self.gcs_lost
        self._gcs_lost_reported = gcs_lost
        return CommanderInputs(
            time_us=result.time_us,
            estimator_converged=att is not None and self.estimator.attitude_filter.converged,
            roll_rad=att.roll_rad if att is not None else 0.0,
            pitch_rad=att.pitch_rad if att is not None else 0.0,
            sensors_healthy=not reason,
            altitude_m=alt.altitude_m if alt is not None else 0.0,
            climb_rate_m_s=alt.climb_rate_m_s if alt is not None else 0.0,
            thrust_cmd_norm=self.collective_thrust_norm,
            throttle_stick_norm=_stick01(self.sticks.throttle) if self.sticks else None,
            rc_lost=self.rc_lost,
            sensors_reason=reason,
            imu_healthy=health.imu_healthy,
            baro_healthy=health.baro.healthy,
            mag_healthy=health.mag.healthy,
            imu_reason=imu_reason,
            baro_reason=health.baro.reason,
            mag_reason=health.mag.reason,
            gcs_lost=gcs_lost,
            rebased=result.rebased,
            position_valid=self._position_valid(),
            landing=self.nav.landing,
        )

    def _position_valid(self) -> bool:
        pos = self.estimator.position
        return pos is not None and pos.valid and self.home is not None

    def _failsafe_setpoint(self, att, alt) -> Setpoint:
        """A link-loss hold: the altitude and heading of its start, level."""
        if self._failsafe_alt_m is None:
            self._failsafe_alt_m = alt.altitude_m
        return Setpoint(altitude_m=self._failsafe_alt_m, roll_rad=0.0, pitch_rad=0.0,
                        yaw_rad=self._hold_yaw(att.yaw_rad))

    # Set-points per mode -------------------------------------------------------------
    def _setpoint(self, status: CommanderOutput, att, alt, dt: float) -> Setpoint:
        mode = status.mode
        if mode is _GUIDED:
            self._hold_yaw_rad = None  # a later LAND or hold keeps the heading of then
            return self._guided_setpoint(dt)
        if mode is _TAKEOFF:
            return self._takeoff_setpoint(status, att, alt, dt)
        if mode is _LAND and status.failure_descent:  # level, no heading to hold
            rate = self.commander.params.failure_descent_rate_m_s
            return Setpoint(altitude_m=None, climb_rate_m_s=-rate, yaw_rad=att.yaw_rad)
        if mode is _AUTOTUNE:
            return self.autotune.setpoint(status, att, alt, dt)
        if mode is _LAND:
            yaw = self._hold_yaw(att.yaw_rad)
            rate = self.commander.params.land_descent_rate_m_s
            return Setpoint(altitude_m=None, climb_rate_m_s=-rate, yaw_rad=yaw)
        return self._stick_setpoint(mode, att, alt)

    def _guided_setpoint(self, dt: float) -> Setpoint:
        """The guided set-point, with the climb rate of a moving altitude set-point as
        feed-forward (a ramp is tracked without lag; a jump, faster than any climb,
        gets none)."""
        sp = self.guided
        prev, self._prev_guided_alt_m = self._prev_guided_alt_m, sp.altitude_m
        if sp.altitude_m is None or prev is None or dt <= 0.0 or sp.climb_rate_m_s:
            return sp
        rate = (sp.altitude_m - prev) / dt
        if rate == 0.0 or not (
            -self.params.max_descent_rate_m_s <= rate <= self.params.max_climb_rate_m_s
        ):
            return sp
        return Setpoint(sp.altitude_m, rate, sp.roll_rad, sp.pitch_rad, sp.yaw_rad,
                        sp.yaw_rate_rad_s, sp.throttle)

    def hold_yaw(self, yaw_rad: float) -> float:
        """The heading held since a mode began (the present one at first) [rad]."""
        return self._hold_yaw(yaw_rad)

    def stick_setpoint_for(self, mode: FlightMode, att, alt) -> Setpoint:
        """The set-point the sticks give in ``mode`` (LOITER takes ALT_HOLD's vertical
        and yaw)."""
        return self._stick_setpoint(mode, att, alt)

    def stick_horizontal(self) -> tuple[float, float]:
        """Stick forward (pitch stick, +1 = nose down) and right (roll) in [-1, 1];
        centred without RC."""
        s = self.sticks
        if s is None or self.rc_lost:
            return 0.0, 0.0
        return _clamp1(s.pitch), _clamp1(s.roll)

    def task_setpoint(self, status: CommanderOutput, att, alt, dt: float) -> Setpoint:
        """LAND's or TAKEOFF's own set-point (their vertical and heading)."""
        return self._setpoint(status, att, alt, dt)

    def _hold_yaw(self, yaw_rad: float) -> float:
        if self._hold_yaw_rad is None:
            self._hold_yaw_rad = yaw_rad
        return self._hold_yaw_rad

    def _takeoff_setpoint(self, status, att, alt, dt) -> Setpoint:
        target = status.takeoff_target_m if status.takeoff_target_m is not None else 2.5
        if self._hold_alt_m is None:
            self._takeoff_sp_m = alt.altitude_m
        self._takeoff_sp_m = min(target, self._takeoff_sp_m + self.params.takeoff_speed_m_s * dt)
        self._hold_alt_m = target
        return Setpoint(
            altitude_m=self._takeoff_sp_m,
            climb_rate_m_s=self.params.takeoff_speed_m_s if self._takeoff_sp_m < target else 0.0,
            yaw_rad=self._hold_yaw(att.yaw_rad),
        )

    def _stick_setpoint(self, mode: FlightMode, att, alt) -> Setpoint:
        p = self.params
        s = self.sticks
        if s is None or (self.rc_lost and mode is _ALT_HOLD):  # centred
            throttle, roll_in, pitch_in, yaw_in = (
                0.5 if mode is _ALT_HOLD else 0.0), 0.0, 0.0, 0.0
        else:
            throttle, roll_in, pitch_in, yaw_in = s.throttle, s.roll, s.pitch, s.yaw
        roll = _clamp1(roll_in) * p.max_tilt_rad
        pitch = -_clamp1(pitch_in) * p.max_tilt_rad
        yaw_rad: float = 0.0
        yaw_rate: float | None = None
        if abs(yaw_in) > 0.02:
            self._hold_yaw_rad = None
            yaw_rate = _clamp1(yaw_in) * p.max_yaw_rate_rad_s
        else:
            yaw_rad = self._hold_yaw(att.yaw_rad)
        throttle = min(max(throttle, 0.0), 1.0)
        if mode is _STABILIZE:
            return Setpoint(0.0, 0.0, roll, pitch, yaw_rad, yaw_rate, throttle)
        # ALT_HOLD: throttle stick -> climb rate outside the dead-band, hold inside it.
        offset = throttle - 0.5
        band = p.throttle_deadband
        if abs(offset) <= band:
            if self._hold_alt_m is None:
                self._hold_alt_m = alt.altitude_m
            return Setpoint(self._hold_alt_m, 0.0, roll, pitch, yaw_rad, yaw_rate, None)
        self._hold_alt_m = None
        scale = (abs(offset) - band) / (0.5 - band)
        rate = scale * (p.max_climb_rate_m_s if offset > 0 else -p.max_descent_rate_m_s)
        return Setpoint(None, rate, roll, pitch, yaw_rad, yaw_rate, None)


def _hold(status: CommanderOutput, att: AttitudeEstimate, alt: AltitudeEstimate) -> Setpoint:
    """Hold the altitude (the take-off target after or during a take-off) and heading."""
    target = status.takeoff_target_m
    return Setpoint(altitude_m=alt.altitude_m if target is None else target,
                    yaw_rad=att.yaw_rad)


def _why(status, name: str) -> str:
    return "" if status.healthy else f"{name} {status.reason}"


def _clamp1(v: float) -> float:
    if v != v:
        return 0.0
    return -1.0 if v < -1.0 else (1.0 if v > 1.0 else v)


def _stick01(v: float) -> float:
    if v != v:
        return 0.0
    return 0.0 if v < 0.0 else (1.0 if v > 1.0 else v)
