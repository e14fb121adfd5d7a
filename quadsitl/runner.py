"""In-process closed loop: plant + sensors + flight-controller core in lockstep.

Each control period the plant's sensors are sampled into HIL_SENSOR fields, the flight
controller's cycle (the same :class:`firmware_py.loop.FlightController` the FC process
runs) turns them into motor commands, and the plant advances one control period at its
physics rate with those commands. Nothing but sensor samples reaches the controller.

The procedure (warm-up on the ground, take-off and settling for a hovering start, the
scenario's set-points and events at their times) is
:class:`firmware_py.scenario_driver.ScenarioDriver`, the same object the flight-controller
process runs on the HIL_SENSOR times it receives (`quadsitl.stack_runner`), and the log
is the same :class:`firmware_py.flight_log.FlightLog`. With ``wire_precision`` (default)
the sensor fields and motor commands are rounded to float32 as MAVLink carries them, so
an in-process run is bit-identical in its control path (estimate, set-points, ESC
commands) to the same run through the plant and flight-controller processes; with
``truth="hil"`` the true state is also logged through HIL_STATE_QUATERNION's resolution,
as the FC process logs it, and the whole time series is identical.

The flight controller is told the airframe's constants (mass, geometry, maximum thrust,
thrust model, inertia) the way a user configures a real one: see
:func:`vehicle_config_for`.
"""

from __future__ import annotations

import math
import struct
import time
from collections.abc import Callable
from dataclasses import dataclass, field, replace

import numpy as np

from firmware_py.build import build_flight_controller
from firmware_py.flight_log import FlightLog
from firmware_py.intake import gps_sample_from_hil_gps
from firmware_py.laws import LAW_NAMES, LawKind
from firmware_py.laws.mpc import MpcParams
from firmware_py.loop import FlightController
from firmware_py.scenario_driver import Phase, ProcedureParams, ScenarioDriver, mode_from_name
from quadbase.fault_wire import Unsupported, fault_command, fault_command_faults
from quadbase.faults import BatterySag, MotorFault, describe
from quadbase.geo import LocalProjection
from quadbase.hil_messages import HilSensor, state_from_hil_state_quaternion
from quadbase.scenario import Environment, Scenario, load_scenario
from simulator.airframe import Airframe, get_airframe
from simulator.build import build_plant
from simulator.environment import TURBULENCE_W20_KT, WindParams
from simulator.hil_config import ServerConfig
from simulator.hil_fields import battery_status, hil_gps, hil_sensor_fields, hil_state_quaternion
from simulator.plant import Plant

from .param_files import apply_params, read_param_file
from .vehicles import vehicle_config_for

__all__ = ["Interrupted", "LockstepLoop", "RunConfig", "RunStoppedError", "RunResult",
           "WEAK_MOTOR_INDEX", "config_for_scenario", "interrupt_name", "mode_from_name",
           "plant_airframe", "run_scenario", "scenario_wind", "vehicle_config_for",
           "wind_from_speed"]

TRUTH_SOURCES = ("exact", "hil")
_F32_13 = struct.Struct("<13f")  # HIL_SENSOR's float fields, xacc .. temperature
_F32_4 = struct.Struct("<4f")
_F32_3 = struct.Struct("<3f")


BATTERY_RATE_HZ = ServerConfig().battery_rate_hz
"""How often the flight controller gets a battery reading [Hz of sensor time], as the
plant process sends BATTERY_STATUS."""
_CELL_UNKNOWN = 0xFFFF  # BATTERY_STATUS.voltages: no such cell

WEAK_MOTOR_INDEX = 0
"""The motor (ESC output, 0-based) that ``RunConfig.motor_efficiency`` weakens."""


def battery_voltage_v(plant: Plant) -> float:
    """The pack voltage [V] the flight controller reads from the plant's BATTERY_STATUS:
    its cells' millivolts summed (`firmware_py.hil_link.battery_reading`)."""
    assert plant.battery is not None
    status = battery_status(plant.battery.reading(), plant.battery.spec)
    cells = [v for v in status.voltages if v != _CELL_UNKNOWN]
    return 1e-3 * sum(cells + [v for v in status.voltages_ext if v])


IN_PROCESS_LAW_SETTINGS = {LawKind.MPC: MpcParams(deadline_s=0.1)}
"""Law parameters of an in-process flight: the loop waits for the controller (it is not
real time), so the MPC's solves are bounded by their iteration cap alone (LMPC_MAX_ITER,
about 1 ms) and not also by the wall clock (LMPC_DEADLINE, 3 ms in the flight-controller
process): a run is the same on a loaded machine as on a quiet one."""


@dataclass(frozen=True)
class RunConfig:
    """How to run a scenario in process.

    Attributes
    ----------
    gains : str
        Flight-controller gain set (of the PID law, and of the PID a law falls back to).
    controller : str
        Control law: ``"pid"`` (the gain set's cascaded PID), ``"lqr"``, ``"lqg"``,
        ``"mpc"`` or ``"smc"`` (`firmware_py.laws`).
    airframe : str
        Plant airframe: preset name or TOML path (None: the scenario's suggestion or
        "report").
    control_rate_hz : float
        HIL_SENSOR / control-cycle rate [Hz].
    physics_rate_hz : float
        Plant integration rate [Hz].
    seed : int
        Sensor-noise and turbulence seed.
    noise_free : bool
        Ideal sensors (still through the estimator).
    warmup_s : float
        Sensor time on the ground before the scenario starts (estimator convergence).
    hover_settle_s : float
        For scenarios that start in the air: time to take off to and settle at the
        initial altitude before the scenario's time 0.
    wind : WindParams or None
    ground_effect : bool
    aerodynamics : bool
        The plant's rotor aerodynamics beyond hover (hub forces, blade flapping,
        translational lift: `simulator.aerodynamics`); False: the hover rotor model.
    gps_realistic : bool
        A GPS whose position wanders (`simulator.sensors.GPS_REALISTIC`); a scenario
        that sets ``gps_realistic`` turns it on too.
    log_every : int
        Log one row every this many control cycles.
    time_offset_us : int
        Added to the sensor time stamps (e.g. a Unix epoch start).
    vehicle_overrides : dict
        Fields of the flight controller's VehicleConfig to change.
    plant_mass_scale, plant_inertia_scale : float
        The plant's true mass and inertia relative to the airframe the flight
        controller is told about (robustness studies).
    motor_efficiency : float
        Thrust and reaction-torque factor of motor :data:`WEAK_MOTOR_INDEX` from the
        start, in (0, 1] (a weak motor or a damaged propeller: a
        :class:`quadbase.faults.MotorFault` in force before the warm-up; 1: healthy).
        A scenario's own motor fault or ``clear`` of the motors replaces it.
    thrust_scale : float
        The plant's rotor thrust coefficient over the airframe's (the one the flight
        controller is told): a propeller that gives more or less thrust per rotor speed
        squared than its configuration says.
    noise_scale : float
        Every sensor's noise std times this (`simulator.sensor_suite.SensorConfig.noise_scaled`;
        1: as configured).
    wire_precision : bool
        Round the HIL_SENSOR fields and the ESC commands to float32, as the MAVLink
        messages between the processes do (False: full float64 precision).
    truth : str
        Source of the logged true state: ``"exact"`` (the plant's float64 state) or
        ``"hil"`` (through HIL_STATE_QUATERNION's resolution, as the FC process logs it:
        about 1 cm position, 1 mm altitude, 1 cm/s velocity).
    params_file : str or None
        A parameter file (``NAME VALUE`` lines, or QGroundControl's layout) set in the
        flight controller before the flight, as a ground station's ``param load``
        would (`quadsitl.param_files`); e.g. what ``quadsitl autotune`` writes.
    params : tuple of (str, float)
        Parameters set after the file's (MAVLink names and wire values).
    """

    gains: str = "default"
    controller: str = "pid"
    airframe: str | None = None
    control_rate_hz: float = 250.0
    physics_rate_hz: float = 250.0
    seed: int = 1
    noise_free: bool = False
    warmup_s: float = ProcedureParams.warmup_s
    hover_settle_s: float = ProcedureParams.hover_settle_s
    wind: WindParams | None = None
    ground_effect: bool = False
    aerodynamics: bool = False
    gps_realistic: bool = False
    log_every: int = 1
    time_offset_us: int = 0
    vehicle_overrides: dict = field(default_factory=dict)
    plant_mass_scale: float = 1.0
    plant_inertia_scale: float = 1.0
    motor_efficiency: float = 1.0
    thrust_scale: float = 1.0
    noise_scale: float = 1.0
    wire_precision: bool = True
    truth: str = "exact"
    params_file: str | None = None
    params: tuple[tuple[str, float], ...] = ()

    def parameter_values(self) -> list[tuple[str, float]]:
        """The parameters the flight controller flies with beyond its defaults: the
        file's, then :attr:`params` (empty: none)."""
        values = [] if self.params_file is None else read_param_file(self.params_file)
        return values + [(str(n), float(v)) for n, v in self.params]

    def __post_init__(self) -> None:
        if self.truth not in TRUTH_SOURCES:
            raise ValueError(f"truth: use one of {list(TRUTH_SOURCES)}, got {self.truth!r}")
        if self.controller not in LAW_NAMES:
            raise ValueError(f"controller: use one of {list(LAW_NAMES)}, "
                             f"got {self.controller!r}")
        for name in ("plant_mass_scale", "plant_inertia_scale", "thrust_scale"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0.0):
                raise ValueError(f"{name}: must be finite and > 0, got {value!r}")
        if not (math.isfinite(self.noise_scale) and self.noise_scale >= 0.0):
            raise ValueError(f"noise_scale: must be finite and >= 0, got {self.noise_scale!r}")
        if not 0.0 < self.motor_efficiency <= 1.0:
            raise ValueError(f"motor_efficiency: must be in (0, 1], "
                             f"got {self.motor_efficiency!r}")

    @property
    def procedure(self) -> ProcedureParams:
        """The warm-up and hover-settle times as the scenario driver takes them."""
        return ProcedureParams(warmup_s=self.warmup_s, hover_settle_s=self.hover_settle_s)


def scenario_wind(scenario: Scenario) -> WindParams | None:
    """The plant's wind a scenario's ``[environment]`` asks for (None: still air)."""
    env = scenario.environment
    if not env.windy:
        return None
    return WindParams(mean_wind_ned_m_s=env.mean_wind_ned_m_s, turbulence=env.turbulence)


def wind_from_speed(speed_m_s: float, from_deg: float = 0.0,
                    turbulence: str = "none") -> WindParams | None:
    """The plant's wind of a speed, a direction and a turbulence level.

    Parameters
    ----------
    speed_m_s : float
        Mean wind speed [m/s], >= 0.
    from_deg : float
        Where the wind comes from [deg clockwise from true north], as weather reports
        give it: 90 is an east wind, whose air moves west.
    turbulence : str
        Dryden level: ``"none"``, ``"light"``, ``"moderate"`` or ``"severe"``
        (`simulator.environment.TURBULENCE_W20_KT`).

    Returns
    -------
    WindParams or None
        None for 0 m/s without turbulence (still air: the scenario's own wind applies).
    """
    if not (math.isfinite(speed_m_s) and speed_m_s >= 0.0):
        raise ValueError(f"wind speed: must be finite and >= 0 m/s, got {speed_m_s!r}")
    if not math.isfinite(from_deg):
        raise ValueError(f"wind direction: must be finite, got {from_deg!r}")
    if turbulence not in TURBULENCE_W20_KT:
        raise ValueError(f"turbulence: use one of {list(TURBULENCE_W20_KT)}, got {turbulence!r}")
    if speed_m_s == 0.0 and turbulence == "none":
        return None
    # the conversion a scenario's [environment] makes (the air moves away from where it
    # comes from)
    env = Environment(wind_m_s=speed_m_s, wind_from_deg=from_deg,
                      turbulence=turbulence)  # type: ignore[arg-type]
    return WindParams(mean_wind_ned_m_s=env.mean_wind_ned_m_s, turbulence=turbulence)  # type: ignore[arg-type]


def plant_airframe(airframe: Airframe, cfg: RunConfig) -> Airframe:
    """The vehicle the plant flies: ``airframe`` (what the flight controller is told)
    with ``cfg``'s true mass, inertia and thrust coefficient."""
    true_airframe = airframe
    if cfg.plant_mass_scale != 1.0 or cfg.plant_inertia_scale != 1.0:
        true_airframe = airframe.scaled(cfg.plant_mass_scale, cfg.plant_inertia_scale)
    if cfg.thrust_scale != 1.0:
        true_airframe = true_airframe.with_changes(
            thrust_coeff_n_s2=true_airframe.thrust_coeff_n_s2 * cfg.thrust_scale)
    return true_airframe


def config_for_scenario(cfg: RunConfig, scenario: Scenario) -> RunConfig:
    """``cfg`` with the scenario's wind (:func:`scenario_wind`) unless ``cfg`` sets one."""
    if cfg.wind is None:
        wind = scenario_wind(scenario)
        if wind is not None:
            return replace(cfg, wind=wind)
    return cfg


class Interrupted(KeyboardInterrupt):
    """A stop signal turned into an exception by the command line's handler, like the
    KeyboardInterrupt of SIGINT (so every ``except KeyboardInterrupt`` takes it)."""

    def __init__(self, signal_name: str = "SIGINT") -> None:
        super().__init__(signal_name)
        self.signal_name = signal_name


def interrupt_name(exc: BaseException) -> str:
    """The signal's name of a KeyboardInterrupt (an :class:`Interrupted` or SIGINT's)."""
    return getattr(exc, "signal_name", "SIGINT")


class RunStoppedError(RuntimeError):
    """The run stopped before the scenario's end; what was flown comes with it.

    Attributes
    ----------
    reason : str
        One line: why (``"interrupted (SIGTERM)"``, ``"the plant process was killed
        (SIGKILL)"``, ...); the message adds ``details`` (e.g. the processes' last log
        lines).
    interrupted : str or None
        The name of the signal that stopped the run (its exit code is then 130), None
        for a failure.
    partial : RunResult or None
        The scenario's rows so far (None: it had not started).
    extra : dict
        More for ``metrics.json`` (the stack's counters, as far as they were written).
    metrics : dict or None
        Set once the partial run folder is written (`quadsitl.flight`).
    """

    def __init__(self, reason: str, *, interrupted: str | None = None,
                 partial: RunResult | None = None, extra: dict | None = None,
                 details: str = "") -> None:
        super().__init__(reason + details)
        self.reason = reason
        self.interrupted = interrupted
        self.partial = partial
        self.extra = dict(extra or {})
        self.metrics: dict | None = None


@dataclass
class RunResult:
    """Columns of the logged time series and the run's bookkeeping."""

    columns: dict[str, np.ndarray]
    scenario: Scenario
    sim_time_s: float
    wall_time_s: float
    cycles: int | None  # control cycles run (None: unknown, a killed FC's partial run)
    events: list[tuple[float, str]]
    warmup_sim_s: float = 0.0
    warmup_wall_s: float = 0.0

    @property
    def realtime_factor(self) -> float:
        return self.sim_time_s / self.wall_time_s if self.wall_time_s > 0 else math.inf




class LockstepLoop:
    """The lockstep pairing of one plant and one flight controller in this process: one
    control cycle is a sensor sample, the controller's answer and the plant's steps."""

    def __init__(self, plant: Plant, fc: FlightController, cfg: RunConfig) -> None:
        self.plant, self.fc, self.cfg = plant, fc, cfg
        self.dt_s = 1.0 / cfg.control_rate_hz
        self.n_sub = round(cfg.physics_rate_hz / cfg.control_rate_hz)
        if self.n_sub < 1 or abs(self.n_sub * cfg.control_rate_hz - cfg.physics_rate_hz) > 1e-6:
            raise ValueError("physics_rate_hz must be a whole multiple of control_rate_hz")
        self.h = self.dt_s / self.n_sub
        self._last_mag = self._last_baro = None
        self._k = 0
        self._battery_every = max(1, round(cfg.control_rate_hz / BATTERY_RATE_HZ))
        self.pending_faults: list = []
        gps = plant.sensors.config.gps
        # the plant's local frame (its GPS home): the frame of the true north/east
        self.projection = LocalProjection(gps.home_lat_deg, gps.home_lon_deg,
                                          gps.home_alt_amsl_m)

    def queue_fault(self, event) -> str:
        """A scenario's fault event (the driver's fault sink): checked now, injected into
        the plant after this cycle's sensor sample and before its step, as a plant
        process applies a fault command that arrives with the reply to a sample. With
        ``wire_precision`` its magnitudes are rounded as MAV_CMD_INJECT_FAILURE's float32
        params would carry them (a gust or a clear as the project's extension command's
        float32 params)."""
        fault = event.fault_spec
        self.plant.faults.check(fault)
        faults: tuple = (fault,)
        if self.cfg.wire_precision:  # sent and read back as the two processes would
            command, params = fault_command(fault, self.plant.n_rotors)
            result = fault_command_faults(command, params, self.plant.n_rotors)
            if isinstance(result, Unsupported):
                raise ValueError(result.reason)
            faults = result
        self.pending_faults.extend(faults)
        return describe(fault)

    def sample_time_us(self) -> int:
        """HIL_SENSOR ``time_usec`` of the next sample (the plant's time)."""
        return self.cfg.time_offset_us + round(self.plant.time_s * 1e6)

    def truth(self, t_us: int) -> tuple[float, ...]:
        """The true state at the sample time, as configured (``RunConfig.truth``)."""
        plant = self.plant
        if self.cfg.truth == "exact":
            return plant.state
        g = hil_state_quaternion(t_us, plant.state, plant.specific_force_frd_m_s2(),
                                 self.projection, plant.wind_ned_m_s)
        q = _F32_4.unpack(_F32_4.pack(*g.attitude_quaternion))  # float32 on the wire
        p, q_, r = _F32_3.unpack(_F32_3.pack(g.rollspeed, g.pitchspeed, g.yawspeed))
        g = replace(g, attitude_quaternion=q, rollspeed=p, pitchspeed=q_, yawspeed=r)
        return state_from_hil_state_quaternion(g, self.projection)

    def cycle(self, t_us: int) -> None:
        """Sample the sensors at ``t_us``, run the FC cycle, step the plant one period."""
        plant, fc = self.plant, self.fc
        readings = plant.read_sensors(self.dt_s)
        fields = hil_sensor_fields(t_us, readings, self._last_mag, self._last_baro)
        if self.cfg.wire_precision:  # as HIL_SENSOR carries them: float32
            fields = (fields[0], *_F32_13.unpack(_F32_13.pack(*fields[1:14])), *fields[14:])
        msg = HilSensor(*fields)
        self.last_sample = msg
        if readings.mag is not None:
            self._last_mag = readings.mag
        if readings.baro is not None:
            self._last_baro = readings.baro
        if readings.gps is not None:
            fc.handle_gps(gps_sample_from_hil_gps(hil_gps(t_us, readings.gps)))
        if plant.battery is not None and self._k % self._battery_every == 0:
            # the plant process sends BATTERY_STATUS before this sample's HIL_SENSOR
            fc.battery_voltage_v = battery_voltage_v(plant)
        self._k += 1
        out = fc.handle_sensor(msg)
        commands = out.commands
        if self.cfg.wire_precision:  # as HIL_ACTUATOR_CONTROLS carries them: float32
            commands = struct.unpack(f"<{len(commands)}f", struct.pack(f"<{len(commands)}f",
                                                                      *commands))
        plant.motors_enabled = out.armed
        if self.pending_faults:
            for fault in self.pending_faults:
                plant.inject_fault(fault)
            self.pending_faults = []
        h = self.h
        plant.step(h, esc_commands=commands)
        for _ in range(self.n_sub - 1):
            plant.step(h)


def _check_faults(scenario: Scenario, plant: Plant) -> None:
    """Refuse, before flying, a fault this plant cannot take (a motor it lacks, ...)."""
    for k, ev in enumerate(scenario.events):
        if ev.action == "fault":
            try:
                plant.faults.check(ev.fault_spec)
                if isinstance(ev.fault_spec, BatterySag) and plant.battery is None:
                    raise ValueError("battery: this plant has no battery model")
            except ValueError as exc:
                raise ValueError(f"{scenario.source}: events[{k}].fault.{exc}") from None


def run_scenario(scenario: Scenario | str, cfg: RunConfig | None = None,
                 observe: Callable[[Plant, FlightController, HilSensor], None] | None = None,
                 built: Callable[[Plant, FlightController], None] | None = None,
                 ) -> RunResult:
    """Fly a scenario in process and return the logged columns.

    ``observe(plant, fc, sample)``, if given, is called after every scenario cycle with
    the HIL_SENSOR sample the flight controller handled (studies and tests that watch
    more than the log holds, e.g. a failure detector on the FC's view).
    ``built(plant, fc)``, if given, is called once with the two as built, before anything
    runs (benchmarks that time or record them).

    The plant's wind is ``cfg.wind``, else the scenario's (:func:`scenario_wind`).
    The flight controller is :func:`firmware_py.build.build_flight_controller`'s for the
    airframe (told as :func:`vehicle_config_for` tells it, with ``vehicle_overrides``)
    and the site's magnetic declination (as PX4 takes it from its magnetic model).

    Raises
    ------
    RunStoppedError
        SIGINT or SIGTERM (a KeyboardInterrupt) stopped the run: the rows flown so far
        come with it.
    RuntimeError
        The take-off of a hovering start was refused after the warm-up.
    ValueError
        A fault event this plant cannot take (e.g. a motor index it does not have).
    """
    cfg = cfg or RunConfig()
    if isinstance(scenario, str):
        scenario = load_scenario(scenario)
    cfg = config_for_scenario(cfg, scenario)
    airframe = get_airframe(cfg.airframe or scenario.airframe or "report")
    plant = build_plant(plant_airframe(airframe, cfg), physics_rate_hz=cfg.physics_rate_hz,
                        seed=cfg.seed, noise_free=cfg.noise_free, wind=cfg.wind,
                        ground_effect=cfg.ground_effect, aerodynamics=cfg.aerodynamics,
                        gps_realistic=cfg.gps_realistic or scenario.gps_realistic,
                        noise_scale=cfg.noise_scale)
    if cfg.motor_efficiency != 1.0:
        plant.inject_fault(MotorFault(index=WEAK_MOTOR_INDEX, efficiency=cfg.motor_efficiency))
    fc = build_flight_controller(vehicle_config_for(airframe, **cfg.vehicle_overrides),
                                 cfg.gains,
                                 mag_declination_deg=plant.sensors.config.mag.declination_deg,
                                 law=cfg.controller, law_settings=IN_PROCESS_LAW_SETTINGS)
    values = cfg.parameter_values()
    if values:
        apply_params(fc, values, cfg.params_file or "params")
    loop = LockstepLoop(plant, fc, cfg)
    if built is not None:
        built(plant, fc)
    _check_faults(scenario, plant)
    driver = ScenarioDriver(scenario, cfg.procedure, fault_sink=loop.queue_fault)
    log = FlightLog(cfg.log_every, setpoints=scenario.input == "setpoint",
                    navigation=scenario.navigation, truth_frame=loop.projection,
                    sensors=scenario.log_sensors)
    marks = {"start": time.perf_counter()}
    try:
        _fly(loop, driver, log, observe, marks)
    except KeyboardInterrupt as exc:  # SIGINT, or SIGTERM through the CLI's handler
        name = interrupt_name(exc)
        partial = None
        if "scenario" in marks and len(log):
            partial = _result(scenario, driver, log, fc, marks, time.perf_counter())
        raise RunStoppedError(f"interrupted ({name})", interrupted=name, partial=partial) from None
    end = time.perf_counter()
    if driver.error:
        raise RuntimeError(driver.error)
    # the driver finishes only after its scenario phase (at least one sample) has run
    return _result(scenario, driver, log, fc, marks, end)


def _fly(loop: LockstepLoop, driver: ScenarioDriver, log: FlightLog,
         observe: Callable[[Plant, FlightController, HilSensor], None] | None,
         marks: dict[str, float]) -> None:
    """The lockstep loop until the driver is done; ``marks["scenario"]`` gets the wall
    time [s, perf_counter] of the scenario's first sample."""
    plant, fc = loop.plant, loop.fc
    while not driver.finished:
        t_us = loop.sample_time_us()
        phase = driver.before_sample(fc, t_us)
        if phase is Phase.DONE:
            break
        if phase is Phase.SCENARIO:
            if "scenario" not in marks:
                marks["scenario"] = time.perf_counter()
            truth = loop.truth(t_us)
            loop.cycle(t_us)
            t_s = driver.scenario_time_s
            assert t_s is not None, "set by the driver for every scenario sample"
            log.add(t_s, truth, fc, driver.setpoint, loop.last_sample)
            if observe is not None:
                observe(plant, fc, loop.last_sample)
        else:
            loop.cycle(t_us)


def _result(scenario: Scenario, driver: ScenarioDriver, log: FlightLog, fc: FlightController,
            marks: dict[str, float], end: float) -> RunResult:
    """The run's result from its log (all of it, or what was flown when it stopped)."""
    assert driver.start_us is not None and driver.first_us is not None
    t0 = (driver.start_us - driver.first_us) / 1e6
    start = marks["scenario"]
    return RunResult(log.columns(), scenario, driver.scenario_elapsed_s, end - start,
                     fc.cycles, driver.events, warmup_sim_s=t0,
                     warmup_wall_s=start - marks["start"])
