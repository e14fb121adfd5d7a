"""In-process closed loop: plant + sensors + flight-controller core in lockstep.

Each control period the plant's sensors are sampled into HIL_SENSOR fields, the flight
controller's cycle (the same :class:`firmware_py.loop.FlightController` the FC process
runs) turns them into motor commands, and the plant advances one control period at its
physics rate with those commands. Nothing but sensor samples reaches the controller.

The flight controller is told the airframe's constants (mass, geometry, maximum thrust,
thrust model, inertia) the way a user configures a real one: see
:func:`vehicle_config_for`.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np

from firmware_py.commander import FlightMode
from firmware_py.control import Setpoint
from firmware_py.estimation import AttitudeFilterParams, EstimatorParams
from firmware_py.intake import gps_sample_from_hil_gps
from firmware_py.loop import FlightController, Sticks
from simulator.airframe import Airframe, get_airframe
from simulator.environment import Wind, WindParams, ground_effect_gain
from simulator.hil import hil_gps, hil_sensor
from simulator.plant import Plant, PlantConfig
from simulator.sensor_suite import SensorConfig, SensorSuite

from .scenario import Scenario, load_scenario
from .vehicles import vehicle_config_for

__all__ = ["RunConfig", "RunResult", "run_scenario", "vehicle_config_for"]

_MODE_ALIASES = {
    "stabilize": FlightMode.STABILIZE,
    "stabilized": FlightMode.STABILIZE,
    "althold": FlightMode.ALT_HOLD,
    "alt_hold": FlightMode.ALT_HOLD,
    "guided": FlightMode.GUIDED,
    "offboard": FlightMode.GUIDED,
    "takeoff": FlightMode.TAKEOFF,
    "land": FlightMode.LAND,
}


def mode_from_name(name: str) -> FlightMode:
    key = name.strip().lower().replace("-", "_")
    if key in _MODE_ALIASES:
        return _MODE_ALIASES[key]
    raise ValueError(f"unknown flight mode {name!r}: use one of {sorted(_MODE_ALIASES)}")


@dataclass(frozen=True)
class RunConfig:
    """How to run a scenario in process.

    Attributes
    ----------
    gains : str
        Flight-controller gain set.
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
    log_every : int
        Log one row every this many control cycles.
    time_offset_us : int
        Added to the sensor time stamps (e.g. a Unix epoch start).
    vehicle_overrides : dict
        Fields of the flight controller's VehicleConfig to change.
    plant_mass_scale, plant_inertia_scale : float
        The plant's true mass and inertia relative to the airframe the flight
        controller is told about (robustness studies).
    """

    gains: str = "default"
    airframe: str | None = None
    control_rate_hz: float = 250.0
    physics_rate_hz: float = 500.0
    seed: int = 1
    noise_free: bool = False
    warmup_s: float = 8.0
    hover_settle_s: float = 8.0
    wind: WindParams | None = None
    ground_effect: bool = False
    log_every: int = 1
    time_offset_us: int = 0
    vehicle_overrides: dict = field(default_factory=dict)
    plant_mass_scale: float = 1.0
    plant_inertia_scale: float = 1.0


@dataclass
class RunResult:
    """Columns of the logged time series and the run's bookkeeping."""

    columns: dict[str, np.ndarray]
    scenario: Scenario
    sim_time_s: float
    wall_time_s: float
    cycles: int
    events: list[tuple[float, str]]
    warmup_sim_s: float = 0.0
    warmup_wall_s: float = 0.0

    @property
    def realtime_factor(self) -> float:
        return self.sim_time_s / self.wall_time_s if self.wall_time_s > 0 else math.inf


def _build_plant(airframe: Airframe, cfg: RunConfig) -> Plant:
    wind = Wind(cfg.wind, rng=cfg.seed + 1000) if cfg.wind is not None else None
    return Plant(
        airframe,
        PlantConfig(physics_rate_hz=cfg.physics_rate_hz, ground_effect=cfg.ground_effect),
        wind=wind,
        ground_effect_gain=ground_effect_gain if cfg.ground_effect else None,
        sensors=SensorSuite(seed=cfg.seed, noise_free=cfg.noise_free),
    )


def _build_fc(airframe: Airframe, cfg: RunConfig, sensors: SensorConfig) -> FlightController:
    """The flight controller, configured as a user would for this airframe and site
    (the magnetic declination comes from the site, as PX4 takes it from its WMM table)."""
    declination = math.radians(sensors.mag.declination_deg)
    estimator = EstimatorParams(attitude=AttitudeFilterParams(mag_declination_rad=declination))
    vehicle = vehicle_config_for(airframe, **cfg.vehicle_overrides)
    return FlightController(vehicle, cfg.gains, estimator=estimator)


class _Loop:
    """The lockstep pairing of one plant and one flight controller."""

    def __init__(self, plant: Plant, fc: FlightController, cfg: RunConfig) -> None:
        self.plant, self.fc, self.cfg = plant, fc, cfg
        self.dt_s = 1.0 / cfg.control_rate_hz
        self.n_sub = round(cfg.physics_rate_hz / cfg.control_rate_hz)
        if self.n_sub < 1 or abs(self.n_sub * cfg.control_rate_hz - cfg.physics_rate_hz) > 1e-6:
            raise ValueError("physics_rate_hz must be a whole multiple of control_rate_hz")
        self.h = self.dt_s / self.n_sub
        self._last_mag = self._last_baro = None

    def cycle(self) -> None:
        plant, fc = self.plant, self.fc
        readings = plant.read_sensors(self.dt_s)
        t_us = self.cfg.time_offset_us + round(plant.time_s * 1e6)
        msg = hil_sensor(t_us, readings, self._last_mag, self._last_baro)
        if readings.mag is not None:
            self._last_mag = readings.mag
        if readings.baro is not None:
            self._last_baro = readings.baro
        if readings.gps is not None:
            fc.handle_gps(gps_sample_from_hil_gps(hil_gps(t_us, readings.gps)))
        out = fc.handle_sensor(msg)
        plant.motors_enabled = out.armed
        h = self.h
        plant.step(h, esc_commands=out.commands)
        for _ in range(self.n_sub - 1):
            plant.step(h)


def run_scenario(scenario: Scenario | str, cfg: RunConfig | None = None) -> RunResult:
    """Fly a scenario in process and return the logged columns."""
    cfg = cfg or RunConfig()
    if isinstance(scenario, str):
        scenario = load_scenario(scenario)
    airframe = get_airframe(cfg.airframe or scenario.airframe or "report")
    true_airframe = airframe
    if cfg.plant_mass_scale != 1.0 or cfg.plant_inertia_scale != 1.0:
        true_airframe = airframe.scaled(cfg.plant_mass_scale, cfg.plant_inertia_scale)
    plant = _build_plant(true_airframe, cfg)
    fc = _build_fc(airframe, cfg, plant.sensors.config)
    loop = _Loop(plant, fc, cfg)
    plant.reset()
    wall0 = time.perf_counter()
    _warm_up(loop, cfg, scenario)
    warm_wall = time.perf_counter() - wall0
    wall0 = time.perf_counter()
    t0 = plant.time_s
    log = _Log(cfg.log_every)
    events: list[tuple[float, str]] = []
    n = round(scenario.duration_s * cfg.control_rate_hz)
    prev_t = -1.0
    times = np.arange(n) * loop.dt_s
    tracks = scenario.setpoints(times)  # every channel's set-point at every cycle
    names = list(tracks)
    rows = list(zip(*[tracks[name].tolist() for name in names]))
    last = None
    for k in range(n):
        t = k * loop.dt_s
        for ev in scenario.events_between(prev_t if prev_t >= 0 else -1e-9, t + 1e-12):
            events.append((t, _apply_event(fc, ev, scenario)))
        prev_t = t + 1e-12
        if rows[k] != last:
            last = rows[k]
            sp = dict(zip(names, last))
            _apply_setpoint(fc, scenario, sp)
        loop.cycle()
        log.add(t, plant, fc, sp, scenario)
    wall = time.perf_counter() - wall0
    return RunResult(log.columns(), scenario, plant.time_s - t0, wall, fc.cycles, events,
                     warmup_sim_s=t0, warmup_wall_s=warm_wall)


def _warm_up(loop: _Loop, cfg: RunConfig, scenario: Scenario) -> None:
    """Let the estimator converge on the ground; for a scenario that starts in the air,
    take off in GUIDED to its initial altitude and settle there first."""
    for _ in range(round(cfg.warmup_s * cfg.control_rate_hz)):
        loop.cycle()
    if scenario.start != "hover":
        return
    fc = loop.fc
    fc.set_guided(Setpoint(altitude_m=scenario.initial_altitude_m))
    result = fc.arm()
    if not result.accepted:
        raise RuntimeError(f"could not arm after warm-up: {result.reason}")
    fc.set_mode(FlightMode.GUIDED)
    for _ in range(round(cfg.hover_settle_s * cfg.control_rate_hz)):
        loop.cycle()


def _apply_event(fc: FlightController, ev, scenario: Scenario) -> str:
    action = ev.action
    if action == "arm":
        result = fc.arm()
        if scenario.input == "setpoint":
            fc.set_mode(FlightMode.GUIDED)
        elif scenario.mode:
            fc.set_mode(mode_from_name(scenario.mode))
    elif action == "disarm":
        result = fc.disarm()
    elif action == "takeoff":
        result = fc.takeoff(ev.altitude_m)
    elif action == "land":
        result = fc.land()
    elif action == "mode":
        result = fc.set_mode(mode_from_name(ev.name))
    else:
        return f"{action}: not supported in this version"
    return f"{action}: {'accepted' if result.accepted else 'refused: ' + result.reason}"


def _apply_setpoint(fc: FlightController, scenario: Scenario, sp: dict) -> None:
    """Hand one set-point (the scenario's channels at a time) to the flight controller."""
    if scenario.input == "setpoint":
        fc.set_guided(
            Setpoint(
                altitude_m=sp["altitude"],
                roll_rad=math.radians(sp["roll"]),
                pitch_rad=math.radians(sp["pitch"]),
                yaw_rad=math.radians(sp["yaw"]),
            )
        )
    else:
        fc.set_sticks(Sticks(sp["throttle"], sp["roll"], sp["pitch"], sp["yaw"]))


class _Log:
    """Raw rows in the loop (cheap), turned into unit-converted columns at the end."""

    NAMES = (
        "time_s", "north_m", "east_m", "down_m", "true_altitude_m", "est_altitude_m",
        "true_climb_m_s", "est_climb_m_s", "true_roll_deg", "true_pitch_deg", "true_yaw_deg",
        "est_roll_deg", "est_pitch_deg", "est_yaw_deg", "esc_0", "esc_1", "esc_2", "esc_3",
        "armed",
    )
    _NAN_ATT = (math.nan, math.nan, math.nan)

    def __init__(self, every: int) -> None:
        self.every = every
        self.rows: list[tuple] = []
        self.sp_rows: list[tuple] = []
        self._k = 0

    def add(self, t: float, plant: Plant, fc: FlightController, sp: dict, scenario) -> None:
        self._k += 1
        if (self._k - 1) % self.every:
            return
        att, alt = fc.attitude, fc.altitude
        out = fc.output
        self.rows.append((
            t, plant.state,
            (att.roll_rad, att.pitch_rad, att.yaw_rad) if att is not None else self._NAN_ATT,
            (alt.altitude_m, alt.climb_rate_m_s) if alt is not None else self._NAN_ATT[:2],
            out.commands, out.armed,
        ))
        if scenario.input == "setpoint":
            self.sp_rows.append((sp["altitude"], sp["roll"], sp["pitch"], sp["yaw"]))

    def columns(self) -> dict[str, np.ndarray]:
        n = len(self.rows)
        t = np.array([r[0] for r in self.rows], dtype=float)
        state = np.array([r[1] for r in self.rows], dtype=float).reshape(n, 13)
        est = np.array([r[2] for r in self.rows], dtype=float).reshape(n, 3)
        alt = np.array([r[3] for r in self.rows], dtype=float).reshape(n, 2)
        esc = np.zeros((n, 4))
        for i, r in enumerate(self.rows):
            c = r[4][:4]
            esc[i, : len(c)] = c
        qw, qx, qy, qz = state[:, 6], state[:, 7], state[:, 8], state[:, 9]
        roll = np.arctan2(2 * (qw * qx + qy * qz), 1 - 2 * (qx * qx + qy * qy))
        pitch = np.arcsin(np.clip(2 * (qw * qy - qz * qx), -1.0, 1.0))
        yaw = np.arctan2(2 * (qw * qz + qx * qy), 1 - 2 * (qy * qy + qz * qz))
        values = [
            t, state[:, 0], state[:, 1], state[:, 2], -state[:, 2], alt[:, 0], -state[:, 5],
            alt[:, 1], np.degrees(roll), np.degrees(pitch), np.degrees(yaw),
            np.degrees(est[:, 0]), np.degrees(est[:, 1]), np.degrees(est[:, 2]),
            esc[:, 0], esc[:, 1], esc[:, 2], esc[:, 3],
            np.array([float(r[5]) for r in self.rows]),
        ]
        cols = dict(zip(self.NAMES, values, strict=True))
        if self.sp_rows:
            sp = np.array(self.sp_rows, dtype=float)
            for i, ch in enumerate(("altitude_m", "roll_deg", "pitch_deg", "yaw_deg")):
                cols[f"sp_{ch}"] = sp[:, i]
        return cols
